"""make identify-demo: issue 14's workflow on the emulated hidden axis, end to end.

1. record: device_emulator runs test/identification/hidden_axis.yaml, the nodes (driver_node,
   reference_node and pid_node with config/excitation.yaml, evaluator_node) keep
   config/axis.yaml; a bag of --duration s in realtime (pneumatic_eval.identification.
   emulator_session);
2. identify: ``ros2 run pneumatic_eval identify BAG --out rig.yaml --report DIR``;
3. the identified parameters against the hidden and the nominal ones, and the three-way
   check (FL and SMC on the hidden plant carrying the nominal, the identified and the true
   model: pneumatic_eval.identification.model_check; SMC with config/smc_axis_model.yaml, as
   the workflow runs it), as markdown on stdout and in OUT/identification.md;
4. with --figures DIR: the fit report's figures and the three-way tracking errors as
   DIR/identification_*.png.

    python tools/identification_demo.py [--out DIR] [--duration S] [--bag BAG]
        [--figures DIR] [--priority P]

--bag skips the recording (identify an existing bag). Exit 2 on bad input, 1 when a step
fails (its message says which, with the log to read).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HIDDEN = ROOT / 'test' / 'identification' / 'hidden_axis.yaml'
EXCITATION = ROOT / 'config' / 'excitation.yaml'
#: The sliding mode as the workflow runs it with a rig's file (docs/identification.md, step 4).
SMC_AXIS_MODEL = ROOT / 'config' / 'smc_axis_model.yaml'
FIGURE_PREFIX = 'identification_'


def parse(argv):
    from pneumatic_eval.identification import emulator_session
    parser = argparse.ArgumentParser(prog='identify-demo', description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, default=None,
                        help='run directory (default runs/identify-<time>)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='s of sample time recorded (default 60: three multisine periods)')
    parser.add_argument('--bag', type=Path, default=None, help='identify this bag instead')
    parser.add_argument('--figures', type=Path, default=None,
                        help='write identification_*.png into this directory')
    parser.add_argument('--priority', type=int, default=emulator_session.PRIORITY,
                        help='SCHED_FIFO priority of the controller (0: none; default '
                             f'{emulator_session.PRIORITY})')
    args = parser.parse_args(argv)
    if args.duration <= 0:
        parser.error('--duration must be > 0')
    if args.bag is not None and not args.bag.exists():
        parser.error(f'--bag {args.bag}: no such file or directory')
    if args.out is None:
        args.out = ROOT / 'runs' / time.strftime('identify-%Y%m%d-%H%M%S')
    return args


def parameter_table(found, hidden, nominal) -> str:
    """Markdown: each free parameter of the identification table, hidden / identified /
    nominal and the identified value's error."""
    from pneumatic_eval.identification import parameters
    lines = ['| parameter | unit | hidden | identified | error | nominal |',
             '|---|---|---|---|---|---|']
    for p in parameters.TABLE:
        if not p.free or p.field is None:
            continue
        h, f, n = (getattr(a, p.field) for a in (hidden, found, nominal))
        error = f'{f / h - 1.0:+.1%}' if h else f'{f - h:+.3g}'
        lines.append(f'| `{p.key}` ({p.symbol}) | {p.unit} | {h:.4g} | {f:.4g} | {error} '
                     f'| {n:.4g} |')
    return '\n'.join(lines)


def law_files() -> list:
    """The laws' parameter files of the three-way check: config/ and SMC_AXIS_MODEL."""
    from pneumatic_common.params import default_files
    return [*default_files(), SMC_AXIS_MODEL]


