"""bench: performance figures of this machine's 1 kHz loop, ours beside the naive way.

    ros2 run pneumatic_eval bench [--duration 60] [--controller smc] [--json FILE]
        [--parts realtime,lockstep,offline,analysis,floor] [--bag DIR] [--keep DIR]

Parts (docs/performance.md describes every figure and the JSON field names):

* ``realtime``, twice: "ours" (config/nodes.yaml: deadline loop, EventsExecutor, the
  plant publishing asynchronously; plus SCHED_FIFO and mlockall for plant and controller)
  and the "baseline" (plant ``realtime_loop:=timer``, every node ``executor:=single_threaded``,
  synchronous publication).
  Each runs plant, controller, reference and evaluator (recording) as separate processes
  for ``--duration`` s after the loop has closed, and reports the plant's period and loop
  latency (from the whole-run histograms the plant publishes on /diagnostics, differenced
  over the window), messages published vs received vs recorded per topic, and the CPU use
  of each process (/proc/<pid>/stat).
* ``lockstep``: compare's run_trial of the paper's trial; simulated s per wall s.
* ``offline``: the simulator and the control law in one loop, no ROS.
* ``analysis``: analyze's reader (bag_reader) on a synthetic bag of ``--bag-minutes`` at
  1 kHz, and rosbags deserializing every message it reads on the same bag (the baseline,
  for at most ``--rosbags-seconds`` s from the bag's start unless ``--rosbags-full``).
* ``floor``: :mod:`pneumatic_eval.floor_benchmark`, rclpy's own round trip and handshake
  rate in the loop's shape with no work in it; our latency and lockstep factor are also
  given as multiples of these (``floor.ratio``).

The bench itself only listens to /diagnostics (a few messages per second).
"""
import argparse
import json
import math
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from pneumatic_plant.params import ConfigError, load_parameters

SCHEMA = 'pneumatic_axis.bench/1'
PARTS = ('realtime', 'lockstep', 'offline', 'analysis', 'floor')
CONTROLLERS = {'pid': 'pid_node', 'fl': 'fl_node', 'smc': 'smc_node'}
NODE_ORDER = ('evaluator_node', 'controller', 'reference_node', 'plant_node')
SAMPLE_TOPICS = ('state', 'chamber_1/pressure', 'chamber_2/pressure')
COMMAND_TOPIC = 'valve/command'
PERIOD_NS = 1_000_000             # the plant's 1 kHz (checked against config at start)
SETTLE_S = 1.0                    # s after the loop closed before the window opens
STARTUP_TIMEOUT_S = 60.0          # s for the nodes to come up and close the loop
LOCKSTEP_TRIAL_S = 5.0            # s of simulated time: compare's default trial
OFFLINE_SIM_S = 20.0              # s simulated by the offline loop
FLOOR_S = 10.0                    # s of each floor phase

#: The two realtime configurations: extra ``-p`` arguments per node role, and environment.
#: "ours" is config/nodes.yaml (deadline loop, EventsExecutor; the plant publishes
#: asynchronously in realtime) plus SCHED_FIFO and mlockall for the plant and the
#: controller, which this machine permits (as root); the baseline is rclpy's plain way.
REALTIME_OPTIONS = ['realtime_priority:={}', 'lock_memory:=true']
PLANT_PRIORITY, CONTROLLER_PRIORITY = 80, 70
CONFIGS = {
    'ours': {
        'plant_node': [o.format(PLANT_PRIORITY) for o in REALTIME_OPTIONS],
        'controller': [o.format(CONTROLLER_PRIORITY) for o in REALTIME_OPTIONS],
        'reference_node': [], 'evaluator_node': [], 'env': {},
    },
    'baseline': {
        'plant_node': ['realtime_loop:=timer', 'executor:=single_threaded'],
        'controller': ['executor:=single_threaded'],
        'reference_node': ['executor:=single_threaded'],
        'evaluator_node': ['executor:=single_threaded'],
        'env': {'RMW_FASTRTPS_PUBLICATION_MODE': 'SYNCHRONOUS'},   # rmw_fastrtps' default
    },
}

#: Targets on a 2-core machine: (figure path, comparison, limit, description).
TARGETS = (
    ('realtime.ours.periods_over_2ms', '<=', 0, 'no missed period (a period over 2 ms)'),
    ('realtime.ours.period_deviation_us.p99', '<=', 100.0, 'p99 |period - 1 ms| <= 100 us'),
    ('realtime.ours.latency_us.p99', '<=', 500.0, 'loop latency p99 <= 0.5 ms'),
    ('realtime.ours.late_command_share', '<=', 0.01, '>= 99 % of commands at the next sample'),
    ('realtime.ours.messages_lost', '<=', 0, 'no message lost in the recording'),
    ('realtime.ours.cpu.total', '<=', 1.0, 'all node processes <= one core'),
    ('lockstep.realtime_factor', '>=', 2.0, 'lockstep >= 2x real time'),
    ('offline.realtime_factor', '>=', 20.0, 'offline core simulation >= 20x'),
    ('analysis.speedup', '>=', 10.0, 'analyze >= 10x the rosbags reader'),
)


