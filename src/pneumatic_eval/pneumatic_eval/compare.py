"""compare: the paper's experiment over real ROS 2 topics, one controller after another.

For each controller (a law of the registry, :mod:`pneumatic_controllers.laws`: the paper's
pid, fl, smc and any law another distribution installs), four node processes in the
caller's ROS domain: evaluator_node (recording), controller_node running that law (as
node ``<law>_node``), reference_node and plant_node; lockstep by default
(deterministic), or realtime. When the trial's duration is reached the plant and the
evaluator stop by themselves; the rest is stopped, and every process is stopped on error
or Ctrl-C. Then the table of the paper's figures beside ours is printed, and DIR holds
summary.json, each run's bag (with the evaluator's report.json) and its figures.

    ros2 run pneumatic_eval compare --out DIR [--force] [--controllers pid,fl,smc]
        [--duration S] [--mode lockstep|realtime] [--plant sim|emulator] [--priority P]
        [--params-file FILE ...]

``--params-file`` (repeatable) goes to every node after config/ (a law's own section
``<law>_node`` included: a law installed without a section in config/nodes.yaml brings its
parameters this way). A law the paper does not treat has ``n/a`` in the paper's columns,
with the reason.

DIR must be new, empty, or an earlier run of compare; a non-empty directory compare did
not make is refused unless ``--force``. Re-run into its own run, compare replaces the runs
of the controllers it runs only once every trial has completed, and puts them back if one
fails or it is interrupted (:mod:`pneumatic_eval.run_directory`); summary.json keeps the
entries of the earlier runs it does not replace (named under ``carried_over``, each with
its own ``mode`` and ``duration_s``). summary.json and the runs it describes are replaced
together: a signal waits until both are done. A figure that cannot be computed (e.g. max |e|
after the first period of a trial shorter than that) is ``null`` in summary.json, with the
reason under ``unavailable``, and ``n/a`` in the table.

Exit codes: 0 done; 1 a node failed or timed out (the message names its log), or the
figures could not be written; 2 bad options, configuration or --out; 3
(:data:`EXIT_INCOMPLETE`) every trial ran but one has no I(e,u): a contract topic missing
(the evaluator's ``missing_topics``) or no sample had both an error and a command, or its
recording lost messages (the evaluator's ``lost_messages``);
the warning names the trial and the topics, and summary.json holds it under ``warnings``
and the trial's ``incomplete``; 130 interrupted (SIGINT, SIGTERM: at any moment; a second
signal does not cut the clean-up short).

``--plant emulator`` (realtime only) runs the hardware path instead of plant_node:
device_emulator (the model behind the UDP device protocol) and driver_node, with the same
controller, reference and evaluator (docs/hardware.md).
"""
import argparse
import contextlib
import json
import signal
import sys
import time
from pathlib import Path

from pneumatic_common import realtime
from pneumatic_common.params import (ConfigError, config_dir, default_files, load_parameters,
                                     read_file)
from pneumatic_controllers import laws
from pneumatic_plant.model import AxisParameters

from . import paper, run_directory
from .compare_summary import format_table, summary_entry
from .compare_trial import RunError, run_trial
from .processes import ros_environment

#: Exit code: every trial ran, but one has no I(e,u) (a contract topic missing, or no
#: sample had both an error and a command); the table and summary.json say which.
EXIT_INCOMPLETE = 3

PLANTS = ('sim', 'emulator')


def assumptions(axis, duration, mode, files=None):
    """The values the paper leaves out, as this comparison used them (``files``: the
    parameter files read, default config/)."""
    return {
        'supply_pressure_pa': axis.supply_pressure,
        'initial_pressures_pa': [axis.initial_pressure_1, axis.initial_pressure_2],
        'initial_position_m': axis.initial_position,
        'valve_conductance_max_m3_per_s_pa': axis.conductance_max,
        'valve_voltage_max_v': axis.voltage_max,
        'trial_duration_s': duration,
        'mode': mode,
        'sample_rate_hz': load_parameters('plant_node', files)['rate_hz'],
        'solver': 'classic RK4, sub-steps per 1 ms chosen from the local stiffness',
        'index_u': 'u = C_max * V / voltage_max (m^3/(s Pa)), as the paper defines it',
        'config': str(config_dir()),
        'trial': paper.TRIAL,
    }


