"""The ROS shell the three controller nodes share: samples in, one command per sample out.

Subscribes ``state``, ``chamber_1/pressure``, ``chamber_2/pressure`` and ``reference``
(docs/interfaces.md). When the three parts of one sample (same stamp) are in and the
reference covers that stamp (:class:`pneumatic_controllers.sample_sync.SampleSync`), the
control law runs once for that sample and ``valve/command`` is published with the sample's
stamp. Not on a timer: the plant's samples set the pace, in realtime and in lockstep.

* A re-sent sample (same stamp; lockstep) gets the cached command again, the law's memory
  untouched, so two lockstep runs give the same command sequence.
* A sample whose parts are not all in within ``controller.sync_timeout`` s (wall clock) is
  skipped and counted once a newer sample has begun to arrive (realtime; in lockstep no
  newer sample comes first, so a slow part only delays the answer).
* No sample for ``controller.stale_timeout`` s (wall clock), in realtime: 0 V is published
  once (stamped with the last answered sample) and the node waits. In lockstep the stale
  timeout does not act (simulated time stands still while the plant waits; a slow plant
  is not a dead sensor stream, and a 0 V the law did not compute would enter the
  recording): the node is in lockstep while ``use_sim_time`` is true or ``/clock`` has a
  publisher (only the lockstep plant publishes it), judged when the timeout would act.
  A gap of more than stale_timeout between consecutive sample *stamps* (sample time)
  resets the law's memory (the loop was open), in both modes.
* A reference message goes into the buffer after the next answer, off the sample's path
  (decoding and inserting its 101 points takes ~0.2 ms), unless a waiting sample needs it
  or the buffer ends within ``REFERENCE_DEFER_MARGIN_NS`` of the last answered sample.
* NaN/inf in a sample gives 0 V (counted); a sample message that does not decode has no
  stamp to answer and is dropped (counted); a malformed or non-finite reference message is
  rejected (counted).
* The subscriptions are raw and decoded by :mod:`pneumatic_plant.cdr` (a fraction of
  rclpy's cost for message objects).
* ``~/terms`` (sensor_msgs/JointState: name = term names, position = values, stamp = sample
  stamp) every ``controller.diagnostics_decimation``-th sample; counters on /diagnostics
  about once a second.
* ``realtime_priority`` / ``lock_memory`` / ``cpu_affinity`` (config/nodes.yaml ``/**``)
  apply as in the plant: opt-in SCHED_FIFO, mlockall and pinning to one CPU, with a
  warning when the OS refuses; read-only once the node runs.
* Every other parameter can change at runtime (``ros2 param set``); the whole set is validated,
  a rejected change says why and keeps the old values; the law keeps its memory (the PID
  integral) across a change.
"""
import math
import time
from dataclasses import dataclass

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory

from pneumatic_plant import cdr, diagnostics, interfaces
from pneumatic_plant.node_support import LogThrottle, ParameterBinding
from pneumatic_plant.params import ConfigError, check_durations, load_parameters, require
from pneumatic_plant.realtime import (REALTIME_PARAMETERS, apply_realtime_settings,
                                      realtime_settings)

from .sample_sync import SampleSync
from .trajectory import ReferenceBuffer
from .velocity import VelocityEstimator, check_velocity_settings

DIAGNOSTICS_PERIOD = 1.0   # s, wall clock
#: ns: a reference goes into the buffer at once when the buffer ends closer than this to
#: the last answered sample (else after the next answer; reference_node sends 0.1 s of
#: points every 0.05 s, so the buffer normally reaches 0.05 s ahead).
REFERENCE_DEFER_MARGIN_NS = 10_000_000
#: ns: reference points further than this behind the newest one are dropped, so the buffer
#: stays bounded while no samples come (reference_node sends ~1000 new points a second).
REFERENCE_KEEP_NS = 1_000_000_000


@dataclass(frozen=True)
class ControllerSettings:
    """A controller node's parameters: its law plus the ``controller.*`` settings."""

    law: object
    velocity_source: str
    velocity_filter_cutoff: float
    stale_timeout: float
    sync_timeout: float
    diagnostics_decimation: int

    @classmethod
    def from_parameters(cls, values, build_law):
        source = require(values, 'controller.velocity_source', str)
        cutoff = values.get('controller.velocity_filter_cutoff')
        check_velocity_settings(source, cutoff)
        settings = cls(build_law(values), source, float(cutoff),
                       require(values, 'controller.stale_timeout'),
                       require(values, 'controller.sync_timeout'),
                       require(values, 'controller.diagnostics_decimation', int))
        check_durations(settings, ('stale_timeout', 'sync_timeout'), prefix='controller.')
        if settings.diagnostics_decimation < 1:
            raise ConfigError('parameter "controller.diagnostics_decimation" = '
                              f'{settings.diagnostics_decimation!r}: must be >= 1')
        return settings


def _joint_value(msg, field, name):
    """``field`` of joint ``name`` in ``msg`` (a :class:`pneumatic_plant.cdr.JointState`),
    by the contract's one rule (:meth:`~pneumatic_plant.cdr.JointState.index`), or None."""
    index = msg.index(field, name)
    return None if index is None else float(getattr(msg, field)[index])