class BenchError(RuntimeError):
    """A part of the bench could not run; the message says which node and its log."""


# ---------------------------------------------------------------------------------------
# Statistics and accounting (pure functions; test/test_bench.py).

def percentiles(values):
    """{'p50', 'p99', 'max', 'count'} of ``values`` (NaN when empty)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan, 'count': 0}
    p50, p99 = np.percentile(values, [50, 99])
    return {'p50': float(p50), 'p99': float(p99), 'max': float(values.max()),
            'count': int(values.size)}


def parse_histogram(text):
    """{bin_us: count} of a histogram as plant_node publishes it ("us:count us:count")."""
    histogram = {}
    for item in text.split():
        key, _, count = item.partition(':')
        histogram[int(key)] = int(count)
    return histogram


def histogram_difference(later, earlier):
    """The counts added between two snapshots of one cumulative histogram."""
    difference = {k: n - earlier.get(k, 0) for k, n in later.items()}
    if any(n < 0 for n in difference.values()) or set(earlier) - set(later):
        raise ValueError('the later histogram has fewer counts than the earlier one')
    return {k: n for k, n in difference.items() if n}


def histogram_percentiles(histogram, bin_width=lambda us: 1):
    """{'p50', 'p99', 'max', 'count'} in us of a {bin lower edge us: count} histogram.

    A percentile is the lower edge of the bin holding that rank (the nearest-rank
    definition), so it is exact to the bin width (plant_node's: 1 us below 100 us, 10 us
    below 1 ms, 100 us below 10 ms); max is the highest bin's upper edge."""
    if not histogram:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan, 'count': 0}
    keys = np.array(sorted(histogram), dtype=np.int64)
    counts = np.array([histogram[k] for k in keys], dtype=np.int64)
    cumulative = np.cumsum(counts)
    total = int(cumulative[-1])

    def rank(q):
        return float(keys[np.searchsorted(cumulative, max(1, math.ceil(q * total)))])

    top = int(keys[-1])
    return {'p50': rank(0.50), 'p99': rank(0.99), 'max': float(top + bin_width(top)),
            'count': total}


def count_over(histogram, threshold_us):
    """Values in bins at or above ``threshold_us``."""
    return sum(n for k, n in histogram.items() if k >= threshold_us)


def cpu_seconds(stat_text, clock_ticks):
    """utime + stime (s) from the text of /proc/<pid>/stat (all the process' threads)."""
    fields = stat_text[stat_text.rindex(')') + 2:].split()
    # fields[0] is field 3 (state) of proc(5); utime and stime are fields 14 and 15.
    return (int(fields[11]) + int(fields[12])) / clock_ticks


def read_cpu_seconds(pid):
    """CPU seconds used so far by process ``pid`` (None when it has gone)."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    return cpu_seconds(text, os.sysconf('SC_CLK_TCK'))


def cpu_shares(start, end, wall_seconds):
    """{name: cores used} from two {name: cpu seconds} snapshots, plus 'total'."""
    shares = {name: (end[name] - start[name]) / wall_seconds
              for name in start if start[name] is not None and end.get(name) is not None}
    shares['total'] = sum(shares.values())
    return shares


def published_in_window(first, last, published_key, stamp_key):
    """(count, (stamp_lo, stamp_hi]) published between two diagnostics snapshots."""
    return (int(last[published_key]) - int(first[published_key]),
            (int(first[stamp_key]), int(last[stamp_key])))


def count_in_window(stamps_ns, window):
    """Stamps in the half-open window (lo, hi], each counted once."""
    lo, hi = window
    stamps = np.unique(np.asarray(stamps_ns, dtype=np.int64))
    return int(np.count_nonzero((stamps > lo) & (stamps <= hi)))


def nearest_stamp(stamps_ns, seconds):
    """The stamp (ns) of ``stamps_ns`` nearest to ``seconds`` (a float stamp, s)."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    target = round(seconds * 1e9)
    return int(stamps[np.argmin(np.abs(stamps - target))])


def ratio(ours, baseline):
    """ours / baseline, NaN when undefined (0/0 is 1: equal)."""
    if ours is None or baseline is None:
        return math.nan
    if baseline == 0:
        return 1.0 if ours == 0 else math.inf
    return ours / baseline