def write_figures(out_dir: Path, controllers: list[str], params_files=()) -> int:
    """The paper's figures for each run and overlaid, through analyze (same core);
    returns analyze's exit code."""
    from . import analyze
    bags = [out_dir / c / 'bag' for c in controllers]
    return analyze.main([*map(str, bags), '--plots', str(out_dir / 'figures'),
                         '--labels', ','.join(controllers), '--quiet',
                         *(a for f in params_files for a in ('--params-file', str(f)))])


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='compare', description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', required=True, type=Path,
                        help='output directory: new, empty, or an earlier run of compare')
    parser.add_argument('--force', action='store_true',
                        help='write into a non-empty directory compare did not make')
    installed = laws.names()
    parser.add_argument('--controllers', default='pid,fl,smc',
                        help='comma-separated, from the installed laws: ' + ', '.join(installed))
    parser.add_argument('--duration', type=float, default=5.0, help='trial length, s')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--plant', choices=PLANTS, default='sim',
                        help='sim: plant_node; emulator: device_emulator + driver_node '
                             '(the hardware path; realtime only)')
    parser.add_argument('--priority', type=int, default=0, metavar='P',
                        help='SCHED_FIFO P for the controller and the other nodes above it '
                             '(pneumatic_common.realtime.LOOP_PRIORITIES: recorder, plant side, '
                             'reference), plant side and controller memory locked (needs '
                             'permission; default 0: config/)')
    parser.add_argument('--params-file', action='append', default=[], type=Path,
                        metavar='FILE', help='parameter file every node reads after config/ '
                                             '(repeatable)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='wall-clock limit per run, s (default 60 + 20 x duration)')
    args = parser.parse_args(argv)
    args.controllers = list(dict.fromkeys(c.strip() for c in args.controllers.split(',')
                                          if c.strip()))
    unknown = [c for c in args.controllers if c not in installed]
    if unknown or not args.controllers:
        parser.error(f'unknown controller(s) {unknown}; choose from the installed laws: '
                     f'{laws.describe_installed()}')
    for path in args.params_file:
        try:
            read_file(path)
        except ConfigError as exc:
            parser.error(f'--params-file: {exc}')
    if not args.duration > 0:
        parser.error('--duration must be > 0')
    top = realtime.max_controller_priority()
    if not 0 <= args.priority <= top:
        parser.error(f'--priority must be in [0, {top}] (the recorder runs '
                     f'{realtime.role_priority("recorder", 0)} above it, SCHED_FIFO ends at '
                     f'{realtime.MAX_PRIORITY})')
    if args.plant == 'emulator' and args.mode != 'realtime':
        parser.error('--plant emulator runs in real time: add --mode realtime')
    return args


def carried_over(out_dir: Path, rerun: list[str]) -> dict:
    """The entries of the earlier summary.json in compare's own ``out_dir`` for the
    controllers this invocation does not run, whose run ``DIR/<c>`` is on disk (a killed
    compare's leftovers undone first: :func:`run_directory.recover`); each entry keeps its
    own ``duration_s`` and ``mode``. Empty if there is no readable earlier summary.json."""
    path = out_dir / 'summary.json'
    try:
        earlier = json.loads(path.read_text())['controllers']
        if not isinstance(earlier, dict):
            raise TypeError('"controllers" is not an object')
    except FileNotFoundError:
        return {}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f'compare: the earlier {path} is unreadable ({exc}); no earlier run is '
              'carried over into the new one', file=sys.stderr)
        return {}
    return {c: entry for c, entry in earlier.items()
            if c in laws.names() and c not in rerun and isinstance(entry, dict)
            and run_directory.recover(out_dir, c) and (out_dir / c / 'bag').is_dir()}


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Interrupts:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the main thread (compare's way out:
    every node stopped, the directory made consistent), the first one only: a second
    signal cannot cut that clean-up short. Inside :meth:`held` a signal waits until the
    block ends. A signal ignored at start stays ignored; the handlers from before are put
    back on exit.

    (Python runs a signal's handler in the main thread whichever thread the signal came
    to, so a flag the handler tests holds it back where blocking the signal with
    ``pthread_sigmask`` would not: that blocks it for the calling thread only.)
    """

    def __init__(self):
        self.stopping = False
        self._held = 0
        self._pending = False
        self._before = {}

    def _handle(self, signum, frame):
        if self.stopping:
            return
        if self._held:
            self._pending = True
            return
        self.stopping = True
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def held(self):
        """A block that SIGINT and SIGTERM do not interrupt: one that came meanwhile
        raises KeyboardInterrupt when it ends."""
        self._held += 1
        try:
            yield
        finally:
            self._held -= 1
            if not self._held and self._pending and not self.stopping:
                self.stopping = True
                raise KeyboardInterrupt

    def __enter__(self):
        for signum in _STOP_SIGNALS:
            before = signal.getsignal(signum)
            if before is not signal.SIG_IGN:
                self._before[signum] = signal.SIG_DFL if before is None else before
                signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc):
        for signum, before in self._before.items():
            signal.signal(signum, before)
        return False


def _abort(replacements: run_directory.Replacements, interrupts: _Interrupts) -> None:
    """Put the earlier runs back (:meth:`run_directory.Replacements.abort`), not
    interrupted; nothing to do once committed."""
    with interrupts.held():
        for note in replacements.abort():
            print(f'compare: {note}', file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """compare's command line (module docstring); returns the exit code."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    # SIGTERM ends the comparison like Ctrl-C: every node is stopped on the way out.
    with _Interrupts() as interrupts:
        replacements = None
        try:
            try:
                axis = AxisParameters.from_parameters(
                    load_parameters('plant_node', parameter_files(args)))
            except ConfigError as exc:
                print(f'compare: {exc}', file=sys.stderr)
                return 2
            out_dir = args.out
            try:
                own = run_directory.claim(out_dir, args.force)
            except run_directory.OutputError as exc:
                print(f'compare: {exc}', file=sys.stderr)
                return 2
            if not own:
                print(f'compare: --force: writing into {out_dir}, which compare did not make',
                      file=sys.stderr)
            earlier = carried_over(out_dir, args.controllers) if own else {}
            replacements = run_directory.Replacements(out_dir)
            summary = _run(args, axis, out_dir, replacements, interrupts)
            if summary is None:
                return 1
            return _finish(args, out_dir, summary, earlier, replacements, interrupts)
        except KeyboardInterrupt:
            interrupts.stopping = True
            print('compare: interrupted; all nodes stopped', file=sys.stderr)
            if replacements is not None:
                _abort(replacements, interrupts)
            return 130


