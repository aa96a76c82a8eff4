"""pneumatic_common.cdr, cdr_encode and cdr_batch against rclpy's own serializer, one
message at a time and vectorized (message builders: ros_messages.py, shared with the bag
tests of pneumatic_eval)."""
import math
import struct
import tracemalloc

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from pneumatic_common import cdr, cdr_batch
from ros_messages import fluid_pressure, joint_state, trajectory


@pytest.mark.parametrize('frame_id', ['', 'a', 'base_link', 'xyz'])
@pytest.mark.parametrize('arrays', [
    ((0.25,), (0.5,), (12.5,)),
    ((0.25,), (), (12.5,)),          # velocity left empty: controllers estimate it
    ((), (), (-3.0,)),               # a valve command carries only effort
])
def test_joint_state_round_trip(frame_id, arrays):
    msg = joint_state(1_700_000_000_123_456_789, position=arrays[0], velocity=arrays[1],
                      effort=arrays[2], frame_id=frame_id)
    decoded = cdr.decode_joint_state(serialize_message(msg))
    assert decoded.stamp_ns == 1_700_000_000_123_456_789
    assert decoded.frame_id == frame_id
    assert decoded.name == ['piston']
    assert decoded.position == arrays[0]
    assert decoded.velocity == arrays[1]
    assert decoded.effort == arrays[2]
    assert cdr.header_stamp_ns(serialize_message(msg)) == 1_700_000_000_123_456_789


def test_multi_joint_state_round_trip():
    msg = joint_state(5, names=('a', 'piston'), position=(1.0, 2.0), velocity=(3.0, 4.0),
                      effort=(5.0, 6.0))
    decoded = cdr.decode_joint_state(serialize_message(msg))
    assert decoded.name == ['a', 'piston']
    assert decoded.value('position', 'piston') == 2.0
    assert decoded.value('effort', 'a') == 5.0


def test_fluid_pressure_round_trip():
    data = serialize_message(fluid_pressure(42_000_000_001, 3.5e5, frame_id='ch'))
    decoded = cdr.decode_fluid_pressure(data)
    assert (decoded.stamp_ns, decoded.frame_id) == (42_000_000_001, 'ch')
    assert (decoded.fluid_pressure, decoded.variance) == (3.5e5, 4.0)


def test_clock_round_trip():
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 12, 345
    assert cdr.decode_clock(serialize_message(msg)) == 12_000_000_345


@pytest.mark.parametrize('n_points', [0, 1, 2, 3, 200])
@pytest.mark.parametrize('frame_id', ['', 'abcd'])
def test_joint_trajectory_round_trip(n_points, frame_id):
    points = [(k * 1_000_000, [0.25 + k], [0.1 * k], [-k * 1.0], [k * 7.0])
              for k in range(n_points)]
    stamp = 3_000_000_007
    decoded = cdr.decode_joint_trajectory(serialize_message(
        trajectory(stamp, points, frame_id=frame_id)))
    assert decoded.joint_names == ['piston']
    t, y, dy, ddy, dddy = decoded.joint('piston')
    assert list(t) == [stamp + p[0] for p in points]
    assert list(y) == [p[1][0] for p in points]
    assert list(dy) == [p[2][0] for p in points]
    assert list(ddy) == [p[3][0] for p in points]
    assert list(dddy) == [p[4][0] for p in points]


def test_joint_trajectory_with_missing_fields_and_two_joints():
    points = [(k * 1_000_000, [1.0 + k, 2.0], [], [3.0, 4.0], []) for k in range(5)]
    decoded = cdr.decode_joint_trajectory(serialize_message(
        trajectory(0, points, joints=('other', 'piston'))))
    t, y, dy, ddy, dddy = decoded.joint('piston')
    assert list(y) == [2.0] * 5
    assert np.all(np.isnan(dy)) and np.all(np.isnan(dddy))
    assert list(decoded.positions[:, 0]) == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert list(ddy) == [4.0] * 5


def test_message_size_is_what_a_subscriber_receives():
    # A raw subscription received 60 bytes for this message (rmw_fastrtps, Jazzy);
    # serialize_message gives 68: 8 slack bytes after the two empty sequences.
    msg = JointState(name=['valve'], effort=[1.0])
    data = serialize_message(msg)
    assert len(data) == 68
    assert cdr.message_size(data, 'sensor_msgs/msg/JointState') == 60
    assert cdr.decode_joint_state(data[:60]).effort == (1.0,)
    full = serialize_message(joint_state(1))
    assert cdr.message_size(full, 'sensor_msgs/msg/JointState') == len(full)
    for msg, type_name in ((fluid_pressure(1, 2.0), 'sensor_msgs/msg/FluidPressure'),
                           (trajectory(1, [(0, [1.0], [2.0], [3.0], [4.0])] * 3),
                            'trajectory_msgs/msg/JointTrajectory')):
        data = serialize_message(msg)
        assert cdr.message_size(data, type_name) == len(data)