def get_path(figures, path):
    """figures['a']['b'] for path 'a.b' (None when absent)."""
    value = figures
    for key in path.split('.'):
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def check_targets(figures):
    """[{name, value, target, met}] for every target whose figure was measured."""
    results = []
    for path, op, limit, name in TARGETS:
        value = get_path(figures, path)
        if value is None:
            continue
        met = (value <= limit) if op == '<=' else (value >= limit)
        if isinstance(value, float) and math.isnan(value):
            met = False
        results.append({'name': name, 'figure': path, 'value': value,
                        'target': f'{op} {limit}', 'met': bool(met)})
    return results


def finite(value):
    """``value`` with NaN/inf floats as None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def load_average():
    return [round(x, 2) for x in os.getloadavg()]


# ---------------------------------------------------------------------------------------
# Listening to /diagnostics.

class DiagnosticsWatcher:
    """An rclpy node in this process that keeps every status on /diagnostics with its
    receive time (monotonic s), spun in a background thread; waits are on a Condition."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from pneumatic_plant import interfaces
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bench_watcher', context=self.context)
        self.condition = threading.Condition()
        self.history = []                 # (received s, node prefix, {key: value})
        self.node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS_TOPIC,
                                      self._on_diagnostics, 100)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - the context shuts down under us at close
                if self.context.ok():
                    raise

    def _on_diagnostics(self, msg):
        now = time.monotonic()
        with self.condition:
            for status in msg.status:
                node = status.name.split(':')[0]
                self.history.append((now, node, {kv.key: kv.value for kv in status.values}))
            self.condition.notify_all()

    def clear(self):
        with self.condition:
            self.history.clear()

    def latest(self, node, before=math.inf):
        """(time, values) of ``node``'s latest status received before ``before``."""
        with self.condition:
            for t, name, values in reversed(self.history):
                if name == node and t <= before:
                    return t, values
        return None

    def wait_for(self, predicate, timeout, check=None):
        """Wait until ``predicate(history)`` returns a value (not None); returns it.
        ``check()`` runs between waits (for example to notice a node that died)."""
        deadline = time.monotonic() + timeout
        with self.condition:
            while True:
                result = predicate(self.history)
                if result is not None:
                    return result
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self.condition.wait(min(remaining, 0.5))
                if check is not None:
                    self.condition.release()
                    try:
                        check()
                    finally:
                        self.condition.acquire()

    def close(self):
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def _first_after(history, node, after, condition=lambda values: True):
    for t, name, values in history:
        if name == node and t >= after and condition(values):
            return t, values
    return None


# ---------------------------------------------------------------------------------------
# Realtime.

def _check_alive(processes):
    for role, process in processes.items():
        if process.poll() is not None:
            raise BenchError(f'{role} exited with code {process.poll()} during the run; '
                             f'see {process.log_path}')


def _start(group, role, package, name, args, profile_dir, extra_env):
    """Start a node with ``extra_env`` added; with ``profile_dir``, its spin runs under
    cProfile timed by thread CPU time (node_support's PNEUMATIC_PROFILE), written to
    DIR/<run>_<role>.prof at exit."""
    from pneumatic_plant.node_support import PROFILE_VARIABLE

    from .processes import NodeProcess, executable
    env = dict(group.env)
    env.update(extra_env)
    if profile_dir is not None:
        profile_dir.mkdir(parents=True, exist_ok=True)
        env[PROFILE_VARIABLE] = str(profile_dir / f'{group.log_dir.parent.name}_{role}.prof')
    process = NodeProcess([executable(package, name), *args], env,
                          group.log_dir / f'{role}.log')
    group.processes.append(process)
    return process


