"""The plant's realtime loop parts: the deadline wait, the timing statistics, the overload
check of its /diagnostics."""
import time

import pytest

from pneumatic_plant.realtime_loop import LoopTiming, OverloadCheck, wait_for_deadline

MS = 1_000_000


class _Executor:
    def __init__(self):
        self.timeouts = []

    def spin_once(self, timeout_sec):
        self.timeouts.append(timeout_sec)


def test_a_far_deadline_serves_callbacks_up_to_the_margin_and_asks_again():
    executor = _Executor()
    deadline = time.monotonic_ns() + 500 * MS
    assert wait_for_deadline(executor, deadline, spin_margin_ns=MS, busy_wait_ns=0) is None
    assert len(executor.timeouts) == 1 and 0.45 < executor.timeouts[0] <= 0.499


def test_a_near_deadline_is_waited_for_without_the_executor():
    executor = _Executor()
    deadline = time.monotonic_ns() + 2 * MS
    reached = wait_for_deadline(executor, deadline, spin_margin_ns=10 * MS,
                                busy_wait_ns=MS // 2)
    assert reached >= deadline and executor.timeouts == []


def test_the_timing_counts_intervals_long_periods_and_latencies():
    timing = LoopTiming(period_ns=MS)
    for now in (0, MS, 2 * MS + 50_000, 5 * MS):     # intervals 1, 1.05 and 2.95 ms
        timing.tick(now)
    timing.command(300_000)
    values = timing.values(timing.periods.summary(), timing.latencies.summary())
    assert timing.long_periods == 1
    assert values['period_max_s'] == pytest.approx(2.95e-3)
    assert values['latency_max_s'] == pytest.approx(3e-4)
    assert list(values) == ['period_p50_s', 'period_p99_s', 'period_max_s', 'latency_p50_s',
                            'latency_p99_s', 'latency_max_s', 'long_periods',
                            'period_deviation_histogram_us', 'latency_histogram_us']


def test_overload_is_reported_for_late_answers_since_the_last_report_only():
    check = OverloadCheck()
    # samples, late, missed, commands received, command timeouts (whole-run counters)
    assert check.since_last_report(100, 50, 0, 0, 0) is None      # before the first command
    assert check.since_last_report(200, 51, 0, 100, 0) is None    # 1 of 100 late: 1 %
    reason = check.since_last_report(300, 101, 0, 200, 0)
    assert reason.startswith('overloaded: 50% of the last 100 samples')
    assert check.since_last_report(400, 101, 2, 300, 0).endswith(
        'docs/performance.md)')                                    # periods skipped
    assert check.since_last_report(500, 201, 2, 300, 1) is None   # commands timed out
