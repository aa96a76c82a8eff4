"""The recorder's bags, read back by independent readers: rosbags and mcap's own reader."""
import json
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock

from pneumatic_common import contract
from pneumatic_eval import bag_metadata, msgdefs
from pneumatic_eval.mcap_recorder import BagRecorder, QosProfile, RecorderError

from ros_messages import fluid_pressure, joint_state, trajectory, wire

SAMPLES = 300


def contract_messages():
    """(topic, type, bytes, log_ns, publish_ns) of a short trial on every contract topic."""
    out = []
    for k in range(SAMPLES):
        stamp = 5_000_000_000 + k * 1_000_000
        log = stamp + 30_000
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(stamp, 1_000_000_000)
        out.append(('/clock', 'rosgraph_msgs/msg/Clock', serialize_message(clock), log, None))
        out.append(('/state', 'sensor_msgs/msg/JointState',
                    serialize_message(joint_state(stamp, position=(0.25 + k * 1e-4,))),
                    log, stamp))
        for i, topic in enumerate(('/chamber_1/pressure', '/chamber_2/pressure')):
            out.append((topic, 'sensor_msgs/msg/FluidPressure',
                        serialize_message(fluid_pressure(stamp, 3e5 + 1e3 * i + k)), log, stamp))
        command = joint_state(stamp, names=('valve',), position=(), velocity=(),
                              effort=(k * 0.01,))
        out.append(('/valve/command', 'sensor_msgs/msg/JointState',
                    wire(command, 'sensor_msgs/msg/JointState'), log + 50_000, stamp))
        if k % 50 == 0:
            points = [(j * 1_000_000, [0.25], [0.0], [0.0], [0.0]) for j in range(200)]
            out.append(('/reference', 'trajectory_msgs/msg/JointTrajectory',
                        serialize_message(trajectory(stamp, points)), log, stamp))
        if k % 100 == 0:
            diag = DiagnosticArray()
            diag.header.stamp.sec = 5
            diag.status = [DiagnosticStatus(name='plant_node: loop', message='ok',
                                            values=[KeyValue(key='samples_published',
                                                             value=str(k))])]
            out.append(('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
                        serialize_message(diag), log, 5_000_000_000))
    return out


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    directory = tmp_path_factory.mktemp('bags') / 'trial'
    messages = contract_messages()
    qos = QosProfile.from_rclpy(contract.sample_publisher_qos())
    with BagRecorder(directory, compression='zstd', chunk_size=16_384,
                     custom_data={'controller': 'smc'}) as recorder:
        channels = {}
        for topic, type_name, data, log, publish in messages:
            if topic not in channels:
                channels[topic] = recorder.add_topic(topic, type_name, [qos])
            recorder.write(channels[topic], data, log, publish)
    return directory, messages


def expected_counts(messages):
    counts = {}
    for topic, *_ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    return counts


def test_bag_directory_layout(recorded):
    directory, _ = recorded
    assert sorted(p.name for p in directory.iterdir()) == ['metadata.yaml', 'trial_0.mcap']


