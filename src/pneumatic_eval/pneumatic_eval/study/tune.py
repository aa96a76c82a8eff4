"""tune: a law's gains tuned against a study's distribution of plants (docs/robustness.md).

    ros2 run pneumatic_eval tune SPEC.yaml --law smc --out gains.yaml [--objective mean|p95]
        [--trials 30] [--gains lambda,k_s,phi] [--bounds NAME=LO:HI ...] [--bound-factor 4]
        [--maxiter 12] [--popsize 8] [--seed N] [--workers N] [--scheduler tcp://HOST:8786]
        [--params-file FILE ...] [--no-progress]

The objective of a gain vector is computed on the same ``--trials`` draws of SPEC.yaml's
distributions for every candidate (common random numbers: trials 0..N-1 of the study, the
law keeping the nominal model), each trial run by :func:`.trial.run_trial`::

    J = mean or p95 of I(e,u) over the trials that did not fail
        + saturation_weight * mean saturation share + failure_weight * failed share

(a trial that failed counts in the failure term only; all failed: J = 2 * failure_weight).
The search is scipy.optimize.differential_evolution: seeded (``--seed``, default the spec's),
box bounds, the starting gains in its first population (so the result is never worse than
them on these draws), no local polish; its ``workers=`` takes a map-like callable, so each
generation's population is evaluated in parallel on the study's engine (a local Dask cluster,
``--workers N`` processes, or ``--scheduler``; ``--workers 0``: in this process).

Bounds per gain: ``--bounds NAME=LO:HI``, else the law schema's two-sided range where it
gives one, else [nominal / F, nominal * F] with F = ``--bound-factor`` (a list parameter
such as fl's ``poles``: per element), cut to the schema's one-sided limits. A range of one
sign is searched on a log scale. Default gains: :data:`DEFAULT_GAINS`; another law needs
``--gains``.

Writes ``--out`` as a ROS 2 parameter file holding the tuned gains for the law's node
(``<law>_node: ros__parameters: ...``): ``--params-file gains.yaml`` of the controller node,
of compare or of study. Exit codes: 0 written; 1 the engine failed; 2 bad options, spec or
configuration; 130 interrupted (nothing written).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from pneumatic_common.params import ConfigError, default_files, read_file
from pneumatic_controllers import laws

from .cli import add_engine_options

PROG = 'tune'
#: The gains tuned by default per law (its section's parameter names).
DEFAULT_GAINS = {'pid': ('p', 'i', 'd'), 'fl': ('poles',), 'smc': ('lambda', 'k_s', 'phi')}
BOUND_FACTOR = 4.0                # nominal / F .. nominal * F where the schema gives no range
SATURATION_WEIGHT = 0.002         # objective units (those of I(e,u), m) per unit saturation share
FAILURE_WEIGHT = 1.0              # objective units per unit failed share (~100x a nominal I)
STATISTICS = ('mean', 'p95')


@dataclasses.dataclass(frozen=True)
class Dimension:
    """One searched number: parameter ``name`` (element ``element`` of a list parameter, or
    None), its range [lo, hi] and start value ``nominal``; ``log``: searched as log |x|."""

    name: str
    element: Optional[int]
    lo: float
    hi: float
    nominal: float

    @property
    def log(self) -> bool:
        return self.lo * self.hi > 0.0

    @property
    def label(self) -> str:
        return self.name if self.element is None else f'{self.name}[{self.element}]'

    def to_search(self, value: float) -> float:
        return math.log(abs(value)) if self.log else value

    def from_search(self, z: float) -> float:
        return math.copysign(math.exp(z), self.lo) if self.log else z

    def search_bounds(self) -> tuple:
        a, b = self.to_search(self.lo), self.to_search(self.hi)
        return (min(a, b), max(a, b))


def dimensions(law: str, values: dict, gains: Sequence[str], explicit: dict,
               factor: float = BOUND_FACTOR) -> list:
    """The searched numbers of ``gains`` (module docstring, "Bounds").

    :param values: the law's flat parameters (config/ and the --params-file's).
    :param explicit: {name or name[i]: (lo, hi)} from ``--bounds``.
    :raises ConfigError: a gain the law does not have, not a number, or with no usable range.
    """
    schema = laws.schema(laws.load(law))
    out = []
    for name in gains:
        if name not in values:
            own = schema.names() if schema is not None else sorted(values)
            raise ConfigError(f'--gains: law {law} has no parameter "{name}" (its own: '
                              f'{", ".join(own)})')
        value = values[name]
        elements = list(enumerate(value)) if isinstance(value, (list, tuple)) else [(None, value)]
        param = schema[name] if schema is not None and name in schema else None
        for element, nominal in elements:
            if isinstance(nominal, bool) or not isinstance(nominal, (int, float)):
                raise ConfigError(f'--gains: parameter "{name}" = {value!r} is not a number')
            label = name if element is None else f'{name}[{element}]'
            lo, hi = _range(label, float(nominal), param, explicit, factor)
            out.append(Dimension(name, element, lo, hi, float(nominal)))
    return out


def _range(label, nominal, param, explicit, factor):
    if label in explicit:
        lo, hi = explicit[label]
    elif param is not None and param.bounds is not None:
        lo, hi = (float(b) for b in param.bounds)
    elif nominal == 0.0:
        raise ConfigError(f'gain {label} is 0: a factor around it is no range; give '
                          f'--bounds {label}=LO:HI')
    else:
        lo, hi = sorted((nominal / factor, nominal * factor))
        if param is not None:
            lower = [v for v in (param.gt, param.gt_eq) if v is not None]
            upper = [v for v in (param.lt, param.lt_eq) if v is not None]
            lo = max([lo] + [float(v) for v in lower])
            hi = min([hi] + [float(v) for v in upper])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f'gain {label}: range [{lo:g}, {hi:g}] is empty')
    if not lo <= nominal <= hi:
        raise ConfigError(f'gain {label}: the starting value {nominal:g} lies outside '
                          f'[{lo:g}, {hi:g}]')
    return lo, hi


def gain_values(dims: Sequence[Dimension], x: Sequence[float], values: dict) -> dict:
    """{parameter: value} of the searched vector ``x`` (lists rebuilt from their elements)."""
    out = {}
    for dim, z in zip(dims, x):
        number = dim.from_search(float(z))
        if dim.element is None:
            out[dim.name] = number
        else:
            current = out.setdefault(dim.name, list(values[dim.name]))
            current[dim.element] = number
    return out


def score(rows: Sequence[dict], statistic: str, saturation_weight: float = SATURATION_WEIGHT,
          failure_weight: float = FAILURE_WEIGHT) -> dict:
    """{objective, statistic_value, saturation_share, failed, trials} of a candidate's rows
    (module docstring)."""
    failed = [bool(r['failed']) or not math.isfinite(r['I_eu']) for r in rows]
    good = np.array([r['I_eu'] for r, f in zip(rows, failed) if not f], dtype=float)
    saturation = np.array([r['saturation_share'] for r in rows], dtype=float)
    saturation = float(np.mean(saturation[np.isfinite(saturation)])) if np.isfinite(
        saturation).any() else 1.0
    share = sum(failed) / len(rows)
    if good.size == 0:
        value = math.nan
        objective = 2.0 * failure_weight
    else:
        value = float(np.mean(good) if statistic == 'mean' else np.percentile(good, 95))
        objective = value + saturation_weight * saturation + failure_weight * share
    return {'objective': objective, 'statistic_value': value, 'saturation_share': saturation,
            'failed': sum(failed), 'trials': len(rows)}


class Objective:
    """J of a searched vector (picklable: it travels to the workers with the tasks)."""

    def __init__(self, tasks, dims, values, statistic, saturation_weight, failure_weight):
        self.tasks, self.dims, self.values = list(tasks), list(dims), dict(values)
        self.statistic = statistic
        self.weights = (saturation_weight, failure_weight)

    def rows(self, x) -> list:
        from .trial import run_trial
        override = gain_values(self.dims, x, self.values)
        rows = []
        for task in self.tasks:
            values = dict(task.law_values)
            values.update({k: tuple(v) if isinstance(v, list) else v
                           for k, v in override.items()})
            rows.append(run_trial(dataclasses.replace(task, law_values=tuple(sorted(
                values.items())))))
        return rows

    def details(self, x) -> dict:
        return score(self.rows(x), self.statistic, *self.weights)

    def __call__(self, x) -> float:
        return self.details(x)['objective']


def tune(objective: Objective, mapper: Callable, maxiter: int, popsize: int, seed: int,
         on_generation: Optional[Callable[[], None]] = None):
    """differential_evolution over ``objective``'s dimensions from its nominal gains;
    ``mapper(func, items)`` evaluates each population. Returns scipy's OptimizeResult."""
    from scipy.optimize import differential_evolution
    dims = objective.dims
    x0 = [d.to_search(d.nominal) for d in dims]

    def callback(intermediate_result):
        if on_generation is not None:
            on_generation()
    return differential_evolution(
        objective, [d.search_bounds() for d in dims], x0=x0, seed=seed, maxiter=maxiter,
        popsize=popsize, init='latinhypercube', polish=False, updating='deferred',
        workers=mapper, callback=callback, tol=0.0)