def run_realtime(config_name, controller, duration, work_dir, watcher, env, profile=()):
    """One realtime run; returns its figures (see docs/performance.md). Roles named in
    ``profile`` run under cProfile (profiles in <work_dir>/profiles)."""
    from .processes import ProcessGroup
    extra = CONFIGS[config_name]
    profile_dir = Path(work_dir) / 'profiles'

    run_dir = Path(work_dir) / f'realtime_{config_name}'
    bag = run_dir / 'bag'
    controller_node = CONTROLLERS[controller]

    def params(role):
        return [a for p in extra[role] for a in ('-p', p)]

    watcher.clear()
    with ProcessGroup(env, run_dir / 'logs') as group:
        nodes = (
            ('evaluator_node', 'pneumatic_eval', 'evaluator_node',
             ['-p', f'output:={bag}', '-p', 'duration:=0.0']),
            ('controller', 'pneumatic_controllers', controller_node, []),
            ('reference_node', 'pneumatic_controllers', 'reference_node', []),
            ('plant_node', 'pneumatic_plant', 'plant_node',
             ['-p', 'clock_mode:=realtime', '-p', 'duration:=0.0']),
        )
        processes = {
            role: _start(group, role, package, name, ['--ros-args', *args, *params(role)],
                         profile_dir if role in profile else None, extra['env'])
            for role, package, name, args in nodes}
        pids = {role: p.pid for role, p in processes.items()}
        check = lambda: _check_alive(processes)  # noqa: E731

        def loop_closed(history):
            plant = [v for _, n, v in history if n == 'plant_node'
                     and int(v.get('commands_received', 0)) > 0]
            answered = [v for _, n, v in history if n == controller_node
                        and int(v.get('samples_answered', 0)) > 0]
            recording = [v for _, n, v in history if n == 'evaluator_node']
            return time.monotonic() if plant and answered and recording else None

        closed = watcher.wait_for(loop_closed, STARTUP_TIMEOUT_S, check)
        if closed is None:
            raise BenchError(f'{config_name}: the loop did not close within '
                             f'{STARTUP_TIMEOUT_S:g} s; logs in {run_dir / "logs"}')
        start = watcher.wait_for(
            lambda h: _first_after(h, 'plant_node', closed + SETTLE_S), 10.0, check)
        cpu_start = {role: read_cpu_seconds(pid) for role, pid in pids.items()}
        cpu_start['bench'] = read_cpu_seconds(os.getpid())
        wall_start = time.monotonic()
        load_start = load_average()
        controller_start = watcher.latest(controller_node)
        end = watcher.wait_for(
            lambda h: _first_after(h, 'plant_node', start[0] + duration), duration + 10.0,
            check)
        if end is None:
            raise BenchError(f'{config_name}: plant_node stopped publishing /diagnostics; '
                             f'see {processes["plant_node"].log_path}')
        cpu_end = {role: read_cpu_seconds(pid) for role, pid in pids.items()}
        cpu_end['bench'] = read_cpu_seconds(os.getpid())
        wall = time.monotonic() - wall_start
        controller_end = watcher.latest(controller_node)
        load_end = load_average()
        # The window's last samples reach the recorder well within a controller diagnostics
        # period; then everything stops (SIGINT: the evaluator writes report.json).
        # The plant stops first: it waits until every reliable subscriber (the recorder)
        # has acknowledged its last samples, so the window's samples are all delivered.
        processes['plant_node'].stop(timeout=10.0)
        group.stop_all()
        codes = {role: p.poll() for role, p in processes.items()}
    report_path = bag / 'report.json'
    if not report_path.is_file():
        raise BenchError(f'{config_name}: the evaluator wrote no report.json (exit code '
                         f'{codes["evaluator_node"]}); see {processes["evaluator_node"].log_path}')
    report = json.loads(report_path.read_text())
    cpu = cpu_shares(cpu_start, cpu_end, wall)
    cpu['total'] = sum(v for k, v in cpu.items() if k not in ('total', 'bench'))
    figures = realtime_figures(start[1], end[1], controller_start[1], controller_end[1],
                               read_stamps(bag))
    figures.update(
        config={'controller': controller_node,
                'parameters': {role: extra[role] for role in NODE_ORDER},
                'environment': extra['env']},
        window_s=round(end[0] - start[0], 3), cpu=cpu, load_average_start=load_start,
        load_average_end=load_end, recorded_messages=report.get('recorded_messages', {}),
        exit_codes=codes)
    return figures


def read_stamps(bag):
    """{topic: stamps (ns)} of the sample and command topics in the bag."""
    from .bag_reader import read_bag
    trial = read_bag(bag).trial
    return {'state': trial.state.stamp_ns, 'chamber_1/pressure': trial.pressure_1.stamp_ns,
            'chamber_2/pressure': trial.pressure_2.stamp_ns,
            COMMAND_TOPIC: trial.command.stamp_ns}


