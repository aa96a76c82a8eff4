"""The topic contract of the pneumatic axis (docs/interfaces.md is its full text).

Names are relative, so ``--ros-args -r __ns:=/axis2`` moves a whole axis. Every message
type comes from common_interfaces. The constants here are plain Python; the QoS helpers
import rclpy only when called, so ROS-free tools can use the names.

Streams (one *sample* = state + both pressures with the same ``header.stamp``):

* ``state`` sensor_msgs/JointState: name ``[piston]``, position [m], velocity [m/s]
  (may be empty: controllers then estimate it), effort [N] = net pneumatic force.
* ``chamber_1/pressure``, ``chamber_2/pressure`` sensor_msgs/FluidPressure: absolute Pa.
* ``valve/command`` sensor_msgs/JointState: name ``[valve]``, effort [V] in
  [-voltage_max, voltage_max]; ``header.stamp`` = the stamp of the sample it answers.
* ``reference`` trajectory_msgs/JointTrajectory: joint ``piston``; point i is at
  ``header.stamp + time_from_start``; positions [m], velocities [m/s], accelerations
  [m/s^2], effort [m/s^3] = jerk (JointTrajectoryPoint has no jerk field).
* ``/clock`` rosgraph_msgs/Clock in lockstep; ``/diagnostics`` diagnostic_msgs.
"""

STATE_TOPIC = 'state'
PRESSURE_TOPICS = ('chamber_1/pressure', 'chamber_2/pressure')
COMMAND_TOPIC = 'valve/command'
REFERENCE_TOPIC = 'reference'
CLOCK_TOPIC = '/clock'
DIAGNOSTICS_TOPIC = '/diagnostics'
RESET_SERVICE = 'reset'               # plant_node: back to the initial state
ESTOP_SERVICE = 'estop'               # driver_node: latch 0 V, enable off
RESET_ESTOP_SERVICE = 'reset_estop'   # driver_node: release the latch

JOINT_NAME = 'piston'
VALVE_NAME = 'valve'

#: ROS message type of each contract topic, as "pkg/msg/Type".
TOPIC_TYPES = {
    STATE_TOPIC: 'sensor_msgs/msg/JointState',
    PRESSURE_TOPICS[0]: 'sensor_msgs/msg/FluidPressure',
    PRESSURE_TOPICS[1]: 'sensor_msgs/msg/FluidPressure',
    COMMAND_TOPIC: 'sensor_msgs/msg/JointState',
    REFERENCE_TOPIC: 'trajectory_msgs/msg/JointTrajectory',
    CLOCK_TOPIC: 'rosgraph_msgs/msg/Clock',
    DIAGNOSTICS_TOPIC: 'diagnostic_msgs/msg/DiagnosticArray',
}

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
