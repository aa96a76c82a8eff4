"""study: Monte Carlo trials of the control laws against drawn plants (docs/robustness.md).

    ros2 run pneumatic_eval study SPEC.yaml --out DIR [--workers N]
        [--scheduler tcp://HOST:8786] [--params-file FILE ...] [--no-figures] [--no-progress]

Reads SPEC.yaml (:mod:`.spec`), the nominal model and the laws' parameters from config/
(then each ``--params-file``), makes one task per (law, law model, trial index) with the
trial's drawn plant (:mod:`.draws`), runs the tasks missing from DIR on the engine
(:func:`pneumatic_eval.study.engine.run_tasks`: a local Dask cluster of ``--workers``
processes, default one per core, or the cluster at ``--scheduler``; ``--workers 0`` runs
them in this process, without Dask), writes each row once into DIR's Parquet dataset
(:mod:`.results`), then prints the summary table and writes DIR/summary.json
(:mod:`.summary`) and DIR/figures/ (:mod:`.figures`).

Exit codes: 0 done (failed *trials* are results, not errors); 1 the engine failed or a trial
raised a defect (the rows done so far are kept: re-run to resume); 2 bad options, spec,
configuration or --out; 130 interrupted (SIGINT, SIGTERM: the rows done so far are written
first).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

from pneumatic_common.params import ConfigError, default_files, load_parameters, read_file
from pneumatic_controllers import laws, profiles
from pneumatic_plant.axis_schema import AXIS_SCHEMA
from pneumatic_plant.model import AxisParameters

from . import draws, results, spec as spec_module, summary as summary_module
from .trial import TrialSettings, TrialTask, run_trial

PROG = 'study'


def add_engine_options(parser: argparse.ArgumentParser, params_file_help: str) -> None:
    """--workers, --scheduler and --params-file, as study and tune take them."""
    parser.add_argument('--workers', type=int, default=None, metavar='N',
                        help='worker processes of the local cluster (default: one per core; '
                             '0: in this process, without Dask)')
    parser.add_argument('--scheduler', default=None, metavar='tcp://HOST:8786',
                        help='run on the Dask cluster of this scheduler instead')
    parser.add_argument('--params-file', action='append', default=[], type=Path,
                        metavar='FILE', help=params_file_help)


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('spec', type=Path, help='the study spec (config/study.yaml: the default)')
    parser.add_argument('--out', required=True, type=Path,
                        help='output directory: new, empty, or this study\'s (resumed)')
    add_engine_options(parser, 'parameter file read after config/ (the nominal model, the '
                               "laws' gains; repeatable)")
    parser.add_argument('--no-figures', action='store_true', help='summary only')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 0:
        parser.error('--workers must be >= 0')
    if args.workers == 0 and args.scheduler:
        parser.error('--workers 0 runs in this process: not with --scheduler')
    for path in args.params_file:
        try:
            read_file(path)
        except ConfigError as exc:
            parser.error(f'--params-file: {exc}')
    return args


def _tupled(values: dict) -> tuple:
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in values.items()))


def settings_of(spec, files) -> tuple[TrialSettings, dict]:
    """(the trials' settings, {law: its parameter values}) from config/ + ``files``.

    :raises ConfigError: the nominal model, the trial's profile or a law's parameters are
        unusable, or a relative distribution's parameter has no nominal value.
    """
    plant_values = load_parameters('plant_node', files)
    try:
        AxisParameters.from_parameters(plant_values)
    except ConfigError as exc:
        raise ConfigError(f'the nominal model: {exc}') from None
    nominal = {k: v for k, v in plant_values.items() if k in AXIS_SCHEMA}
    for dist in spec.distributions:
        if dist.name not in nominal:
            raise ConfigError(f'{spec.path}: key "distributions.{dist.name}": the nominal '
                              'model (config/axis.yaml) does not set it')
        if dist.relative and nominal[dist.name] == 0:
            raise ConfigError(f'{spec.path}: key "distributions.{dist.name}": relative to a '
                              'nominal value of 0 draws only 0; give absolute values')
    names = set(profiles.SCHEMA.names()) | {'step_positions'}
    profile = {k: v for k, v in load_parameters('reference_node', files).items() if k in names}
    profile.update({k: list(v) if isinstance(v, tuple) else v for k, v in spec.trial.items()
                    if k in names})
    try:
        profiles.from_parameters(profile)
    except ConfigError as exc:
        raise ConfigError(f'{spec.path}: key "trial": {exc}') from None
    rate = load_parameters('plant_node', files).get('rate_hz', 1000.0)
    steady = spec.trial.get('steady_state_after',
                            load_parameters('evaluator_node', files).get('steady_state_after',
                                                                         1.0))
    settings = TrialSettings(
        profile=_tupled(profile), duration=float(spec.trial['duration']),
        period=float(spec.trial.get('period', 1.0 / rate)),
        steady_state_after=float(steady), nominal=_tupled(nominal),
        max_steady_error=spec.failure['max_steady_error'],
        end_stop_penetration=spec.failure['end_stop_penetration'])
    law_values = {}
    for law in spec.laws:
        values = load_parameters(laws.section(law), files)
        try:
            laws.build(law, values)
        except ConfigError as exc:
            raise ConfigError(f'law {law} (section {laws.section(law)}): {exc}') from None
        law_values[law] = _tupled(values)
    return settings, law_values


def make_tasks(spec, settings: TrialSettings, law_values: dict, hashes: dict) -> list:
    """Every task of the study, trial by trial (each trial's laws and modes together)."""
    nominal = dict(settings.nominal)
    tasks = []
    for index in range(spec.trials_per_law):
        drawn = tuple(draws.draw(spec, index, nominal).items())
        seed = draws.noise_seed(spec.seed, index)
        for law in spec.laws:
            for mode in spec.modes:
                tasks.append(TrialTask(law, index, mode, drawn, seed, settings,
                                       law_values[law], hashes[law]))
    return tasks


def _run_here(fn, tasks, on_result) -> None:
    """The engine's contract without Dask: each task in this process, in order."""
    for task in tasks:
        on_result(task, fn(task))


def _terminate(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """study's command line (module docstring); returns the exit code."""
    started = time.monotonic()
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        spec = spec_module.load(args.spec)
        settings, law_values = settings_of(spec, default_files() + list(args.params_file))
    except ConfigError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    common = results.study_hash(spec, settings)
    hashes = {law: results.law_hash(common, law, law_values[law]) for law in spec.laws}
    marker = {'created_by': 'pneumatic_eval study', 'study_hash': common,
              'spec': spec.canonical(), 'spec_path': str(args.spec)}
    before = signal.signal(signal.SIGTERM, _terminate)
    try:
        results.claim(args.out, marker)
        with results.Lock(args.out):
            return _study(args, spec, settings, law_values, hashes, common, started)
    except results.OutputError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:    # outside the trials (their own handler writes the rows)
        print(f'{PROG}: interrupted; the rows written are kept in {args.out} (re-run to '
              'resume)', file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, before)


def _study(args, spec, settings, law_values, hashes, common, started) -> int:
    results.remove_partial_parts(args.out)
    done = results.check_rows(args.out, hashes)
    tasks = make_tasks(spec, settings, law_values, hashes)
    missing = [t for t in tasks if t.key not in done]
    print(f'{PROG}: {len(tasks)} trials ({", ".join(spec.laws)}; {", ".join(spec.modes)}; '
          f'{spec.trials_per_law} each), {len(tasks) - len(missing)} already in {args.out}, '
          f'running {len(missing)}', flush=True)
    writer = results.RowWriter(args.out, results.arrow_schema(spec.distributions), done)
    try:
        if missing and args.workers == 0:
            _run_here(run_trial, missing, lambda task, row: writer.add(row))
        elif missing:
            from .engine import run_tasks
            # One trial of each law here first: it compiles each law's loop into numba's
            # disk cache once, which the local workers then load instead of compiling it.
            first_of_law = {}
            for index, task in enumerate(missing):
                first_of_law.setdefault(task.law, index)
            run_tasks(run_trial, missing, workers=args.workers, scheduler=args.scheduler,
                      on_result=lambda task, row: writer.add(row),
                      progress=not args.no_progress, warm_up=list(first_of_law.values()))
    except KeyboardInterrupt:
        writer.close()
        print(f'{PROG}: interrupted; {writer.written} new rows written into {args.out} '
              '(re-run to resume)', file=sys.stderr)
        return 130
    except Exception as exc:     # the engine's (a cluster gone) or a defect: rows are kept
        writer.close()
        print(f'{PROG}: stopped: {type(exc).__name__}: {exc}; {writer.written} new '
              f'rows written into {args.out} (re-run to resume)', file=sys.stderr)
        return 1
    writer.close()
    return _report(args, spec, settings, tasks, writer, common, started)


def _report(args, spec, settings, tasks, writer, common, started) -> int:
    table = results.read_rows(args.out)
    groups = [(law, mode) for law in spec.laws for mode in spec.modes]
    summary = summary_module.summarize(table, groups, spec.trials_per_law)
    summary.update(spec=str(args.spec), study_hash=common,
        trials_per_law=spec.trials_per_law, law_model=spec.law_model,
        settings={'duration_s': settings.duration, 'period_s': settings.period,
                  'steady_state_after_s': settings.steady_state_after,
                  'profile': dict(settings.profile),
                  'max_steady_error_m': settings.max_steady_error,
                  'end_stop_penetration_m': settings.end_stop_penetration},
        distributions=spec.canonical()['distributions'],
        run={'trials_run_now': writer.written, 'duplicates_dropped': writer.dropped,
             'wall_time_s': round(time.monotonic() - started, 2)})
    path = args.out / 'summary.json'
    results._write_atomic(path, json.dumps(summary, indent=2) + '\n')
    print(summary_module.format_table(summary))
    if not args.no_figures:
        from . import figures
        by_key = {t.key: t for t in tasks}
        for note in figures.write_all(args.out / 'figures', table, summary, by_key):
            print(f'{PROG}: {note}', file=sys.stderr)
    print(f'{PROG}: summary.json{"" if args.no_figures else " and figures"} in {args.out} '
          f'({writer.written} trials run in {time.monotonic() - started:.1f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
