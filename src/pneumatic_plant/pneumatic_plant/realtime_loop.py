"""The plant's realtime loop, ROS-free: waiting for an absolute deadline, the loop's timing
statistics and the overload check of its /diagnostics.

:class:`pneumatic_plant.plant_node.PlantNode` runs the loop; times are ns of the monotonic
clock unless a name says otherwise.
"""
import time
from typing import Optional

from pneumatic_common.realtime import LATE_COMMAND_SHARE_LIMIT
from pneumatic_common.timing import MicrosecondHistogram, PeriodStats


def wait_for_deadline(executor, deadline_ns: int, spin_margin_ns: int,
                      busy_wait_ns: int) -> Optional[int]:
    """One step of the wait for ``deadline_ns``: serve callbacks until ``spin_margin_ns``
    before it (then return None: call again), sleep through the margin up to
    ``busy_wait_ns`` before it, poll the rest; returns the time reached (>= the deadline).

    The executor's wait and a sleep wake later than a poll, the executor's the latest: hence
    the margin and the busy wait (docs/performance.md)."""
    remaining = deadline_ns - time.monotonic_ns()
    if remaining > spin_margin_ns:
        executor.spin_once(timeout_sec=(remaining - spin_margin_ns) * 1e-9)
        return None
    if remaining > busy_wait_ns:
        time.sleep((remaining - busy_wait_ns) * 1e-9)
    while time.monotonic_ns() < deadline_ns:
        pass
    return time.monotonic_ns()


class LoopTiming:
    """Whole-run statistics of the realtime loop: the intervals between ticks and the loop
    latency (sample k published -> command k received), as percentiles and as microsecond
    histograms that ``bench`` differences over its window (docs/performance.md)."""

    def __init__(self, period_ns: int):
        self.period_ns = period_ns
        self.periods = PeriodStats()        # s between ticks
        self.latencies = PeriodStats()      # s from publishing sample k to its command
        self.long_periods = 0               # ticks more than 2 periods apart
        self.period_deviation = MicrosecondHistogram()   # |tick interval - period|
        self.latency_histogram = MicrosecondHistogram()  # sample k published -> command k
        self._last_tick_ns: Optional[int] = None

    def tick(self, now_ns: int) -> None:
        """Count the interval since the previous tick."""
        if self._last_tick_ns is not None:
            interval = now_ns - self._last_tick_ns
            self.periods.add(interval * 1e-9)
            self.period_deviation.add_ns(abs(interval - self.period_ns))
            if interval > 2 * self.period_ns:
                self.long_periods += 1
        self._last_tick_ns = now_ns

    def command(self, latency_ns: int) -> None:
        """Count a command received ``latency_ns`` after its sample was published."""
        self.latencies.add(latency_ns * 1e-9)
        self.latency_histogram.add_ns(latency_ns)

    def values(self, periods: dict, latencies: dict) -> dict:
        """The /diagnostics values, from ``periods.summary()`` and ``latencies.summary()``
        (taken by the caller, a stage each: a summary costs part of a period)."""
        return {
            'period_p50_s': periods['p50'],
            'period_p99_s': periods['p99'],
            'period_max_s': periods['max'],
            'latency_p50_s': latencies['p50'],
            'latency_p99_s': latencies['p99'],
            'latency_max_s': latencies['max'],
            'long_periods': self.long_periods,
            'period_deviation_histogram_us': self.period_deviation.text(),
            'latency_histogram_us': self.latency_histogram.text(),
        }


class OverloadCheck:
    """Realtime: whether the machine was too slow or too busy for the loop since the last
    report (:meth:`since_last_report`)."""

    def __init__(self):
        self._last_counts = (0, 0, 0, 0, 0)

    def since_last_report(self, samples_published: int, late_commands: int,
                          missed_periods: int, commands_received: int,
                          command_timeouts: int) -> Optional[str]:
        """The reason to WARN when, since the last call, more than
        realtime.LATE_COMMAND_SHARE_LIMIT of the samples had no command in time or a period
        was skipped; None otherwise, and for a period that began before the first command or
        in which commands timed out (no controller yet, or one that stopped: not a slow
        machine). The arguments are the loop's whole-run counters."""
        now = (samples_published, late_commands, missed_periods, commands_received,
               command_timeouts)
        before, self._last_counts = self._last_counts, now
        samples, late, missed, _, timeouts = (a - b for a, b in zip(now, before))
        if samples <= 0 or before[3] == 0 or timeouts or (
                late <= LATE_COMMAND_SHARE_LIMIT * samples and not missed):
            return None
        return (f'overloaded: {late / samples:.0%} of the last {samples} samples without '
                f'their command in time, {missed} periods skipped (the machine is too '
                'slow or too busy for this loop: docs/performance.md)')
