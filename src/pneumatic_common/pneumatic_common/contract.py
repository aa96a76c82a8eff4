"""The topic contract of the pneumatic axis (docs/interfaces.md is its full text).

One table, :data:`STREAMS`: each stream's role, topic, message type, the QoS its publishers
offer and the control path subscribes with, its joint and the field that carries its value.
Every node, the bag reader, the recorder and the bench take their topics from it. Names
are relative, so ``--ros-args -r __ns:=/axis2`` moves a whole axis. Every message type
comes from common_interfaces. The table is plain Python; the QoS helpers import rclpy only
when called, so ROS-free tools can use the names.

Streams (one *sample* = state + both pressures with the same ``header.stamp``):

* ``state`` sensor_msgs/JointState: name ``[piston]``, position [m], velocity [m/s]
  (may be empty: controllers then estimate it), effort [N] = net pneumatic force.
* ``chamber_1/pressure``, ``chamber_2/pressure`` sensor_msgs/FluidPressure: absolute Pa.
* ``valve/command`` sensor_msgs/JointState: name ``[valve]``, effort [V] in
  [-voltage_max, voltage_max]; ``header.stamp`` = the stamp of the sample it answers.
* ``valve/applied`` sensor_msgs/JointState (optional): name ``[valve]``, effort [V] = the
  voltage the valve was driven with over the period that ended at this sample;
  ``header.stamp`` = that sample's stamp. Published by a plant or driver that knows it
  (driver_node, from the device's sensor frame); nothing waits for it.
* ``reference`` trajectory_msgs/JointTrajectory: joint ``piston``; point i is at
  ``header.stamp + time_from_start``; positions [m], velocities [m/s], accelerations
  [m/s^2], effort [m/s^3] = jerk (JointTrajectoryPoint has no jerk field).
* ``/clock`` rosgraph_msgs/Clock in lockstep; ``/diagnostics`` diagnostic_msgs.
"""
import importlib
from dataclasses import dataclass
from typing import Any, Callable, Optional

RESET_SERVICE = 'reset'               # plant_node: back to the initial state
ESTOP_SERVICE = 'estop'               # driver_node: latch 0 V, enable off
RESET_ESTOP_SERVICE = 'reset_estop'   # driver_node: release the latch

JOINT_NAME = 'piston'
VALVE_NAME = 'valve'

#: History depth offered by publishers of the 1 kHz streams (10 s at 1 kHz): a recorder may
#: fall this far behind without losing a message.
SAMPLE_HISTORY_DEPTH = 10000
#: History depth offered by the publisher of ``reference``: 10 s, as the samples', up to 100
#: messages per s (reference_node sends 20 per s by default).
REFERENCE_HISTORY_DEPTH = 1000


