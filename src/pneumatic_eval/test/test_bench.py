"""bench's pure parts: statistics, histogram windows, CPU accounting, JSON field names.

No timing is asserted here: the figures are what ``make bench`` prints."""
import json
import math

import numpy as np
import pytest

from pneumatic_eval import bench
from pneumatic_plant.plant_node import MicrosecondHistogram, bin_width

# A /proc/<pid>/stat line whose command contains spaces and parentheses, as proc(5) allows.
STAT = ('4242 (python (x) y) S 1 4242 4242 0 -1 4194560 1234 0 0 0 '
        '250 75 0 0 20 0 9 0 123456 1000000 5000 18446744073709551615 1 1 0 0 0 0 0 '
        '16781312 134234626 0 0 0 17 1 0 0 0 0 0')


def test_cpu_seconds_is_utime_plus_stime_over_the_clock_ticks():
    assert bench.cpu_seconds(STAT, 100) == pytest.approx((250 + 75) / 100)


def test_cpu_seconds_of_this_process_agree_with_os_times():
    import os
    sum(i * i for i in range(300000))          # some CPU time to measure
    times = os.times()
    assert bench.read_cpu_seconds(os.getpid()) == pytest.approx(
        times.user + times.system, abs=0.05)


def test_read_cpu_seconds_of_a_process_that_is_gone_is_none():
    assert bench.read_cpu_seconds(2 ** 22 + 12345) is None


def test_cpu_shares_per_process_and_total():
    start = {'plant_node': 1.0, 'controller': 2.0, 'gone': None}
    end = {'plant_node': 4.0, 'controller': 3.0, 'gone': None}
    shares = bench.cpu_shares(start, end, wall_seconds=10.0)
    assert shares == pytest.approx({'plant_node': 0.3, 'controller': 0.1, 'total': 0.4})


def test_plant_histogram_text_round_trips_through_the_parser():
    histogram = MicrosecondHistogram()
    for ns in (0, 999, 1000, 1500, 250_000, 1500, 99_999, 100_000, 5_432_100, 12_345_000):
        histogram.add_ns(ns)
    parsed = bench.parse_histogram(histogram.text())
    # 1 us bins below 100 us, then 10 us, 100 us and 1 ms wide bins (keys: lower edges)
    assert parsed == {0: 2, 1: 3, 99: 1, 100: 1, 250: 1, 5400: 1, 12000: 1}
    assert histogram.total == 10
    assert bench.histogram_percentiles(parsed, bin_width)['max'] == 13000.0
    assert bench.parse_histogram('') == {}


def test_histogram_window_is_the_difference_of_two_snapshots():
    earlier = {0: 10, 5: 2}
    later = {0: 15, 5: 2, 700: 1}
    assert bench.histogram_difference(later, earlier) == {0: 5, 700: 1}
    with pytest.raises(ValueError):
        bench.histogram_difference(earlier, later)


def test_histogram_percentiles_are_nearest_rank_on_1_us_bins():
    histogram = {0: 98, 10: 1, 2500: 1}          # 100 values
    stats = bench.histogram_percentiles(histogram)
    assert stats == {'p50': 0.0, 'p99': 10.0, 'max': 2501.0, 'count': 100}
    # the same values as a plain list give the same p50 and, on the bin edge, p99
    values = [0.0] * 98 + [10.0, 2500.0]
    assert bench.percentiles(values)['p50'] == stats['p50']
    assert math.isnan(bench.histogram_percentiles({})['p99'])
    assert bench.count_over(histogram, 1000) == 1


def test_percentiles_of_values():
    stats = bench.percentiles(range(1, 101))
    assert stats['p50'] == pytest.approx(50.5)
    assert stats['max'] == 100.0 and stats['count'] == 100
    assert math.isnan(bench.percentiles([])['p50'])


def test_counts_in_a_stamp_window_are_half_open_and_ignore_duplicates():
    stamps = [1000, 2000, 2000, 3000, 4000]
    assert bench.count_in_window(stamps, (1000, 3000)) == 2
    assert bench.nearest_stamp(stamps, 2.9e-6) == 3000


def snapshot(published, stamp, **extra):
    histogram = MicrosecondHistogram()
    for _ in range(published):
        histogram.add_ns(3000)
    values = {'samples_published': published, 'sample_stamp_ns': stamp,
              'late_commands': 0, 'missed_periods': 0, 'long_periods': 0,
              'commands_received': published,
              'period_deviation_histogram_us': histogram.text(),
              'latency_histogram_us': histogram.text()}
    values.update({k: v for k, v in extra.items()})
    return {k: str(v) for k, v in values.items()}


def controller_snapshot(answered, last_stamp_ns):
    return {'samples_answered': str(answered), 'last_sample_time_s': repr(last_stamp_ns * 1e-9),
            'sync_timeouts': '0', 'superseded': '0'}


