"""Publishing one sample (``state`` + both chamber pressures; driver_node also
``valve/applied``), as plant_node and driver_node both do, from pre-encoded bytes
(docs/interfaces.md, docs/performance.md).

The messages are built by :mod:`pneumatic_common.cdr_encode` templates and published
serialized: rclpy's own conversion and serialization of message objects would cost more
than the encoding, three times per sample (docs/performance.md).
"""
from __future__ import annotations

from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import FluidPressure, JointState

from pneumatic_common import cdr_encode, contract


class SamplePublisher:
    """The three sample publishers of one node: the contract's sample streams
    (contract.SAMPLE_ROLES), each with its publisher QoS; with ``applied``, also the
    optional ``valve/applied`` stream (contract role 'applied'), for a node that knows the
    voltage the valve was driven with."""

    def __init__(self, node: Node, applied: bool = False) -> None:
        state, *pressures = (contract.BY_ROLE[role] for role in contract.SAMPLE_ROLES)
        self.state_pub = node.create_publisher(JointState, state.topic, state.publisher_qos())
        self.pressure_pubs = [node.create_publisher(FluidPressure, p.topic, p.publisher_qos())
                              for p in pressures]
        self._state = cdr_encode.JointStateTemplate([state.joint], (1, 1, 1))
        self._pressure = cdr_encode.FluidPressureTemplate()
        self.applied_pub = None
        if applied:
            stream = contract.BY_ROLE['applied']
            self.applied_pub = node.create_publisher(JointState, stream.topic,
                                                     stream.publisher_qos())
            self._applied = cdr_encode.JointStateTemplate([stream.joint], (0, 0, 1))

    @property
    def publishers(self) -> tuple[Publisher, ...]:
        """The state publisher, the two pressure publishers, then the applied one if any."""
        applied = () if self.applied_pub is None else (self.applied_pub,)
        return (self.state_pub, *self.pressure_pubs, *applied)

    def publish(self, stamp_ns: int, position: float, velocity: float, force: float,
                pressure_1: float, pressure_2: float,
                applied_voltage: float | None = None) -> None:
        """One sample stamped ``stamp_ns``: m, m/s, N (net pneumatic force), Pa, Pa; then,
        if this publisher has the applied stream and ``applied_voltage`` is given, the
        voltage (V) the valve was driven with over the period that ended at this sample."""
        self.state_pub.publish(self._state.pack(stamp_ns, position, velocity, force))
        pack = self._pressure.pack
        self.pressure_pubs[0].publish(pack(stamp_ns, pressure_1))
        self.pressure_pubs[1].publish(pack(stamp_ns, pressure_2))
        if self.applied_pub is not None and applied_voltage is not None:
            self.applied_pub.publish(self._applied.pack(stamp_ns, applied_voltage))