def test_rosbags_reads_every_topic_type_and_message(recorded):
    directory, messages = recorded
    counts = expected_counts(messages)
    types = {topic: type_name for topic, type_name, *_ in messages}
    with AnyReader([directory]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == types
        assert {c.topic: c.msgcount for c in reader.connections} == counts
        got = {topic: [] for topic in counts}
        for connection, timestamp, raw in reader.messages():
            got[connection.topic].append((timestamp, raw,
                                          reader.deserialize(raw, connection.msgtype)))
    for topic in counts:
        sent = [(log, data) for t, _, data, log, _ in messages if t == topic]
        assert [(ts, bytes(raw)) for ts, raw, _ in got[topic]] == sent, topic
    state = [m for _, _, m in got['/state']]
    assert [s.position[0] for s in state] == [0.25 + k * 1e-4 for k in range(SAMPLES)]
    assert got['/reference'][0][2].points[199].time_from_start.nanosec == 199_000_000
    assert got['/diagnostics'][1][2].status[0].values[0].value == '100'


def test_mcap_reader_with_crcs_sees_the_ros2_profile(recorded):
    directory, messages = recorded
    with open(directory / 'trial_0.mcap', 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(messages)
        assert summary.statistics.chunk_count > 5
        by_topic = {c.topic: c for c in summary.channels.values()}
        for topic, type_name, *_ in messages:
            channel = by_topic[topic]
            schema = summary.schemas[channel.schema_id]
            assert (schema.name, schema.encoding, channel.message_encoding) == (
                type_name, 'ros2msg', 'cdr')
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert qos[0]['reliability'] == 'reliable' and qos[0]['depth'] == contract.SAMPLE_HISTORY_DEPTH
            assert qos[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
        read = [(ch.topic, bytes(m.data), m.log_time, m.publish_time)
                for _, ch, m in reader.iter_messages(log_time_order=False)]
        assert read == [(t, d, log, log if pub is None else pub)
                        for t, _, d, log, pub in messages]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        information = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
        assert information['message_count'] == len(messages)


def test_schema_is_msg_text_with_dependencies(recorded):
    directory, _ = recorded
    with open(directory / 'trial_0.mcap', 'rb') as f:
        schemas = {s.name: s.data.decode() for s in make_reader(f).get_summary().schemas.values()}
    separator = '\n' + '=' * 80 + '\n'
    parts = schemas['trajectory_msgs/msg/JointTrajectory'].split(separator)
    share = Path(msgdefs._share_file('trajectory_msgs/msg/JointTrajectory', '.msg')).parents[2]
    assert parts[0] == (share / 'trajectory_msgs/msg/JointTrajectory.msg').read_text()
    names = [p.split('\n', 1)[0] for p in parts[1:]]
    assert names == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                     'MSG: trajectory_msgs/JointTrajectoryPoint',
                     'MSG: builtin_interfaces/Duration']
    for part in parts[1:]:
        header, text = part.split('\n', 1)
        pkg, name = header[len('MSG: '):].split('/')
        assert text == (share / pkg / 'msg' / f'{name}.msg').read_text()
    diag = schemas['diagnostic_msgs/msg/DiagnosticArray']
    assert 'MSG: diagnostic_msgs/KeyValue\n' in diag
    assert schemas['rosgraph_msgs/msg/Clock'].count('MSG: ') == 1


def test_metadata_yaml_is_rosbag2_version_9(recorded):
    directory, messages = recorded
    info = yaml.safe_load((directory / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['trial_0.mcap']
    assert info['message_count'] == len(messages)
    logs = [log for *_, log, _ in messages]
    assert info['starting_time']['nanoseconds_since_epoch'] == min(logs)
    assert info['duration']['nanoseconds'] == max(logs) - min(logs)
    assert info['files'][0]['path'] == 'trial_0.mcap'
    assert info['files'][0]['message_count'] == len(messages)
    assert (info['compression_format'], info['compression_mode']) == ('', '')
    assert info['custom_data'] == {'controller': 'smc'}
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == expected_counts(messages)
    topic = info['topics_with_message_count'][0]['topic_metadata']
    assert topic['serialization_format'] == 'cdr'
    assert topic['type_description_hash'] == msgdefs.type_hash(topic['type'])
    assert topic['offered_qos_profiles'][0]['history'] == 'keep_last'
    hashes = json.loads(msgdefs._share_file('sensor_msgs/msg/JointState', '.json').read_text())
    expected = hashes['type_hashes'][0]['hash_string']
    assert msgdefs.type_hash('sensor_msgs/msg/JointState') == expected


@pytest.mark.parametrize('compression', ['lz4', 'none'])
def test_other_compressions_read_back(tmp_path, compression):
    data = serialize_message(joint_state(1))
    with BagRecorder(tmp_path / 'b', compression=compression, chunk_size=1000) as recorder:
        channel = recorder.add_topic('/state', 'sensor_msgs/msg/JointState')
        for k in range(100):
            recorder.write(channel, data, k)
    with open(tmp_path / 'b' / 'b_0.mcap', 'rb') as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == 100
    with AnyReader([tmp_path / 'b']) as reader:
        assert sum(1 for _ in reader.messages()) == 100


def test_recorder_refuses_what_it_cannot_do(tmp_path):
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('')
    with pytest.raises(RecorderError, match='not empty'):
        BagRecorder(tmp_path / 'full')
    with pytest.raises(RecorderError, match='compression'):
        BagRecorder(tmp_path / 'a', compression='gzip')
    with BagRecorder(tmp_path / 'b') as recorder:
        recorder.add_topic('/state', 'sensor_msgs/msg/JointState')
        with pytest.raises(RecorderError, match='already recorded'):
            recorder.add_topic('/state', 'sensor_msgs/msg/FluidPressure')
        with pytest.raises(RecorderError, match='no message definition'):
            recorder.add_topic('/x', 'no_such_pkg/msg/Thing')


def test_a_chunk_is_written_after_chunk_duration_of_log_time(tmp_path):
    """With a time limit a chunk ends after that much log time though far below its size,
    so a killed recorder loses at most that span; without, one chunk holds it all."""
    data = serialize_message(joint_state(1))
    spans = {}
    for name, duration in (('timed', 100_000_000), ('sized', None)):
        with BagRecorder(tmp_path / name, chunk_duration_ns=duration) as recorder:
            channel = recorder.add_topic('/state', 'sensor_msgs/msg/JointState')
            for k in range(1000):                      # 1 s at 1 kHz, ~100 kB
                recorder.write(channel, data, k * 1_000_000)
        with open(tmp_path / name / f'{name}_0.mcap', 'rb') as f:
            summary = make_reader(f, validate_crcs=True).get_summary()
        spans[name] = [(c.message_start_time, c.message_end_time)
                       for c in summary.chunk_indexes]
    assert len(spans['sized']) == 1
    assert len(spans['timed']) == 10
    assert all(end - start == 100_000_000 for start, end in spans['timed'][:-1])


def test_the_recording_parameters_come_first_and_in_custom_data(tmp_path):
    """The parameters record is the first record after the header (before any chunk, so
    a killed recorder keeps it); mcap's reader sees it; metadata.yaml repeats it."""
    parameters = {'valve.conductance_max': '1e-07', 'valve.voltage_max': '10.0',
                  'steady_state_after': '1.0'}
    with BagRecorder(tmp_path / 'bag', custom_data={'recorded_by': '/me'},
                     parameters=parameters) as recorder:
        qos = (QosProfile.from_rclpy(contract.sample_publisher_qos()),)
        for topic, type_name, data, log, publish in contract_messages()[:50]:
            recorder.write(recorder.add_topic(topic, type_name, qos), data, log, publish)
    raw = recorder.path.read_bytes()
    header_end = 8 + 9 + int.from_bytes(raw[9:17], 'little')
    assert raw[header_end] == 0x0C                          # Metadata
    assert bag_metadata.metadata_records(recorder.path) == {
        bag_metadata.RECORD_NAME: parameters, 'rosbag2': bag_metadata.metadata_records(
            recorder.path)['rosbag2']}
    with open(recorder.path, 'rb') as f:
        names = [m.name for m in make_reader(f, validate_crcs=True).iter_metadata()]
    assert names == [bag_metadata.RECORD_NAME, 'rosbag2']
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['custom_data'] == {'recorded_by': '/me',
                                                                  **parameters}
    assert bag_metadata.recorded_parameters(tmp_path / 'bag') == {
        k: float(v) for k, v in parameters.items()}
