"""rclpy messages of the contract's types built from values, and the bytes a subscriber
receives for them: shared by the codec tests here and the bag tests of pneumatic_eval
(pytest.ini puts this directory on the path)."""
from builtin_interfaces.msg import Duration
from rclpy.serialization import serialize_message
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pneumatic_common import cdr


def joint_state(ns, names=('piston',), position=(0.25,), velocity=(0.5,), effort=(12.5,),
                frame_id=''):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position, msg.velocity, msg.effort = list(position), list(velocity), list(effort)
    return msg


def fluid_pressure(ns, pascal, frame_id='chamber_1'):
    msg = FluidPressure()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.fluid_pressure, msg.variance = pascal, 4.0
    return msg


def trajectory(ns, points, joints=('piston',), frame_id=''):
    msg = JointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.joint_names = list(joints)
    for k, (t_ns, y, dy, ddy, dddy) in enumerate(points):
        p = JointTrajectoryPoint()
        p.positions, p.velocities, p.accelerations, p.effort = y, dy, ddy, dddy
        p.time_from_start = Duration(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        msg.points.append(p)
    return msg


def wire(msg, type_name):
    """The bytes a subscriber receives for ``msg`` (serialize_message without slack)."""
    data = serialize_message(msg)
    return data[:cdr.message_size(data, type_name)]
