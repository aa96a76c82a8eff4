"""plant_node: the simulated pneumatic axis on the topic contract (docs/interfaces.md).

Publishes one sample per period (``state`` + both chamber pressures, one stamp) from the
integrated model (:class:`pneumatic_plant.simulator.Simulator`) as the axis's sensors read
it (:class:`pneumatic_plant.sensor_model.Sensors`: noise seeded by ``noise_seed``, drawn
once per sample), and applies the latest valve command through a
:class:`pneumatic_plant.command_guard.CommandGuard`. With ``publish_applied``, each sample
also goes with ``valve/applied``: the voltage the model was stepped with over the period
that ended at it (0 V before the first), as driver_node reports a device's.

Clock modes (parameter ``clock_mode``):

* ``realtime``: a wall-clock timer drives the loop. Stamps lie on the grid
  t0 + k * period; a late tick advances the model over every elapsed period but publishes
  one sample (missed periods are skipped, not caught up, and counted). The command held
  over [t_k, t_k+1] is the latest valid one when t_k+1 is computed. As a driver does, a
  command is taken only if its stamp is one of the last ``PUBLISHED_AT_KEPT`` samples
  published (else ``unmatched_commands``) and it arrives within ``command_timeout`` of
  that sample's publication (else ``stale_commands``). /diagnostics carries,
  besides counters, whole-run microsecond histograms of |tick interval - period| and of
  the loop latency (sample k published -> command k received), which ``bench`` differences
  over its window (docs/performance.md).
* ``lockstep``: deterministic simulated time from 0. The plant publishes ``/clock`` and
  sample k, and advances only when the command whose stamp equals sample k arrives (it
  re-sends sample k every ``lockstep_resend_period`` s of wall time meanwhile, and stops
  with an error after ``lockstep_timeout`` s).
"""
import sys
import time

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pneumatic_common import cdr, cdr_encode, contract, diagnostics
from pneumatic_common.node_parameters import ParameterBinding, configured_value
from pneumatic_common.node_runtime import run, running, spin
from pneumatic_common.realtime import apply_realtime_settings, prefer_asynchronous_publication

from .command_guard import CommandGuard
from .plant_settings import SCHEMA, PlantSettings
from .realtime_loop import LoopTiming, OverloadCheck, wait_for_deadline
from .sample_publisher import SamplePublisher
from .model import pneumatic_force
from .sensor_model import Sensors
from .simulator import Simulator

#: Realtime: publish times kept, by stamp, for the loop latency and to match commands (a
#: command whose stamp is none of these is dropped as unmatched, as by a driver); more when
#: ``command_timeout`` spans more samples, so that a timely command always matches.
PUBLISHED_AT_KEPT = 1000
#: s the plant waits at its stop for every reliable subscriber to acknowledge its samples.
ACK_TIMEOUT = 10.0


