"""One trial of a study: a law against one drawn plant, without ROS -> one result row.

:class:`TrialTask` carries everything a worker needs (on another machine too: the nominal
parameter values travel with it, not the path of a config file); :func:`run_trial` runs
it and returns the row (:data:`ROW_COLUMNS` and a ``draw.<ROS name>`` column per drawn
parameter). The loop is :func:`pneumatic_eval.fast_loop.run_fast` when the law has a fast
kernel (:func:`pneumatic_controllers.laws.fast_kernel`), else
:func:`pneumatic_eval.closed_loop.run`.

The metrics are :func:`pneumatic_eval.metrics.trial_metrics` with the *nominal* valve
(config/axis.yaml's voltage_max and conductance_max, not the drawn C_max): u in I(e,u) is
then the same function of the commanded voltage in every trial, so values are comparable
across draws.

Failure (``failed`` True, ``failure`` its kind, ``reason`` in words), checked in this order:

* ``invalid_parameters``: the drawn set is not a valid plant (AxisParameters.validate);
* ``law_error``: the law cannot be built (mode ``true``: it refuses the drawn model,
  a ConfigError, ArithmeticError or ValueError);
* ``numerical_error``: the law or the loop raised an ArithmeticError or ValueError (a
  division by zero, a math domain error, ...; the type and message are the reason). Any
  other exception is a defect, not a result, and stops the study;
* ``non_finite``: a position or a command is NaN or infinite;
* ``law_invalid``: the law flagged an update invalid (non-finite inputs or result: it
  then sent 0 V);
* ``end_stop``: the piston went more than ``end_stop_penetration`` m beyond an end stop
  (a static contact at full supply force penetrates about 3 um at the default 1e8 N/m
  stiffness, so 0.1 mm means an impact);
* ``error_bound``: the steady max |e| (from ``steady_state_after`` on) exceeds
  ``max_steady_error`` m (0.05 m: ten times PID's nominal error: the law has lost the
  reference).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pneumatic_common.params import ConfigError
from pneumatic_controllers import laws, profiles
from pneumatic_plant import model
from pneumatic_plant.model import AxisParameters

from .. import closed_loop
from ..metrics import trial_metrics
from . import draws

#: The metrics of pneumatic_eval.metrics a row holds (SI, named as in METRICS).
METRIC_COLUMNS = ('I_eu', 'rms_error_m', 'max_abs_error_m', 'steady_max_abs_error_m',
                  'rms_voltage_v', 'max_abs_voltage_v')
#: Every row's columns but the drawn values, with their Arrow type names.
ROW_COLUMNS = (
    ('law', 'string'), ('mode', 'string'), ('trial', 'int64'), ('spec_hash', 'string'),
    ('noise_seed', 'int64'),
    *((name, 'float64') for name in METRIC_COLUMNS),
    ('saturation_share', 'float64'), ('force_ratio', 'float64'), ('failed', 'bool'),
    ('failure', 'string'),
    ('reason', 'string'), ('loop', 'string'), ('wall_time_s', 'float64'),
)
DRAW_PREFIX = 'draw.'
#: What a law or the loop raises when it breaks down numerically on a draw: a failed trial.
#: Any other exception is a defect, not a result: it stops the study (exit 1).
NUMERICAL = (ArithmeticError, ValueError)


@dataclass(frozen=True)
class TrialSettings:
    """What every trial of a study shares. ``profile``: reference_node's profile values
    ((name, value) pairs); ``duration``, ``period``, ``steady_state_after`` in s;
    ``nominal``: the plant's flat parameter values (config/ and --params-file) as pairs;
    ``max_steady_error``, ``end_stop_penetration`` in m (the failure bounds)."""

    profile: tuple
    duration: float
    period: float
    steady_state_after: float
    nominal: tuple
    max_steady_error: float
    end_stop_penetration: float


@dataclass(frozen=True)
class TrialTask:
    """One trial: ``law`` (registry name) in ``mode`` ('nominal': the law keeps the nominal
    model; 'true': it is given the drawn one) against trial ``index``'s plant ``draw``
    ((ROS name, value) pairs), sensor noise seeded by ``noise_seed``. ``law_values``: the
    law's flat parameters (its section, ``/**`` and config/axis.yaml) as pairs;
    ``spec_hash``: the study's hash for this law (:mod:`.results`)."""

    law: str
    index: int
    mode: str
    draw: tuple
    noise_seed: int
    settings: TrialSettings
    law_values: tuple
    spec_hash: str

    @property
    def key(self) -> tuple:
        """(law, mode, index): the row's key."""
        return (self.law, self.mode, self.index)