def realtime_figures(plant_start, plant_end, controller_start, controller_end, stamps):
    """The realtime figures from two snapshots of the plant's and the controller's
    /diagnostics values and the stamps recorded in the bag."""
    from pneumatic_plant.plant_node import bin_width
    deviation = histogram_difference(parse_histogram(plant_end['period_deviation_histogram_us']),
                                     parse_histogram(plant_start['period_deviation_histogram_us']))
    latency = histogram_difference(parse_histogram(plant_end['latency_histogram_us']),
                                   parse_histogram(plant_start['latency_histogram_us']))

    def delta(values_start, values_end, key):
        return int(values_end[key]) - int(values_start[key])

    samples = delta(plant_start, plant_end, 'samples_published')
    late = delta(plant_start, plant_end, 'late_commands')
    messages = {}
    published, window = published_in_window(plant_start, plant_end, 'samples_published',
                                            'sample_stamp_ns')
    for topic in SAMPLE_TOPICS:
        recorded = count_in_window(stamps[topic], window)
        messages[topic] = {'published': published, 'recorded': recorded,
                           'lost': published - recorded}
    # The controller's window, on the stamps it answered: its last_sample_time_s is a
    # float of the stamp, mapped to the nearest recorded state stamp.
    command_window = (nearest_stamp(stamps['state'], float(controller_start['last_sample_time_s'])),
                      nearest_stamp(stamps['state'], float(controller_end['last_sample_time_s'])))
    answered = delta(controller_start, controller_end, 'samples_answered')
    recorded = count_in_window(stamps[COMMAND_TOPIC], command_window)
    messages[COMMAND_TOPIC] = {'published': answered, 'recorded': recorded,
                               'lost': answered - recorded}
    received = delta(plant_start, plant_end, 'commands_received')
    return {
        'periods': sum(deviation.values()),
        'samples_published': samples,
        'period_deviation_us': histogram_percentiles(deviation, bin_width),
        'periods_over_2ms': delta(plant_start, plant_end, 'long_periods'),
        'missed_periods': delta(plant_start, plant_end, 'missed_periods'),
        'latency_us': histogram_percentiles(latency, bin_width),
        'late_commands': late,
        'late_command_share': late / samples if samples else math.nan,
        'commands_received_by_plant': received,
        'controller_sync_timeouts': delta(controller_start, controller_end, 'sync_timeouts'),
        'controller_superseded': delta(controller_start, controller_end, 'superseded'),
        'messages': messages,
        'messages_lost': sum(m['lost'] for m in messages.values()),
    }


REALTIME_RATIO_FIELDS = ('period_deviation_us.p50', 'period_deviation_us.p99',
                         'period_deviation_us.max', 'periods_over_2ms', 'missed_periods',
                         'latency_us.p50',
                         'latency_us.p99', 'latency_us.max', 'late_command_share',
                         'messages_lost', 'cpu.total', 'cpu.plant_node', 'cpu.controller',
                         'cpu.evaluator_node', 'cpu.reference_node')


def realtime_ratios(ours, baseline):
    """{field: ours / baseline} for the realtime figures (lower is better for all)."""
    return {field: ratio(get_path(ours, field), get_path(baseline, field))
            for field in REALTIME_RATIO_FIELDS}


# ---------------------------------------------------------------------------------------
# Lockstep, offline, analysis.

def run_lockstep(controller, work_dir, watcher, env, duration=LOCKSTEP_TRIAL_S):
    """compare's run_trial in lockstep; simulated s per wall s, whole run and steady part
    (between the plant's first and last /diagnostics, start-up excluded)."""
    from .compare import RunError, run_trial
    import resource
    watcher.clear()
    started = time.monotonic()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        report = run_trial(controller, Path(work_dir) / 'lockstep', duration, 'lockstep', env,
                           60.0 + 20.0 * duration)
    except RunError as exc:
        raise BenchError(f'lockstep: {exc}') from None
    wall = time.monotonic() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
    points = [(t, float(v['sample_time_s'])) for t, n, v in watcher.history
              if n == 'plant_node' and float(v['sample_time_s']) > 0.0]
    steady = math.nan
    if len(points) >= 2 and points[-1][0] > points[0][0]:
        steady = (points[-1][1] - points[0][1]) / (points[-1][0] - points[0][0])
    return {'controller': CONTROLLERS[controller], 'simulated_s': duration,
            'wall_s': round(wall, 3), 'realtime_factor': steady,
            'realtime_factor_with_startup': duration / wall,
            'cpu_seconds': round(cpu, 3), 'cpu_seconds_per_simulated_second': cpu / duration,
            'samples': report['metrics']['samples'], 'I_eu': report['metrics']['I_eu']}


def build_law(controller):
    """The control law core of ``controller`` from config/ (as its node builds it)."""
    from pneumatic_controllers import feedback_linearization, pid, sliding_mode
    module = {'pid': pid, 'fl': feedback_linearization, 'smc': sliding_mode}[controller]
    return module.from_parameters(load_parameters(CONTROLLERS[controller]))