def stamp_to_ns(stamp):
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def set_stamp(stamp, ns):
    """Write integer nanoseconds ``ns`` into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def sample_publisher_qos():
    """QoS every publisher of state, pressures and command offers: reliable, keep last
    SAMPLE_HISTORY_DEPTH, volatile. Reliable offers serve both reliable subscribers (the
    recorder) and best-effort ones (a latency-minded controller)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SAMPLE_HISTORY_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def control_subscriber_qos(reliable=True, depth=10):
    """QoS of the control path's subscriptions (controllers, plant, driver)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=DurabilityPolicy.VOLATILE)


def recorder_subscriber_qos():
    """QoS of the evaluator's subscriptions: reliable, as deep as the publishers' history."""
    return control_subscriber_qos(reliable=True, depth=SAMPLE_HISTORY_DEPTH)


def reference_publisher_qos():
    """QoS ``reference`` is published with: reliable, keep last REFERENCE_HISTORY_DEPTH,
    volatile, so that a recorder may fall as far behind on it as on the samples."""
    return control_subscriber_qos(reliable=True, depth=REFERENCE_HISTORY_DEPTH)


def reference_subscriber_qos():
    """QoS a controller receives ``reference`` with: reliable, keep last 10, volatile."""
    return control_subscriber_qos(reliable=True, depth=10)


def clock_publisher_qos():
    """QoS of ``/clock`` as the plant publishes it: reliable, keep last
    SAMPLE_HISTORY_DEPTH like the samples, so a recorder that falls behind loses none (with
    10, a recorder 10 messages behind in a fast lockstep run lost some); rclpy's own time
    source subscribes best effort, depth 1, which is compatible."""
    return control_subscriber_qos(reliable=True, depth=SAMPLE_HISTORY_DEPTH)


def clock_subscriber_qos():
    """QoS of a node that follows ``/clock`` (reference_node): reliable, depth 10."""
    return control_subscriber_qos(reliable=True, depth=10)


def sample_subscriber_qos():
    """QoS a controller receives the sample's parts with: best effort, keep last 10,
    volatile (a late part is of no use to it)."""
    return control_subscriber_qos(reliable=False, depth=10)


def diagnostics_qos():
    """QoS of ``/diagnostics``, offered and subscribed: reliable, keep last 10, volatile."""
    return control_subscriber_qos(reliable=True, depth=10)


@dataclass(frozen=True)
class Stream:
    """One stream of the contract.

    :param role: the name every module uses for it ('state', 'pressure_1', ...).
    :param topic: its topic, relative unless it is global (``/clock``, ``/diagnostics``).
    :param type_name: its message type, "pkg/msg/Type".
    :param publisher_qos: () -> the QoS its publishers offer.
    :param subscriber_qos: () -> the QoS the control path subscribes with (a recorder uses
        :func:`recorder_subscriber_qos` for every stream).
    :param joint: the joint whose value it carries (JointState, JointTrajectory), or None.
    :param field: the field carrying its value ('position', 'fluid_pressure', ...).
    :param sample: part of a sample (state + both pressures, one stamp).
    :param trial: one of the streams a trial is evaluated from.
    """

    role: str
    topic: str
    type_name: str
    publisher_qos: Callable[[], Any]
    subscriber_qos: Callable[[], Any]
    joint: Optional[str]
    field: str
    sample: bool = False
    trial: bool = False

    def message_class(self) -> type:
        """The rclpy message class of :attr:`type_name` (imports the message package)."""
        package, _, name = self.type_name.split('/')
        return getattr(importlib.import_module(package + '.msg'), name)


#: The contract, one row per stream (docs/interfaces.md).
STREAMS = (
    Stream('state', 'state', 'sensor_msgs/msg/JointState', sample_publisher_qos,
           sample_subscriber_qos, JOINT_NAME, 'position', sample=True, trial=True),
    Stream('pressure_1', 'chamber_1/pressure', 'sensor_msgs/msg/FluidPressure',
           sample_publisher_qos, sample_subscriber_qos, None, 'fluid_pressure', sample=True,
           trial=True),
    Stream('pressure_2', 'chamber_2/pressure', 'sensor_msgs/msg/FluidPressure',
           sample_publisher_qos, sample_subscriber_qos, None, 'fluid_pressure', sample=True,
           trial=True),
    Stream('command', 'valve/command', 'sensor_msgs/msg/JointState', sample_publisher_qos,
           control_subscriber_qos, VALVE_NAME, 'effort', trial=True),
    Stream('applied', 'valve/applied', 'sensor_msgs/msg/JointState', sample_publisher_qos,
           control_subscriber_qos, VALVE_NAME, 'effort'),
    Stream('reference', 'reference', 'trajectory_msgs/msg/JointTrajectory',
           reference_publisher_qos, reference_subscriber_qos, JOINT_NAME, 'positions',
           trial=True),
    Stream('clock', '/clock', 'rosgraph_msgs/msg/Clock', clock_publisher_qos,
           clock_subscriber_qos, None, 'clock'),
    Stream('diagnostics', '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
           diagnostics_qos, diagnostics_qos, None, 'status'),
)
#: role -> :class:`Stream`.
BY_ROLE = {stream.role: stream for stream in STREAMS}
#: The roles of one sample's parts, in the table's order: state, pressure_1, pressure_2.
SAMPLE_ROLES = tuple(stream.role for stream in STREAMS if stream.sample)
#: The roles a trial is evaluated from: the sample's, command, reference.
TRIAL_ROLES = tuple(stream.role for stream in STREAMS if stream.trial)

STATE_TOPIC = BY_ROLE['state'].topic
PRESSURE_TOPICS = (BY_ROLE['pressure_1'].topic, BY_ROLE['pressure_2'].topic)
COMMAND_TOPIC = BY_ROLE['command'].topic
APPLIED_TOPIC = BY_ROLE['applied'].topic
REFERENCE_TOPIC = BY_ROLE['reference'].topic
CLOCK_TOPIC = BY_ROLE['clock'].topic
DIAGNOSTICS_TOPIC = BY_ROLE['diagnostics'].topic
#: ROS message type of each contract topic, as "pkg/msg/Type".
TOPIC_TYPES = {stream.topic: stream.type_name for stream in STREAMS}