def _flat(pairs) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in pairs}


def build_law(task: TrialTask):
    """The task's law: its nominal values, with the drawn model in mode 'true'."""
    values = _flat(task.law_values)
    if task.mode == 'true':
        values.update(dict(task.draw))
    return laws.build(task.law, values)


def _loop(law):
    """(run function, name) for ``law``: the compiled loop when it has a fast kernel
    (:func:`pneumatic_controllers.laws.fast_kernel`), else the Python loop."""
    if laws.fast_kernel(law) is not None:
        from .. import fast_loop
        return fast_loop.run_fast, 'fast'
    return closed_loop.run, 'python'


def _simulate(run, law, profile, plant, settings, seed):
    # Samples at 0, T, ..., duration inclusive: the trial the recorder cuts (its end stamp
    # is recorded), so a study's nominal point gives make demo's figures.
    return run(law, profile, plant, settings.duration + settings.period,
               period=settings.period, seed=seed)


def empty_row(task: TrialTask) -> dict:
    """The task's row before it runs: its key, draw and NaN metrics."""
    row = {'law': task.law, 'mode': task.mode, 'trial': task.index,
           'spec_hash': task.spec_hash, 'noise_seed': task.noise_seed,
           **{name: float('nan') for name in METRIC_COLUMNS},
           'saturation_share': float('nan'), 'force_ratio': float('nan'), 'failed': False,
           'failure': '', 'reason': '',
           'loop': '', 'wall_time_s': float('nan')}
    row.update({DRAW_PREFIX + name: value for name, value in task.draw})
    return row


def simulate(task: TrialTask, keep: bool = False):
    """Run ``task``: (row, the LoopResult or None). ``keep``: return the trajectory too
    (figures re-run a trial this way)."""
    start = time.perf_counter()
    row = empty_row(task)

    def failed(kind, why, result=None):
        row.update(failed=True, failure=kind, reason=why,
                   wall_time_s=time.perf_counter() - start)
        return row, result if keep else None

    settings = task.settings
    nominal = _flat(settings.nominal)
    try:
        plant = draws.plant(nominal, dict(task.draw))
    except ConfigError as exc:
        return failed('invalid_parameters', str(exc))
    try:
        law = build_law(task)
        run, row['loop'] = _loop(law)
    except ConfigError as exc:
        return failed('law_error', str(exc))
    except NUMERICAL as exc:     # a law's factory cannot take the drawn model
        return failed('law_error', f'{type(exc).__name__}: {exc}')
    profile = profiles.from_parameters(_flat(settings.profile))
    row['force_ratio'] = force_ratio(plant, profile, settings)
    try:
        with np.errstate(all='ignore'):
            result = _simulate(run, law, profile, plant, settings, task.noise_seed)
    except NUMERICAL as exc:     # the law or the plant broke down on this draw
        return failed('numerical_error', f'{type(exc).__name__}: {exc}')
    valve = AxisParameters.from_parameters(nominal).valve
    stamps = np.round(np.asarray(result.t) * 1e9).astype(np.int64)
    with np.errstate(all='ignore'):
        metrics = trial_metrics(stamps, result.y, result.y_d, result.voltage, valve,
                                steady_state_after=settings.steady_state_after)
    row.update({name: float(getattr(metrics, name)) for name in METRIC_COLUMNS})
    row['saturation_share'] = saturation_share(result, valve.voltage_max)
    row['wall_time_s'] = time.perf_counter() - start
    kind, why = failure(result, plant, metrics, settings)
    if kind:
        return failed(kind, why, result)
    return row, result if keep else None


