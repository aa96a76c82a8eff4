"""controller_node, the ROS shell of every control law: samples in, one command per sample out.

The law is the read-only parameter ``law``, a name of :mod:`pneumatic_controllers.laws`
(unknown: exit 2, naming the installed laws); its parameters are ``/**``, the law's section
``<law>_node`` (:func:`~.controller_settings.law_defaults`), ``controller_node`` and
config/axis.yaml. ``pid_node``, ``fl_node`` and ``smc_node`` are this node, law fixed.

Subscribes ``state``, ``chamber_1/pressure``, ``chamber_2/pressure`` and ``reference``
(docs/interfaces.md). When the three parts of one sample (same stamp) are in and the
reference covers that stamp (:class:`pneumatic_controllers.sample_sync.SampleSync`), the
control law runs once for that sample and ``valve/command`` is published with the sample's
stamp. Not on a timer: the plant's samples set the pace, in realtime and in lockstep.

* A law with a preview (:mod:`pneumatic_controllers.controller`) gets the reference over
  its horizon; its sample waits until the reference covers all of it.
* A re-sent sample (same stamp; lockstep) gets the cached command again, the law's memory
  untouched, so two lockstep runs give the same command sequence.
* A sample whose parts are not all in within ``controller.sync_timeout`` s (wall clock) is
  skipped and counted once a newer sample has begun to arrive (realtime; in lockstep no
  newer sample comes first, so a slow part only delays the answer).
* No sample for ``controller.stale_timeout`` s (wall clock), in realtime: 0 V is published
  once (stamped with the last answered sample) and the node waits. Not in lockstep
  (``use_sim_time`` true or a ``/clock`` publisher): a slow plant is not a dead sensor
  stream. A gap of more than stale_timeout between sample *stamps* resets the law's
  memory, in both modes.
* Lockstep: no command before ``controller.lockstep_command_subscribers`` subscriptions
  have matched (:mod:`~.command_readers`).
* A reference message goes into the buffer after the next answer, off the sample's path,
  unless a waiting sample needs it or the buffer ends within ``REFERENCE_DEFER_MARGIN_NS``
  of the last answered sample.
* NaN/inf in a sample gives 0 V; else, ``controller.dither_*`` on, the dither of the
  sample's stamp is added (:class:`~.dither.Dither`, limited to valve.voltage_max). An
  undecodable sample message is dropped; a malformed or non-finite reference is rejected
  (each counted). Subscriptions are raw (:mod:`pneumatic_common.cdr`).
* ``~/terms`` every ``controller.diagnostics_decimation``-th sample; counters on
  /diagnostics about once a second.
* ``realtime_priority`` / ``lock_memory`` / ``cpu_affinity`` apply as in the plant
  (read-only); every other parameter can change at runtime, validated as a whole set, the
  law keeping its memory (docs/controllers.md).
"""
import math
import sys
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory

from pneumatic_common import cdr, cdr_encode, contract, diagnostics
from pneumatic_common.node_logging import LogThrottle
from pneumatic_common.node_parameters import ParameterBinding
from pneumatic_common.node_runtime import run
from pneumatic_common.params import load_parameters
from pneumatic_common.realtime import apply_realtime_settings, realtime_settings
from pneumatic_common.reference_buffer import ReferenceBuffer
from pneumatic_common.velocity import VelocityEstimator

from . import laws
from .command_readers import CommandReaders
from .controller_settings import (LAW_DESCRIPTION, ControllerSettings, check_law,
                                  law_defaults, node_schema)
from .sample_sync import SampleSync

DIAGNOSTICS_PERIOD = 1.0   # s, wall clock
#: ns: a reference goes into the buffer at once when the buffer ends closer than this to
#: the last answered sample, else after the next answer.
REFERENCE_DEFER_MARGIN_NS = 10_000_000
#: ns: reference points further than this behind the newest one are dropped (bounded
#: while no samples come).
REFERENCE_KEEP_NS = 1_000_000_000


def _joint_value(msg, field, name):
    """``field`` of joint ``name`` in ``msg`` (a :class:`pneumatic_common.cdr.JointState`),
    by the contract's one rule (:meth:`~pneumatic_common.cdr.JointState.index`), or None."""
    index = msg.index(field, name)
    return None if index is None else float(getattr(msg, field)[index])


