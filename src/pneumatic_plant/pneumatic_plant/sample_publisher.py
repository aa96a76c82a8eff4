"""Publishing one sample (``state`` + both chamber pressures), as plant_node and
driver_node both do, from pre-encoded bytes (docs/interfaces.md, docs/performance.md).

The messages are built by :mod:`pneumatic_common.cdr_encode` templates and published
serialized: rclpy's own conversion and serialization of message objects would cost more
than the encoding, three times per sample (docs/performance.md).
"""
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import FluidPressure, JointState

from pneumatic_common import cdr_encode, contract


class SamplePublisher:
    """The three sample publishers of one node: the contract's sample streams
    (contract.SAMPLE_ROLES), each with its publisher QoS."""

    def __init__(self, node: Node) -> None:
        state, *pressures = (contract.BY_ROLE[role] for role in contract.SAMPLE_ROLES)
        self.state_pub = node.create_publisher(JointState, state.topic, state.publisher_qos())
        self.pressure_pubs = [node.create_publisher(FluidPressure, p.topic, p.publisher_qos())
                              for p in pressures]
        self._state = cdr_encode.JointStateTemplate([state.joint], (1, 1, 1))
        self._pressure = cdr_encode.FluidPressureTemplate()

    @property
    def publishers(self) -> tuple[Publisher, Publisher, Publisher]:
        """The state publisher, then the two pressure publishers."""
        return (self.state_pub, *self.pressure_pubs)

    def publish(self, stamp_ns: int, position: float, velocity: float, force: float,
                pressure_1: float, pressure_2: float) -> None:
        """One sample stamped ``stamp_ns``: m, m/s, N (net pneumatic force), Pa, Pa."""
        self.state_pub.publish(self._state.pack(stamp_ns, position, velocity, force))
        pack = self._pressure.pack
        self.pressure_pubs[0].publish(pack(stamp_ns, pressure_1))
        self.pressure_pubs[1].publish(pack(stamp_ns, pressure_2))