def test_errors_are_cdr_errors():
    data = serialize_message(joint_state(1))
    with pytest.raises(cdr.CdrError, match='ends at byte'):
        cdr.decode_joint_state(data[:30])
    with pytest.raises(cdr.CdrError, match='encapsulation'):
        cdr.decode_joint_state(b'\x00\x00\x00\x00' + data[4:])
    with pytest.raises(cdr.CdrError):
        cdr.decode_fluid_pressure(b'\x00\x01')


def _pack(messages):
    """Messages laid end to end with junk between them, as in an MCAP chunk."""
    blob, offsets, lengths = bytearray(), [], []
    for k, data in enumerate(messages):
        blob += bytes(range(k % 7 + 1))          # junk of varying length
        offsets.append(len(blob))
        lengths.append(len(data))
        blob += data
    return np.frombuffer(bytes(blob), dtype=np.uint8), np.array(offsets), np.array(lengths)


def test_joint_state_arrays_match_single_decoder():
    rng = np.random.default_rng(1)
    msgs = []
    for k in range(300):
        kind = k % 5
        if kind == 0:
            msgs.append(joint_state(k, position=(rng.normal(),), velocity=(), effort=(1.0,)))
        elif kind == 1:
            msgs.append(joint_state(k, names=('a', 'piston'), position=(9.0, rng.normal()),
                                    velocity=(1.0, 2.0), effort=(3.0, 4.0)))
        elif kind == 2:
            msgs.append(joint_state(k, names=('valve',), position=(), velocity=(),
                                    effort=(rng.normal(),), frame_id='v' * (k % 4)))
        else:
            msgs.append(joint_state(k * 10**9 + 17, position=(rng.normal(),),
                                    velocity=(float('nan'),), effort=(rng.normal(),),
                                    frame_id='f' * (k % 3)))
    data = [serialize_message(m) for m in msgs]
    buf, offsets, lengths = _pack(data)
    arrays = cdr_batch.joint_state_arrays(buf, offsets, lengths, joint='piston')
    for i, d in enumerate(data):
        single = cdr.decode_joint_state(d)
        name = 'piston' if 'piston' in single.name else single.name[0]
        assert arrays.stamp_ns[i] == single.stamp_ns
        for field in ('position', 'velocity', 'effort'):
            expected = single.value(field, name)
            got = getattr(arrays, field)[i]
            assert (math.isnan(expected) and math.isnan(got)) or got == expected, (i, field)


def test_fluid_pressure_arrays_match_single_decoder():
    data = [serialize_message(fluid_pressure(k * 1_000_000, 1e5 + k, frame_id='c' * (k % 5)))
            for k in range(100)]
    buf, offsets, lengths = _pack(data)
    arrays = cdr_batch.fluid_pressure_arrays(buf, offsets, lengths)
    assert list(arrays.stamp_ns) == [k * 1_000_000 for k in range(100)]
    assert list(arrays.fluid_pressure) == [1e5 + k for k in range(100)]
    assert np.all(arrays.variance == 4.0)


def test_vectorized_decoders_reject_truncated_messages():
    data = [serialize_message(fluid_pressure(1, 2.0)), serialize_message(joint_state(1))]
    buf, offsets, lengths = _pack(data)
    with pytest.raises(cdr.CdrError, match='FluidPressure message 0'):
        cdr_batch.fluid_pressure_arrays(buf, offsets[:1], lengths[:1] - 12)
    with pytest.raises(cdr.CdrError, match='JointState message 0'):
        cdr_batch.joint_state_arrays(buf, offsets[1:], lengths[1:] - 20)