def three_way_figure(plant, models, path: Path) -> None:
    """The tracking error of FL and SMC on ``plant`` carrying each model, over time."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from pneumatic_eval.identification import model_check
    runs = model_check.trajectories(plant, models, files=law_files())
    laws = sorted({law for law, _ in runs}, key=['fl', 'smc'].index)
    fig, axes = plt.subplots(len(laws), 1, figsize=(9, 3.2 * len(laws)), sharex=True)
    for ax, law in zip(np.atleast_1d(axes), laws):
        for (run_law, name), result in runs.items():
            if run_law == law and result is not None:
                ax.plot(result.t, (np.asarray(result.y_d) - np.asarray(result.y)) * 1e3,
                        lw=0.8, ls='--' if name == 'true' else '-', label=f'{name} model')
        ax.set_ylabel(f'{law.upper()}: e = y_d - y [mm]')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper right')
    np.atleast_1d(axes)[-1].set_xlabel('t [s]')
    fig.suptitle('Hidden axis: the law carrying the nominal, identified and true model')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    from pneumatic_common.params import ConfigError
    from pneumatic_eval.compare_trial import RunError
    from pneumatic_eval.identification import coverage, data, emulator_session, model_check
    from pneumatic_eval.processes import executable, ros_environment

    args = parse(sys.argv[1:] if argv is None else argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    sections = []
    if args.bag is None:
        print(f'identify-demo: recording {args.duration:g} s of the excitation on the hidden '
              f'axis into {out}/run ...', file=sys.stderr, flush=True)
        try:
            recorded = emulator_session.record(out / 'run', args.duration, HIDDEN,
                                               params_files=(EXCITATION,),
                                               priority=args.priority)
        except RunError as exc:
            print(f'identify-demo: recording failed: {exc}', file=sys.stderr)
            return 1
        bag, report = recorded.bag, recorded.report
        stats = emulator_session.bag_statistics(bag, report)
        stats.update({f'driver.{k}': v for k, v in
                      emulator_session.driver_counters(bag).items()})
        stats.update({f'emulator.{k}': v for k, v in
                      emulator_session.emulator_counts(recorded.logs).items()
                      if k in ('frames', 'commands', 'missed', 'watchdog_trips')})
        sections.append('## The bag\n\n| figure | value |\n|---|---|\n' + '\n'.join(
            f'| {k} | {v:.4g} |' if isinstance(v, float) else f'| {k} | {v} |'
            for k, v in stats.items()))
        d = data.load([bag])
        visited = coverage.coverage(model_check.axis_from_file(HIDDEN), d.position,
                                    d.velocity, d.pressure_1, d.pressure_2, d.voltage,
                                    d.period)
        sections.append('## What the excitation visited (hidden axis)\n\n```\n'
                        + coverage.coverage_text(visited) + '\n```')
    else:
        bag = args.bag
    rig, report_dir = out / 'rig.yaml', out / 'report'
    command = [executable('pneumatic_eval', 'identify'), str(bag), '--out', str(rig),
               '--report', str(report_dir)]
    print('identify-demo: ' + ' '.join(command), file=sys.stderr, flush=True)
    result = subprocess.run(command, env=ros_environment(), capture_output=True, text=True)
    (out / 'identify.log').write_text(result.stdout + result.stderr)
    if result.returncode != 0:
        print(f'identify-demo: identify exited with {result.returncode}; see '
              f'{out / "identify.log"}', file=sys.stderr)
        return 1
    try:
        hidden = model_check.axis_from_file(HIDDEN)
        nominal = model_check.axis_from_file()
        found = model_check.axis_from_file(rig)
    except ConfigError as exc:
        print(f'identify-demo: {exc}', file=sys.stderr)
        return 1
    sections.append('## Identified against hidden parameters\n\n'
                    + parameter_table(found, hidden, nominal))
    models = {'nominal': nominal, 'identified': found, 'true': hidden}
    rows = model_check.three_way(hidden, models, files=law_files())
    sections.append('## Three-way check (FL and SMC on the hidden axis, '
                    f'{model_check.DEFAULT_DURATION:g} s sine of '
                    f'{model_check.DEFAULT_PROFILE["sine_amplitude"]:g} m at 1 Hz; SMC with '
                    f'{SMC_AXIS_MODEL.relative_to(ROOT)})\n\n'
                    + model_check.table_markdown(rows))
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        for png in sorted(report_dir.glob('*.png')):
            shutil.copyfile(png, args.figures / f'{FIGURE_PREFIX}{png.name}')
        three_way_figure(hidden, models, args.figures / f'{FIGURE_PREFIX}three_way.png')
    text = (f'# identify-demo ({bag})\n\n' + '\n\n'.join(sections) + '\n\nrig file: '
            f'{rig}\nfit report: {report_dir}/fit_report.txt\n')
    (out / 'identification.md').write_text(text)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