def test_realtime_figures_count_lost_messages_in_the_window():
    period = 1_000_000
    t0 = 1_700_000_000 * 10 ** 9
    recorded = [t0 + k * period for k in range(0, 101) if k != 50]    # sample 50 lost
    stamps = {'state': recorded, 'chamber_1/pressure': recorded,
              'chamber_2/pressure': [t0 + k * period for k in range(101)],
              'valve/command': [t0 + k * period for k in range(101)]}
    figures = bench.realtime_figures(
        snapshot(10, t0 + 10 * period), snapshot(100, t0 + 100 * period, late_commands=9),
        controller_snapshot(5, t0 + 5 * period), controller_snapshot(95, t0 + 95 * period),
        stamps)
    assert figures['messages']['state'] == {'published': 90, 'recorded': 89, 'lost': 1}
    assert figures['messages']['chamber_2/pressure']['lost'] == 0
    assert figures['messages']['valve/command'] == {'published': 90, 'recorded': 90, 'lost': 0}
    assert figures['messages_lost'] == 2
    assert figures['late_command_share'] == pytest.approx(9 / 90)
    assert figures['period_deviation_us'] == {'p50': 3.0, 'p99': 3.0, 'max': 4.0, 'count': 90}


def test_ratios_and_targets():
    ours = {'latency_us': {'p99': 400.0}, 'periods_over_2ms': 0, 'cpu': {'total': 0.5}}
    baseline = {'latency_us': {'p99': 800.0}, 'periods_over_2ms': 0, 'cpu': {'total': 1.0}}
    ratios = bench.realtime_ratios(ours, baseline)
    assert ratios['latency_us.p99'] == 0.5 and ratios['periods_over_2ms'] == 1.0
    assert math.isnan(ratios['latency_us.p50'])
    results = {t['figure']: t['met'] for t in bench.check_targets(
        {'realtime': {'ours': ours}, 'offline': {'realtime_factor': 12.0}})}
    assert results == {'realtime.ours.periods_over_2ms': True,
                       'realtime.ours.latency_us.p99': True,
                       'realtime.ours.cpu.total': True,
                       'offline.realtime_factor': False}


def test_json_field_names_are_the_documented_ones():
    """The field names docs/performance.md documents, as a run would write them."""
    period = 1_000_000
    stamps = {topic: [k * period for k in range(20)]
              for topic in ('state', 'chamber_1/pressure', 'chamber_2/pressure', 'valve/command')}
    run = bench.realtime_figures(snapshot(1, 0), snapshot(11, 10 * period),
                                 controller_snapshot(1, 0), controller_snapshot(11, 10 * period),
                                 stamps)
    assert set(run) == {
        'periods', 'samples_published', 'period_deviation_us', 'periods_over_2ms',
        'missed_periods', 'latency_us', 'late_commands', 'late_command_share',
        'commands_received_by_plant', 'controller_sync_timeouts', 'controller_superseded',
        'messages', 'messages_lost'}
    assert set(run['latency_us']) == {'p50', 'p99', 'max', 'count'}
    assert set(run['messages']['state']) == {'published', 'recorded', 'lost'}
    figures = {'realtime': {'ours': run}, 'lockstep': {'realtime_factor': 2.5}}
    figures['targets'] = bench.check_targets(figures)
    text = json.dumps(bench.finite(figures))
    assert 'NaN' not in text and 'Infinity' not in text
    assert set(json.loads(text)['targets'][0]) == {'name', 'figure', 'value', 'target', 'met'}
    assert set(bench.REALTIME_RATIO_FIELDS) >= {'latency_us.p99', 'cpu.total', 'messages_lost'}


def test_floor_figures_and_our_figures_as_multiples_of_them():
    from pneumatic_eval import floor_benchmark
    floor = floor_benchmark.figures(np.array([200_000, 250_000, 300_000, 1_200_000]), 1, 2500.0)
    assert floor['round_trip_us']['p50'] == pytest.approx(275.0)
    assert floor['round_trip_us']['max'] == pytest.approx(1200.0)
    assert floor['late_share'] == 0.25 and floor['unanswered'] == 1
    assert floor['lockstep_ceiling'] == 2.5
    figures = {'realtime': {'ours': {'latency_us': {'p50': 550.0, 'p99': 1000.0}}},
               'lockstep': {'realtime_factor': 1.25}, 'floor': floor}
    ratios = bench.floor_ratios(figures)
    assert ratios['latency_us.p50'] == pytest.approx(2.0)
    assert ratios['lockstep.realtime_factor'] == pytest.approx(0.5)
    floor['ratio'] = ratios
    table = bench.format_table({'floor': floor, 'targets': [], 'machine': {
        'cpus': 2, 'load_average_start': [0, 0, 0], 'load_average_end': [0, 0, 0]}})
    assert 'lockstep ceiling 2.50x' in table and 'p50 2.00x' in table
    assert all(math.isnan(v) for v in bench.floor_ratios({'floor': floor}).values())