def write_params(path: Path, law: str, gains: dict, header: Sequence[str]) -> None:
    """The gains as a ROS 2 parameter file for the law's node, written atomically."""
    import yaml
    body = {laws.node_name(law): {'ros__parameters': {
        k: [float(x) for x in v] if isinstance(v, (list, tuple)) else float(v)
        for k, v in gains.items()}}}
    text = ''.join(f'# {line}\n' for line in header) + yaml.safe_dump(
        body, default_flow_style=False, sort_keys=False)
    path = Path(path)
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text)
    os.replace(tmp, path)


# -- the command line -----------------------------------------------------------------------

def _bounds(items) -> dict:
    out = {}
    for item in items:
        name, _, rng = item.partition('=')
        lo, _, hi = rng.partition(':')
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise argparse.ArgumentTypeError(f'--bounds {item!r}: expected NAME=LO:HI') from None
    return out


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('spec', type=Path, help="the study spec whose distributions the gains "
                                                "are tuned against (config/study.yaml)")
    parser.add_argument('--law', required=True, help='a law of the registry: '
                        + ', '.join(laws.names()))
    parser.add_argument('--out', required=True, type=Path, help='the parameter file written')
    parser.add_argument('--objective', choices=STATISTICS, default='mean',
                        help='statistic of I(e,u) over the trials (default mean)')
    parser.add_argument('--trials', type=int, default=30,
                        help='draws of the spec per candidate, the same for all (default 30)')
    parser.add_argument('--gains', default=None,
                        help='comma-separated parameters to tune (default per law: '
                             + '; '.join(f'{k}: {",".join(v)}' for k, v in DEFAULT_GAINS.items())
                             + ')')
    parser.add_argument('--bounds', action='append', default=[], metavar='NAME=LO:HI',
                        help='range of one gain (a list element as name[i]); repeatable')
    parser.add_argument('--bound-factor', type=float, default=BOUND_FACTOR,
                        help=f'range nominal/F..nominal*F otherwise (default {BOUND_FACTOR:g})')
    parser.add_argument('--maxiter', type=int, default=12, help='generations (default 12)')
    parser.add_argument('--popsize', type=int, default=8,
                        help='population per gain (scipy popsize, default 8)')
    parser.add_argument('--seed', type=int, default=None, help="default: the spec's seed")
    parser.add_argument('--saturation-weight', type=float, default=SATURATION_WEIGHT)
    parser.add_argument('--failure-weight', type=float, default=FAILURE_WEIGHT)
    add_engine_options(parser, "read after config/ (the nominal model, the law's starting "
                               'gains; repeatable)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = parser.parse_args(argv)
    if args.law not in laws.names():
        parser.error(f'--law {args.law!r}: installed laws: {laws.describe_installed()}')
    if args.trials < 1 or args.maxiter < 0 or args.popsize < 1:
        parser.error('--trials and --popsize must be >= 1, --maxiter >= 0')
    if not args.bound_factor > 1.0:
        parser.error('--bound-factor must be > 1')
    if args.workers is not None and args.workers < 0:
        parser.error('--workers must be >= 0')
    if args.workers == 0 and args.scheduler:
        parser.error('--workers 0 runs in this process: not with --scheduler')
    gains = args.gains.split(',') if args.gains else DEFAULT_GAINS.get(args.law)
    if not gains:
        parser.error(f'--gains: law {args.law} has no default gains to tune; name them')
    args.gains = [g.strip() for g in gains if g.strip()]
    try:
        args.bounds = _bounds(args.bounds)
    except argparse.ArgumentTypeError as exc:
        parser.error(str(exc))
    for path in args.params_file:
        try:
            read_file(path)
        except ConfigError as exc:
            parser.error(f'--params-file: {exc}')
    return args


def tuning_tasks(spec_path: Path, law: str, trials: int, files) -> tuple:
    """(spec, the law's trial tasks 0..trials-1 in the nominal model, its values)."""
    from . import cli, results, spec as spec_module
    spec = dataclasses.replace(spec_module.load(spec_path), laws=(law,), law_model='nominal',
                               trials_per_law=trials)
    settings, law_values = cli.settings_of(spec, files)
    common = results.study_hash(spec, settings)
    hashes = {law: results.law_hash(common, law, law_values[law])}
    tasks = cli.make_tasks(spec, settings, law_values, hashes)
    return spec, tasks, {k: list(v) if isinstance(v, tuple) else v
                         for k, v in law_values[law]}


def _terminate(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """tune's command line (module docstring); returns the exit code."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    started = time.monotonic()
    try:
        spec, tasks, values = tuning_tasks(args.spec, args.law, args.trials,
                                           default_files() + list(args.params_file))
        dims = dimensions(args.law, values, args.gains, args.bounds, args.bound_factor)
    except ConfigError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    objective = Objective(tasks, dims, values, args.objective, args.saturation_weight,
                          args.failure_weight)
    seed = spec.seed if args.seed is None else args.seed
    print(f'{PROG}: {args.law}, {args.objective} of I(e,u) over {len(tasks)} draws of '
          f'{args.spec}; ' + ', '.join(f'{d.label} in [{d.lo:.4g}, {d.hi:.4g}] from '
                                       f'{d.nominal:.4g}' for d in dims), flush=True)
    before = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _run(args, objective, dims, values, seed, started)
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted; {args.out} not written', file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, before)


def _run(args, objective, dims, values, seed, started) -> int:
    from tqdm import tqdm

    from .engine import Engine, EngineError
    engine = None
    try:
        if args.workers != 0:
            engine = Engine(workers=args.workers, scheduler=args.scheduler)
            mapper = engine.map
        else:
            mapper = lambda fn, items: list(map(fn, items))      # noqa: E731
        x0 = [d.to_search(d.nominal) for d in dims]
        start = score(mapper(objective.rows, [x0])[0], args.objective,
                      *objective.weights)
        with tqdm(total=args.maxiter, unit='generation', file=sys.stderr,
                  disable=args.no_progress) as bar:
            result = tune(objective, mapper, args.maxiter, args.popsize, seed, bar.update)
        best = score(mapper(objective.rows, [list(result.x)])[0], args.objective,
                     *objective.weights)
    except EngineError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 1
    finally:
        if engine is not None:
            engine.close()
    if best['objective'] > start['objective']:       # cannot happen: x0 is in the population
        best, result.x = start, x0
    gains = gain_values(dims, result.x, values)
    header = [f'{args.law} gains tuned by: ros2 run pneumatic_eval tune {args.spec} '
              f'--law {args.law} --objective {args.objective} --trials {args.trials} '
              f'--seed {seed}',
              f'objective {best["objective"]:.6g} (start {start["objective"]:.6g}); '
              f'{args.objective} I(e,u) {best["statistic_value"]:.6g} (start '
              f'{start["statistic_value"]:.6g}); failed {best["failed"]}/{best["trials"]} '
              f'(start {start["failed"]}); saturation {best["saturation_share"]:.4f} (start '
              f'{start["saturation_share"]:.4f}); {result.nfev} evaluations']
    write_params(args.out, args.law, gains, header)
    print(f'{PROG}: {header[1]}')
    print(f'{PROG}: ' + ', '.join(f'{k} = {v}' for k, v in gains.items()))
    print(f'{PROG}: wrote {args.out} (--params-file for {laws.node_name(args.law)}) in '
          f'{time.monotonic() - started:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