#: Reference samples :func:`force_ratio` evaluates at most (evenly spaced over the trial).
FORCE_SAMPLES = 400


def force_ratio(plant: AxisParameters, profile, settings: TrialSettings) -> float:
    """The peak force the reference needs per the largest the drawn plant can give, in its
    direction: max over t of (M ddy_d + friction(dy_d)) / F_max, F_max the pneumatic force
    with one chamber at supply and the other at atmosphere (eq. 3). Above 1 no law can
    follow the reference on this plant (the valve's flow limit comes on top)."""
    push = model.pneumatic_force(plant, plant.supply_pressure, plant.atmospheric_pressure)
    pull = -model.pneumatic_force(plant, plant.atmospheric_pressure, plant.supply_pressure)
    steps = max(1, int(round(settings.duration / settings.period)))
    worst = 0.0
    for k in np.linspace(0, steps - 1, min(steps, FORCE_SAMPLES)):
        _, velocity, acceleration, _ = profile.evaluate(float(k) * settings.period)
        need = plant.mass * acceleration + model.friction_force(plant, velocity)
        worst = max(worst, need / push if need > 0 else -need / pull)
    return worst


def saturation_share(result, voltage_max: float) -> float:
    """Share of the samples at which the law's output was at its limit: its own
    ``saturated`` term where the loop reports it, else |V| >= voltage_max."""
    saturated = result.terms.get('saturated') if isinstance(result.terms, dict) else None
    if saturated is not None and len(saturated):
        return float(np.mean(np.asarray(saturated) > 0.5))
    voltage = np.abs(np.asarray(result.voltage))
    return float(np.mean(voltage >= voltage_max * (1.0 - 1e-12))) if voltage.size else 0.0


def failure(result, plant: AxisParameters, metrics, settings: TrialSettings):
    """(kind, reason) of the first failure of a finished trial (module docstring), or
    ('', '')."""
    y, voltage = np.asarray(result.y), np.asarray(result.voltage)
    if getattr(result, 'failure', None):
        return 'non_finite', str(result.failure)
    bad = ~(np.isfinite(y) & np.isfinite(voltage))
    if bad.any():
        k = int(np.argmax(bad))
        return 'non_finite', (f'non-finite position or command from t = {result.t[k]:.3f} s '
                              f'(y = {y[k]!r}, V = {voltage[k]!r})')
    invalid = result.terms.get('invalid') if isinstance(result.terms, dict) else None
    if invalid is not None and np.any(np.asarray(invalid) > 0.5):
        k = int(np.argmax(np.asarray(invalid) > 0.5))
        return 'law_invalid', (f'the law flagged {int(np.sum(np.asarray(invalid) > 0.5))} '
                               f'update(s) invalid, the first at t = {result.t[k]:.3f} s')
    depth = settings.end_stop_penetration
    beyond = np.maximum(-y, y - plant.stroke)
    if beyond.max() > depth:
        k = int(np.argmax(beyond))
        return 'end_stop', (f'the piston went {beyond[k] * 1e3:.3g} mm into an end stop at '
                            f't = {result.t[k]:.3f} s (bound {depth * 1e3:g} mm)')
    steady = metrics.steady_max_abs_error_m
    if np.isfinite(steady) and steady > settings.max_steady_error:
        return 'error_bound', (f'steady max |e| = {steady * 1e3:.4g} mm after '
                               f'{settings.steady_state_after:g} s exceeds '
                               f'{settings.max_steady_error * 1e3:g} mm')
    return '', ''


def run_trial(task: TrialTask) -> dict:
    """Run ``task``; returns its row (module docstring). A failed trial is a row with
    ``failed`` True and the reason; only a defect (:data:`NUMERICAL` aside) raises."""
    return simulate(task)[0]
