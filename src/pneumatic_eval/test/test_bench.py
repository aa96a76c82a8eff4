"""bench's pure parts: statistics, histogram windows, CPU accounting, JSON field names.

No timing is asserted here: the figures are what ``make bench`` prints."""
import json
import math

import numpy as np
import pytest

from pneumatic_common.timing import MicrosecondHistogram, bin_width
from pneumatic_eval.bench import report as bench_report, stats as bench
from pneumatic_eval.json_finite import finite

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
    assert bench.unrecorded_tail_ms(stamps, (1000, 3000)) == 0.0
    assert bench.unrecorded_tail_ms(stamps, (1000, 6_000_000)) == pytest.approx(5.996)
    assert bench.unrecorded_tail_ms(stamps, (5000, 2_005_000)) == pytest.approx(2.0)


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
    return {'samples_answered': str(answered), 'last_answered_stamp_ns': str(last_stamp_ns),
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
    assert figures['messages']['state'] == {'published': 90, 'recorded': 89, 'lost': 1,
                                            'unrecorded_tail_ms': 0.0}
    assert figures['messages']['chamber_2/pressure']['lost'] == 0
    assert figures['messages']['valve/command'] == {'published': 90, 'recorded': 90, 'lost': 0,
                                                    'unrecorded_tail_ms': 0.0}
    assert figures['messages_lost'] == 2
    assert figures['late_command_share'] == pytest.approx(9 / 90)
    assert figures['period_deviation_us'] == {'p50': 3.0, 'p99': 3.0, 'max': 4.0, 'count': 90}


def test_the_command_window_is_the_controllers_exact_stamps_not_the_nearest_recorded_state():
    """A burst of state samples missing from the bag around the controller's snapshot
    must not move the command window (it did when the window was mapped from a float
    time to the nearest recorded state stamp: 3 commands "lost" here)."""
    period = 1_000_000
    t0 = 1_700_000_000 * 10 ** 9
    states = [t0 + k * period for k in range(101) if not 93 <= k <= 99]   # 7 lost
    commands = [t0 + k * period for k in range(101)]
    stamps = {'state': states, 'chamber_1/pressure': commands,
              'chamber_2/pressure': commands, 'valve/command': commands}
    figures = bench.realtime_figures(
        snapshot(0, t0), snapshot(100, t0 + 100 * period),
        controller_snapshot(5, t0 + 5 * period), controller_snapshot(95, t0 + 95 * period),
        stamps)
    assert figures['messages']['valve/command']['lost'] == 0
    assert figures['messages']['valve/command']['recorded'] == 90
    assert figures['messages']['state']['lost'] == 7
    assert figures['messages_lost'] == 7


def test_loss_lines_say_published_against_recorded_and_the_recorders_reasons():
    run = {'messages_lost': 3, 'messages': {
        'state': {'published': 100, 'recorded': 97, 'lost': 3, 'unrecorded_tail_ms': 2.0},
        'valve/command': {'published': 100, 'recorded': 100, 'lost': 0}},
        'recorder_lost_messages': {'/state': 3},
        'evaluator_warnings': ['/state: 3 messages published and never recorded']}
    lines = bench.loss_lines(run)
    assert lines[0] == '3 messages lost in the recording'
    assert ('state: 100 published in the window, 97 recorded (3 lost; none recorded in the '
            'last 2 ms of the window)') in lines
    assert not any(line.startswith('valve/command') for line in lines)
    assert any('sequence gaps' in line and '/state 3' in line for line in lines)
    assert lines[-1] == 'evaluator warning: /state: 3 messages published and never recorded'
    # an evaluator without the field: said so, not taken as "no gap"
    del run['recorder_lost_messages']
    assert any('gives no lost_messages' in line for line in bench.loss_lines(run))
    assert bench.loss_lines({'messages_lost': 0, 'messages': {}}) == []


def test_window_trial_keeps_the_state_samples_in_the_half_open_window():
    from pneumatic_eval.trial import CommandSamples, StateSamples, Trial
    stamps = np.arange(10, dtype=np.int64) * 1000
    trial = Trial(state=StateSamples(log_ns=stamps, stamp_ns=stamps, position=stamps * 1.0,
                                     velocity=np.zeros(10), effort=np.zeros(10)),
                  command=CommandSamples(log_ns=stamps, stamp_ns=stamps, voltage=np.ones(10)))
    windowed = bench.window_trial(trial, (2000, 5000))
    assert windowed.state.stamp_ns.tolist() == [3000, 4000, 5000]
    assert windowed.state.position.tolist() == [3000.0, 4000.0, 5000.0]
    assert windowed.command.stamp_ns.size == 10 and trial.state.stamp_ns.size == 10


def test_realtime_ratios():
    ours = {'latency_us': {'p99': 400.0}, 'periods_over_2ms': 0, 'cpu': {'total': 0.5}}
    baseline = {'latency_us': {'p99': 800.0}, 'periods_over_2ms': 0, 'cpu': {'total': 1.0}}
    ratios = bench.realtime_ratios(ours, baseline)
    assert ratios['latency_us.p99'] == 0.5 and ratios['periods_over_2ms'] == 1.0
    assert math.isnan(ratios['latency_us.p50'])


def floor_figures(p99=400.0, ceiling=3.0, cpu_total=0.3):
    return {'round_trip_us': {'p50': 300.0, 'p99': p99, 'max': 900.0},
            'lockstep_ceiling': ceiling, 'handshakes_per_s': ceiling * 1000,
            'cpu_cores': {'ping': None if cpu_total is None else cpu_total / 2,
                          'pong': None if cpu_total is None else cpu_total / 2,
                          'total': cpu_total}}


def ours(latency_p99=500.0, cpu=0.40, late=0.005, steady=0.3e-3):
    return {'latency_us': {'p99': latency_p99}, 'late_command_share': late,
            'periods_over_2ms': 0, 'period_deviation_us': {'p99': 30.0}, 'messages_lost': 0,
            'cpu': {'total': cpu}, 'steady_max_abs_error_m': steady,
            'messages': {'state': {'published': 100, 'recorded': 100, 'lost': 0}}}


def by_figure(figures):
    return {t['figure']: t for t in bench_report.check_targets(figures)}


def test_floor_relative_targets_take_their_limit_from_the_floor_of_the_same_run():
    figures = {'realtime': {'ours': ours()}, 'floor': floor_figures(),
               'lockstep': {'realtime_factor': 1.9, 'steady_max_abs_error_m': 0.2e-3}}
    t = by_figure(figures)
    latency = t['realtime.ours.latency_us.p99']
    assert latency['met'] is True and latency['limit'] == pytest.approx(600.0)
    assert latency['reference_value'] == 400.0
    assert latency['relative_to'] == 'floor.round_trip_us.p99'
    assert t['realtime.ours.cpu.total']['limit'] == pytest.approx(0.45)
    assert t['realtime.ours.cpu.total']['met'] is True
    assert t['lockstep.realtime_factor']['limit'] == pytest.approx(1.8)
    assert t['lockstep.realtime_factor']['met'] is True
    assert t['realtime.ours.steady_max_abs_error_m']['limit'] == pytest.approx(0.4e-3)
    assert t['realtime.ours.steady_max_abs_error_m']['met'] is True
    # the same figures against a faster floor miss
    t = by_figure(dict(figures, floor=floor_figures(p99=300.0, ceiling=3.5, cpu_total=0.25)))
    assert t['realtime.ours.latency_us.p99']['met'] is False          # 500 > 450
    assert t['realtime.ours.cpu.total']['met'] is False               # 0.40 > 0.375
    assert t['lockstep.realtime_factor']['met'] is False              # 1.9 < 2.1
    # late commands and the others stay absolute
    assert by_figure({'realtime': {'ours': ours(late=0.02)}})[
        'realtime.ours.late_command_share']['met'] is False


def test_a_target_whose_floor_or_lockstep_figure_is_missing_is_not_checked_never_met():
    t = by_figure({'realtime': {'ours': ours()}})
    for figure, reason in (('realtime.ours.latency_us.p99', 'floor not run'),
                           ('realtime.ours.cpu.total', 'floor not run'),
                           ('realtime.ours.steady_max_abs_error_m', 'lockstep not run'),
                           ('lockstep.realtime_factor', 'lockstep not run'),
                           ('offline.realtime_factor', 'offline not run')):
        assert t[figure]['met'] is None and t[figure]['reason'] == reason, figure
        assert t[figure]['limit'] is None
    assert t['realtime.ours.messages_lost']['met'] is True
    # the floor ran but a side gave no CPU figure: not checked, with the figure named
    t = by_figure({'realtime': {'ours': ours()}, 'floor': floor_figures(cpu_total=None)})
    assert t['realtime.ours.cpu.total']['met'] is None
    assert t['realtime.ours.cpu.total']['reason'] == 'floor.cpu_cores.total not measured'
    assert t['realtime.ours.latency_us.p99']['met'] is True
    # a figure of a part that ran but gave no value is a miss
    t = by_figure({'realtime': {'ours': ours(steady=None)},
                   'lockstep': {'steady_max_abs_error_m': 0.2e-3}})
    assert t['realtime.ours.steady_max_abs_error_m']['met'] is False
    assert t['realtime.ours.steady_max_abs_error_m']['reason'] == 'no value measured'
    t = by_figure({'realtime': {'baseline': ours()}})
    assert t['realtime.ours.messages_lost']['reason'] == 'realtime "ours" not run'


def test_the_table_says_which_targets_were_not_checked_and_why():
    figures = {'realtime': {'ours': ours()}}
    figures['targets'] = bench_report.check_targets(figures)
    lines = [line for line in bench_report.format_table(dict(figures, machine={
        'cpus': 2, 'load_average_start': [0, 0, 0], 'load_average_end': [0, 0, 0]},
        settings={'duration_s': 10.0, 'load': 2})).splitlines()]
    assert lines[0].startswith('bench on 2 cores, 2 busy processes beside (--load 2; realtime, '
                               'lockstep and floor)')
    assert "  [n/a] loop latency p99 <= 1.5x the floor's round-trip p99: 500 (floor not run)" \
        in lines
    assert '  [ok] no message lost in the recording: 0 <= 0' in lines
    assert 'targets: 4 of 4 met, 6 not checked' in lines
    checked = dict(figures, floor=floor_figures())
    checked['targets'] = bench_report.check_targets(checked)
    assert "  [ok] loop latency p99 <= 1.5x the floor's round-trip p99: 500 <= 600 (1.5 x 400)" \
        in bench_report.format_table(dict(checked, machine={
            'cpus': 2, 'load_average_start': [0], 'load_average_end': [0]},
            settings={'duration_s': 10.0, 'load': 0})).splitlines()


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
    assert set(run['messages']['state']) == {'published', 'recorded', 'lost',
                                             'unrecorded_tail_ms'}
    figures = {'realtime': {'ours': run}, 'lockstep': {'realtime_factor': 2.5}}
    figures['targets'] = bench_report.check_targets(figures)
    text = json.dumps(finite(figures))
    assert 'NaN' not in text and 'Infinity' not in text
    assert set(json.loads(text)['targets'][0]) == {
        'name', 'figure', 'value', 'target', 'limit', 'relative_to', 'reference_value',
        'met', 'reason'}
    assert set(bench.REALTIME_RATIO_FIELDS) >= {'latency_us.p99', 'cpu.total', 'messages_lost'}


def test_floor_figures_and_our_figures_as_multiples_of_them():
    from pneumatic_eval.bench import floor as floor_benchmark
    floor = floor_benchmark.figures(np.array([200_000, 250_000, 300_000, 1_200_000]), 1, 2500.0,
                                    0.125, 0.25, recorded=(np.array([400_000, 600_000]), 0,
                                                           0.25, 0.125, 0.125))
    assert floor['round_trip_us']['p50'] == pytest.approx(275.0)
    assert floor['round_trip_us']['max'] == pytest.approx(1200.0)
    assert floor['late_share'] == 0.25 and floor['unanswered'] == 1
    assert floor['lockstep_ceiling'] == 2.5
    assert floor['cpu_cores'] == {'ping': 0.125, 'pong': 0.25, 'total': 0.375}
    assert floor['recorded']['cpu_cores'] == {'ping': 0.25, 'pong': 0.125, 'recorder': 0.125,
                                              'total': 0.5}
    assert floor['recorded']['round_trip_us']['p50'] == pytest.approx(500.0)
    assert floor_benchmark.figures(np.array([1000]), 0, 1.0, 0.1, None)['cpu_cores'] == {
        'ping': 0.1, 'pong': None, 'total': None}
    figures = {'realtime': {'ours': {'latency_us': {'p50': 550.0, 'p99': 1000.0},
                                     'cpu': {'total': 0.75}}},
               'lockstep': {'realtime_factor': 1.25}, 'floor': floor}
    ratios = bench.floor_ratios(figures)
    assert ratios['latency_us.p50'] == pytest.approx(2.0)
    assert ratios['lockstep.realtime_factor'] == pytest.approx(0.5)
    assert ratios['cpu.total'] == pytest.approx(2.0)
    assert ratios['recorded.cpu.total'] == pytest.approx(1.5)
    floor['ratio'] = ratios
    table = bench_report.format_table({'floor': floor, 'targets': [], 'machine': {
        'cpus': 2, 'load_average_start': [0, 0, 0], 'load_average_end': [0, 0, 0]}})
    assert 'lockstep ceiling 2.50x' in table and 'p50 2.00x' in table
    assert 'CPU ping 0.125 + pong 0.250 = 0.375 cores' in table
    assert 'CPU ping 0.250 + pong 0.125 + recorder 0.125 = 0.500 cores' in table
    assert 'CPU 2.00x (with a recorder 1.50x)' in table
    assert all(math.isnan(v) for v in bench.floor_ratios({'floor': floor}).values())


def test_the_floors_cpu_window_is_cpu_seconds_over_wall_seconds_between_marks(monkeypatch):
    from pneumatic_eval.bench import floor as floor_benchmark
    clock = {'wall': 100.0, 'cpu': 5.0}
    monkeypatch.setattr(floor_benchmark.time, 'monotonic', lambda: clock['wall'])
    monkeypatch.setattr(floor_benchmark.time, 'process_time', lambda: clock['cpu'])
    window = floor_benchmark.CpuWindow()
    assert window.cores() is None
    window.mark()
    assert window.cores() is None                 # one mark: no interval
    clock.update(wall=102.0, cpu=5.5)
    window.mark()
    clock.update(wall=110.0, cpu=7.0)
    window.mark()                                 # first to last mark: 2 CPU s in 10 s
    assert window.cores() == pytest.approx(0.2)


def _gone(pids, timeout):
    """Wait (on pidfds: readable when the process has exited) until every pid has
    exited; returns those still running after ``timeout`` s."""
    import os
    import select
    import time
    deadline = time.monotonic() + timeout
    running = []
    for pid in pids:
        try:
            fd = os.pidfd_open(pid)
        except ProcessLookupError:
            continue
        try:
            if not select.select([fd], [], [], max(0.0, deadline - time.monotonic()))[0]:
                running.append(pid)
        finally:
            os.close(fd)
    return running


def test_the_load_runs_busy_processes_only_inside_the_with_block_even_on_an_exception():
    from pneumatic_eval.bench import load as bench_load, stats as bench_stats
    with pytest.raises(RuntimeError):
        with bench_load.BusyLoad(2) as load:
            pids = load.pids
            assert len(pids) == 2 and all(p.poll() is None for p in load.processes)
            assert all(bench_stats.read_cpu_seconds(pid) is not None for pid in pids)
            raise RuntimeError('a part failed')
    assert all(p.poll() is not None for p in load.processes)
    assert all(bench_stats.read_cpu_seconds(pid) is None for pid in pids)   # reaped
    with bench_load.BusyLoad(0) as none:
        assert none.pids == []
    with pytest.raises(ValueError):
        bench_load.BusyLoad(-1)


def test_the_load_dies_with_the_bench_even_by_kill_9():
    """A starter killed by SIGKILL runs no cleanup: each busy process has armed the
    parent-death signal itself (before start() returns)."""
    import signal
    import subprocess
    import sys
    starter = subprocess.Popen(
        [sys.executable, '-c',
         'import sys, time\n'
         'from pneumatic_eval.bench.load import BusyLoad\n'
         'load = BusyLoad(2).start()\n'
         'print(*load.pids, flush=True)\n'
         'time.sleep(60)\n'],
        stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(p) for p in starter.stdout.readline().split()]   # start() returned
        assert len(pids) == 2
    finally:
        starter.send_signal(signal.SIGKILL)
        starter.wait()
    assert _gone(pids, 10.0) == []


def test_the_bags_stamps_and_window_tracking_come_from_the_projects_own_reader(tmp_path):
    """topic_stamps (the fallback for a bag without a trial's topic) reads the same
    stamps as bag_reader; steady_tracking is trial.evaluate's steady max |e| over the
    window's samples, steady from 1 s after the first command."""
    from pneumatic_eval import synthetic
    from pneumatic_eval.bag_reader import read_bag
    from pneumatic_eval.bench.realtime import recorded_stamps, steady_tracking, topic_stamps
    synthetic.write_synthetic_bag(tmp_path / 'bag', duration_s=2.5)
    trial = read_bag(tmp_path / 'bag').trial
    fallback, reader = topic_stamps(tmp_path / 'bag'), recorded_stamps(trial)
    assert set(fallback) == set(reader)
    for topic in reader:
        assert np.array_equal(np.sort(fallback[topic]), np.sort(reader[topic])), topic
    period = 1_000_000
    window = (500 * period, 2200 * period)            # steady from 1.0 s (first command: 0)
    tracking = steady_tracking(trial, window)
    t = np.arange(1000, 2201) * 1e-3
    expected = np.max(np.abs(synthetic.position(t) - synthetic.desired(t)[0]))
    assert tracking['steady_max_abs_error_m'] == pytest.approx(expected, rel=1e-6)
    assert tracking['samples'] == 1700
    # the window alone bounds it when it opens later than 1 s after the first command
    late = steady_tracking(trial, (1800 * period, 2200 * period))
    t = np.arange(1801, 2201) * 1e-3
    assert late['steady_max_abs_error_m'] == pytest.approx(
        np.max(np.abs(synthetic.position(t) - synthetic.desired(t)[0])), rel=1e-6)
