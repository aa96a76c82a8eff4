"""The hardware driver's logic, ROS-free: sensor frames in, samples and valve frames out.

:class:`DriverCore` sits between the rig's I/O board (frames of
:mod:`pneumatic_plant.device_protocol`, handed over as bytes) and the topic contract (the
node publishes the :class:`Sample` objects it returns and hands it every valve command).
docs/hardware.md describes the behaviour; in short:

* A sensor frame becomes a sample only if it passes every check: CRC, magic, version,
  type and length (:func:`device_protocol.unpack_sensor`); a sequence number newer than the
  last accepted one (repeats and older frames are dropped); no SENSOR_FAULT bit; calibrated
  values inside the sensors' physical range. Each rejected frame is counted by reason.
* Velocity: the device's if the frame has HAS_VELOCITY, else :class:`pneumatic_common.velocity.VelocityEstimator`
  of the position over the device's own clock.
* Each sample is stamped by the caller (the ROS clock at receipt); the core remembers
  stamp -> sensor sequence so that every command frame echoes the sequence of the sample the
  command answers. Commands answering an unknown stamp (``unmatched_commands``), or a
  sample received more than ``command_timeout`` ago (``stale_commands``), are dropped; a
  sample not answered before the next one arrives counts in ``late_commands``, as in
  plant_node.
* Commands: NaN/inf dropped, out-of-range clamped (:class:`CommandGuard`, counted); a
  command that drives further into an end stop beyond a soft limit is cut to 0 V (positive
  voltage moves towards y = L, negative towards y = 0).
* Every valid sensor frame is answered when the controller is not answering it: with 0 V
  once no command was forwarded for ``command_timeout`` (keep-alive, so the device watchdog
  only trips when the driver itself is gone), with 0 V and ENABLE clear while latched.
* Latches: an e-stop, and the stale fault (no valid frame for ``stale_timeout``), hold the
  valve at 0 V with ENABLE clear until :meth:`DriverCore.reset_estop`.
* The core starts inactive: every valid frame is answered with 0 V and ENABLE clear and
  every command is blocked until :meth:`DriverCore.activate` (the node's lifecycle
  ``activate``); :meth:`DriverCore.deactivate` returns to that at once.

All times are integer nanoseconds of a monotonic clock passed in by the caller, so the
core runs deterministically under test.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable

from pneumatic_common.timing import PeriodStats
from pneumatic_common.velocity import VelocityEstimator

from . import device_protocol as protocol
from .command_guard import CommandGuard
from .driver_diagnostics import DriverCounters, report
from .driver_safety import SafetyStates
from .driver_settings import DriverSettings
from .model import pneumatic_force

#: How many recent samples (stamp -> sequence) and sent commands are remembered.
MEMORY = 1000


@dataclass(frozen=True)
class Sample:
    """One published sample (SI units) and where it came from."""

    stamp_ns: int
    sequence: int
    device_time_us: int
    position: float         # m
    velocity: float         # m/s
    velocity_measured: bool
    pressure_1: float       # Pa absolute
    pressure_2: float       # Pa absolute
    force: float            # N, net pneumatic force (eq. 3)
    applied_voltage: float = 0.0  # V the device drove the valve with over the period
    #                               that ended at this frame (its applied_voltage_mv)


class DriverCore(SafetyStates):
    """The driver's state machine; see the module docstring. Activation and the latches
    are :class:`pneumatic_plant.driver_safety.SafetyStates`; the counters and the
    diagnostics report are :mod:`pneumatic_plant.driver_diagnostics`.

    :param settings: :class:`DriverSettings`.
    :param send: ``send(bytes)``, the transport towards the device.
    """

    def __init__(self, settings: DriverSettings, send: Callable[[bytes], Any]) -> None:
        self.settings = settings
        self._send = send
        self.counters = DriverCounters()
        self.guard = CommandGuard(settings.voltage_limit, settings.command_timeout)
        self.velocity = VelocityEstimator(settings.velocity_filter_cutoff, 'velocity_filter_cutoff')
        self.stream = 'waiting'        # waiting (no frame yet) | running | stale
        self._init_safety()
        self.last_sample = None
        self.output_voltage = 0.0      # what the last frame sent told the valve, V
        self.output_enabled = False
        self.device_status = 0
        self.device_voltage = 0.0      # what the device reports applying, V
        self.echo_latency = PeriodStats(2000)    # s, command sent -> device reports it
        self.frame_intervals = PeriodStats(2000) # s between published samples (receipt)
        self._events = []
        self._last_sequence = None
        self._last_valid_ns = None
        self._last_stamp_ns = None
        self._samples = OrderedDict()  # stamp_ns -> (sensor sequence, received ns)
        self._sent = OrderedDict()     # command sequence -> sent ns
        self._command_sequence = 0
        self._last_sent_ns = None
        self._last_forwarded_ns = None
        self._last_echo = None
        self._answered_stamp = None

    def apply_settings(self, settings: DriverSettings) -> None:
        """Take runtime-changed settings (addresses excepted: the node keeps those)."""
        self.settings = settings
        self.guard.voltage_max = settings.voltage_limit
        self.guard.timeout = settings.command_timeout
        self.velocity.set_cutoff(settings.velocity_filter_cutoff)

    def link_opened(self) -> None:
        """Forget the sensor stream of an earlier link (the node's configure): the stream
        waits for its first frame again. Latches and counters are kept."""
        self.stream = 'waiting'
        self._last_sequence = None
        self._last_valid_ns = None
        self._samples.clear()
        self._answered_stamp = None
        self.last_sample = None
        self.velocity.reset()

    @property
    def last_valid_ns(self) -> int | None:
        """When the last valid sensor frame arrived (monotonic ns), or None."""
        return self._last_valid_ns

    def take_events(self) -> list[tuple[str, str]]:
        """[(level, text)] of what happened since the last call ('info'|'warn'|'error')."""
        events, self._events = self._events, []
        return events

    # -- sensor frames -----------------------------------------------------------------
    def on_datagram(self, data: bytes, now_ns: int, stamp_ns: int) -> Sample | None:
        """Handle one datagram from the device, received at ``now_ns`` (monotonic).

        Returns the :class:`Sample` to publish, stamped ``stamp_ns`` (moved 1 ns past the
        previous stamp if it is not later), or None when the frame was rejected.
        """
        c = self.counters
        c.frames_received += 1
        try:
            frame = protocol.unpack_sensor(data)
        except protocol.ProtocolError as exc:
            c.frames_rejected[exc.kind] += 1
            return None
        if self._last_sequence is not None:
            delta = protocol.sequence_delta(frame.sequence, self._last_sequence)
            if delta == 0:
                c.frames_repeated += 1
                return None
            if delta < 0:
                c.frames_old += 1
                return None
            c.frames_lost += delta - 1
        self._last_sequence = frame.sequence
        self._track_device(frame, now_ns)
        if frame.status & protocol.SensorStatus.SENSOR_FAULT:
            c.frames_sensor_fault += 1
            return None
        sample = self._calibrate(frame, stamp_ns)
        if sample is None:
            c.frames_out_of_range += 1
            return None
        self._accept(sample, now_ns)
        self._answer(frame.sequence, now_ns)
        return sample

    def _calibrate(self, frame: protocol.SensorFrame, stamp_ns: int) -> Sample | None:
        s, cal = self.settings, self.settings.calibration
        position = cal.position.to_physical(frame.position_raw)
        p1 = cal.pressure_1.to_physical(frame.pressure_1_raw)
        p2 = cal.pressure_2.to_physical(frame.pressure_2_raw)
        measured = bool(frame.status & protocol.SensorStatus.HAS_VELOCITY)
        low, high = s.position_range
        if not (low <= position <= high and
                s.pressure_range_min <= p1 <= s.pressure_range_max and
                s.pressure_range_min <= p2 <= s.pressure_range_max):
            return None
        if measured:
            velocity = cal.velocity_to_physical(frame.velocity_raw)
            if not abs(velocity) <= s.velocity_range_max:
                return None
        estimate = self.velocity.update_at(position, frame.device_time_us * 1e-6)
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            stamp_ns = self._last_stamp_ns + 1
        return Sample(stamp_ns=stamp_ns, sequence=frame.sequence,
                      device_time_us=frame.device_time_us, position=position,
                      velocity=velocity if measured else estimate,
                      velocity_measured=measured, pressure_1=p1, pressure_2=p2,
                      force=pneumatic_force(s.axis, p1, p2),
                      applied_voltage=protocol.millivolts_to_volts(frame.applied_voltage_mv))

    def _accept(self, sample, now_ns):
        if self._last_valid_ns is not None and self.stream == 'running':
            self.frame_intervals.add((now_ns - self._last_valid_ns) * 1e-9)
        if self.last_sample is not None and self._answered_stamp != self.last_sample.stamp_ns:
            self.counters.late_commands += 1
        self._last_valid_ns = now_ns
        self._last_stamp_ns = sample.stamp_ns
        self._samples[sample.stamp_ns] = (sample.sequence, now_ns)
        if len(self._samples) > MEMORY:
            self._samples.popitem(last=False)
        self.last_sample = sample
        self.counters.frames_published += 1
        if self.stream == 'stale':
            self._event('warn', 'sensor frames resumed; the valve stays at 0 V with the '
                                'output disabled until reset_estop')
        elif self.stream == 'waiting':
            self._event('info', 'first valid sensor frame from the device')
        self.stream = 'running'

    def _track_device(self, frame, now_ns):
        status = protocol.SensorStatus
        tripped = bool(frame.status & status.WATCHDOG_TRIPPED)
        if tripped and not self.device_status & status.WATCHDOG_TRIPPED and \
                self._command_sequence:
            self.counters.device_watchdog_trips += 1
            self._event('error', 'the device reports its watchdog tripped (no valid command '
                                 'in time): valve at 0 V')
        self.device_status = frame.status
        self.device_voltage = protocol.millivolts_to_volts(frame.applied_voltage_mv)
        echoed = frame.last_command_sequence
        if echoed != self._last_echo:
            self._last_echo = echoed
            sent_ns = self._sent.get(echoed)
            if sent_ns is not None:
                self.echo_latency.add((now_ns - sent_ns) * 1e-9)

    def _answer(self, sensor_sequence, now_ns):
        """Send what this sample needs from the driver itself (nothing while the
        controller answers and no limit is hit)."""
        if self.holding:
            self._send_frame(0.0, False, sensor_sequence, now_ns, 'safe')
            return
        _, newly_timed_out = self.guard.voltage(now_ns * 1e-9)
        if newly_timed_out:
            self._event('warn', f'no valve command for {self.settings.command_timeout:g} s: '
                                'valve at 0 V')
        if self._last_forwarded_ns is None or \
                now_ns - self._last_forwarded_ns > self.settings.command_timeout * 1e9:
            self._send_frame(0.0, True, sensor_sequence, now_ns, 'keepalive')
        elif self.drives_into_stop(self.output_voltage):
            self.counters.soft_limit_cuts += 1
            self._send_frame(0.0, True, sensor_sequence, now_ns, 'limit')

    def drives_into_stop(self, voltage: float) -> bool:
        """True if ``voltage`` pushes further into an end stop beyond a soft limit."""
        if self.last_sample is None:
            return False
        lower, upper = self.settings.soft_limits
        y = self.last_sample.position
        return (voltage > 0.0 and y >= upper) or (voltage < 0.0 and y <= lower)

    # -- commands --------------------------------------------------------------------
    def on_command(self, voltage: float, stamp_ns: int, now_ns: int) -> float | None:
        """A valve command (V) answering the sample stamped ``stamp_ns``, received at
        ``now_ns``. Returns the voltage sent to the device, or None if dropped."""
        c = self.counters
        c.commands_received += 1
        entry = self._samples.get(stamp_ns)
        if entry is None:
            c.unmatched_commands += 1
            return None
        sensor_sequence, received_ns = entry
        if now_ns - received_ns > self.settings.command_timeout * 1e9:
            c.stale_commands += 1
            return None
        self._answered_stamp = stamp_ns
        voltage = self.guard.offer(voltage, now_ns * 1e-9)
        if voltage is None:
            return None
        if self.holding:
            c.commands_blocked += 1
            return None
        if self.drives_into_stop(voltage):
            c.soft_limit_cuts += 1
            voltage = 0.0
        self._send_frame(voltage, True, sensor_sequence, now_ns, 'command')
        self._last_forwarded_ns = now_ns
        return voltage

    def _send_frame(self, voltage, enable, sensor_sequence, now_ns, kind):
        self._command_sequence = (self._command_sequence + 1) & 0xFFFFFFFF or 1
        flags = protocol.CommandFlags.ENABLE if enable else protocol.CommandFlags(0)
        frame = protocol.CommandFrame(self._command_sequence, sensor_sequence,
                                      protocol.volts_to_millivolts(voltage), flags)
        self._send(protocol.pack_command(frame))
        self.counters.frames_sent[kind] += 1
        self.output_voltage = voltage if enable else 0.0
        self.output_enabled = enable
        self._last_sent_ns = now_ns
        self._sent[self._command_sequence] = now_ns
        if len(self._sent) > MEMORY:
            self._sent.popitem(last=False)

    # -- time ------------------------------------------------------------------------
    def poll(self, now_ns: int) -> None:
        """Check the sensor stream at ``now_ns``; call at least every few ms."""
        s = self.settings
        if self.stream == 'running' and now_ns - self._last_valid_ns > s.stale_timeout * 1e9:
            self.stream = 'stale'
            self.counters.stale_events += 1
            self.fault = self.fault or 'sensor frames stale'
            self._last_sequence = None   # a restarted device starts its sequence again
            self.velocity.reset()
            self._event('error', f'no valid sensor frame for {s.stale_timeout:g} s: state '
                                 'stream stopped, valve at 0 V, output disabled')
            self._send_safe(now_ns)
        elif self.stream == 'stale' and now_ns - self._last_sent_ns >= s.safe_frame_period * 1e9:
            self._send_safe(now_ns)

    def _send_safe(self, now_ns):
        sequence = self.last_sample.sequence if self.last_sample else 0
        self._send_frame(0.0, False, sequence, now_ns, 'safe')

    def release(self, now_ns: int) -> None:
        """Leave the device safe (0 V, output disabled), for example at shutdown."""
        self._send_safe(now_ns)

    def _event(self, level: str, text: str) -> None:
        self._events.append((level, text))

    # -- diagnostics -----------------------------------------------------------------
    def diagnostics(self, now_ns: int) -> tuple[str, str, dict[str, Any]]:
        """(level, message, {key: value}) with level 'ok' | 'warn' | 'error'
        (:func:`pneumatic_plant.driver_diagnostics.report`)."""
        return report(self, now_ns)
