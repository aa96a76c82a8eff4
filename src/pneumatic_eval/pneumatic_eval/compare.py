"""compare: the paper's experiment over real ROS 2 topics, one controller after another.

For each controller, four node processes in the caller's ROS domain: evaluator_node
(recording), the controller, reference_node and plant_node; lockstep by default
(deterministic), or realtime. When the trial's duration is reached the plant and the
evaluator stop by themselves; the rest is stopped, and every process is stopped on error
or Ctrl-C. Then the table of the paper's figures beside ours is printed, and DIR holds
summary.json, each run's bag (with the evaluator's report.json) and its figures.

    ros2 run pneumatic_eval compare --out DIR [--controllers pid,fl,smc]
        [--duration S] [--mode lockstep|realtime] [--plant sim|emulator] [--priority P]

``--plant emulator`` (realtime only) runs the hardware path instead of plant_node:
device_emulator (the model behind the UDP device protocol) and driver_node, with the same
controller, reference and evaluator (docs/hardware.md).
"""
import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

from pneumatic_plant.model import AxisParameters
from pneumatic_plant.params import ConfigError, config_dir, load_parameters

from . import paper
from .processes import ProcessGroup, ros_environment, wait_any

CONTROLLERS = {'pid': 'pid_node', 'fl': 'fl_node', 'smc': 'smc_node'}
REPORT_NAME = 'report.json'


class RunError(RuntimeError):
    """A run did not complete; the message says which node and where its log is."""


PLANTS = ('sim', 'emulator')


def realtime_arguments(priority):
    """``-p`` arguments (plant or driver, controller) for SCHED_FIFO at ``priority`` (the
    plant side 10 above), memory locked; none for priority 0 (config/ decides)."""
    if priority <= 0:
        return [], []

    def options(p):
        return ['-p', f'realtime_priority:={p}', '-p', 'lock_memory:=true']
    return options(priority + 10), options(priority)


def run_trial(controller, out_dir, duration, mode, env, timeout, plant_kind='sim',
              priority=0):
    """Run one trial; returns the evaluator's report (dict). Raises RunError.

    ``plant_kind``: 'sim' (plant_node) or, in realtime, 'emulator' (device_emulator +
    driver_node). ``priority`` > 0: SCHED_FIFO for the controller at that priority, and
    10 above it for plant_node, or for driver_node and device_emulator."""
    run_dir = out_dir / controller
    bag = run_dir / 'bag'
    logs = run_dir / 'logs'
    lockstep = mode == 'lockstep'
    sim_time = ['-p', f'use_sim_time:={"true" if lockstep else "false"}']
    with ProcessGroup(env, logs) as group:
        evaluator = group.start('pneumatic_eval', 'evaluator_node', '--ros-args',
                                '-p', f'output:={bag}', '-p', f'duration:={duration}',
                                *sim_time)
        plant_rt, controller_rt = realtime_arguments(priority)
        group.start('pneumatic_controllers', CONTROLLERS[controller], '--ros-args',
                    *controller_rt)
        if lockstep:
            group.start('pneumatic_controllers', 'reference_node', '--ros-args', *sim_time)
            plant = group.start('pneumatic_plant', 'plant_node', '--ros-args',
                                '-p', 'clock_mode:=lockstep', '-p', f'duration:={duration}',
                                '-p', 'lockstep_subscribers:=2', *plant_rt)
        elif plant_kind == 'emulator':
            emulator = group.start('pneumatic_plant', 'device_emulator', '--duration',
                                   str(duration + 30.0))
            if priority > 0:      # a plain process: its priority is set from here
                try:
                    os.sched_setscheduler(emulator.pid, os.SCHED_FIFO,
                                          os.sched_param(priority + 10))
                except OSError as exc:
                    print(f'compare: device_emulator stays at normal priority ({exc})',
                          file=sys.stderr)
            plant = group.start('pneumatic_plant', 'driver_node', '--ros-args', *plant_rt)
            group.start('pneumatic_controllers', 'reference_node', '--ros-args', *sim_time)
        else:
            # Realtime: the trial starts with the reference, once everything else is up.
            plant = group.start('pneumatic_plant', 'plant_node', '--ros-args',
                                '-p', 'clock_mode:=realtime',
                                '-p', f'duration:={duration + 30.0}', *plant_rt)
            group.start('pneumatic_controllers', 'reference_node', '--ros-args', *sim_time)
        deadline = time.monotonic() + timeout
        finished = wait_any([evaluator, plant] + group.processes, timeout)
        if finished is None:
            raise RunError(f'{controller}: no result within {timeout:.0f} s; logs in {logs}')
        if finished is not evaluator:
            if finished.poll() != 0 or finished is not plant:
                raise RunError(f'{controller}: {finished.name} exited with code '
                               f'{finished.poll()} before the trial ended; see '
                               f'{finished.log_path}')
            try:
                evaluator.wait(max(1.0, deadline - time.monotonic()))
            except Exception as exc:
                raise RunError(f'{controller}: evaluator did not finish; see '
                               f'{evaluator.log_path}') from exc
        if evaluator.poll() != 0:
            raise RunError(f'{controller}: evaluator_node exited with code {evaluator.poll()}; '
                           f'see {evaluator.log_path}')
    report_path = bag / REPORT_NAME
    if not report_path.is_file():
        raise RunError(f'{controller}: no {REPORT_NAME} in {bag}')
    return json.loads(report_path.read_text())


