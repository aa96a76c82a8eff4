"""Valve-command safety shared by the simulated plant and the hardware driver (ROS-free).

A real proportional valve must never see a NaN, a voltage outside its range, or a command
that a dead controller left behind. :class:`CommandGuard` enforces that and counts each
case, so the counters can be reported on /diagnostics.
"""
import math
from dataclasses import dataclass


@dataclass
class CommandCounters:
    """What happened to the commands so far."""

    received: int = 0      # commands offered to the guard
    nonfinite: int = 0     # NaN or infinite: dropped
    clamped: int = 0       # outside [-voltage_max, voltage_max]: clamped
    timeouts: int = 0      # times the latest command went stale and the valve was zeroed


class CommandGuard:
    """The voltage to apply, from the latest valid command.

    :param voltage_max: valve range is [-voltage_max, voltage_max], V.
    :param timeout: s; a command older than this sets the valve to 0 V until the next one.

    Times are plain seconds on whatever clock the caller uses (wall time in realtime,
    simulated time in lockstep), so the guard is deterministic under test.
    """

    def __init__(self, voltage_max: float, timeout: float) -> None:
        self.voltage_max = float(voltage_max)
        self.timeout = float(timeout)
        self.counters = CommandCounters()
        self.reset()

    def reset(self) -> None:
        """Forget the last command: the valve is at 0 V until a new one arrives."""
        self._voltage = 0.0
        self._received_at = None
        self._timed_out = True

    def offer(self, voltage: float, now: float) -> float | None:
        """Take a command received at ``now`` (s). Returns the voltage kept, or None when
        the command was dropped (NaN or infinite)."""
        self.counters.received += 1
        if not math.isfinite(voltage):
            self.counters.nonfinite += 1
            return None
        if abs(voltage) > self.voltage_max:
            self.counters.clamped += 1
            voltage = math.copysign(self.voltage_max, voltage)
        self._voltage = float(voltage)
        self._received_at = now
        self._timed_out = False
        return self._voltage

    def voltage(self, now: float) -> tuple[float, bool]:
        """Voltage (V) to apply at ``now`` (s): the latest command, or 0 V once it is older
        than ``timeout``. Returns (voltage, newly_timed_out)."""
        if self._received_at is None:
            return 0.0, False
        if now - self._received_at > self.timeout:
            if not self._timed_out:
                self._timed_out = True
                self.counters.timeouts += 1
                return 0.0, True
            return 0.0, False
        return self._voltage, False
