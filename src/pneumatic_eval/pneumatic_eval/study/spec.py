"""A study's SPEC.yaml, read and checked (ROS-free): :func:`load` -> :class:`Spec`.

    laws: [pid, fl, smc]             # names of the law registry (pneumatic_controllers.laws)
    trial:                           # reference_node's profile parameters (config/nodes.yaml
      profile: sine                  #   gives those not set here), plus:
      duration: 5.0                  # s simulated per trial
      period: 0.001                  # s per sample (optional, default 1 / plant_node.rate_hz)
      steady_state_after: 1.0        # s (optional, default evaluator_node's)
    trials_per_law: 300
    seed: 20261215                   # integer >= 0
    law_model: nominal               # nominal | true | both
    failure:                         # optional; the defaults below (docs/robustness.md)
      max_steady_error: 0.05         # m: steady |e| beyond this is a failure
      end_stop_penetration: 1.0e-4   # m: a position this far beyond an end stop is one
    distributions:                   # ROS names of config/axis.yaml's parameters only
      model.mass: {uniform: [4.0, 10.0]}
      model.viscous_friction: {uniform: [0.7, 1.3], relative: true}
      valve.transport_delay_samples: {choice: [0, 1, 2]}

A distribution is exactly one of ``uniform: [lo, hi]``, ``normal: [mean, sd]``,
``lognormal: [median, sigma]`` (ln X ~ N(ln median, sigma^2)), ``choice: [a, b, ...]``
(equally likely) or ``grid: [a, b, ...]`` (a full factorial of every grid parameter, cycled
over the trial indices: :mod:`.draws`); ``relative: true`` makes the drawn number a factor
of the nominal value. Which parameters may be drawn is read from
:data:`pneumatic_plant.axis_schema.AXIS_SCHEMA` when the spec is read: the plant's
parameters only, never the laws' gains. An integer parameter takes ``choice`` or ``grid``
of integers only.

Every problem is a :class:`SpecError` (a ConfigError) of one line naming the file and the
key; the CLI prints it and exits 2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from pneumatic_common import params as _params
from pneumatic_common.params import ConfigError

#: The distribution kinds and what their list holds.
KINDS = {
    'uniform': '[lo, hi] with lo <= hi',
    'normal': '[mean, sd] with sd >= 0',
    'lognormal': '[median, sigma] with median > 0 and sigma >= 0',
    'choice': 'a non-empty list of numbers',
    'grid': 'a non-empty list of numbers',
}
LAW_MODELS = ('nominal', 'true', 'both')
TOP_KEYS = ('laws', 'trial', 'trials_per_law', 'seed', 'law_model', 'failure',
            'distributions')
REQUIRED = ('laws', 'trial', 'trials_per_law', 'seed', 'distributions')
#: The failure bounds (m) and their defaults (docs/robustness.md, "Failure").
FAILURE_DEFAULTS = {'max_steady_error': 0.05, 'end_stop_penetration': 1.0e-4}
#: Keys of ``trial`` that are not reference_node parameters.
TRIAL_KEYS = ('duration', 'period', 'steady_state_after')


class SpecError(ConfigError):
    """SPEC.yaml is unusable; the message names the file and the key."""


@dataclass(frozen=True)
class Distribution:
    """One drawn parameter: ``name`` (ROS name), ``kind`` (:data:`KINDS`), ``args`` (the
    list), ``relative`` (a factor of the nominal value), ``integer`` (an int parameter)."""

    name: str
    kind: str
    args: tuple
    relative: bool = False
    integer: bool = False


@dataclass(frozen=True)
class Spec:
    """A checked SPEC.yaml. ``trial`` holds the spec's own ``trial`` keys (profile
    parameters and :data:`TRIAL_KEYS`), unmerged: :mod:`.cli` completes it from config/."""

    path: str
    laws: tuple
    trial: dict
    trials_per_law: int
    seed: int
    law_model: str
    failure: dict
    distributions: tuple

    @property
    def modes(self) -> tuple:
        """The law models run: ('nominal',), ('true',) or both."""
        return ('nominal', 'true') if self.law_model == 'both' else (self.law_model,)

    def canonical(self) -> dict:
        """The spec as plain data (what the study's hash covers, but trials_per_law, laws
        and law_model, which a resumed study may change)."""
        return {
            'trial': {k: (list(v) if isinstance(v, (list, tuple)) else v)
                      for k, v in sorted(self.trial.items())},
            'seed': self.seed, 'failure': dict(sorted(self.failure.items())),
            'distributions': [{'name': d.name, 'kind': d.kind, 'args': list(d.args),
                               'relative': d.relative} for d in self.distributions],
        }


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(
        value)


def _integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def load(path: str | Path, laws_installed: tuple | None = None, schema=None) -> Spec:
    """Read and check SPEC.yaml.

    :param laws_installed: the law names allowed (default: the registry's,
        :func:`pneumatic_controllers.laws.names`).
    :param schema: the axis schema (default :data:`pneumatic_plant.axis_schema.AXIS_SCHEMA`,
        read now: parameters added to the plant are drawable at once).
    :raises SpecError: naming the file and the key.
    """
    path = Path(path)
    try:
        document = yaml.load(path.read_text(), Loader=_params._Loader)
    except OSError as exc:
        raise SpecError(f'cannot read the spec {path}: {exc.strerror}') from exc
    except UnicodeDecodeError as exc:
        raise SpecError(f'the spec {path} is not text: {exc.reason}') from exc
    except yaml.YAMLError as exc:
        raise SpecError(f'the spec {path} is not valid YAML: '
                        f'{_params._yaml_problem(exc)}') from exc
    return parse(document, str(path), laws_installed, schema)


def parse(document: Any, where: str = 'SPEC', laws_installed: tuple | None = None,
          schema=None) -> Spec:
    """:func:`load` on an already parsed document (``where`` names it in messages)."""
    if laws_installed is None:
        from pneumatic_controllers import laws
        laws_installed = laws.names()
    if schema is None:
        from pneumatic_plant.axis_schema import AXIS_SCHEMA as schema

    def fail(key, why):
        raise SpecError(f'{where}: key "{key}": {why}')

    if not isinstance(document, dict):
        raise SpecError(f'{where}: expected a mapping with the keys {", ".join(REQUIRED)}')
    for key in document:
        if key not in TOP_KEYS:
            fail(key, f'unknown key; the keys are {", ".join(TOP_KEYS)}')
    for key in REQUIRED:
        if key not in document:
            fail(key, 'is missing')
    return Spec(where, _laws(document['laws'], laws_installed, fail),
                _trial(document['trial'], fail),
                _count(document['trials_per_law'], 'trials_per_law', 1, fail),
                _count(document['seed'], 'seed', 0, fail),
                _law_model(document.get('law_model', 'nominal'), fail),
                _failure(document.get('failure') or {}, fail),
                _distributions(document['distributions'], schema, fail))


def _laws(value, installed, fail):
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        fail('laws', 'must be a non-empty list of law names')
    unknown = [v for v in value if v not in installed]
    if unknown:
        fail('laws', f'no such law {", ".join(unknown)}; installed laws: '
                     f'{", ".join(installed) or "none"}')
    if len(set(value)) != len(value):
        fail('laws', 'names a law twice')
    return tuple(value)


def _count(value, key, lowest, fail):
    if not _integer(value) or value < lowest:
        fail(key, f'must be an integer >= {lowest}, got {value!r}')
    return value


def _law_model(value, fail):
    if value not in LAW_MODELS:
        fail('law_model', f'must be one of {", ".join(LAW_MODELS)}, got {value!r}')
    return value


def _trial(value, fail):
    if not isinstance(value, dict):
        fail('trial', 'must be a mapping (profile parameters, duration)')
    if 'duration' not in value:
        fail('trial.duration', 'is missing (s simulated per trial)')
    for key in TRIAL_KEYS:
        if key in value and not (_number(value[key]) and value[key] > 0):
            fail(f'trial.{key}', f'must be a number > 0 s, got {value[key]!r}')
    from pneumatic_controllers.profiles import SCHEMA
    allowed = set(TRIAL_KEYS) | set(SCHEMA.names()) | {'step_positions'}
    for key in value:
        if key not in allowed:
            fail(f'trial.{key}', 'unknown; a trial takes duration, period, '
                                 'steady_state_after and reference_node\'s profile parameters '
                                 f'({", ".join(SCHEMA.names())}, step_positions)')
    return {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}


def _failure(value, fail):
    if not isinstance(value, dict):
        fail('failure', 'must be a mapping of ' + ', '.join(FAILURE_DEFAULTS))
    bounds = dict(FAILURE_DEFAULTS)
    for key, bound in value.items():
        if key not in FAILURE_DEFAULTS:
            fail(f'failure.{key}', 'unknown; the keys are ' + ', '.join(FAILURE_DEFAULTS))
        if not (_number(bound) and bound > 0):
            fail(f'failure.{key}', f'must be a number > 0 m, got {bound!r}')
        bounds[key] = float(bound)
    return bounds


def _distributions(value, schema, fail):
    if not isinstance(value, dict):
        fail('distributions', 'must be a mapping {parameter: {kind: [...]}}')
    return tuple(_distribution(name, body, schema, fail)
                 for name, body in sorted(value.items()))


def _distribution(name, body, schema, fail):
    key = f'distributions.{name}'
    if name not in schema:
        fail(key, 'not a parameter of the plant (config/axis.yaml); drawable: '
                  + ', '.join(schema.names()))
    if not isinstance(body, dict):
        fail(key, 'must be a mapping such as {uniform: [lo, hi]}')
    kinds = [k for k in body if k in KINDS]
    others = [k for k in body if k not in KINDS and k != 'relative']
    if others or len(kinds) != 1:
        fail(key, 'must hold exactly one of ' + ', '.join(KINDS) + ' (and optionally '
                  f'relative: true), got {", ".join(map(str, body)) or "nothing"}')
    kind = kinds[0]
    relative = body.get('relative', False)
    if not isinstance(relative, bool):
        fail(f'{key}.relative', f'must be true or false, got {relative!r}')
    args = body[kind]
    if not isinstance(args, list) or not args or not all(_number(a) for a in args):
        fail(f'{key}.{kind}', f'must be {KINDS[kind]}, got {args!r}')
    integer = schema[name].type == 'int'
    if kind in ('uniform', 'normal', 'lognormal'):
        if len(args) != 2:
            fail(f'{key}.{kind}', f'must be {KINDS[kind]}, got {args!r}')
        a, b = args
        if (kind == 'uniform' and not a <= b) or (kind != 'uniform' and b < 0) or (
                kind == 'lognormal' and not a > 0):
            fail(f'{key}.{kind}', f'must be {KINDS[kind]}, got {args!r}')
        if integer:
            fail(key, f'an integer parameter: use choice or grid of integers, not {kind}')
    elif integer and not all(_integer(a) for a in args):
        fail(f'{key}.{kind}', f'an integer parameter: the values must be integers, got {args!r}')
    if integer and relative:
        fail(f'{key}.relative', 'an integer parameter cannot be drawn relative')
    if kind == 'grid' and len(set(args)) != len(args):
        fail(f'{key}.grid', f'repeats a value: {args!r}')
    return Distribution(name, kind, tuple(args), relative, integer)
