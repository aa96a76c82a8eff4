"""repair_bag: a bag cut as a killed recorder leaves it is made whole for rosbags and mcap."""
import shutil

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from pneumatic_common import contract
from pneumatic_eval import bag_metadata, bag_reader, bag_repair
from pneumatic_eval.mcap_recorder import BagRecorder, QosProfile

from test_mcap_recorder import contract_messages


def _cut_bag(directory, cut_inside_chunk=0, parameters=None):
    """A bag whose recorder 'died': the file as it is after the last complete chunk
    (the open chunk only in memory), optionally cut ``cut_inside_chunk`` bytes further
    into a chunk that was written. Returns (bag directory, messages in the whole chunks)."""
    recorder = BagRecorder(directory / 'src', chunk_size=16 * 1024, parameters=parameters)
    qos = (QosProfile.from_rclpy(contract.sample_publisher_qos()),)
    channels = {}
    sizes = []                      # file size and messages written at each chunk's end
    for topic, type_name, data, log, publish in contract_messages():
        if topic not in channels:
            channels[topic] = recorder.add_topic(topic, type_name, qos)
        before = recorder._writer.chunk_count
        recorder.write(channels[topic], data, log, publish)
        if recorder._writer.chunk_count != before:
            sizes.append((recorder.path.stat().st_size, recorder.message_count))
    assert len(sizes) >= 4
    bag = directory / 'cut'
    bag.mkdir()
    (size, complete), (next_size, _) = sizes[-2], sizes[-1]
    with open(recorder.path, 'rb') as f:
        data = f.read(next_size)
    assert cut_inside_chunk < next_size - size
    (bag / 'cut_0.mcap').write_bytes(data[:size + cut_inside_chunk] if cut_inside_chunk
                                     else data[:next_size])
    recorder.close()
    return bag, (complete if cut_inside_chunk else sizes[-1][1])


def _rosbags_count(bag):
    with AnyReader([bag]) as reader:
        count = 0
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
        return count


@pytest.mark.parametrize('cut', [0, 1000])
def test_a_cut_bag_is_made_whole_for_rosbags_and_mcap(tmp_path, cut):
    bag, complete = _cut_bag(tmp_path, cut)
    with pytest.raises(Exception):
        _rosbags_count(bag)                         # no metadata.yaml: refused
    result = bag_repair.repair(bag)
    assert result.repaired and result.messages == complete and result.damaged_chunks == 0
    assert (bag / 'cut_0.mcap.cut').is_file()       # the cut file is kept
    assert _rosbags_count(bag) == complete
    with open(bag / 'cut_0.mcap', 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == complete
        assert sum(1 for _ in reader.iter_messages()) == complete
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == complete
    assert sum(t['message_count'] for t in info['topics_with_message_count']) == complete
    state = [t for t in info['topics_with_message_count']
             if t['topic_metadata']['name'] == '/state'][0]['topic_metadata']
    assert state['type'] == 'sensor_msgs/msg/JointState'
    assert state['offered_qos_profiles'][0]['depth'] == contract.SAMPLE_HISTORY_DEPTH
    assert state['type_description_hash'].startswith('RIHS01_')
    recording = bag_reader.read_bag(bag)
    assert not recording.truncated
    assert recording.trial.state.stamp_ns.size > 0
    # A second run finds it whole and changes nothing.
    again = bag_repair.repair(bag)
    assert not again.repaired and not again.metadata_written


def test_a_whole_file_without_metadata_gets_only_its_metadata(tmp_path):
    bag, complete = _cut_bag(tmp_path)
    whole = tmp_path / 'src'
    copy = tmp_path / 'whole'
    shutil.copytree(whole, copy)
    (copy / 'src_0.mcap').rename(copy / 'whole_0.mcap')
    (copy / 'metadata.yaml').unlink()
    original = (copy / 'whole_0.mcap').read_bytes()
    result = bag_repair.repair(copy)
    assert not result.repaired and result.metadata_written
    assert (copy / 'whole_0.mcap').read_bytes() == original
    assert _rosbags_count(copy) == result.messages == len(contract_messages())


def test_unreadable_input_is_one_clear_error(tmp_path, capsys):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'text').mkdir()
    (tmp_path / 'text' / 'text_0.mcap').write_text('not a bag')
    assert bag_repair.main([str(tmp_path / 'missing'), str(tmp_path / 'empty'),
                            str(tmp_path / 'text')]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith('repair_bag: ') for line in lines)
    assert 'no such file' in lines[0] and 'no .mcap' in lines[1] and 'MCAP' in lines[2]


def test_a_cut_bag_keeps_its_recording_parameters(tmp_path):
    """The parameters record, written before the first chunk, survives the kill, and the
    repaired file and its metadata.yaml carry it (analyze then uses the bag's valve)."""
    recorded = {'valve.conductance_max': '2e-07', 'valve.voltage_max': '10.0',
                'steady_state_after': '0.5'}
    bag, _ = _cut_bag(tmp_path, 1000, parameters=recorded)
    assert bag_metadata.recorded_parameters(bag) == {k: float(v) for k, v in recorded.items()}
    assert bag_repair.repair(bag).repaired
    assert bag_metadata.metadata_records(bag / 'cut_0.mcap')[bag_metadata.RECORD_NAME] == recorded
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert {k: info['custom_data'][k] for k in recorded} == recorded
    with open(bag / 'cut_0.mcap', 'rb') as f:
        records = {m.name: m.metadata for m in make_reader(f, validate_crcs=True).iter_metadata()}
    assert records[bag_metadata.RECORD_NAME] == recorded
    assert bag_metadata.recorded_parameters(bag)['valve.conductance_max'] == 2e-7
