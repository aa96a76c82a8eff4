"""bench: performance figures of this machine's 1 kHz loop, ours beside the naive way.

    ros2 run pneumatic_eval bench [--duration 60] [--controller smc] [--json FILE]
        [--parts realtime,lockstep,offline,analysis,floor,study] [--load N] [--bag DIR]
        [--keep DIR] [--study-trials N]

Parts (docs/performance.md describes every figure, the targets and the JSON field names):

* ``realtime``, twice: "ours" (config/nodes.yaml: deadline loop, EventsExecutor, the
  plant publishing asynchronously; plus SCHED_FIFO and mlockall for plant and controller)
  and the "baseline" (plant ``realtime_loop:=timer``, every node ``executor:=single_threaded``,
  synchronous publication): :mod:`pneumatic_eval.bench.realtime`.
* ``lockstep``: compare's run_trial of the paper's trial; simulated s per wall s.
* ``offline``: the simulator and the control law in one loop, no ROS.
* ``analysis``: analyze's reader (bag_reader) on a synthetic bag of ``--bag-minutes`` at
  1 kHz, and rosbags deserializing every message it reads on the same bag (the baseline,
  for at most ``--rosbags-seconds`` s from the bag's start unless ``--rosbags-full``).
* ``study``: :mod:`pneumatic_eval.bench.study`, the compiled trial of config/study.yaml:
  trials per second on one core in this process, and on a local Dask cluster of 1 and of 2
  workers (start-up, warm-up, the speed-up from 1 to 2) on its first ``--study-trials`` tasks.
* ``floor``: :mod:`pneumatic_eval.bench.floor`, rclpy's own round trip, handshake
  rate and CPU in the loop's shape with no work in it: the timing and CPU targets are
  multiples of these (:mod:`pneumatic_eval.bench.report`).

``--load N`` runs N busy processes (:mod:`pneumatic_eval.bench.load`) through the parts
that measure timing: realtime, lockstep and floor (run in that order, then offline,
analysis and study without the load). The bench itself only listens to /diagnostics.
"""
import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers import laws

from ..json_finite import finite
from ..study.engine import EngineError
from .load import BusyLoad, LoadError
from .parts import run_analysis, run_lockstep, run_offline
from .realtime import CONFIGS, NODE_ORDER, BenchError, run_realtime
from .report import check_targets, format_table
from .stats import floor_ratios, load_average, realtime_ratios

SCHEMA = 'pneumatic_axis.bench/1'
PARTS = ('realtime', 'lockstep', 'offline', 'analysis', 'floor', 'study')
PERIOD_NS = 1_000_000             # the plant's 1 kHz (checked against config at start)
FLOOR_S = 10.0                    # s of each floor phase


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='bench', description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='s of each realtime window (default 60)')
    parser.add_argument('--controller', choices=laws.names(), default='smc',
                        help='a law of the registry (pneumatic_controllers.laws)')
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
    parser.add_argument('--load', type=int, default=0, metavar='N',
                        help='N busy processes (normal priority) beside the realtime, '
                             'lockstep and floor parts (default 0; one per core: a machine '
                             'with half the CPU)')
    parser.add_argument('--study-trials', type=int, default=600, metavar='N',
                        help='study: tasks of config/study.yaml run on 1 and on 2 Dask '
                             'workers (default 600)')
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
    if args.load < 0:
        parser.error('--load must be >= 0')
    if args.study_trials < 1:
        parser.error('--study-trials must be >= 1')
    return args


def run_bench(args, work_dir):
    """Every part asked for; returns the figures (with ``targets``)."""
    from ..processes import ros_environment
    # The load runs beside the parts that measure timing only: with none, none runs.
    load = args.load if {'realtime', 'lockstep', 'floor'} & set(args.parts) else 0
    figures = {'schema': SCHEMA,
               'machine': {'cpus': os.cpu_count(), 'load_average_start': load_average(),
                           'python': platform.python_version(), 'kernel': platform.release()},
               'settings': {'duration_s': args.duration, 'controller': args.controller,
                            'parts': args.parts, 'configs': args.configs, 'load': load}}
    env = ros_environment()
    with BusyLoad(load):
        _timed_parts(args, work_dir, env, figures)
    if 'offline' in args.parts:
        print('bench: offline core ...', flush=True)
        figures['offline'] = run_offline(args.controller)
    if 'analysis' in args.parts:
        print('bench: analysis reader ...', flush=True)
        figures['analysis'] = run_analysis(work_dir, args.bag_minutes, args.bag,
                                           None if args.rosbags_full else args.rosbags_seconds)
    if 'study' in args.parts:
        from .study import run_study_bench
        print('bench: study trials (in process, then Dask with 1 and 2 workers) ...',
              flush=True)
        figures['study'] = run_study_bench(args.study_trials)
    if 'floor' in figures:
        figures['floor']['ratio'] = floor_ratios(figures)
    figures['machine']['load_average_end'] = load_average()
    figures['targets'] = check_targets(figures)
    return figures


def _timed_parts(args, work_dir, env, figures):
    """realtime, lockstep and floor (those asked for), beside the load if any."""
    from .diagnostics import DiagnosticsWatcher
    needs_ros = 'realtime' in args.parts or 'lockstep' in args.parts
    watcher = DiagnosticsWatcher() if needs_ros else None
    beside = f' beside {args.load} busy processes' if args.load else ''
    try:
        if 'realtime' in args.parts:
            realtime = {}
            for config in args.configs:
                print(f'bench: realtime, {config} ({args.duration:g} s){beside} ...', flush=True)
                realtime[config] = run_realtime(config, args.controller, args.duration,
                                                work_dir, watcher, env, args.profile)
            if 'ours' in realtime and 'baseline' in realtime:
                realtime['ratio'] = realtime_ratios(realtime['ours'], realtime['baseline'])
            figures['realtime'] = realtime
        if 'lockstep' in args.parts:
            print(f'bench: lockstep trial{beside} ...', flush=True)
            figures['lockstep'] = run_lockstep(args.controller, work_dir, watcher, env)
    finally:
        if watcher is not None:
            watcher.close()
    if 'floor' in args.parts:
        from . import floor
        print(f'bench: floor (rclpy alone, the loop\'s shape){beside} ...', flush=True)
        try:
            figures['floor'] = floor.run(env, FLOOR_S)
        except (RuntimeError, subprocess.SubprocessError) as exc:
            raise BenchError(f'floor: {exc}') from None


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
    except (BenchError, ConfigError, EngineError, LoadError) as exc:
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