class PlantNode(Node):
    """The simulated axis; see the module docstring."""

    node_name = 'plant_node'

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self._binding = ParameterBinding(self, PlantSettings.from_parameters,
                                         on_change=self._on_settings, schema=SCHEMA)
        settings = self._binding.value
        self.settings = settings
        self.lockstep = settings.clock_mode == 'lockstep'
        self.period_ns = settings.period_ns
        self.sim = Simulator(settings.axis, self.period_ns * 1e-9)
        self.sensors = Sensors(settings.axis, settings.noise_seed)
        self.guard = CommandGuard(settings.axis.voltage_max, settings.command_timeout)

        self.samples = SamplePublisher(self, applied=settings.publish_applied)
        self._held_voltage = 0.0        # V over the period before the last sample (at rest: 0)
        self.diag_pub = self.create_publisher(
            diagnostics.DiagnosticArray, contract.DIAGNOSTICS_TOPIC, 10)
        self.clock_pub = (self.create_publisher(Clock, contract.CLOCK_TOPIC,
                                                contract.clock_publisher_qos())
                          if self.lockstep else None)
        # Deep enough that a burst from a controller catching up is counted, not lost; raw
        # bytes, decoded by cdr (a fraction of rclpy's cost for message objects). Realtime:
        # best effort, no acknowledgements on the loop's path (a lost command is a late
        # one). Lockstep: reliable, because a lost command would be answered by the
        # controller's stale-timeout 0 V, stamped with that very sample: a wrong command in a
        # trial that must be deterministic (docs/performance.md).
        self._command_subscription = self.create_subscription(
            JointState, contract.COMMAND_TOPIC, self._on_command,
            contract.control_subscriber_qos(reliable=self.lockstep, depth=100), raw=True)
        self.create_service(Trigger, contract.RESET_SERVICE, self._on_reset)

        self.sample_index = 0           # k of the last published sample
        self.sample_stamp_ns = None     # its stamp
        self.samples_published = 0
        self.commands_received = 0      # commands that decode, whatever happens to them
        self.late_commands = 0          # realtime: no command answering the previous sample
        # Dropped: lockstep, a stamp other than the sample awaited (or answered twice);
        # realtime, the stamp of none of the last PUBLISHED_AT_KEPT samples published.
        self.unmatched_commands = 0
        self.stale_commands = 0         # realtime: its sample published > command_timeout ago
        self.malformed_commands = 0     # command bytes that do not decode (dropped)
        self.missed_periods = 0
        self._overload = OverloadCheck()
        self.resends = 0
        self._answered_stamp = None     # stamp of the latest command received
        self.timing = LoopTiming(self.period_ns)    # realtime: tick intervals, latencies
        self._published_at = {}             # stamp -> monotonic ns when it was published

        # The deadline loop publishes /diagnostics itself, right after a sample, where it
        # has a whole period to spare; otherwise a wall-clock timer does.
        self._deadline_loop = not self.lockstep and settings.realtime_loop == 'deadline'
        if not self._deadline_loop:
            self.create_timer(settings.diagnostics_period, self._publish_diagnostics,
                              clock=self._wall_clock())
        if self.lockstep:
            self._waiting_since_ns = None
            self._started = False
            self._start_timer = self.create_timer(0.02, self._lockstep_try_start,
                                                  clock=self._wall_clock())
        else:
            apply_realtime_settings(self, settings.realtime_priority, settings.lock_memory,
                                    settings.cpu_affinity)
            self._t0_ns = self._t0_mono = None     # set when the loop starts
            if settings.realtime_loop == 'timer':
                self.create_timer(self.period_ns * 1e-9, self._realtime_tick)
        self.get_logger().info(
            f'{settings.clock_mode} at {settings.rate_hz:g} Hz; publishing '
            f'{contract.STATE_TOPIC}, {", ".join(contract.PRESSURE_TOPICS)}')

    # -- parameters ------------------------------------------------------------------
    def _on_settings(self, settings):
        self.settings = settings
        self.sim.params = settings.axis
        self.sensors.params = settings.axis
        self.guard.voltage_max = settings.axis.voltage_max
        self.guard.timeout = settings.command_timeout

    def _wall_clock(self):
        from rclpy.clock import Clock as RclClock, ClockType
        return RclClock(clock_type=ClockType.STEADY_TIME)

    # -- publishing ------------------------------------------------------------------
    def _publish_sample(self, index, stamp_ns):
        y, velocity, p1, p2 = self.sensors.read(stamp_ns, self.sim.state)
        if self.clock_pub is not None:
            self.clock_pub.publish(cdr_encode.encode_clock(stamp_ns))
        self.samples.publish(stamp_ns, y, velocity, pneumatic_force(self.settings.axis, p1, p2),
                             p1, p2, self._held_voltage)
        self.sample_index, self.sample_stamp_ns = index, stamp_ns
        self.samples_published += 1
        if not self.lockstep:
            self._published_at[stamp_ns] = time.monotonic_ns()
            settings = self.settings
            if len(self._published_at) > max(
                    PUBLISHED_AT_KEPT, int(settings.command_timeout * settings.rate_hz) + 2):
                self._published_at.pop(next(iter(self._published_at)))

    def _finished(self):
        duration = self.settings.duration
        return duration > 0.0 and self.sample_index * self.period_ns >= duration * 1e9 - 1

    def _stop(self, code, message):
        (self.get_logger().error if code else self.get_logger().info)(message)
        self.exit_code = code
        self._publish_diagnostics()
        # The last samples must reach every reliable subscriber (the recorder) before exit.
        for pub in (*self.samples.publishers, self.diag_pub):
            if not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT)):
                self.get_logger().error(
                    f'{pub.topic_name}: a reliable subscriber has not acknowledged the last '
                    f'samples within {ACK_TIMEOUT:g} s: they are lost to it (a recorder '
                    'this far behind is short of CPU: docs/performance.md)')
        self.context.try_shutdown()

    # -- realtime --------------------------------------------------------------------
    def spin(self, executor):
        """The node's loop. Realtime with ``realtime_loop: deadline``: serve callbacks until
        ``deadline_spin_margin`` before each absolute deadline t0 + k * period (monotonic
        clock), sleep through the margin up to ``deadline_busy_wait`` before the deadline,
        poll the rest (:func:`pneumatic_plant.realtime_loop.wait_for_deadline`), then
        advance; otherwise the executor's own spin.

        Realtime: time starts, and sample 0 goes out, when the loop starts (not at
        construction: a command answering a sample published before the loop could
        take it would be stale)."""
        if not self.lockstep:
            self._t0_ns = self.get_clock().now().nanoseconds
            self._t0_mono = time.monotonic_ns()
            self._publish_sample(0, self._t0_ns)
        if self.lockstep or self.settings.realtime_loop != 'deadline':
            spin(executor, self.context)
            return
        period, margin = self.period_ns, int(self.settings.deadline_spin_margin * 1e9)
        busy_wait = int(self.settings.deadline_busy_wait * 1e9)
        deadline = self._t0_mono + period
        next_diagnostics, stages = self._t0_mono, None
        while running(self.context):
            now = wait_for_deadline(executor, deadline, margin, busy_wait)
            if now is None:
                continue
            self._advance_realtime(now)
            deadline = self._t0_mono + (self.sample_index + 1) * period
            if stages is None and now >= next_diagnostics:
                next_diagnostics = now + int(self.settings.diagnostics_period * 1e9)
                stages = self._diagnostics_stages()
            if stages is not None and self.context.ok():
                if next(stages, StopIteration) is StopIteration:
                    stages = None

    def _realtime_tick(self):
        self._advance_realtime(time.monotonic_ns())

    def _advance_realtime(self, now_mono):
        """Advance the model to the last period boundary before ``now_mono`` and publish
        that sample; periods in between are skipped (counted), not published."""
        self.timing.tick(now_mono)
        index = (now_mono - self._t0_mono) // self.period_ns
        if index <= self.sample_index:
            return
        self.missed_periods += index - self.sample_index - 1
        if self._answered_stamp != self.sample_stamp_ns:
            self.late_commands += 1
        voltage = self._voltage_at(now_mono * 1e-9)
        for _ in range(index - self.sample_index):
            self.sim.step(voltage)
        self._held_voltage = voltage
        self._publish_sample(index, self._t0_ns + index * self.period_ns)
        if self._finished():
            self._stop(0, f'duration {self.settings.duration:g} s reached')

    def _voltage_at(self, now_s):
        voltage, timed_out = self.guard.voltage(now_s)
        if timed_out:
            # Counted every time (command_timeouts); said at most every 5 s.
            self.get_logger().warn(
                f'no valve command for {self.settings.command_timeout:g} s: valve at 0 V '
                f'({self.guard.counters.timeouts} times so far)', throttle_duration_sec=5.0)
        return voltage

    # -- lockstep --------------------------------------------------------------------
    def _lockstep_try_start(self):
        """Start once ``lockstep_subscribers`` nodes subscribe to each sample topic and a
        controller publishes commands, so that sample 0 reaches everyone."""
        needed = self.settings.lockstep_subscribers
        topics = (contract.STATE_TOPIC, *contract.PRESSURE_TOPICS)
        if self._started or any(self.count_subscribers(t) < needed for t in topics) or \
                (needed and not self.count_publishers(contract.COMMAND_TOPIC)):
            return
        self._started = True
        self._start_timer.cancel()
        self._publish_sample(0, 0)
        self._waiting_since_ns = self._wall_clock().now().nanoseconds
        self.create_timer(self.settings.lockstep_resend_period, self._lockstep_watchdog,
                          clock=self._wall_clock())

    def _lockstep_watchdog(self):
        waited = (self._wall_clock().now().nanoseconds - self._waiting_since_ns) * 1e-9
        if waited > self.settings.lockstep_timeout:
            self._stop(1, f'lockstep: no command answering the sample at '
                          f't = {self.sample_stamp_ns * 1e-9:.3f} s within '
                          f'{self.settings.lockstep_timeout:g} s; stopping')
            return
        if waited >= self.settings.lockstep_resend_period:
            self.resends += 1
            self._publish_sample(self.sample_index, self.sample_stamp_ns)

    def _lockstep_advance(self):
        voltage = self._voltage_at(self.sample_stamp_ns * 1e-9)
        self.sim.step(voltage)
        self._held_voltage = voltage
        index = self.sample_index + 1
        self._publish_sample(index, index * self.period_ns)
        self._waiting_since_ns = self._wall_clock().now().nanoseconds
        if self._finished():
            self._stop(0, f'duration {self.settings.duration:g} s reached')

    # -- commands and services -------------------------------------------------------
    def _on_command(self, data):
        try:
            stamp_ns, voltage = cdr.command_voltage(data, contract.VALVE_NAME)
        except cdr.CdrError:
            self.malformed_commands += 1     # no stamp to match: dropped
            return
        self.commands_received += 1
        if self.lockstep:
            if not self._started or stamp_ns != self.sample_stamp_ns or \
                    self._answered_stamp == stamp_ns:
                self.unmatched_commands += 1
                return
            now_s = stamp_ns * 1e-9
        else:
            # As a driver (docs/interfaces.md): a command answers one of the recent samples
            # and arrives within command_timeout of it, or it is dropped.
            now_mono = time.monotonic_ns()
            published = self._published_at.get(stamp_ns)
            if published is None:
                self.unmatched_commands += 1
                return
            self.timing.command(now_mono - published)
            if now_mono - published > self.settings.command_timeout * 1e9:
                self.stale_commands += 1
                return
            now_s = now_mono * 1e-9
        self.guard.offer(voltage, now_s)
        self._answered_stamp = stamp_ns
        if self.lockstep:
            self._lockstep_advance()

    def _on_reset(self, request, response):
        self.sim.reset()
        self.sensors.forget()
        self.guard.reset()
        self._held_voltage = 0.0
        response.success = True
        response.message = 'axis reset to its initial state'
        self.get_logger().info(response.message)
        return response

    # -- diagnostics -----------------------------------------------------------------
    def _overload_since_last_report(self):
        """Realtime: the reason to WARN, or None (realtime_loop.OverloadCheck)."""
        return self._overload.since_last_report(
            self.samples_published, self.late_commands, self.missed_periods,
            self.commands_received, self.guard.counters.timeouts)

    def _publish_diagnostics(self):
        """Publish the loop's /diagnostics at once (timer, lockstep, stop)."""
        for _ in self._diagnostics_stages():
            pass

    def _diagnostics_stages(self):
        """Build and publish /diagnostics in stages, each a small part of a period (a
        generator): the deadline loop runs one stage after each sample, so a full message,
        which costs most of a period, never delays a tick."""
        stats = self.timing.periods.summary()
        yield
        latency = self.timing.latencies.summary()
        yield
        counters = self.guard.counters
        values = {
            'clock_mode': self.settings.clock_mode,
            'rate_hz': self.settings.rate_hz,
            'samples_published': self.samples_published,
            'sample_index': self.sample_index,
            'sample_time_s': (self.sample_stamp_ns or 0) * 1e-9,
            'sample_stamp_ns': self.sample_stamp_ns or 0,
            'commands_received': self.commands_received,
            'command_publishers': self._command_subscription.get_publisher_count(),
            'commands_nonfinite': counters.nonfinite,
            'commands_malformed': self.malformed_commands,
            'commands_clamped': counters.clamped,
            'command_timeouts': counters.timeouts,
            'late_commands': self.late_commands,
            'unmatched_commands': self.unmatched_commands,
            'stale_commands': self.stale_commands,
            'missed_periods': self.missed_periods,
            'lockstep_resends': self.resends,
            **self.timing.values(stats, latency),
            'realtime_loop': self.settings.realtime_loop,
        }
        bad = (counters.nonfinite or counters.timeouts or self.missed_periods
               or self.malformed_commands or self.stale_commands
               or (self.unmatched_commands and not self.lockstep))
        overload = None if self.lockstep else self._overload_since_last_report()
        yield
        level = diagnostics.WARN if bad or overload else diagnostics.OK
        message = overload or ('ok' if not bad else 'commands dropped, timed out or periods missed')
        self.diag_pub.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            diagnostics.status(f'{self.get_name()}: loop', level, message, values)))


def configured_clock_mode(argv):
    """clock_mode as the node will see it, read before rclpy starts: config/ (plant_node),
    then ``-p`` and ``--params-file`` as rclpy applies them
    (:func:`pneumatic_common.node_parameters.configured_value`)."""
    return configured_value(PlantNode.node_name, 'clock_mode', argv)


def choose_publication_mode(argv):
    """Realtime: asynchronous publication, so a transport that blocks never holds a tick
    (docs/performance.md). Lockstep keeps the synchronous default: there the extra thread
    hop is on the critical path of every sample. Decided before rclpy starts (the
    middleware reads it then), so before the parameters exist."""
    if configured_clock_mode(argv) == 'realtime':
        prefer_asynchronous_publication()


def main(args=None):
    choose_publication_mode(sys.argv if args is None else args)
    return run(PlantNode, args)


if __name__ == '__main__':
    sys.exit(main())
