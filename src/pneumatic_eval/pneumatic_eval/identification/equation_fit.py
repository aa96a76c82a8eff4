"""Stage 1: the motion equation and the pressure equations fitted apart, as equation error.

Both sides of each equation go through the same linear filter L, the Savitzky-Golay first
derivative of :mod:`.simulation` (per segment): L applied to a measured signal x gives its
smoothed rate, and L applied to the running integral of a model rate f gives f smoothed the
same way, so that the measured and the modelled side carry the same lag and noise
suppression (an equation that holds pointwise holds after L).

Motion, eq. (3), linear in the parameters:
    M L(dy) + sum_j c_j L(int phi_j(dy)) = L(int F_p)
with F_p = model.pneumatic_force(p1, p2) and phi_j the friction's shape per unit coefficient
(model.friction_force of a parameter set whose only non-zero coefficient is c_j = 1:
viscous B, Coulomb F_c, Stribeck F_s). Ordinary least squares; fixed coefficients move to
the right-hand side. Samples within ``END_STOP_MARGIN`` of an end stop are dropped (the stop's
force is not in the regression). Standard errors: OLS (the filtered residuals are
correlated, so they are optimistic; stage 2 gives the cluster-robust ones).

Pressures, eqs. (4)-(5): L(p_i) = L(int dp_i/dt), dp_i/dt from the model
(:func:`.simulation.model_rates`: model.derivatives' fast copy) at the measured state
(through the short state filter, :data:`.simulation.STATE_WINDOW`) and the valve's u from
the commands (:func:`.simulation.valve_inputs`); period k's integral is the trapezoid of the
rates at its start and at its end, both with u_k (the command held over the period). A
chamber's equation is left out near a port pressure (:data:`PORT_RATIO_LIMIT`). Fitted with
scipy.optimize.least_squares over the free pressure-stage parameters (and the position
offset if free) for each transport delay of :data:`.parameters.DELAY_GRID`; the delay with
the least cost is kept.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from pneumatic_plant.model import AxisParameters, friction_force, pneumatic_force

from . import parameters as P
from . import simulation as S
from .data import IdentificationData, IdentificationError

#: m: samples closer than this to an end stop are left out of the motion fit.
END_STOP_MARGIN = 2e-3
#: The friction coefficient each motion-stage key multiplies (AxisParameters fields).
FRICTION_FIELDS = {'model.viscous_friction': 'viscous_friction',
                   'model.coulomb_friction': 'coulomb_friction',
                   'model.stribeck_friction': 'stribeck_friction'}
#: Iterations of the pressure fit: in full, and probing another transport delay.
FULL_NFEV, PROBE_NFEV = 100, 6
#: Pa/s: the scale of the pressure-rate residuals (the optimizer's unit).
RATE_SCALE = 1e5
#: A chamber's equation is left out where its pressure ratio to a port (p / p_s or
#: p_atm / p) exceeds this, widened by the filter: there the flow function's slope is so
#: steep that the sensor noise on p scrambles the modelled rate (stage 2 fits it there).
PORT_RATIO_LIMIT = 0.98


@dataclass
class StageResult:
    """Estimates {key: value}, their standard errors {key: SE} (same units), the RMS of
    the residuals (in ``residual_unit``) and notes."""

    estimates: dict
    standard_errors: dict
    rms: float
    residual_unit: str
    samples: int
    notes: list = field(default_factory=list)


def integrated(data: IdentificationData, rate: np.ndarray,
               rate_end: np.ndarray | None = None) -> np.ndarray:
    """The running trapezoidal integral of a rate (per s) within each segment: period k
    adds T (rate[k] + rate_end[k]) / 2, ``rate_end[k]`` the rate at the period's end with
    the input of period k (default ``rate[k + 1]``, for a rate without a held input)."""
    out = np.zeros(len(data))
    for a, b in data.segments():
        end = rate[a + 1:b] if rate_end is None else rate_end[a:b - 1]
        out[a + 1:b] = np.cumsum(0.5 * (rate[a:b - 1] + end) * data.period)
    return out


def _filtered_rate(data: IdentificationData, rate: np.ndarray,
                   rate_end: np.ndarray | None = None) -> np.ndarray:
    """L applied to the running integral of a rate: the rate smoothed as L smooths."""
    return S.smoothed(data, integrated(data, rate, rate_end), deriv=1)


def friction_shapes(base: AxisParameters, velocity: np.ndarray, keys) -> np.ndarray:
    """(n, len(keys)) friction per unit coefficient of each key (model.friction_force)."""
    zero = {name: 0.0 for name in FRICTION_FIELDS.values()}
    columns = []
    for key in keys:
        unit = dataclasses.replace(base, **{**zero, FRICTION_FIELDS[key]: 1.0})
        columns.append([friction_force(unit, float(v)) for v in velocity])
    return np.array(columns, dtype=float).T.reshape(velocity.size, len(keys))


def fit_motion(data: IdentificationData, base: AxisParameters, free) -> StageResult:
    """Eq. (3) by OLS over the free motion-stage keys of ``free`` (module docstring)."""
    free = [row.key for row in P.rows(free) if row.stage == 'motion']
    friction_keys = list(FRICTION_FIELDS)
    dy = S.smoothed(data, data.velocity, window=S.STATE_WINDOW)
    shapes = friction_shapes(base, dy, friction_keys)
    left = _filtered_rate(data, pneumatic_force(base, data.pressure_1, data.pressure_2))
    accel = S.smoothed(data, data.velocity, deriv=1)
    columns, names = [], []
    if 'model.mass' in free:
        columns.append(accel)
        names.append('model.mass')
    else:
        left = left - base.mass * accel
    for j, key in enumerate(friction_keys):
        filtered = _filtered_rate(data, shapes[:, j])
        if key in free:
            columns.append(filtered)
            names.append(key)
        else:
            left = left - getattr(base, FRICTION_FIELDS[key]) * filtered
    if not names:
        return StageResult({}, {}, float('nan'), 'N', 0)
    y = data.position
    keep = (np.isfinite(left) & np.all(np.isfinite(np.column_stack(columns)), axis=1)
            & (y > END_STOP_MARGIN) & (y < base.stroke - END_STOP_MARGIN))
    a, b = np.column_stack(columns)[keep], left[keep]
    if b.size <= len(names):
        raise IdentificationError(f'too few samples for the motion fit ({b.size})')
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    residual = b - a @ coef
    dof = max(b.size - len(names), 1)
    sigma2 = float(residual @ residual) / dof
    cov = sigma2 * np.linalg.pinv(a.T @ a)
    notes = []
    estimates = {}
    for key, value in zip(names, coef):
        row = P.BY_KEY[key]
        clipped = float(np.clip(value, row.lower, row.upper))
        if clipped != value:
            notes.append(f'motion fit: {key} = {value:.4g} outside [{row.lower:g}, '
                         f'{row.upper:g}], clipped')
        estimates[key] = clipped
    return StageResult(estimates, {k: float(np.sqrt(cov[i, i])) for i, k in enumerate(names)},
                       float(np.sqrt(sigma2)), 'N', int(b.size), notes)


def near_ports(data: IdentificationData, base: AxisParameters, states: np.ndarray,
               chamber: int) -> np.ndarray:
    """Samples where chamber ``chamber`` (1 or 2) is near a port pressure
    (:data:`PORT_RATIO_LIMIT`), widened by the filter's length."""
    p = states[:, 1 + chamber]
    near = ((p / base.supply_pressure > PORT_RATIO_LIMIT)
            | (base.atmospheric_pressure / p > PORT_RATIO_LIMIT) | ~np.isfinite(p))
    n = S.window_samples(data.period)
    return np.convolve(near, np.ones(n), 'same') > 0


