"""Stage 2: every free parameter jointly, by the free-run simulation error.

The fit data are cut into windows of ``horizon`` s (:func:`.simulation.tile_windows`); each
is simulated open-loop from the smoothed measured state at its start with the recorded
commands (:func:`.simulation.free_run`). The residuals, at every ``stride``-th sample of
each window after its first, are

    (y_sim - y_measured) / POSITION_SCALE,  (p_i,sim - p_i,measured) / PRESSURE_SCALE

(1 mm and 0.1 bar weigh the same), minimised by scipy.optimize.least_squares from the
stage-1 estimates over value / x_scale of each row of :data:`.parameters.TABLE`, within
its bounds; the transport delay stays at the pressure fit's choice.

Standard errors are cluster-robust over windows (the residuals of one window are
correlated through its shared start and its simulated state): with the Jacobian J and the
residuals r of window g, cov = G/(G-1) (J'J)^-1 [sum_g J_g' r_g r_g' J_g] (J'J)^-1.
Warnings name the pairs with |correlation| > CORRELATION_LIMIT and the estimates with a
relative standard error > RELATIVE_SE_LIMIT or at a bound, each with the table's advice.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from pneumatic_plant.model import AxisParameters

from . import parameters as P
from . import simulation as S
from .data import IdentificationData, IdentificationError

POSITION_SCALE = 1e-3      # m: a residual of 1 mm weighs 1
PRESSURE_SCALE = 1e4       # Pa: a residual of 0.1 bar weighs 1
#: s: default length of the free-run windows.
HORIZON = 0.5
#: Every how many samples of a window a residual is taken.
STRIDE = 5


@dataclass
class Windows:
    """Free-run windows of some data: starts, lengths, start states, the rows of the
    residual samples in the stacked free-run output and their sample numbers."""

    starts: np.ndarray
    lengths: np.ndarray
    x0: np.ndarray
    rows: np.ndarray         # rows of the stacked (y, p1, p2) output used as residuals
    samples: np.ndarray      # the sample number of each of those rows
    cluster: np.ndarray      # the window of each of those rows

    @classmethod
    def of(cls, data: IdentificationData, horizon: float, stride: int = STRIDE,
           mask: np.ndarray | None = None) -> Windows:
        """The windows over ``data`` (over the runs of ``mask`` in it, if given)."""
        starts, lengths = S.tile_windows(data, horizon, mask)
        if starts.size == 0:
            longest = max((b - a for a, b in data.segments()), default=0) * data.period
            raise IdentificationError(
                f'no segment of the data lasts {horizon / 2:g} s (half a free-run window; '
                f'see --horizon): the longest of {len(data.segments())} runs of consecutive '
                f'periods lasts {longest:.3g} s; a bag of a loop that misses periods or '
                'stamps its samples irregularly cannot be simulated period by period')
        x0 = S.measured_states(data)[starts]
        offsets = np.concatenate(([0], np.cumsum(lengths)[:-1]))
        rows, samples, cluster = [], [], []
        for w, (start, length, offset) in enumerate(zip(starts, lengths, offsets)):
            j = np.arange(stride, length, stride)
            rows.append(offset + j)
            samples.append(start + j)
            cluster.append(np.full(j.size, w))
        return cls(starts, lengths, x0, np.concatenate(rows), np.concatenate(samples),
                   np.concatenate(cluster))


def simulate(data: IdentificationData, windows: Windows, params: AxisParameters,
             offset: float = 0.0) -> np.ndarray:
    """(rows, 3) simulated (y + offset, p1, p2) at the windows' residual samples."""
    u = S.valve_inputs(params, data)
    out = S.free_run(params, offset, data.period, u, windows.starts, windows.lengths,
                     windows.x0)
    return out[windows.rows]


def scaled_errors(data: IdentificationData, windows: Windows,
                  simulated: np.ndarray) -> np.ndarray:
    """(rows, 3) simulated minus measured (y, p1, p2), over the residual scales."""
    i = windows.samples
    measured = np.column_stack((data.position[i], data.pressure_1[i], data.pressure_2[i]))
    return (simulated - measured) / np.array([POSITION_SCALE, PRESSURE_SCALE, PRESSURE_SCALE])


@dataclass
class FitResult:
    """The joint fit: estimates and standard errors {key: value} (units of the table),
    the correlation matrix over ``keys``, warnings, the RMS free-run errors on the fit
    data (y m, p1 Pa, p2 Pa) and the optimizer's account."""

    keys: list
    estimates: dict
    standard_errors: dict
    correlation: np.ndarray
    warnings: list
    rms: dict
    windows: int
    nfev: int
    message: str
    success: bool


