"""Publishing one sample (``state`` + both chamber pressures), as plant_node and
driver_node both do, from pre-encoded bytes (docs/interfaces.md, docs/performance.md).

The messages are built by :mod:`pneumatic_plant.cdr` templates and published serialized:
rclpy's own conversion and serialization of message objects cost ~25 us per publish, three
times per sample.
"""
from sensor_msgs.msg import FluidPressure, JointState

from . import cdr, interfaces


class SamplePublisher:
    """The three sample publishers of one node (QoS: ``interfaces.sample_publisher_qos``)."""

    def __init__(self, node):
        qos = interfaces.sample_publisher_qos()
        self.state_pub = node.create_publisher(JointState, interfaces.STATE_TOPIC, qos)
        self.pressure_pubs = [node.create_publisher(FluidPressure, topic, qos)
                              for topic in interfaces.PRESSURE_TOPICS]
        self._state = cdr.JointStateTemplate([interfaces.JOINT_NAME], (1, 1, 1))
        self._pressure = cdr.FluidPressureTemplate()

    @property
    def publishers(self):
        """The state publisher, then the two pressure publishers."""
        return (self.state_pub, *self.pressure_pubs)

    def publish(self, stamp_ns, position, velocity, force, pressure_1, pressure_2):
        """One sample stamped ``stamp_ns``: m, m/s, N (net pneumatic force), Pa, Pa."""
        self.state_pub.publish(self._state.pack(stamp_ns, position, velocity, force))
        pack = self._pressure.pack
        self.pressure_pubs[0].publish(pack(stamp_ns, pressure_1))
        self.pressure_pubs[1].publish(pack(stamp_ns, pressure_2))