def _pressure_residual(data, base, keys, scales, states, targets, delay):
    """The residual function of the pressure fit: theta (value / x_scale) -> residuals."""
    def residual(theta):
        values = {key: t * s for key, t, s in zip(keys, theta, scales)}
        values[P.DELAY_KEY] = delay
        params, offset = P.apply(base, values)
        shifted = states if offset == 0.0 else states - np.array([offset, 0.0, 0.0, 0.0])
        u = S.valve_inputs(params, data)
        rates = S.model_rates(params, u, shifted)
        # each period's input u[k] held up to its end: the rate at x_{k+1} with u[k]
        ends = np.vstack((S.model_rates(params, u[:-1], shifted[1:]), rates[-1:]))
        r1 = targets[0] - _filtered_rate(data, rates[:, 2], ends[:, 2])
        r2 = targets[1] - _filtered_rate(data, rates[:, 3], ends[:, 3])
        r = np.concatenate((r1[targets[2]], r2[targets[3]])) / RATE_SCALE
        return np.where(np.isfinite(r), r, 0.0)
    return residual


def fit_pressures(data: IdentificationData, base: AxisParameters, free,
                  delays=P.DELAY_GRID, start: dict | None = None) -> StageResult:
    """Eqs. (4)-(5) as equation error over the free pressure-stage keys (and the position
    offset if free), from ``start`` {key: value} (default: the base values), for each
    delay of ``delays``; the best delay's result, the delay among its estimates."""
    rows = [row for row in P.rows(free) if row.stage in ('pressure', 'sensor')]
    keys = [row.key for row in rows]
    start = start or {}
    if not keys:
        return StageResult({}, {}, float('nan'), 'Pa/s', 0)
    scales = np.array([row.x_scale for row in rows])
    x0 = np.array([start.get(row.key, P.value_of(base, row.key)) for row in rows]) / scales
    bounds = (np.array([row.lower for row in rows]) / scales,
              np.array([row.upper for row in rows]) / scales)
    x0 = np.clip(x0, bounds[0], bounds[1])
    states = S.measured_states(data)
    settled = S.valve_settled(data)
    targets = (S.smoothed(data, data.pressure_1, deriv=1),
               S.smoothed(data, data.pressure_2, deriv=1),
               ~near_ports(data, base, states, 1) & settled,
               ~near_ports(data, base, states, 2) & settled)
    if targets[2].sum() + targets[3].sum() <= 10 * len(keys):
        raise IdentificationError('the pressures stay at the port pressures: too few '
                                  'samples for the pressure fit')
    # The first delay is fitted in full; each other one from that optimum for a few
    # iterations only (a probe), and the best of them in full if it beats the first.
    first = least_squares(_pressure_residual(data, base, keys, scales, states, targets,
                                             delays[0]),
                          x0, bounds=bounds, x_scale=1.0, diff_step=1e-4, max_nfev=FULL_NFEV)
    best = (delays[0], first)
    for delay in delays[1:]:
        probe = least_squares(_pressure_residual(data, base, keys, scales, states, targets,
                                                 delay),
                              first.x, bounds=bounds, x_scale=1.0, diff_step=1e-4,
                              max_nfev=PROBE_NFEV)
        if probe.cost < best[1].cost:
            best = (delay, probe)
    if best[0] != delays[0]:
        best = (best[0], least_squares(
            _pressure_residual(data, base, keys, scales, states, targets, best[0]),
            best[1].x, bounds=bounds, x_scale=1.0, diff_step=1e-4, max_nfev=FULL_NFEV))
    delay, result = best
    n = result.fun.size
    dof = max(n - len(keys), 1)
    sigma2 = 2.0 * result.cost / dof
    cov = sigma2 * np.linalg.pinv(result.jac.T @ result.jac)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0)) * scales
    estimates = {key: float(t * s) for key, t, s in zip(keys, result.x, scales)}
    estimates[P.DELAY_KEY] = int(delay)
    notes = [] if result.success else [f'pressure fit: {result.message}']
    return StageResult(estimates, dict(zip(keys, map(float, se))),
                       float(np.sqrt(sigma2)) * RATE_SCALE, 'Pa/s', int(n), notes)