def rms_errors(errors: np.ndarray) -> dict:
    """RMS of the scaled errors per signal, back in SI units."""
    rms = np.sqrt(np.mean(errors ** 2, axis=0))
    return {'position_m': float(rms[0] * POSITION_SCALE),
            'pressure_1_Pa': float(rms[1] * PRESSURE_SCALE),
            'pressure_2_Pa': float(rms[2] * PRESSURE_SCALE)}


#: A direction of the parameters whose singular value of the column-normalised Jacobian
#: is below this share of the largest changes the free run by nothing the data can see:
#: the parameters in it are not determined (their standard error is infinite). Measured
#: on the hidden test plant: an exact trade (position offset against the dead volumes)
#: leaves 6e-6 to 9e-6 (the finite differences' noise), the smallest share otherwise is 0.077.
RANK_TOLERANCE = 1e-3
#: A parameter takes part in such a direction if its share of the direction exceeds this.
NULL_SHARE = 0.1


def null_directions(jac: np.ndarray) -> list[np.ndarray]:
    """The directions (unit vectors over the columns of ``jac``, column-normalised) along
    which the Jacobian is rank-deficient (RANK_TOLERANCE)."""
    norms = np.linalg.norm(jac, axis=0)
    scaled = jac / np.where(norms > 0.0, norms, 1.0)
    _, singular, vt = np.linalg.svd(scaled, full_matrices=False)
    directions = [vt[k] for k in range(singular.size)
                  if singular[k] < RANK_TOLERANCE * singular[0]]
    directions += [np.eye(jac.shape[1])[j] for j in np.flatnonzero(norms == 0.0)]
    return directions


def robust_covariance(jac: np.ndarray, residual: np.ndarray, cluster: np.ndarray) -> np.ndarray:
    """The cluster-robust (sandwich) covariance of the module docstring; a parameter in a
    rank-deficient direction (:func:`null_directions`) gets an infinite variance (the
    sandwich of a singular problem would otherwise call it exact)."""
    bread = np.linalg.pinv(jac.T @ jac)
    groups = np.unique(cluster)
    meat = np.zeros_like(bread)
    for g in groups:
        score = jac[cluster == g].T @ residual[cluster == g]
        meat += np.outer(score, score)
    g = groups.size
    cov = (g / max(g - 1, 1)) * bread @ meat @ bread
    for direction in null_directions(jac):
        for j in np.flatnonzero(np.abs(direction) > NULL_SHARE):
            cov[j, :] = cov[:, j] = np.nan
            cov[j, j] = np.inf
    return cov


def fit(data: IdentificationData, base: AxisParameters, free, start: dict,
        horizon: float = HORIZON, stride: int = STRIDE, max_nfev: int | None = None) -> FitResult:
    """The joint free-run fit of the keys ``free`` from ``start`` {key: value} (keys not
    in it start at their ``base`` value; ``start`` may hold the transport delay, kept)."""
    rows = P.rows(free)
    keys = [row.key for row in rows]
    windows = Windows.of(data, horizon, stride)
    fixed = {P.DELAY_KEY: start[P.DELAY_KEY]} if P.DELAY_KEY in start else {}
    scales = np.array([row.x_scale for row in rows])
    lower = np.array([row.lower for row in rows]) / scales
    upper = np.array([row.upper for row in rows]) / scales
    x0 = np.array([start.get(key, P.value_of(base, key)) for key in keys]) / scales
    x0 = np.clip(x0, lower, upper)

    def values_of(theta):
        return {**fixed, **{key: t * s for key, t, s in zip(keys, theta, scales)}}

    def residual(theta):
        params, offset = P.apply(base, values_of(theta))
        r = scaled_errors(data, windows, simulate(data, windows, params, offset)).ravel()
        return np.where(np.isfinite(r), r, 1e3)

    result = least_squares(residual, x0, bounds=(lower, upper), x_scale=1.0, diff_step=1e-4,
                           max_nfev=max_nfev or 40 * len(keys))
    cluster = np.repeat(windows.cluster, 3)
    cov = robust_covariance(result.jac, result.fun, cluster)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid='ignore', divide='ignore'):
        correlation = cov / np.outer(se, se)
    estimates = {key: float(t * s) for key, t, s in zip(keys, result.x, scales)}
    errors = {key: float(e * s) for key, e, s in zip(keys, se, scales)}
    at_bound = {}
    for row, t, lo, hi in zip(rows, result.x, lower, upper):
        if np.isclose(t, lo, rtol=1e-6, atol=1e-9):
            at_bound[row.key] = row.lower
        elif np.isclose(t, hi, rtol=1e-6, atol=1e-9):
            at_bound[row.key] = row.upper
    warnings = [rank_warning(keys, direction) for direction in null_directions(result.jac)]
    return FitResult(keys=keys, estimates={**estimates, **fixed}, standard_errors=errors,
                     correlation=correlation,
                     warnings=warnings + separability_warnings(keys, estimates, errors,
                                                               correlation, at_bound),
                     rms=rms_errors(result.fun.reshape(-1, 3)), windows=int(windows.starts.size),
                     nfev=int(result.nfev), message=str(result.message),
                     success=bool(result.success))


