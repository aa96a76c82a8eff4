"""identify: the axis parameters of a rig from its bags (docs/identification.md).

    ros2 run pneumatic_eval identify BAG [BAG ...] --out rig.yaml [--report DIR]
        [--params-file base.yaml ...] [--holdout 0.25] [--horizon 0.5]
        [--free NAME ...] [--fix NAME=VALUE ...] [--namespace /axis] [--commands-only]

Reads the bags (:func:`.data.load`), holds out the last ``--holdout`` share of each,
fits the motion and the pressure equations apart (:mod:`.equation_fit`), then every free
parameter jointly by the free-run simulation error (:mod:`.simulation_fit`), prints the
estimates table with the warnings, writes the params file (:mod:`.rig_file`) and, with
``--report``, fit_report.txt, fit_report.json and the figures (:mod:`.report`).

The base model is config/axis.yaml, then each ``--params-file``: what is not identified
keeps its value there. ``--free`` frees a parameter that is fixed by default (e.g.
model.stribeck_friction, model.leakage_conductance, position_offset), ``--fix`` fixes one
at a value (valve.transport_delay_samples=N skips the delay grid).

Exit codes: 0 done (warnings included); 2 bad options, configuration or bags (one line on
stderr); 1 the identified parameters do not form a valid axis (the message names why).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from pneumatic_common.params import ConfigError, default_files, load_parameters, read_file
from pneumatic_plant.model import AxisParameters

from ..bag_reader import BagError, Topics
from . import data as data_module
from . import equation_fit, parameters as P, report, rig_file, simulation_fit
from .data import IdentificationError

PROG = 'identify'


def _assignment(text: str) -> tuple[str, float]:
    key, sep, value = text.partition('=')
    if not sep:
        raise argparse.ArgumentTypeError(f'expected NAME=VALUE, got "{text}"')
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{key}: "{value}" is not a number') from None
    return key.strip(), number


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', type=Path, help='bag directories or .mcap files')
    parser.add_argument('--out', required=True, type=Path, help='the params file to write')
    parser.add_argument('--report', type=Path, default=None, metavar='DIR',
                        help='write fit_report.txt, fit_report.json and figures here')
    parser.add_argument('--params-file', action='append', default=[], type=Path,
                        metavar='FILE', help='base model read after config/ (repeatable)')
    parser.add_argument('--holdout', type=float, default=0.25,
                        help='share of each bag held out for the free-run check (0..1)')
    parser.add_argument('--horizon', type=float, default=simulation_fit.HORIZON,
                        help='s, length of the free-run windows')
    parser.add_argument('--free', nargs='+', action='extend', default=[], metavar='NAME',
                        help='also free these parameters: ' + ', '.join(
                            row.key for row in P.TABLE if not row.free))
    parser.add_argument('--fix', nargs='+', action='extend', default=[], type=_assignment,
                        metavar='NAME=VALUE', help='fix a parameter at a value')
    parser.add_argument('--namespace', default=None, help="the axis' namespace in the bags")
    parser.add_argument('--commands-only', action='store_true',
                        help='ignore valve/applied: take the command answering each sample '
                             'as the voltage applied over the next period')
    args = parser.parse_args(argv)
    if not 0.0 <= args.holdout < 1.0:
        parser.error(f'--holdout must be in [0, 1), got {args.holdout:g}')
    if not args.horizon > 0.0:
        parser.error(f'--horizon must be > 0 s, got {args.horizon:g}')
    for key in args.free:
        if key not in P.BY_KEY:
            parser.error(f'--free {key}: not identifiable (one of {", ".join(P.BY_KEY)})')
    for key, value in args.fix:
        if key not in P.BY_KEY and key != P.DELAY_KEY:
            parser.error(f'--fix {key}: not identifiable (one of {", ".join(P.BY_KEY)}, '
                         f'{P.DELAY_KEY})')
        if key == P.DELAY_KEY and (value != int(value) or value < 0):
            parser.error(f'--fix {key}: must be an integer >= 0, got {value:g}')
    for path in args.params_file:
        try:
            read_file(path)
        except ConfigError as exc:
            parser.error(f'--params-file: {exc}')
    if args.report is not None and args.report.exists() and not args.report.is_dir():
        parser.error(f'--report {args.report}: exists and is not a directory')
    return args


def base_parameters(files) -> AxisParameters:
    """The base model: plant_node's axis parameters from ``files``."""
    return AxisParameters.from_parameters(load_parameters('plant_node', files))


