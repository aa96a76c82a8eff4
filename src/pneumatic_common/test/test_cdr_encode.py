"""pneumatic_common.cdr_encode: the bytes the nodes publish, read back by rclpy's own
deserializer and by our decoders."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory

from pneumatic_common import cdr, cdr_encode

NS = 1_700_000_000_123_456_789


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.mark.parametrize('frame_id', ['', 'a', 'base_link'])
def test_joint_state_and_its_template_are_what_rclpy_reads(frame_id):
    data = cdr_encode.encode_joint_state(NS, ['piston'], (0.25,), (), (12.5,), frame_id)
    msg = deserialize_message(data, JointState)
    assert (stamp_ns(msg.header.stamp), msg.header.frame_id, list(msg.name)) == \
        (NS, frame_id, ['piston'])
    assert (list(msg.position), list(msg.velocity), list(msg.effort)) == ([0.25], [], [12.5])
    template = cdr_encode.JointStateTemplate(['piston'], (1, 1, 1), frame_id)
    for k in range(3):                                   # re-stamped and re-filled
        msg = deserialize_message(template.pack(NS + k, 0.1 * k, -1.0, 3.0), JointState)
        assert stamp_ns(msg.header.stamp) == NS + k
        assert (list(msg.position), list(msg.velocity), list(msg.effort)) == \
            ([0.1 * k], [-1.0], [3.0])


def test_fluid_pressure_clock_and_their_templates_are_what_rclpy_reads():
    msg = deserialize_message(cdr_encode.encode_fluid_pressure(NS, 3.5e5, 4.0, 'ch'),
                              FluidPressure)
    assert (stamp_ns(msg.header.stamp), msg.header.frame_id, msg.fluid_pressure,
            msg.variance) == (NS, 'ch', 3.5e5, 4.0)
    template = cdr_encode.FluidPressureTemplate()
    assert deserialize_message(template.pack(NS, 2e5), FluidPressure).fluid_pressure == 2e5
    assert stamp_ns(deserialize_message(cdr_encode.encode_clock(NS), Clock).clock) == NS
    assert cdr.decode_clock(cdr_encode.encode_clock(NS)) == NS


@pytest.mark.parametrize('points', [0, 1, 2, 3, 101])
def test_joint_trajectory_is_what_rclpy_and_our_decoder_read(points):
    rng = np.random.default_rng(points)
    times = np.arange(points, dtype=np.int64) * 1_000_000
    fields = [rng.normal(size=(points, 1)) for _ in range(4)]
    data = cdr_encode.encode_joint_trajectory(NS, ['piston'], times, *fields, frame_id='f')
    msg = deserialize_message(data, JointTrajectory)
    assert (stamp_ns(msg.header.stamp), msg.header.frame_id, list(msg.joint_names)) == \
        (NS, 'f', ['piston'])
    assert [stamp_ns(p.time_from_start) for p in msg.points] == times.tolist()
    for f, name in enumerate(('positions', 'velocities', 'accelerations', 'effort')):
        assert [list(getattr(p, name)) for p in msg.points] == fields[f].tolist()
    decoded = cdr.decode_joint_trajectory(data)
    assert decoded.times_ns.tolist() == (times + NS).tolist()
    assert np.array_equal(decoded.positions, fields[0])


def test_a_stamp_outside_builtin_interfaces_time_is_refused():
    with pytest.raises(cdr.CdrError, match='does not fit'):
        cdr_encode.encode_clock(2**31 * 1_000_000_000)
