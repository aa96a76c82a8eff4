"""reference_node: publishes the reference trajectory ahead of the plant's samples.

Every ``publish_period`` s (ROS time) a trajectory_msgs/JointTrajectory on ``reference``
(joint ``piston``; point i at header.stamp + time_from_start; positions, velocities,
accelerations, and effort = jerk) with points every ``sample_period`` s on the grid
k * sample_period, covering at least [now, now + horizon]. The profile
(:mod:`pneumatic_controllers.profiles`) is evaluated at t - origin:

* with ``use_sim_time:=true`` (lockstep: the plant publishes /clock) the origin is
  simulated time 0, and the node follows /clock itself: the first message goes out as soon
  as the first /clock arrives, and later ones when /clock passes their due time. While
  simulated time stands still (the plant waits for a command) the latest message is
  re-sent every ``RESEND_PERIOD`` s of wall time (at most ``RESEND_LIMIT`` times in a
  row), so a controller whose subscription matched late still gets it;
* otherwise (realtime) a timer on the system clock drives it, and the origin is the grid
  instant at which the node started.

Messages are encoded by :func:`pneumatic_common.cdr_encode.encode_joint_trajectory` and
/clock is taken raw (a /clock that does not decode is counted, ``malformed_clock``).

A parameter change applies from the next message on (the new profile replaces the old
from that message's first point).
"""
import sys
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock as RclClock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from pneumatic_common import cdr, cdr_encode, contract, diagnostics
from pneumatic_common.node_parameters import ParameterBinding
from pneumatic_common.node_runtime import run
from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError, load_parameters, require
from pneumatic_common.realtime import NODE_SCHEMA, apply_realtime_settings, realtime_settings
from pneumatic_plant.axis_schema import AXIS_SCHEMA

from . import profiles

RESEND_PERIOD = 0.1        # s, wall clock
RESEND_LIMIT = 50          # re-sends while time stands still (5 s), then silence
DIAGNOSTICS_PERIOD = 1.0   # s, wall clock


#: reference_node's own timing parameters (config/nodes.yaml ``reference_node``), then every
#: node's, the profile's (:data:`pneumatic_controllers.profiles.SCHEMA`) and the axis's
#: (:data:`pneumatic_plant.axis_schema.AXIS_SCHEMA`; the node reads model.stroke).
SCHEMA = Schema(
    Param('sample_period', 'double', 'time between trajectory points', 's', gt_eq=1e-6,
          finite=True),
    Param('horizon', 'double', 'trajectory time in each message; above publish_period', 's',
          gt=0.0, finite=True),
    Param('publish_period', 'double', 'time between messages (simulated time in lockstep)',
          's', gt=0.0, finite=True),
) + NODE_SCHEMA + profiles.SCHEMA + AXIS_SCHEMA


@dataclass(frozen=True)
class ReferenceSettings:
    """The reference node's parameters (config/nodes.yaml ``reference_node``)."""

    profile: object
    sample_period: float
    horizon: float
    publish_period: float

    @classmethod
    def from_parameters(cls, values):
        timing = SCHEMA.validate(values, ('sample_period', 'horizon', 'publish_period'))
        settings = cls(profiles.from_parameters(values), **timing)
        if not settings.horizon > settings.publish_period:
            raise ConfigError(f'parameter "horizon" = {settings.horizon!r}: must exceed '
                              f'publish_period = {settings.publish_period!r}, or the '
                              'reference would not always be ahead of the samples')
        if 'model.stroke' in values:
            stroke = require(values, 'model.stroke')
            low, high = settings.profile.bounds()
            if low < 0.0 or high > stroke:
                raise ConfigError(
                    f'parameter "profile" = {values.get("profile")!r}: reaches [{low:g}, '
                    f'{high:g}] m, outside the stroke [0, model.stroke = {stroke:g}] m')
        return settings

    @property
    def sample_period_ns(self):
        return round(self.sample_period * 1e9)