class ControllerNode(Node):
    """controller_node: the law named by the parameter ``law``. A subclass with
    ``law_name`` set (pid_node, fl_node, smc_node) runs that law, named ``node_name``."""

    node_name = 'controller_node'
    law_name = None

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        law = self.law_name or self._declare_law()
        build_law = laws.load(law, parameter=None if self.law_name else 'law')
        self._binding = ParameterBinding(
            self, lambda values: ControllerSettings.from_parameters(values, build_law),
            on_change=self._on_settings, extra=law_defaults(law, sys.argv),
            read_only=('law',), schema=node_schema(build_law))
        self.settings = settings = self._binding.value
        values = self._binding.values
        apply_realtime_settings(self, *realtime_settings(values))
        self.law = settings.law
        self.term_names = list(self.law.term_names())
        self.estimator = VelocityEstimator(settings.velocity_filter_cutoff)
        self.sync = SampleSync(settings.sync_timeout, restart_gap=settings.stale_timeout)
        self.reference = ReferenceBuffer()
        self._set_preview(settings.preview)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)

        # Messages that could repeat at the sample rate: at most one per 5 s each.
        self._log_rejected, self._log_waiting, self._log_invalid = (
            LogThrottle(5.0), LogThrottle(5.0), LogThrottle(5.0))
        self.counters = dict(samples_answered=0, invalid_samples=0, saturated_samples=0,
                             velocity_estimated=0, stale_events=0, memory_resets=0,
                             waits_for_reference=0, references_received=0,
                             references_rejected=0, malformed_messages=0)
        self._last_stamp = None
        self._last_answered_stamp_ns = 0   # stamp of the last sample answered (diagnostics)
        self._last_sample_wall = None
        self._stale_reported = False
        self._waiting_logged = None
        self._pending_references = []    # bytes not yet in self.reference (_on_reference)

        self.command_pub = self.create_publisher(
            JointState, contract.COMMAND_TOPIC, contract.sample_publisher_qos())
        self.terms_pub = self.create_publisher(JointState, '~/terms', 10)
        self.diag_pub = self.create_publisher(
            diagnostics.DiagnosticArray, contract.DIAGNOSTICS_TOPIC, 10)
        # Raw subscriptions, decoded by pneumatic_common.cdr, which costs a fraction of
        # rclpy's message objects (docs/performance.md).
        state, *pressures = (contract.BY_ROLE[role] for role in contract.SAMPLE_ROLES)
        self.create_subscription(JointState, state.topic, self._on_state,
                                 state.subscriber_qos(), raw=True)
        for stream in pressures:
            self.create_subscription(
                FluidPressure, stream.topic,
                lambda data, part=stream.role: self._on_pressure(data, part),
                stream.subscriber_qos(), raw=True)
        reference = contract.BY_ROLE['reference']
        self.create_subscription(JointTrajectory, reference.topic, self._on_reference,
                                 reference.subscriber_qos(), raw=True)
        # Published as pre-encoded bytes, cheaper than message objects (docs/performance.md).
        self._command_bytes = cdr_encode.JointStateTemplate([contract.VALVE_NAME], (0, 0, 1))
        self.command_readers = CommandReaders(settings.lockstep_command_subscribers,
                                              self.command_pub.get_subscription_count)
        self._terms_bytes = cdr_encode.JointStateTemplate(self.term_names,
                                                          (len(self.term_names), 0, 0))
        self._stale_timer = self.create_timer(settings.stale_timeout / 4.0, self._on_watchdog,
                                              clock=self._wall)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics, clock=self._wall)
        self.get_logger().info(
            f'{type(self.law).__name__} ready: waiting for samples on {contract.STATE_TOPIC} '
            f'and the reference on {contract.REFERENCE_TOPIC}')

    # -- parameters ------------------------------------------------------------------
    def _declare_law(self):
        """The ``law`` parameter (read-only; default: section controller_node)."""
        self.declare_parameter('law', load_parameters(self.node_name).get('law', ''),
                               ParameterDescriptor(dynamic_typing=True, read_only=True,
                                                   description=LAW_DESCRIPTION))
        return check_law(self.get_parameter('law').value)

    def _set_preview(self, preview):
        """Sample coverage for the law's preview: the reference must reach the horizon."""
        self._preview = preview
        self._horizon_ns = 0 if preview is None else (preview[0] - 1) * preview[1]
        covers, horizon = self.reference.covers, self._horizon_ns
        self._covers = covers if not horizon else (
            lambda ns: covers(ns) and covers(ns + horizon))

    def _on_settings(self, settings):
        settings.law.carry_memory_from(self.law)
        self._set_preview(settings.preview)
        self.settings, self.law = settings, settings.law
        self.estimator.set_cutoff(settings.velocity_filter_cutoff)
        self.sync.sync_timeout = settings.sync_timeout
        self.sync.restart_gap_ns = int(settings.stale_timeout * 1e9)

    # -- inputs ----------------------------------------------------------------------
    @staticmethod
    def _now():
        """Wall clock, s: CLOCK_MONOTONIC, the clock of rclpy's STEADY_TIME timers, read
        without building an rclpy Time per part."""
        return time.monotonic()

    def _on_state(self, data):
        try:
            msg = cdr.decode_joint_state(data)
        except cdr.CdrError:
            self.counters['malformed_messages'] += 1   # no stamp to answer: dropped
            return
        stamp = msg.stamp_ns
        y = _joint_value(msg, 'position', contract.JOINT_NAME)
        if y is None:
            self.counters['malformed_messages'] += 1
            y = math.nan                 # answered with 0 V: the plant still gets an answer
        dy = _joint_value(msg, 'velocity', contract.JOINT_NAME)
        now = self._now()
        self._last_sample_wall = now
        self._stale_reported = False
        event, cached = self.sync.offer(stamp, 'state', (y, dy), now)
        if event == 'repeat':
            self._publish_command(stamp, cached)
            return
        if event == 'restart':
            self._on_restart()
        if self.sync.is_complete(stamp):
            self._process(now)

    def _on_restart(self):
        """The sample stamps jumped back (the plant restarted): forget the law's memory
        and the old run's reference points (those from the new run's start on, which
        would otherwise count as covering the new run's samples)."""
        self._reset_memory('the sample stamps jumped back: the plant restarted')
        self._insert_references()
        if self._last_stamp is not None:
            self.reference.drop_from(self._last_stamp - self.sync.restart_gap_ns)
        self._last_stamp = None

    def _on_pressure(self, data, part):
        try:
            msg = cdr.decode_fluid_pressure(data)
        except cdr.CdrError:
            self.counters['malformed_messages'] += 1
            return
        now = self._now()
        event, _ = self.sync.offer(msg.stamp_ns, part, msg.fluid_pressure, now)
        if event == 'restart':
            self._on_restart()
        if self.sync.is_complete(msg.stamp_ns):
            self._process(now)

    def _on_reference(self, data):
        """Keep the bytes for :meth:`_process` to insert after the next answer, off the
        samples' path (docs/performance.md); at once only when it is needed now."""
        self.counters['references_received'] += 1
        self._pending_references.append(data)
        span = self.reference.span()
        # A complete sample still waiting waits for the reference.
        if span is None or self.sync.has_complete() or self._last_stamp is None or \
                span[1] - self._last_stamp < REFERENCE_DEFER_MARGIN_NS + self._horizon_ns:
            self._process(self._now())

    def _insert_references(self):
        pending = self._pending_references
        while pending:                    # in arrival order; each leaves the list first
            self._insert_reference(pending.pop(0))
        span = self.reference.span()
        if span is not None:
            self.reference.prune(span[1] - REFERENCE_KEEP_NS)

    def _insert_reference(self, data):
        try:
            msg = cdr.decode_joint_trajectory(data)
            if contract.JOINT_NAME not in msg.joint_names:
                raise ValueError(f'no joint "{contract.JOINT_NAME}" in {msg.joint_names}')
            # A field a point leaves out is NaN here: insert() rejects the message.
            self.reference.insert(*msg.joint(contract.JOINT_NAME))
        except ValueError as exc:             # cdr.CdrError is a ValueError
            self.counters['references_rejected'] += 1
            if self._log_rejected.ready():
                self.get_logger().warn(f'reference message rejected: {exc}')

    # -- the control step ------------------------------------------------------------
    def _process(self, now):
        """Answer what is ready, then insert the waiting references and answer what they
        make ready. Called when a part completes a sample, when a reference is needed at
        once, and by the watchdog while references wait (nothing else can make a sample
        ready); expiry of incomplete samples runs here and in the watchdog."""
        sync = self.sync
        sync.expire(now)
        if not self._commands_reach_every_reader():
            return                    # the samples wait; a lockstep plant sends them again
        for stamp, parts in sync.take_ready(self._covers):
            self._answer(stamp, parts)
        if self._pending_references:      # after the answers: off the samples' path
            self._insert_references()
            for stamp, parts in sync.take_ready(self._covers):
                self._answer(stamp, parts)
        newest = sync.newest_waiting()
        if newest is not None and self._waiting_logged != newest and \
                not self._covers(newest):
            self._waiting_logged = newest
            self.counters['waits_for_reference'] += 1
            if self._log_waiting.ready():
                self.get_logger().info(
                    f'sample at t = {newest * 1e-9:.3f} s waits for a reference covering it')
        oldest = sync.oldest_waiting()
        prune_before = oldest if oldest is not None else self._last_stamp
        if prune_before is not None:
            self.reference.prune(prune_before)

    def _answer(self, stamp, parts):
        settings = self.settings
        dt = 0.0 if self._last_stamp is None else (stamp - self._last_stamp) * 1e-9
        if dt > settings.stale_timeout or dt < 0.0:
            self._reset_memory(f'{dt:.3f} s since the previous sample')
            dt = 0.0
        self._last_stamp = stamp
        self._waiting_logged = None
        y, dy_measured = parts['state']
        dy = self.estimator.update(y, dt)
        if settings.velocity_source == 'measured' and dy_measured is not None:
            dy = dy_measured
        else:
            self.counters['velocity_estimated'] += 1
        sample = (y, dy, parts['pressure_1'], parts['pressure_2'])
        if self._preview is None:
            voltage, terms = self.law.update(sample, self.reference.sample(stamp), dt)
        else:
            points, spacing = self._preview
            preview = tuple(self.reference.sample(stamp + k * spacing) for k in range(points))
            voltage, terms = self.law.update(sample, preview[0], dt, preview)
        voltage = settings.dither.add(voltage, stamp, terms['invalid'])
        self.sync.answered(stamp, voltage)
        self._publish_command(stamp, voltage)
        self.counters['samples_answered'] += 1
        self._last_answered_stamp_ns = stamp
        if terms['invalid']:
            self.counters['invalid_samples'] += 1
            if self._log_invalid.ready():
                self.get_logger().warn(f'non-finite input at t = {stamp * 1e-9:.3f} s: 0 V')
        if terms['saturated']:
            self.counters['saturated_samples'] += 1
        if self.counters['samples_answered'] % settings.diagnostics_decimation == 0:
            self.terms_pub.publish(self._terms_bytes.pack(
                stamp, *(float(terms[name]) for name in self.term_names)))

    def _commands_reach_every_reader(self) -> bool:
        """:class:`~.command_readers.CommandReaders`: no command before every expected
        subscriber has matched (lockstep)."""
        readers = self.command_readers
        was_open = readers.open
        if readers.ready(self.sync.has_complete()) and not was_open:
            self.get_logger().info(f'{contract.COMMAND_TOPIC}: {readers.needed} '
                                   'subscriptions matched: answering')
        return readers.open

    def _publish_command(self, stamp, voltage):
        self.command_pub.publish(self._command_bytes.pack(stamp, float(voltage)))

    def _reset_memory(self, why):
        self.law.reset()
        self.estimator.reset()
        self.counters['memory_resets'] += 1
        self.get_logger().info(f'controller memory reset: {why}')

    # -- watchdog and diagnostics ----------------------------------------------------
    def _on_watchdog(self):
        now = self._now()
        if self._pending_references:      # no sample came to take them in
            self._process(now)
        self.sync.expire(now)
        if self._last_sample_wall is None or self._stale_reported:
            return
        if now - self._last_sample_wall > self.settings.stale_timeout:
            if self.in_lockstep():
                return        # no wall-clock timeout acts on a lockstep trial
            self._stale_reported = True
            self.counters['stale_events'] += 1
            if self._last_stamp is not None:
                self._publish_command(self._last_stamp, 0.0)
            self.get_logger().warn(
                f'no sample for {self.settings.stale_timeout:g} s: valve command 0 V, waiting')

    def in_lockstep(self):
        """True while samples come in simulated time: ``use_sim_time`` is true, or
        ``/clock`` has a publisher (the lockstep plant_node; a realtime plant and the
        driver publish none). A graph query: asked only when the stale timeout would act."""
        return bool(self.get_parameter('use_sim_time').value) or \
            self.count_publishers(contract.CLOCK_TOPIC) > 0

    def _publish_diagnostics(self):
        sync = self.sync.counters
        values = dict(self.counters, waits_for_command_subscribers=self.command_readers.waits)
        values.update(parts_received=sync.parts_received, repeats=sync.repeats,
                      late_parts=sync.late, sync_timeouts=sync.sync_timeouts,
                      superseded=sync.superseded, waiting_overflow=sync.overflow,
                      restarts=sync.restarts, waiting=len(self.sync.waiting()),
                      reference_points=len(self.reference),
                      last_sample_time_s=(self._last_stamp or 0) * 1e-9,
                      last_answered_stamp_ns=self._last_answered_stamp_ns,
                      law=type(self.law).__name__)
        bad = (self.counters['invalid_samples'] or self.counters['references_rejected']
               or sync.sync_timeouts or sync.superseded or self._stale_reported)
        message = 'stale: no samples' if self._stale_reported else (
            'samples skipped or invalid' if bad else 'ok')
        self.diag_pub.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f'{self.get_name()}: control', diagnostics.WARN if bad
                               else diagnostics.OK, message, values)))


def main(args=None):
    """controller_node's entry point (``ros2 run pneumatic_controllers controller_node
    --ros-args -p law:=NAME``)."""
    return run(ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