def run_offline(controller, simulated_s=OFFLINE_SIM_S):
    """The simulator and the control law in one loop, no ROS; simulated s per wall s."""
    from pneumatic_controllers import closed_loop, profiles
    from pneumatic_plant.model import AxisParameters
    params = AxisParameters.from_parameters(load_parameters('plant_node'))
    profile = profiles.from_parameters(load_parameters('reference_node'))
    law = build_law(controller)
    started, cpu_started = time.perf_counter(), time.process_time()
    result = closed_loop.run(law, profile, params, simulated_s)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    # The simulator alone on the same trajectory: the loop's voltages replayed open loop
    # give the same states, so the same sub-steps, without the law and the loop around it.
    from pneumatic_plant.simulator import Simulator
    simulator = Simulator(params, 1e-3)
    voltages = result.voltage.tolist()
    replay_started = time.perf_counter()
    for voltage in voltages:
        simulator.step(voltage)
    replay_seconds = time.perf_counter() - replay_started
    return {'controller': CONTROLLERS[controller], 'simulated_s': simulated_s,
            'wall_s': round(seconds, 3), 'realtime_factor': simulated_s / seconds,
            'cpu_realtime_factor': simulated_s / cpu,
            'simulator_only_realtime_factor': simulated_s / replay_seconds,
            'steady_max_abs_error_m': result.steady_state()[0]}


def run_analysis(work_dir, minutes, bag=None, rosbags_seconds=15.0):
    """analyze's reader on a bag of ``minutes`` at 1 kHz, and the rosbags baseline."""
    from . import synthetic
    from .bag_reader import read_bag
    from .reader_benchmark import rosbags_rate
    figures = {}
    if bag is None:
        bag = Path(work_dir) / 'synthetic'
        started = time.perf_counter()
        recorder = synthetic.write_synthetic_bag(bag, duration_s=minutes * 60.0)
        figures['bag_written_s'] = round(time.perf_counter() - started, 2)
        figures['bag_minutes'] = minutes
    bag = Path(bag)
    recording = read_bag(bag)
    figures.update(bag=str(bag), bag_bytes=sum(f.stat().st_size for f in recording.files),
                   messages=recording.messages_read, seconds=round(recording.read_seconds, 3),
                   messages_per_second=recording.messages_per_second)
    count, failed, seconds, complete = rosbags_rate(bag, set(recording.topics.values()),
                                                    rosbags_seconds)
    figures.update(rosbags_messages=count, rosbags_failed=failed,
                   rosbags_seconds=round(seconds, 3), rosbags_complete=complete,
                   rosbags_messages_per_second=(count + failed) / seconds)
    figures['speedup'] = figures['messages_per_second'] / figures['rosbags_messages_per_second']
    return figures


# ---------------------------------------------------------------------------------------
# Output.

def _fmt(value, digits=1):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if isinstance(value, int):
        return str(value)
    return f'{value:.{digits}f}'


#: (label, figure path, decimals) of the realtime table.
REALTIME_ROWS = (
    ('window [s]', 'window_s', 1),
    ('period |T-1ms| p50 [us]', 'period_deviation_us.p50', 0),
    ('period |T-1ms| p99 [us]', 'period_deviation_us.p99', 0),
    ('period |T-1ms| max [us]', 'period_deviation_us.max', 0),
    ('periods over 2 ms', 'periods_over_2ms', 0),
    ('missed (skipped) periods', 'missed_periods', 0),
    ('loop latency p50 [us]', 'latency_us.p50', 0),
    ('loop latency p99 [us]', 'latency_us.p99', 0),
    ('loop latency max [us]', 'latency_us.max', 0),
    ('late commands [%]', 'late_command_share', 2),
    ('messages lost', 'messages_lost', 0),
    ('CPU plant [cores]', 'cpu.plant_node', 3),
    ('CPU controller [cores]', 'cpu.controller', 3),
    ('CPU reference [cores]', 'cpu.reference_node', 3),
    ('CPU evaluator [cores]', 'cpu.evaluator_node', 3),
    ('CPU all nodes [cores]', 'cpu.total', 3),
)