class ReferenceNode(Node):
    """See the module docstring."""

    node_name = 'reference_node'

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self._binding = ParameterBinding(self, ReferenceSettings.from_parameters,
                                         on_change=self._on_settings,
                                         extra=load_parameters(self.node_name),
                                         schema=SCHEMA)
        self.settings = self._binding.value
        values = self._binding.values
        # The controllers wait for the reference: it must not starve beside them.
        apply_realtime_settings(self, *realtime_settings(values))
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.publisher = self.create_publisher(JointTrajectory, contract.REFERENCE_TOPIC,
                                               contract.reference_publisher_qos())
        self.diag_pub = self.create_publisher(
            diagnostics.DiagnosticArray, contract.DIAGNOSTICS_TOPIC, 10)
        self.origin_ns = None
        self.next_due_ns = None
        self.latest_ns = None            # latest time seen
        self._message = None             # latest message published
        self._resent_at_ns = None        # latest time at the last (re-)send
        self._stalled_resends = 0
        self.messages_published = 0
        self.resends = 0
        wall = RclClock(clock_type=ClockType.STEADY_TIME)
        self.malformed_clock = 0
        if self.sim_time:
            self.create_subscription(Clock, contract.CLOCK_TOPIC, self._on_clock,
                                     contract.clock_subscriber_qos(), raw=True)
            self.create_timer(RESEND_PERIOD, self._resend_if_stalled, clock=wall)
        else:
            self.create_timer(self.settings.publish_period,
                              lambda: self._tick(self.get_clock().now().nanoseconds))
            self._tick(self.get_clock().now().nanoseconds)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics, clock=wall)
        self.get_logger().info(
            f'{type(self.settings.profile).__name__} reference on {contract.REFERENCE_TOPIC}, '
            f'{"simulated time (/clock)" if self.sim_time else "system time"}')

    def _on_settings(self, settings):
        self.settings = settings
        self.next_due_ns = None          # publish with the new settings at the next tick

    def _on_clock(self, data):
        try:
            now_ns = cdr.decode_clock(data)
        except cdr.CdrError:
            self.malformed_clock += 1
            return
        self._tick(now_ns)

    def _tick(self, now_ns):
        """Publish if a message is due at ``now_ns`` (ns of ROS time)."""
        if self.latest_ns is not None and now_ns < self.latest_ns:
            self.get_logger().info('time jumped back: the reference starts again')
            self.origin_ns = self.next_due_ns = None
        self.latest_ns = now_ns
        step = self.settings.sample_period_ns
        if self.origin_ns is None:
            self.origin_ns = 0 if self.sim_time else (now_ns // step) * step
        if self.next_due_ns is not None and now_ns < self.next_due_ns:
            return
        self._publish(now_ns)
        period = round(self.settings.publish_period * 1e9)
        self.next_due_ns = (now_ns // period + 1) * period

    def _publish(self, now_ns):
        settings, step = self.settings, self.settings.sample_period_ns
        first = now_ns // step
        last = -(-(now_ns + round(settings.horizon * 1e9)) // step)   # ceil
        evaluate, origin = settings.profile.evaluate, self.origin_ns
        points = [evaluate((k * step - origin) / 1e9) for k in range(first, last + 1)]
        y, dy, ddy, dddy = (np.array(column)[:, None] for column in zip(*points))
        # Encoded by cdr_encode rather than built as message objects: a small fraction of
        # the cost (docs/performance.md).
        msg = cdr_encode.encode_joint_trajectory(
            first * step, [contract.JOINT_NAME],
            np.arange(last + 1 - first, dtype=np.int64) * step, y, dy, ddy, dddy)
        self.publisher.publish(msg)
        self._message, self._resent_at_ns = msg, now_ns
        self.messages_published += 1

    def _resend_if_stalled(self):
        """Simulated time has not moved since the last (re-)send: send the message again."""
        if self._message is None:
            return
        if self.latest_ns != self._resent_at_ns:
            self._stalled_resends = 0
        elif self._stalled_resends < RESEND_LIMIT:
            self.publisher.publish(self._message)
            self.resends += 1
            self._stalled_resends += 1
        self._resent_at_ns = self.latest_ns

    def _publish_diagnostics(self):
        values = {'profile': type(self.settings.profile).__name__,
                  'messages_published': self.messages_published, 'resends': self.resends,
                  'malformed_clock': self.malformed_clock,
                  'time_s': (self.latest_ns or 0) * 1e-9,
                  'origin_s': (self.origin_ns or 0) * 1e-9}
        self.diag_pub.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f'{self.get_name()}: reference', diagnostics.OK, 'ok', values)))


def main(args=None):
    return run(ReferenceNode, args)


if __name__ == '__main__':
    sys.exit(main())
