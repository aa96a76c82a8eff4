"""bench's realtime part: the four nodes at 1 kHz for a window, and what they report.

Each run starts plant, controller, reference and evaluator (recording to a bag) as
separate processes, opens a window ``SETTLE_S`` after the loop has closed, at a plant
/diagnostics message, closes it at the first one ``duration`` s later, and takes every
figure as the difference of those snapshots (:func:`stats.realtime_figures`), the
CPU of each process from /proc, and the tracking over the window from the bag (the same
:func:`pneumatic_eval.trial.evaluate` that ``analyze`` and the evaluator use).
"""
import json
import os
import time
from pathlib import Path

import numpy as np

from pneumatic_common import contract
from pneumatic_common.params import load_parameters
from pneumatic_controllers import laws

from .diagnostics import first_after
from .stats import (COMMAND_TOPIC, cpu_shares, load_average, published_in_window,
                          read_cpu_seconds, realtime_figures, window_trial)

NODE_ORDER = ('evaluator_node', 'controller', 'reference_node', 'plant_node')
SETTLE_S = 1.0                    # s after the loop closed before the window opens
STARTUP_TIMEOUT_S = 60.0          # s for the nodes to come up and close the loop

#: The two realtime configurations: extra ``-p`` arguments per node role, and environment.
#: "ours" is config/nodes.yaml (deadline loop, EventsExecutor; the plant publishes
#: asynchronously in realtime) plus SCHED_FIFO at realtime.LOOP_PRIORITIES and mlockall
#: for every node, which this machine permits (as root); the baseline is rclpy's plain way.
def _realtime(role):
    """The ``-p`` values (no ``-p``) that run ``role`` as realtime.realtime_arguments does."""
    from pneumatic_common.realtime import realtime_arguments
    return [a for a in realtime_arguments(role) if a != '-p']


CONFIGS = {
    'ours': {
        'plant_node': _realtime('plant'), 'controller': _realtime('controller'),
        'reference_node': _realtime('reference'), 'evaluator_node': _realtime('recorder'),
        'env': {},
    },
    'baseline': {
        'plant_node': ['realtime_loop:=timer', 'executor:=single_threaded'],
        'controller': ['executor:=single_threaded'],
        'reference_node': ['executor:=single_threaded'],
        'evaluator_node': ['executor:=single_threaded'],
        'env': {'RMW_FASTRTPS_PUBLICATION_MODE': 'SYNCHRONOUS'},   # rmw_fastrtps' default
    },
}


class BenchError(RuntimeError):
    """A part of the bench could not run; the message says which node and its log."""


def tracking_settings():
    """(Valve, steady_state_after [s]) from config/, as the evaluator takes them."""
    from pneumatic_plant.model import AxisParameters

    from ..metrics import STEADY_STATE_AFTER
    values = load_parameters('evaluator_node')
    axis = AxisParameters.from_parameters(values)
    return axis.valve, float(values.get('steady_state_after', STEADY_STATE_AFTER))


def steady_tracking(trial, window=None):
    """{steady_max_abs_error_m, rms_voltage_v, samples} of a recorded trial by
    :func:`pneumatic_eval.trial.evaluate` (the steady part: from ``steady_state_after``
    after the first command recorded, as the evaluator's trial starts in realtime).

    :param window: (lo, hi] stamps (ns): only the state samples in it count, and the
        steady part begins no earlier than the window.
    """
    from .. import trial as trial_module
    valve, steady_after = tracking_settings()
    start_ns = int(np.min(trial.command.stamp_ns)) + round(steady_after * 1e9) \
        if trial.command.stamp_ns.size else None
    if window is not None:
        trial = window_trial(trial, window)
    if not trial.state.stamp_ns.size or start_ns is None:
        return {'steady_max_abs_error_m': None, 'rms_voltage_v': None, 'samples': 0}
    first = int(np.min(trial.state.stamp_ns))
    evaluation = trial_module.evaluate(trial, valve, max(0.0, (start_ns - first) * 1e-9))
    m = evaluation.metrics
    return {'steady_max_abs_error_m': m.steady_max_abs_error_m,
            'rms_voltage_v': m.rms_voltage_v, 'samples': m.samples}


def check_alive(processes):
    """Raise BenchError naming the first of ``processes`` ({role: NodeProcess}) that exited."""
    for role, process in processes.items():
        if process.poll() is not None:
            raise BenchError(f'{role} exited with code {process.poll()} during the run; '
                             f'see {process.log_path}')