def format_table(figures):
    """The bench's figures as text."""
    lines = [f'bench on {figures["machine"]["cpus"]} cores, load average '
             f'{figures["machine"]["load_average_start"]} -> {figures["machine"]["load_average_end"]}']
    realtime = figures.get('realtime')
    if realtime:
        configs = [c for c in CONFIGS if c in realtime]
        ratios = realtime.get('ratio', {})
        lines.append(f'realtime, {figures["settings"]["duration_s"]:g} s window{"":<25}'
                     + ''.join(f'{c:>10}' for c in configs) + (f'{"ratio":>8}' if ratios else ''))
        for label, path, digits in REALTIME_ROWS:
            row = f'  {label:<44}'
            for config in configs:
                value = get_path(realtime[config], path)
                if path == 'late_command_share' and value is not None:
                    value = 100.0 * value
                row += f'{_fmt(value, digits):>10}'
            if ratios:
                row += f'{_fmt(ratios.get(path), 2):>8}'
            lines.append(row)
        for topic in realtime[configs[0]]['messages']:
            lines.append(f'  {topic + " published/recorded":<44}' + ''.join(
                f'{m["published"]:>6}/{m["recorded"]:<6}'
                for m in (realtime[c]['messages'][topic] for c in configs)))
    if 'lockstep' in figures:
        f = figures['lockstep']
        lines.append(f'lockstep ({f["simulated_s"]:g} s trial): {_fmt(f["realtime_factor"], 2)}x '
                     f'real time ({_fmt(f["realtime_factor_with_startup"], 2)}x with start-up, '
                     f'{f["wall_s"]:.1f} s wall; all nodes {f["cpu_seconds_per_simulated_second"]:.2f} '
                     'CPU s per simulated s, start-up included)')
    if 'offline' in figures:
        f = figures['offline']
        lines.append(f'offline core ({f["simulated_s"]:g} s, simulator + law): '
                     f'{f["realtime_factor"]:.1f}x real time ({f["cpu_realtime_factor"]:.1f}x '
                     f'per CPU second); the simulator alone on the same trajectory '
                     f'{f["simulator_only_realtime_factor"]:.1f}x')
    if 'analysis' in figures:
        f = figures['analysis']
        lines.append(f'analysis: bag_reader {f["messages_per_second"]:,.0f} msg/s '
                     f'({f["messages"]} messages in {f["seconds"]:.2f} s); rosbags '
                     f'{f["rosbags_messages_per_second"]:,.0f} msg/s '
                     f'({f["rosbags_messages"]} in {f["rosbags_seconds"]:.1f} s'
                     f'{"" if f["rosbags_complete"] else ", from the start"}); '
                     f'{f["speedup"]:.0f}x')
    if 'floor' in figures:
        f, r = figures['floor'], figures['floor']['ratio']
        rt = f['round_trip_us']
        lines.append(f'floor (rclpy alone: 3 messages out, 1 back, no work): round trip p50 '
                     f'{rt["p50"]:.0f} / p99 {rt["p99"]:.0f} / max {rt["max"]:.0f} us; '
                     f'handshake {f["handshakes_per_s"]:.0f}/s = lockstep ceiling '
                     f'{f["lockstep_ceiling"]:.2f}x; ours: latency p50 '
                     f'{_fmt(r["latency_us.p50"], 2)}x, p99 {_fmt(r["latency_us.p99"], 2)}x, '
                     f'lockstep {_fmt(r["lockstep.realtime_factor"], 2)}x of the floor\'s')
    lines.append('targets:')
    for t in figures['targets']:
        value = t['value']
        lines.append(f'  [{"ok" if t["met"] else "MISS"}] {t["name"]}: '
                     f'{_fmt(value, 3) if isinstance(value, float) else value}')
    return '\n'.join(lines)


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='bench', description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='s of each realtime window (default 60)')
    parser.add_argument('--controller', choices=sorted(CONTROLLERS), default='smc')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    parser.add_argument('--parts', default=','.join(PARTS),
                        help='comma-separated, from: ' + ', '.join(PARTS))
    parser.add_argument('--configs', default='ours,baseline',
                        help='realtime configurations to run: ours, baseline')
    parser.add_argument('--bag-minutes', type=float, default=10.0,
                        help='minutes of the synthetic 1 kHz bag (analysis)')
    parser.add_argument('--bag', type=Path, help='analysis: read this bag instead')
    parser.add_argument('--rosbags-seconds', type=float, default=15.0,
                        help='analysis: s of rosbags reading (its rate is what counts)')
    parser.add_argument('--rosbags-full', action='store_true',
                        help='analysis: rosbags reads the whole bag')
    parser.add_argument('--keep', type=Path, help='keep bags and logs in this directory')
    parser.add_argument('--set', action='append', default=[], metavar='ROLE:NAME:=VALUE',
                        help='realtime "ours": an extra parameter for a node role (repeatable), '
                             'e.g. plant_node:deadline_spin_margin:=5e-5')
    parser.add_argument('--profile', default='',
                        help='realtime: run these roles under cProfile (comma-separated, from '
                             + ', '.join(NODE_ORDER) + '); profiles in KEEP/profiles')
    args = parser.parse_args(argv)
    for item in args.set:
        role, _, assignment = item.partition(':')
        if role not in NODE_ORDER or ':=' not in assignment:
            parser.error(f'--set {item!r}: expected ROLE:NAME:=VALUE, ROLE one of '
                         + ', '.join(NODE_ORDER))
        CONFIGS['ours'][role] = CONFIGS['ours'][role] + [assignment]
    args.profile = [p.strip() for p in args.profile.split(',') if p.strip()]
    if set(args.profile) - set(NODE_ORDER):
        parser.error(f'--profile: choose from {", ".join(NODE_ORDER)}')
    if args.profile and not args.keep:
        parser.error('--profile needs --keep DIR (where the profiles are written)')
    args.parts = [p.strip() for p in args.parts.split(',') if p.strip()]
    args.configs = [c.strip() for c in args.configs.split(',') if c.strip()]
    if set(args.parts) - set(PARTS) or not args.parts:
        parser.error(f'--parts: choose from {", ".join(PARTS)}')
    if set(args.configs) - set(CONFIGS) or not args.configs:
        parser.error(f'--configs: choose from {", ".join(CONFIGS)}')
    if not args.duration > 0:
        parser.error('--duration must be > 0')
    return args