def assumptions(axis, duration, mode):
    """The values the paper leaves out, as this comparison used them."""
    return {
        'supply_pressure_pa': axis.supply_pressure,
        'initial_pressures_pa': [axis.initial_pressure_1, axis.initial_pressure_2],
        'initial_position_m': axis.initial_position,
        'valve_conductance_max_m3_per_s_pa': axis.conductance_max,
        'valve_voltage_max_v': axis.voltage_max,
        'trial_duration_s': duration,
        'mode': mode,
        'sample_rate_hz': load_parameters('plant_node')['rate_hz'],
        'solver': 'classic RK4, sub-steps per 1 ms chosen from the local stiffness',
        'index_u': 'u = C_max * V / voltage_max (m^3/(s Pa)), as the paper defines it',
        'config': str(config_dir()),
        'trial': paper.TRIAL,
    }


def summary_entry(report, out_dir, controller, mode):
    """The summary.json object of one run, from the evaluator's report."""
    m = report['metrics']
    return {
        'I_eu': m['I_eu'], 'rms_error_m': m['rms_error_m'],
        'max_abs_error_m': m['max_abs_error_m'],
        'steady_max_abs_error_m': m['steady_max_abs_error_m'],
        'rms_voltage_v': m['rms_voltage_v'], 'max_abs_voltage_v': m['max_abs_voltage_v'],
        'samples': m['samples'], 'duration_s': m['duration_s'], 'mode': mode,
        'bag': str(Path(controller) / 'bag'),
    }


def format_table(summary):
    """The comparison table as text: the paper's figures beside ours."""
    lines = [f'{"controller":<11}{"I(e,u) paper":>14}{"I(e,u) ours":>13}'
             f'{"max|e| paper":>14}{"max|e| ours*":>14}{"RMS e ours":>12}{"RMS V":>8}']
    for name, ours in summary['controllers'].items():
        theirs = summary['paper'][name]
        lines.append(f'{name:<11}{theirs["I_eu"]:>14.4e}{ours["I_eu"]:>13.4e}'
                     f'{theirs["max_error_m"] * 1e3:>11.2f} mm{ours["steady_max_abs_error_m"] * 1e3:>11.3f} mm'
                     f'{ours["rms_error_m"] * 1e3:>9.3f} mm{ours["rms_voltage_v"]:>8.2f}')
    ranking = sorted(summary['controllers'], key=lambda c: summary['controllers'][c]['I_eu'])
    lines.append('* max |e| after the first reference period; ranking by I(e,u): '
                 + ' < '.join(ranking) + ' (paper: smc < fl < pid)')
    return '\n'.join(lines)


def write_figures(out_dir, controllers):
    """The paper's figures for each run and overlaid, through analyze (same core)."""
    from . import analyze
    bags = [out_dir / c / 'bag' for c in controllers]
    return analyze.main([*map(str, bags), '--plots', str(out_dir / 'figures'),
                         '--labels', ','.join(controllers), '--quiet'])


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='compare', description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', required=True, type=Path, help='output directory')
    parser.add_argument('--controllers', default='pid,fl,smc',
                        help='comma-separated, from: ' + ', '.join(CONTROLLERS))
    parser.add_argument('--duration', type=float, default=5.0, help='trial length, s')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--plant', choices=PLANTS, default='sim',
                        help='sim: plant_node; emulator: device_emulator + driver_node '
                             '(the hardware path; realtime only)')
    parser.add_argument('--priority', type=int, default=0, metavar='P',
                        help='SCHED_FIFO P for the controller, P + 10 for the plant side, '
                             'memory locked (needs permission; default 0: config/)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='wall-clock limit per run, s (default 60 + 20 x duration)')
    args = parser.parse_args(argv)
    args.controllers = [c.strip() for c in args.controllers.split(',') if c.strip()]
    unknown = [c for c in args.controllers if c not in CONTROLLERS]
    if unknown or not args.controllers:
        parser.error(f'unknown controller(s) {unknown}; choose from {", ".join(CONTROLLERS)}')
    if not args.duration > 0:
        parser.error('--duration must be > 0')
    if not 0 <= args.priority <= 89:
        parser.error('--priority must be in [0, 89] (the plant side runs 10 above it, '
                     'SCHED_FIFO ends at 99)')
    if args.plant == 'emulator' and args.mode != 'realtime':
        parser.error('--plant emulator runs in real time: add --mode realtime')
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    # SIGTERM ends the comparison like Ctrl-C: every node is stopped on the way out.
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        axis = AxisParameters.from_parameters(load_parameters('plant_node'))
    except ConfigError as exc:
        print(f'compare: {exc}', file=sys.stderr)
        return 2
    out_dir = args.out
    out_dir.mkdir(parents=True, exist_ok=True)
    env = ros_environment()
    timeout = args.timeout or 60.0 + 20.0 * args.duration
    summary = {'paper': {c: paper.REPORTED[c] for c in args.controllers}, 'controllers': {},
               'assumptions': assumptions(axis, args.duration, args.mode)}
    summary['assumptions'].update(plant=args.plant, realtime_priority=args.priority)
    try:
        for controller in args.controllers:
            t0 = time.monotonic()
            print(f'compare: {controller} ({args.mode}, {args.duration:g} s, plant '
                  f'{args.plant}) ...', flush=True)
            report = run_trial(controller, out_dir, args.duration, args.mode, env, timeout,
                               args.plant, args.priority)
            summary['controllers'][controller] = summary_entry(report, out_dir, controller,
                                                               args.mode)
            summary['controllers'][controller]['wall_time_s'] = round(time.monotonic() - t0, 2)
    except RunError as exc:
        print(f'compare: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('compare: interrupted; all nodes stopped', file=sys.stderr)
        return 130
    (out_dir / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    print(format_table(summary))
    if write_figures(out_dir, args.controllers) != 0:
        print('compare: figures could not be written (see above)', file=sys.stderr)
        return 1
    print(f'compare: summary.json, bags and figures in {out_dir}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