def test_joint_trajectory_arrays_match_single_decoder():
    data = []
    for m in range(40):
        n = 200 if m % 3 else m % 7       # mostly one shape, some others
        points = [(k * 1_000_000, [0.25 + m + k], [0.1 * k], [1.0 * m], [2.0]) for k in range(n)]
        # 'ab' gives the same message length as '': told apart by the frame_id bytes.
        data.append(serialize_message(trajectory(m * 10**9 + 5, points,
                                                 frame_id='ab' if m % 5 == 0 else '')))
    data.append(serialize_message(trajectory(7, [(0, [1.0, 2.0], [], [3.0, 4.0], [])] * 4,
                                             joints=('a', 'piston'))))
    buf, offsets, lengths = _pack(data)
    decoded = cdr_batch.joint_trajectory_arrays(buf, offsets, lengths)
    assert len(decoded) == len(data)
    for d, got in zip(data, decoded):
        expected = cdr.decode_joint_trajectory(d)
        assert (got.stamp_ns, got.frame_id, got.joint_names) == (
            expected.stamp_ns, expected.frame_id, expected.joint_names)
        for name in ('times_ns', 'positions', 'velocities', 'accelerations', 'effort'):
            assert np.array_equal(getattr(got, name), getattr(expected, name), equal_nan=True)
    with pytest.raises(cdr.CdrError, match='JointTrajectory message 0'):
        cdr_batch.joint_trajectory_arrays(buf, offsets[:1], lengths[:1] - 30)


def test_a_claimed_count_beyond_the_bytes_is_refused_before_allocating():
    # A reference of 36 bytes claiming 2^32 - 1 points would ask numpy for ~170 GB.
    data = bytearray(serialize_message(trajectory(0, [])))
    data[-4:] = b'\xff\xff\xff\xff'
    with pytest.raises(cdr.CdrError, match='cannot fit'):
        cdr.decode_joint_trajectory(bytes(data))


def test_one_rule_finds_a_joint_value():
    named = cdr.decode_joint_state(serialize_message(
        joint_state(1, names=('a', 'valve'), position=(), velocity=(), effort=(1.0, 2.0))))
    assert named.value('effort', 'valve') == 2.0
    assert math.isnan(named.value('effort', 'other'))      # two values, none named 'other'
    single = cdr.decode_joint_state(serialize_message(
        joint_state(1, names=('x',), position=(0.5,), velocity=(), effort=(3.0,))))
    assert single.value('effort', 'valve') == 3.0            # a single value is the joint's
    assert single.index('velocity', 'valve') is None
    unnamed = cdr.decode_joint_state(serialize_message(
        joint_state(1, names=(), position=(), velocity=(), effort=(4.0,))))
    assert cdr.command_voltage(serialize_message(joint_state(
        7, names=(), position=(), velocity=(), effort=(4.0,))), 'valve') == (7, 4.0)
    assert unnamed.value('effort', 'valve') == 4.0


# -- crafted messages: refused, and never allocating out of proportion to their size ------

def _cdr_string(e, text):
    """Appends a CDR string; ``text=None`` writes a length of 0 (no NUL), as a forger can."""
    raw = b'' if text is None else text.encode() + b'\x00'
    e += bytes((-(len(e) - 4)) % 4) + struct.pack('<I', len(raw)) + raw


def crafted(kind, names=(), points=0, counts=None):
    """CDR bytes of ``kind`` with joint ``names`` (None: a length-0 string) and, for a
    trajectory, ``points`` points that hold no values; ``counts`` replaces the name count
    (JointState: and the three array counts) by a forged one."""
    e = bytearray(cdr.CDR_LE_HEADER + b'\x00\x00') + struct.pack('<iI', 0, 0)
    _cdr_string(e, None)                                           # frame_id
    e += bytes((-(len(e) - 4)) % 4)
    e += struct.pack('<I', len(names) if counts is None else counts)
    for name in names:
        _cdr_string(e, name)
    e += bytes((-(len(e) - 4)) % 4)
    if kind == 'JointState':
        e += struct.pack('<III', *([0] * 3 if counts is None else [counts] * 3))
    else:
        e += struct.pack('<I', points) + bytes(24 * min(points, 1000))
    return bytes(e)


def _peak_bytes(call):
    """(peak bytes Python allocated during ``call()``, the CdrError it raised); a first
    call untraced leaves out what numpy allocates once per process."""
    with pytest.raises(cdr.CdrError):
        call()
    tracemalloc.start()
    try:
        with pytest.raises(cdr.CdrError) as raised:
            call()
        return tracemalloc.get_traced_memory()[1], raised.value
    finally:
        tracemalloc.stop()


EMPTY = [None] * 6000
DISTINCT = [f'j{k}' for k in range(6000)]
CRAFTED = {
    # The reference of issue 10: 48 KB, 6000 empty joint names, 1000 points (255 MB in smc_node).
    'trajectory of 6000 empty names, 1000 points': crafted('JointTrajectory', EMPTY, 1000),
    'trajectory of 6000 names, 1000 empty points': crafted('JointTrajectory', DISTINCT, 1000),
    'trajectory claiming 2^32-1 names': crafted('JointTrajectory', ['piston'], counts=2**32 - 1),
    'trajectory claiming 2^32-1 points': crafted('JointTrajectory', ['piston'], 2**32 - 1),
    'joint state of 12000 empty names': crafted('JointState', [None] * 12000),
    'joint state claiming 2^32-1 names and values': crafted('JointState', ['piston'],
                                                            counts=2**32 - 1),
}