class ControllerNode(Node):
    """Base of pid_node, fl_node and smc_node; subclasses set ``node_name`` and
    ``build_law`` (values -> controller, e.g. :func:`pneumatic_controllers.pid.from_parameters`)."""

    node_name = None

    @staticmethod
    def build_law(values):
        raise NotImplementedError

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self._binding = ParameterBinding(
            self, lambda values: ControllerSettings.from_parameters(values, self.build_law),
            on_change=self._on_settings, extra=load_parameters(self.node_name),
            read_only=REALTIME_PARAMETERS)
        self.settings = settings = self._binding.value
        values = self._binding.values
        apply_realtime_settings(self, *realtime_settings(values))
        self.law = settings.law
        self.term_names = list(self.law.term_names())
        self.estimator = VelocityEstimator(settings.velocity_filter_cutoff)
        self.sync = SampleSync(settings.sync_timeout, restart_gap=settings.stale_timeout)
        self.reference = ReferenceBuffer()
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)

        # Messages that could repeat at the sample rate: at most one per 5 s each.
        self._log_rejected, self._log_waiting, self._log_invalid = (
            LogThrottle(5.0), LogThrottle(5.0), LogThrottle(5.0))
        self.counters = dict(samples_answered=0, invalid_samples=0, saturated_samples=0,
                             velocity_estimated=0, stale_events=0, memory_resets=0,
                             waits_for_reference=0, references_received=0,
                             references_rejected=0,
                             malformed_messages=0)
        self._last_stamp = None
        self._last_answered_stamp_ns = 0   # stamp of the last sample answered (diagnostics)
        self._last_sample_wall = None
        self._stale_reported = False
        self._waiting_logged = None
        self._pending_references = []    # bytes not yet in self.reference (_on_reference)

        control_qos = interfaces.control_subscriber_qos(reliable=False)
        self.command_pub = self.create_publisher(
            JointState, interfaces.COMMAND_TOPIC, interfaces.sample_publisher_qos())
        self.terms_pub = self.create_publisher(JointState, '~/terms', 10)
        self.diag_pub = self.create_publisher(
            diagnostics.DiagnosticArray, interfaces.DIAGNOSTICS_TOPIC, 10)
        # Raw subscriptions, decoded by pneumatic_plant.cdr: rclpy's message objects cost
        # ~30 us more per sample message and 1.8 ms per 100-point reference
        # (docs/performance.md).
        self.create_subscription(JointState, interfaces.STATE_TOPIC, self._on_state,
                                 control_qos, raw=True)
        for index, topic in enumerate(interfaces.PRESSURE_TOPICS):
            self.create_subscription(
                FluidPressure, topic,
                lambda data, part=f'p{index + 1}': self._on_pressure(data, part),
                control_qos, raw=True)
        self.create_subscription(JointTrajectory, interfaces.REFERENCE_TOPIC, self._on_reference,
                                 interfaces.reference_subscriber_qos(), raw=True)
        # Published as pre-encoded bytes (~25 us less per publish than message objects).
        self._command_bytes = cdr.JointStateTemplate([interfaces.VALVE_NAME], (0, 0, 1))
        self._terms_bytes = cdr.JointStateTemplate(self.term_names, (len(self.term_names), 0, 0))
        self._stale_timer = self.create_timer(settings.stale_timeout / 4.0, self._on_watchdog,
                                              clock=self._wall)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics, clock=self._wall)
        self.get_logger().info(
            f'{type(self.law).__name__} ready: waiting for samples on {interfaces.STATE_TOPIC} '
            f'and the reference on {interfaces.REFERENCE_TOPIC}')

    # -- parameters ------------------------------------------------------------------
    def _on_settings(self, settings):
        settings.law.carry_memory_from(self.law)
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
        y = _joint_value(msg, 'position', interfaces.JOINT_NAME)
        if y is None:
            self.counters['malformed_messages'] += 1
            y = math.nan                 # answered with 0 V: the plant still gets an answer
        dy = _joint_value(msg, 'velocity', interfaces.JOINT_NAME)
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
        """Keep the bytes for :meth:`_process` to insert after the next answer.

        A reference that arrived just before a sample's parts used to delay that sample by
        its ~0.2 ms: the worst 1 % of loop latencies clustered at one phase of the 50 ms
        reference period (docs/performance.md). At once only when it is needed now.
        """
        self.counters['references_received'] += 1
        self._pending_references.append(data)
        span = self.reference.span()
        # A complete sample still waiting waits for the reference.
        if span is None or self.sync.has_complete() or self._last_stamp is None or \
                span[1] - self._last_stamp < REFERENCE_DEFER_MARGIN_NS:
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
            if interfaces.JOINT_NAME not in msg.joint_names:
                raise ValueError(f'no joint "{interfaces.JOINT_NAME}" in {msg.joint_names}')
            # A field a point leaves out is NaN here: insert() rejects the message.
            self.reference.insert(*msg.joint(interfaces.JOINT_NAME))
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
        for stamp, parts in sync.take_ready(self.reference.covers):
            self._answer(stamp, parts)
        if self._pending_references:      # after the answers: off the samples' path
            self._insert_references()
            for stamp, parts in sync.take_ready(self.reference.covers):
                self._answer(stamp, parts)
        newest = sync.newest_waiting()
        if newest is not None and self._waiting_logged != newest and \
                not self.reference.covers(newest):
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
        voltage, terms = self.law.update((y, dy, parts['p1'], parts['p2']),
                                         self.reference.sample(stamp), dt)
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
        driver publish none). A graph query (~tens of us): asked only when the stale
        timeout would act."""
        return bool(self.get_parameter('use_sim_time').value) or \
            self.count_publishers(interfaces.CLOCK_TOPIC) > 0

    def _publish_diagnostics(self):
        sync = self.sync.counters
        values = dict(self.counters)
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