def parameter_files(args) -> list:
    """config/'s files, then ``--params-file``'s, as compare and its nodes read them."""
    return default_files() + list(args.params_file)


def _run(args, axis, out_dir: Path, replacements, interrupts) -> dict | None:
    """Every trial, one after another: the summary of the new runs, or None (the error
    printed, the earlier runs put back) if one failed."""
    env = ros_environment()
    timeout = args.timeout or 60.0 + 20.0 * args.duration
    summary = {'paper': {c: paper.reported(c) for c in args.controllers}, 'controllers': {},
               'assumptions': assumptions(axis, args.duration, args.mode,
                                          parameter_files(args))}
    summary['assumptions'].update(plant=args.plant, realtime_priority=args.priority)
    try:
        for controller in args.controllers:
            t0 = time.monotonic()
            print(f'compare: {controller} ({args.mode}, {args.duration:g} s, plant '
                  f'{args.plant}) ...', flush=True)
            with interrupts.held():
                replacements.begin(controller)
            report = run_trial(controller, out_dir, args.duration, args.mode, env, timeout,
                               args.plant, args.priority, tuple(args.params_file))
            summary['controllers'][controller] = summary_entry(report, controller, args.mode)
            summary['controllers'][controller]['wall_time_s'] = round(time.monotonic() - t0, 2)
    except RunError as exc:
        print(f'compare: {exc}', file=sys.stderr)
        _abort(replacements, interrupts)
        return None
    return summary


def _merge(summary: dict, earlier: dict) -> None:
    """Add the ``earlier`` entries (:func:`carried_over`) to ``summary``, in the earlier
    run's order, the new runs in place of theirs; ``carried_over`` names them."""
    new = summary['controllers']
    order = list(dict.fromkeys([*earlier, *new]))
    summary['controllers'] = {c: new[c] if c in new else earlier[c] for c in order}
    summary['paper'] = {c: paper.reported(c) for c in order}
    summary['carried_over'] = list(earlier)


def _finish(args, out_dir: Path, summary: dict, earlier: dict, replacements,
            interrupts) -> int:
    """Write summary.json and commit the new runs (together, not interrupted), then the
    table and the figures; returns the exit code."""
    _merge(summary, earlier)
    entries = summary['controllers']
    summary['warnings'] = ([e['incomplete'] for e in entries.values() if e.get('incomplete')]
                           + [f'{c}: {w}' for c, e in entries.items()
                              for w in e.get('warnings') or []])
    path = out_dir / 'summary.json'
    with interrupts.held():
        try:
            path.with_suffix('.tmp').write_text(json.dumps(summary, indent=2) + '\n')
            path.with_suffix('.tmp').replace(path)
        except OSError as exc:
            print(f'compare: cannot write {path}: {exc.strerror}', file=sys.stderr)
            for note in replacements.abort():
                print(f'compare: {note}', file=sys.stderr)
            return 1
        replacements.commit()
    print(format_table(summary))
    for warning in summary['warnings']:
        print(f'compare: WARNING: {warning}', file=sys.stderr)
    # An incomplete trial's bag may lack a topic the figures need: figures of the others.
    complete = [c for c, e in entries.items() if not e.get('incomplete')]
    if complete and write_figures(out_dir, complete, args.params_file) != 0:
        print('compare: figures could not be written (see above)', file=sys.stderr)
        return 1
    print(f'compare: summary.json, bags and figures in {out_dir}')
    if len(complete) < len(entries):
        print(f'compare: no figures of the incomplete trial(s) '
              f'{", ".join(c for c in entries if c not in complete)}', file=sys.stderr)
    if any(entries[c].get('incomplete') for c in args.controllers):
        print(f'compare: exit {EXIT_INCOMPLETE}: a trial has no I(e,u) or lost messages in '
              'its recording (see the warnings above and summary.json)', file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


if __name__ == '__main__':
    sys.exit(main())