def floor_ratios(figures):
    """Our realtime latency and lockstep factor as multiples of the floor's."""
    floor = figures['floor']
    ours = get_path(figures, 'realtime.ours') or {}
    lockstep = figures.get('lockstep', {}).get('realtime_factor')
    return {'latency_us.p50': ratio(get_path(ours, 'latency_us.p50'),
                                    floor['round_trip_us']['p50']),
            'latency_us.p99': ratio(get_path(ours, 'latency_us.p99'),
                                    floor['round_trip_us']['p99']),
            'lockstep.realtime_factor': ratio(lockstep, floor['lockstep_ceiling'])}


def run_bench(args, work_dir):
    from .processes import ros_environment
    figures = {'schema': SCHEMA,
               'machine': {'cpus': os.cpu_count(), 'load_average_start': load_average(),
                           'python': platform.python_version(), 'kernel': platform.release()},
               'settings': {'duration_s': args.duration, 'controller': args.controller,
                            'parts': args.parts, 'configs': args.configs}}
    env = ros_environment()
    needs_ros = 'realtime' in args.parts or 'lockstep' in args.parts
    watcher = DiagnosticsWatcher() if needs_ros else None
    try:
        if 'realtime' in args.parts:
            realtime = {}
            for config in args.configs:
                print(f'bench: realtime, {config} ({args.duration:g} s) ...', flush=True)
                realtime[config] = run_realtime(config, args.controller, args.duration,
                                                work_dir, watcher, env, args.profile)
            if 'ours' in realtime and 'baseline' in realtime:
                realtime['ratio'] = realtime_ratios(realtime['ours'], realtime['baseline'])
            figures['realtime'] = realtime
        if 'lockstep' in args.parts:
            print('bench: lockstep trial ...', flush=True)
            figures['lockstep'] = run_lockstep(args.controller, work_dir, watcher, env)
    finally:
        if watcher is not None:
            watcher.close()
    if 'offline' in args.parts:
        print('bench: offline core ...', flush=True)
        figures['offline'] = run_offline(args.controller)
    if 'analysis' in args.parts:
        print('bench: analysis reader ...', flush=True)
        figures['analysis'] = run_analysis(work_dir, args.bag_minutes, args.bag,
                                           None if args.rosbags_full else args.rosbags_seconds)
    if 'floor' in args.parts:
        from . import floor_benchmark
        print('bench: floor (rclpy alone, the loop\'s shape) ...', flush=True)
        try:
            figures['floor'] = floor_benchmark.run(env, FLOOR_S)
        except (RuntimeError, subprocess.SubprocessError) as exc:
            raise BenchError(f'floor: {exc}') from None
        figures['floor']['ratio'] = floor_ratios(figures)
    figures['machine']['load_average_end'] = load_average()
    figures['targets'] = check_targets(figures)
    return figures


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    # SIGTERM ends the bench like Ctrl-C: every node is stopped on the way out.
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        if load_parameters('plant_node')['rate_hz'] != 1e9 / PERIOD_NS:
            print('bench: plant_node rate_hz is not 1000 Hz in config/; the figures assume '
                  '1 kHz', file=sys.stderr)
            return 2
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            figures = run_bench(args, args.keep)
        else:
            with tempfile.TemporaryDirectory(prefix='bench_') as tmp:
                figures = run_bench(args, tmp)
    except (BenchError, ConfigError) as exc:
        print(f'bench: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('bench: interrupted; all nodes stopped', file=sys.stderr)
        return 130
    print(format_table(figures))
    if args.json:
        args.json.write_text(json.dumps(finite(figures), indent=2) + '\n')
        print(f'bench: figures in {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