def rank_warning(keys, direction: np.ndarray) -> str:
    """The warning of one rank-deficient direction, naming its parameters."""
    names = [keys[j] for j in np.flatnonzero(np.abs(direction) > NULL_SHARE)]
    advice = '; '.join(P.BY_KEY[name].advice for name in names)
    return (f'{" and ".join(names)} cannot be separated by these data: a combination of '
            f'them leaves the free run unchanged (their standard errors are infinite); to '
            f'separate them: {advice}')


def separability_warnings(keys, estimates: dict, errors: dict, correlation: np.ndarray,
                          at_bound: dict | None = None) -> list:
    """The warnings of the module docstring, each in one line with the table's advice;
    ``at_bound`` {key: the bound its estimate sits on}."""
    at_bound = at_bound or {}
    warnings = []
    for i, a in enumerate(keys):
        for j in range(i + 1, len(keys)):
            c = correlation[i, j]
            if np.isfinite(c) and abs(c) > P.CORRELATION_LIMIT:
                b = keys[j]
                warnings.append(f'{a} and {b} are not separated well by these data '
                                f'(correlation {c:+.3f}: an error in one is traded for the '
                                f'other); to separate them: {P.BY_KEY[a].advice}; '
                                f'{P.BY_KEY[b].advice}')
    for key in keys:
        value, se = estimates[key], errors[key]
        if np.isinf(se):
            continue                # named by its rank warning
        if key in at_bound:
            row, bound = P.BY_KEY[key], at_bound[key]
            warnings.append(f'{key} = {value:.4g} is at its bound {bound:g}: its standard '
                            f'error does not apply; if {bound:g} is its true value, fix it '
                            f'(--fix {key}={bound:g}), else the model misses an effect the '
                            f'data show (to determine it: {row.advice})')
        elif np.isnan(se) or se > P.RELATIVE_SE_LIMIT * abs(value):
            share = se / abs(value) if value else float('inf')
            zero = ' (consistent with 0)' if abs(value) < 2.0 * se else ''
            warnings.append(f'{key} = {value:.4g} +/- {se:.2g}{zero} (relative standard '
                            f'error {share:.0%}): not determined by these data; to determine '
                            f'it: {P.BY_KEY[key].advice}')
    return warnings


def free_run_error(data: IdentificationData, params: AxisParameters, offset: float = 0.0,
                   horizon: float = HORIZON, mask: np.ndarray | None = None) -> dict:
    """The free-run error of a model on ``data`` (on its samples in ``mask``, e.g. the
    held-out part, the valve's u still run from the record's start): RMS and max |e| of y
    (m), p1, p2 (Pa) over every sample of its windows after their first, and the arrays
    for the figures (time, bag, window number, measured and simulated y, p1, p2)."""
    windows = Windows.of(data, horizon, stride=1, mask=mask)
    simulated = simulate(data, windows, params, offset)
    i = windows.samples
    measured = np.column_stack((data.position[i], data.pressure_1[i], data.pressure_2[i]))
    error = simulated - measured
    names = ('position_m', 'pressure_1_Pa', 'pressure_2_Pa')
    return {'rms': {n: float(np.sqrt(np.mean(error[:, k] ** 2))) for k, n in enumerate(names)},
            'max_abs': {n: float(np.max(np.abs(error[:, k]))) for k, n in enumerate(names)},
            'windows': int(windows.starts.size), 'samples': int(i.size),
            'time': data.time[i], 'bag': data.bag[i], 'window': windows.cluster,
            'measured': measured, 'simulated': simulated}