def start_node(group, role, package, name, args, profile_dir, extra_env):
    """Start a node with ``extra_env`` added; with ``profile_dir``, its spin runs under
    cProfile timed by thread CPU time (node_runtime's PNEUMATIC_PROFILE), written to
    DIR/<run>_<role>.prof at exit."""
    from pneumatic_common.node_runtime import PROFILE_VARIABLE

    from ..processes import NodeProcess, executable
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
    from ..processes import ProcessGroup
    extra = CONFIGS[config_name]
    profile_dir = Path(work_dir) / 'profiles'

    run_dir = Path(work_dir) / f'realtime_{config_name}'
    bag = run_dir / 'bag'
    controller_node = laws.node_name(controller)       # as compare runs it

    def params(role):
        return [a for p in extra[role] for a in ('-p', p)]

    watcher.clear()
    with ProcessGroup(env, run_dir / 'logs') as group:
        nodes = (
            ('evaluator_node', 'pneumatic_eval', 'evaluator_node',
             ['-p', f'output:={bag}', '-p', 'duration:=0.0']),
            ('controller', 'pneumatic_controllers', 'controller_node',
             laws.node_arguments(controller)),
            ('reference_node', 'pneumatic_controllers', 'reference_node', []),
            ('plant_node', 'pneumatic_plant', 'plant_node',
             ['-p', 'clock_mode:=realtime', '-p', 'duration:=0.0']),
        )
        processes = {
            role: start_node(group, role, package, name, ['--ros-args', *args, *params(role)],
                         profile_dir if role in profile else None, extra['env'])
            for role, package, name, args in nodes}
        pids = {role: p.pid for role, p in processes.items()}
        check = lambda: check_alive(processes)  # noqa: E731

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
            lambda h: first_after(h, 'plant_node', closed + SETTLE_S), 10.0, check)
        controller_start = watcher.latest(controller_node)
        if start is None or controller_start is None:
            raise BenchError(f'{config_name}: no /diagnostics from plant_node or '
                             f'{controller_node} after the loop closed; logs in {run_dir / "logs"}')
        cpu_start = {role: read_cpu_seconds(pid) for role, pid in pids.items()}
        cpu_start['bench'] = read_cpu_seconds(os.getpid())
        wall_start = time.monotonic()
        load_start = load_average()
        end = watcher.wait_for(
            lambda h: first_after(h, 'plant_node', start[0] + duration), duration + 10.0,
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
    from ..bag_reader import BagError, read_bag
    _, window = published_in_window(start[1], end[1], 'samples_published', 'sample_stamp_ns')
    try:
        recorded = read_bag(bag).trial
        stamps, tracking, bag_problem = (recorded_stamps(recorded),
                                         steady_tracking(recorded, window), None)
    except BagError as exc:
        # A bag without a topic the trial needs (all its commands lost, say) is a loss
        # to count, not a reason to stop: the stamps of what it holds, no tracking.
        stamps, bag_problem = topic_stamps(bag), str(exc)
        tracking = {'steady_max_abs_error_m': None, 'rms_voltage_v': None}
    figures = realtime_figures(start[1], end[1], controller_start[1], controller_end[1],
                               stamps)
    figures.update(
        config={'controller': controller_node,
                'parameters': {role: extra[role] for role in NODE_ORDER},
                'environment': extra['env']},
        window_s=round(end[0] - start[0], 3), cpu=cpu, load_average_start=load_start,
        load_average_end=load_end, recorded_messages=report.get('recorded_messages', {}),
        recorder_lost_messages=report.get('lost_messages'),
        evaluator_warnings=report.get('warnings', []),
        steady_max_abs_error_m=tracking['steady_max_abs_error_m'],
        rms_voltage_v=tracking['rms_voltage_v'], bag_problem=bag_problem, exit_codes=codes)
    return figures


def topic_stamps(bag):
    """{topic: header stamps (ns)} of the sample and command topics in ``bag`` (a topic
    absent from the bag: none), read with the mcap package, whatever else the bag lacks."""
    from mcap.reader import make_reader

    from pneumatic_common import cdr

    from ..bag_reader import bag_files
    from .stats import SAMPLE_TOPICS
    topics = SAMPLE_TOPICS + (COMMAND_TOPIC,)
    stamps = {topic: [] for topic in topics}
    try:
        for path in bag_files(bag):
            with open(path, 'rb') as stream:
                for _, channel, message in make_reader(stream).iter_messages(
                        topics=['/' + t for t in topics]):
                    stamps[channel.topic.lstrip('/')].append(cdr.header_stamp_ns(message.data))
    except Exception as exc:  # noqa: BLE001 - any damage: the bag cannot be counted
        raise BenchError(f'{bag}: cannot read the recorded stamps ({type(exc).__name__}: '
                         f'{exc})') from None
    return {topic: np.asarray(values, dtype=np.int64) for topic, values in stamps.items()}


def recorded_stamps(trial):
    """{topic: stamps (ns)} of the sample and command topics of a recorded trial."""
    return {contract.BY_ROLE[role].topic: getattr(trial, role).stamp_ns
            for role in (*contract.SAMPLE_ROLES, 'command')}