def identify(data: data_module.IdentificationData, holdout: float, base: AxisParameters,
             free, horizon: float = simulation_fit.HORIZON, fixed: dict | None = None,
             log=None) -> dict:
    """Both stages on ``data`` but its held-out part (the last ``holdout`` share of each
    bag, :func:`.data.held_out_mask`) and the free-run check on that part: a dict with the
    estimates per key (``parameters``: base, stage 1, stage 2 and their standard
    errors), the warnings, the correlation matrix, the free-run errors and the runtime;
    ``params`` (the identified AxisParameters) and ``offset`` (m) for the writers."""
    log = log or (lambda text: None)
    held_mask = data_module.held_out_mask(data, holdout)
    fit, held = data.take(~held_mask), data.take(held_mask)
    fixed = dict(fixed or {})
    base, _ = P.apply(base, fixed)
    free = [row.key for row in P.rows(free) if row.key not in fixed]
    timing, started = {}, time.perf_counter()
    log(f'stage 1: motion equation on {len(fit)} samples')
    motion = equation_fit.fit_motion(fit, base, free)
    delays = (int(fixed[P.DELAY_KEY]),) if P.DELAY_KEY in fixed else P.DELAY_GRID
    log(f'stage 1: pressure equations (transport delay {", ".join(map(str, delays))})')
    pressure = equation_fit.fit_pressures(fit, base, free, delays, start=motion.estimates)
    timing['stage_1_s'] = time.perf_counter() - started
    stage1 = {**motion.estimates, **pressure.estimates}
    stage1_se = {**motion.standard_errors, **pressure.standard_errors}
    log(f'stage 2: free-run fit of {len(free)} parameters, {horizon:g} s windows')
    second = simulation_fit.fit(fit, base, free, stage1, horizon)
    timing['stage_2_s'] = time.perf_counter() - started - timing['stage_1_s']
    params, offset = P.apply(base, second.estimates)
    params, adjusted = _initial_pressures_within_supply(params)
    checks = {}
    if len(held):
        checks = {name: simulation_fit.free_run_error(data, model, model_offset, horizon,
                                                      held_mask)
                  for name, model, model_offset in (('identified', params, offset),
                                                    ('base', base, 0.0))}
    timing['total_s'] = time.perf_counter() - started
    rows = []
    for key in free:
        row = P.BY_KEY[key]
        value, se = second.estimates[key], second.standard_errors[key]
        rows.append({'key': key, 'symbol': row.symbol, 'unit': row.unit, 'stage': row.stage,
                     'base': P.value_of(base, key), 'stage_1': stage1.get(key),
                     'stage_1_se': stage1_se.get(key), 'estimate': value,
                     'standard_error': se,
                     'relative_se': se / abs(value) if value else float('inf')})
    return {'sources': list(fit.source), 'period_s': fit.period,
            'samples': {'fit': len(fit), 'held_out': len(held)},
            'voltage_source': {'applied_share': data.applied_share(),
                               'applied_samples': int(np.sum(data.applied)),
                               'command_samples': int(np.sum(~data.applied))},
            'segments': {'fit': len(fit.segments()), 'held_out': len(held.segments())},
            'parameters': rows, 'transport_delay_samples': int(params.transport_delay_samples),
            'fixed': fixed,
            'correlation': {'keys': second.keys, 'matrix': second.correlation.tolist()},
            'warnings': motion.notes + pressure.notes + second.warnings + adjusted,
            'stage_1': {'motion_rms_N': motion.rms, 'motion_samples': motion.samples,
                        'pressure_rms_Pa_per_s': pressure.rms,
                        'pressure_samples': pressure.samples},
            'stage_2': {'windows': second.windows, 'nfev': second.nfev,
                        'message': second.message, 'success': second.success,
                        'rms_fit': second.rms,
                        'residual_scales': {'position_m': simulation_fit.POSITION_SCALE,
                                            'pressure_Pa': simulation_fit.PRESSURE_SCALE}},
            'held_out': checks, 'horizon_s': horizon, 'runtime_s': timing,
            'params': params, 'offset': offset if 'position_offset' in free else None}


def _initial_pressures_within_supply(params: AxisParameters) -> tuple:
    """(``params``, notes): a base initial pressure above the identified supply pressure
    (which AxisParameters refuses) moved to mid-way between p_atm and p_s."""
    notes, changes = [], {}
    middle = 0.5 * (params.atmospheric_pressure + params.supply_pressure)
    for name in ('initial_pressure_1', 'initial_pressure_2'):
        if getattr(params, name) > params.supply_pressure:
            changes[name] = middle
            notes.append(f'model.{name} = {getattr(params, name):g} Pa of the base lies above '
                         f'the identified supply pressure: written as {middle:g} Pa')
    return (dataclasses.replace(params, **changes) if changes else params), notes


def identified_values(result: dict) -> dict:
    """{axis key: value} of what ``result`` identified (the delay unless it was fixed)."""
    values = {r['key']: r['estimate'] for r in result['parameters'] if r['key'] in P.FIELDS}
    if P.DELAY_KEY not in result['fixed']:
        values[P.DELAY_KEY] = result['transport_delay_samples']
    return values


def main(argv: list[str] | None = None) -> int:
    """identify's command line (module docstring); returns the exit code."""
    started = time.perf_counter()
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        base = base_parameters(default_files() + list(args.params_file))
        data = data_module.load(args.bags, Topics(), args.namespace,
                                use_applied=not args.commands_only)
        held = data_module.held_out_mask(data, args.holdout)
    except (ConfigError, BagError, IdentificationError) as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    log = lambda text: print(f'{PROG}: {text}', flush=True)  # noqa: E731
    log(f'{len(data)} samples of {data.period * 1e3:g} ms from {len(args.bags)} bag(s), '
        f'{int(np.sum(~held))} to fit, {int(np.sum(held))} held out')
    free = list(P.DEFAULT_FREE) + [key for key in args.free if key not in P.DEFAULT_FREE]
    try:
        result = identify(data, args.holdout, base, free, args.horizon, dict(args.fix), log)
    except IdentificationError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    result['runtime_s']['with_reading_s'] = time.perf_counter() - started
    print(report.text(result))
    try:
        result['params'].validate()
        rig_file.write(args.out, result['params'],
                       identified_values(result),
                       {r['key']: r['standard_error'] for r in result['parameters']},
                       result['sources'], result['offset'])
    except ConfigError as exc:
        print(f'{PROG}: the identified axis is not valid: {exc}', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'{PROG}: cannot write {args.out}: {exc.strerror}', file=sys.stderr)
        return 2
    log(f'wrote {args.out}')
    if args.report is not None:
        paths = report.write(result, args.report)
        log(f'wrote {", ".join(str(p) for p in paths)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
