"""bag_reader: values, truncated bags, bags of other writers, and one-line errors."""
import sqlite3

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message
from mcap.writer import Writer
from rclpy.serialization import serialize_message

from pneumatic_eval import bag_reader, synthetic
from pneumatic_eval.bag_reader import BagError, Topics, read_bag
from pneumatic_eval.mcap_recorder import BagRecorder

from ros_messages import fluid_pressure, joint_state, wire

DURATION = 3.0


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    directory = tmp_path_factory.mktemp('reader') / 'trial'
    synthetic.write_synthetic_bag(directory, duration_s=DURATION, chunk_size=64 * 1024)
    return directory


def test_reads_every_sample_with_its_values(bag):
    recording = read_bag(bag)
    assert not recording.truncated and recording.problem == ''
    n = int(DURATION * 1000)
    assert recording.message_counts == {'/state': n, '/chamber_1/pressure': n,
                                        '/chamber_2/pressure': n, '/valve/command': n,
                                        '/reference': n // 50}
    trial = recording.trial
    stamps = np.arange(n) * 1_000_000
    t = stamps * 1e-9
    assert np.array_equal(trial.state.stamp_ns, stamps)
    assert np.array_equal(trial.state.log_ns, stamps + 100_000)
    assert np.array_equal(trial.state.position, synthetic.position(t))
    assert np.array_equal(trial.state.velocity, synthetic.desired(t)[1])
    assert np.array_equal(trial.command.stamp_ns, stamps)
    assert np.array_equal(trial.command.log_ns, stamps + 300_000)
    assert np.array_equal(trial.command.voltage, synthetic.voltage(t))
    assert np.array_equal(trial.pressure_1.pressure, synthetic.pressures(t)[0])
    assert np.array_equal(trial.pressure_2.pressure, synthetic.pressures(t)[1])
    first, last = trial.reference[0], trial.reference[-1]
    assert len(first.times_ns) == 200 and first.times_ns[-1] == 199_000_000
    assert np.array_equal(last.dddy, synthetic.desired(last.times_ns * 1e-9)[3])
    assert recording.non_finite == {'state.position': 0, 'command.voltage': 0,
                                    'pressure_1.pressure': 0, 'pressure_2.pressure': 0}


def test_reads_the_mcap_file_itself_too(bag):
    recording = read_bag(bag / 'trial_0.mcap')
    assert recording.message_counts['/state'] == int(DURATION * 1000)


def independent_message_counts(path):
    """Messages per topic that mcap's stream reader yields before the file ends."""
    counts, channels = {}, {}
    with open(path, 'rb') as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels[record.channel_id]
                    counts[topic] = counts.get(topic, 0) + 1
        except (McapError, EOFError, ValueError, Exception):  # noqa: BLE001 - the cut
            pass
    return counts


@pytest.mark.parametrize('fraction', [0.31, 0.5, 0.77, 0.999])
def test_truncated_bag_returns_the_complete_chunks(bag, tmp_path, fraction):
    source = bag / 'trial_0.mcap'
    data = source.read_bytes()
    cut = int(len(data) * fraction)
    (tmp_path / 'cut').mkdir()
    target = tmp_path / 'cut' / 'cut_0.mcap'
    target.write_bytes(data[:cut])
    recording = read_bag(tmp_path / 'cut')
    assert recording.truncated
    assert 'byte' in recording.problem and '\n' not in recording.problem
    expected = independent_message_counts(target)
    assert recording.message_counts == {t: expected.get(t, 0) for t in recording.message_counts}
    full = read_bag(bag).trial
    n = recording.trial.state.stamp_ns.size
    assert 0 < n <= full.state.stamp_ns.size
    if fraction < 0.9:
        assert n < full.state.stamp_ns.size
    assert np.array_equal(recording.trial.state.position, full.state.position[:n])


def test_bag_of_a_killed_recorder(tmp_path):
    recorder = synthetic.write_synthetic_bag(tmp_path / 'killed', duration_s=1.0,
                                             chunk_size=32 * 1024, close=False)
    # Nothing more is written: the file is what a SIGKILL would leave (every write flushed).
    recording = read_bag(tmp_path / 'killed')
    assert recording.truncated
    counts = independent_message_counts(recorder.path)
    assert recording.message_counts['/state'] == counts['/state']
    assert 0 < counts['/state'] < 1000


def test_namespaced_bag_and_topic_options(tmp_path):
    state = wire(joint_state(1), 'sensor_msgs/msg/JointState')
    command = wire(joint_state(1, names=('valve',), position=(), velocity=(), effort=(1.5,)),
                   'sensor_msgs/msg/JointState')
    from ros_messages import trajectory
    reference = serialize_message(trajectory(0, [(0, [0.3], [0.0], [0.0], [0.0])] * 1))
    topics = (('state', 'sensor_msgs/msg/JointState', state),
              ('valve/command', 'sensor_msgs/msg/JointState', command),
              ('reference', 'trajectory_msgs/msg/JointTrajectory', reference))
    with BagRecorder(tmp_path / 'axis2') as recorder:
        for name, type_name, data in topics:
            recorder.write(recorder.add_topic(f'/axis2/{name}', type_name), data, 5)
    recording = read_bag(tmp_path / 'axis2')
    assert recording.namespace == '/axis2'
    assert recording.topics['state'] == '/axis2/state'
    assert recording.trial.command.voltage.tolist() == [1.5]
    assert recording.warnings == [
        'no pressure_1 topic in the bag (sensor_msgs/msg/FluidPressure)',
        'no pressure_2 topic in the bag (sensor_msgs/msg/FluidPressure)']
    absolute = Topics(state='/axis2/state', command='/axis2/valve/command',
                      reference='/axis2/reference')
    assert read_bag(tmp_path / 'axis2', topics=absolute).topics == recording.topics
    with pytest.raises(BagError, match='no topic /state '):
        read_bag(tmp_path / 'axis2', namespace='/')
    # Two axes in one bag: the namespace must be chosen.
    with BagRecorder(tmp_path / 'both') as recorder:
        for ns in ('/axis2', '/axis3'):
            for name, type_name, data in topics:
                recorder.write(recorder.add_topic(f'{ns}/{name}', type_name), data, 5)
    with pytest.raises(BagError, match=r'several state topics \(/axis2/state, /axis3/state\); '
                                       'choose one with --namespace'):
        read_bag(tmp_path / 'both')
    assert read_bag(tmp_path / 'both', namespace='axis3').topics['command'] == \
        '/axis3/valve/command'


def test_bag_written_by_rosbags_is_read(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer as RosbagsWriter
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    path = tmp_path / 'rosbags'
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {name: writer.add_connection(name, type_name, typestore=typestore)
                 for name, type_name in (('/state', 'sensor_msgs/msg/JointState'),
                                         ('/valve/command', 'sensor_msgs/msg/JointState'),
                                         ('/reference', 'trajectory_msgs/msg/JointTrajectory'))}
        for k in range(50):
            writer.write(conns['/state'], k * 1000, wire(joint_state(k * 10, position=(k * 0.1,)),
                                                           'sensor_msgs/msg/JointState'))
            writer.write(conns['/valve/command'], k * 1000 + 1, wire(
                joint_state(k * 10, names=('valve',), position=(), velocity=(), effort=(-k,)),
                'sensor_msgs/msg/JointState'))
    recording = read_bag(path)
    assert recording.trial.state.position.tolist() == [k * 0.1 for k in range(50)]
    assert recording.trial.command.voltage.tolist() == [-k for k in range(50)]
    assert recording.trial.state.log_ns.tolist() == [k * 1000 for k in range(50)]


def test_unchunked_mcap_is_read(tmp_path):
    path = tmp_path / 'plain.mcap'
    with open(path, 'wb') as f:
        writer = Writer(f, use_chunking=False)
        writer.start('ros2', 'test')
        schema = writer.register_schema('sensor_msgs/msg/JointState', 'ros2msg', b'')
        ids = {t: writer.register_channel(t, 'cdr', schema) for t in ('/state', '/valve/command')}
        ref_schema = writer.register_schema('trajectory_msgs/msg/JointTrajectory', 'ros2msg', b'')
        writer.register_channel('/reference', 'cdr', ref_schema)
        for k in range(20):
            writer.add_message(ids['/state'], k, wire(joint_state(k, position=(k * 1.0,)),
                                                        'sensor_msgs/msg/JointState'), k)
        writer.finish()
    recording = read_bag(path)
    assert recording.trial.state.position.tolist() == [float(k) for k in range(20)]
    assert not recording.truncated


def test_non_finite_samples_are_counted(tmp_path):
    with BagRecorder(tmp_path / 'nan') as recorder:
        ids = {t: recorder.add_topic(t, ty) for t, ty in (
            ('/state', 'sensor_msgs/msg/JointState'),
            ('/valve/command', 'sensor_msgs/msg/JointState'),
            ('/reference', 'trajectory_msgs/msg/JointTrajectory'))}
        for k in range(10):
            y = float('nan') if k in (2, 5) else (float('inf') if k == 7 else 0.1)
            recorder.write(ids['/state'], wire(joint_state(k, position=(y,)),
                                               'sensor_msgs/msg/JointState'), k)
    recording = read_bag(tmp_path / 'nan')
    assert recording.non_finite['state.position'] == 3


@pytest.mark.parametrize('make, message', [
    (lambda p: None, 'no such file or directory'),
    (lambda p: p.write_bytes(b''), 'empty file'),
    (lambda p: p.write_text('hello, this is not a bag\n'), 'not an MCAP file'),
    (lambda p: sqlite3.connect(p).execute('create table t (x)').connection.commit(),
     'sqlite3 bag'),
    (lambda p: p.mkdir(), 'directory without .mcap files'),
])
def test_unusable_paths_give_one_line_errors(tmp_path, make, message):
    path = tmp_path / 'x.mcap'
    make(path)
    with pytest.raises(BagError, match=message) as info:
        read_bag(path)
    assert '\n' not in str(info.value)


def test_foreign_bags_give_one_line_errors(tmp_path, bag):
    with BagRecorder(tmp_path / 'other') as recorder:
        recorder.write(recorder.add_topic('/chatter', 'std_msgs/msg/String'), b'\x00\x01\x00\x00'
                       b'\x03\x00\x00\x00hi\x00', 1)
    with pytest.raises(BagError, match=r'no topic /state .*its topics: /chatter'):
        read_bag(tmp_path / 'other')
    with BagRecorder(tmp_path / 'typed') as recorder:
        recorder.write(recorder.add_topic('/state', 'sensor_msgs/msg/FluidPressure'),
                       serialize_message(fluid_pressure(1, 1.0)), 1)
    with pytest.raises(BagError, match='/state is sensor_msgs/msg/FluidPressure, expected '
                                       'sensor_msgs/msg/JointState'):
        read_bag(tmp_path / 'typed')
    (tmp_path / 'stub').mkdir()
    (tmp_path / 'stub' / 'stub_0.mcap').write_bytes((bag / 'trial_0.mcap').read_bytes()[:200])
    with pytest.raises(BagError, match='no channels'):
        read_bag(tmp_path / 'stub')
    (tmp_path / 'sqlite').mkdir()
    (tmp_path / 'sqlite' / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n')
    with pytest.raises(BagError, match='storage "sqlite3" is not MCAP'):
        read_bag(tmp_path / 'sqlite')


def test_damaged_chunk_in_a_closed_bag_is_an_error(bag, tmp_path):
    data = bytearray((bag / 'trial_0.mcap').read_bytes())
    data[2000:2100] = bytes(100)       # inside the first chunk's compressed data
    (tmp_path / 'd').mkdir()
    (tmp_path / 'd' / 'd_0.mcap').write_bytes(bytes(data))
    with pytest.raises(BagError) as info:
        read_bag(tmp_path / 'd')
    assert '\n' not in str(info.value)


def test_topics_default_to_the_contract():
    assert bag_reader.Topics().state == 'state'
    assert bag_reader.Topics().command == 'valve/command'