@pytest.mark.parametrize('label', list(CRAFTED))
def test_a_crafted_message_is_refused_within_a_small_multiple_of_its_size(label):
    data = CRAFTED[label]
    kind = 'JointState' if label.startswith('joint state') else 'JointTrajectory'
    decode = cdr.decode_joint_state if kind == 'JointState' else cdr.decode_joint_trajectory
    batch = (lambda b, o, n: cdr_batch.joint_state_arrays(b, o, n, 'piston')) \
        if kind == 'JointState' else cdr_batch.joint_trajectory_arrays
    buf, offsets, lengths = _pack([data])
    bound = 8 * len(data) + 64 * 1024
    for call in (lambda: decode(data), lambda: batch(buf, offsets, lengths)):
        peak, error = _peak_bytes(call)
        assert peak < bound, (label, peak, len(data), error)


def test_crafted_pressure_and_clock_are_refused_without_allocating():
    pressure = bytearray(serialize_message(fluid_pressure(1, 2.0, frame_id='c')))
    pressure[12:16] = struct.pack('<I', 2**32 - 1)              # frame_id of 4 GB
    buf, offsets, lengths = _pack([bytes(pressure)])
    for call in (lambda: cdr.decode_fluid_pressure(bytes(pressure)),
                 lambda: cdr_batch.fluid_pressure_arrays(buf, offsets, lengths),
                 lambda: cdr.message_size(bytes(pressure), 'sensor_msgs/msg/FluidPressure'),
                 lambda: cdr.decode_clock(serialize_message(Clock())[:10])):
        assert _peak_bytes(call)[0] < 64 * 1024


def test_repeated_joint_names_are_refused_before_the_points():
    with pytest.raises(cdr.CdrError, match='joint name "" appears twice'):
        cdr.decode_joint_trajectory(crafted('JointTrajectory', EMPTY, 0))
    with pytest.raises(cdr.CdrError, match='joint name "" appears twice'):
        cdr.decode_joint_state(CRAFTED['joint state of 12000 empty names'])
    with pytest.raises(cdr.CdrError, match='"piston" appears twice'):
        cdr.decode_joint_state(serialize_message(joint_state(
            1, names=('piston', 'piston'), position=(1.0, 2.0), velocity=(), effort=())))
    with pytest.raises(cdr.CdrError, match='"piston" appears twice'):
        cdr.decode_joint_trajectory(serialize_message(trajectory(
            0, [(0, [1.0, 2.0], [], [], [])], joints=('piston', 'piston'))))


def test_every_point_holds_one_value_per_joint_in_the_fields_it_fills():
    with pytest.raises(cdr.CdrError, match='cannot fit'):   # a value per joint cannot fit
        cdr.decode_joint_trajectory(CRAFTED['trajectory of 6000 names, 1000 empty points'])
    with pytest.raises(cdr.CdrError, match='point 2 holds no values'):
        cdr.decode_joint_trajectory(serialize_message(trajectory(
            0, [(0, [1.0], [], [], [])] * 2 + [(0, [], [], [], [])] + [(0, [1.0], [], [], [])] * 5)))
    with pytest.raises(cdr.CdrError, match='point 1: velocities holds 1 values for 2 joints'):
        cdr.decode_joint_trajectory(serialize_message(trajectory(
            0, [(0, [1.0, 2.0], [], [], [])] + [(0, [1.0, 2.0], [3.0], [], [])],
            joints=('a', 'piston'))))
    for n in (3, 8):                      # later points of point 1's layout, one of them short
        points = [(k, [1.0, 2.0], [0.0, 0.0], [], []) for k in range(n)]
        data = bytearray(serialize_message(trajectory(0, points, joints=('a', 'piston'))))
        decoded = cdr.decode_joint_trajectory(bytes(data))
        assert decoded.velocities.shape == (n, 2)
        points[-1] = (n - 1, [1.0, 2.0], [0.0], [], [])
        with pytest.raises(cdr.CdrError, match=f'point {n - 1}: velocities holds 1 values'):
            cdr.decode_joint_trajectory(serialize_message(trajectory(
                0, points, joints=('a', 'piston'))))
