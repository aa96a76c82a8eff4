"""The model run against the data, compiled (numba through pneumatic_plant.compiled).

Three kernels, each on the plant's own code (pneumatic_plant.valve_dynamics, and
pneumatic_plant.simulator's ``advance`` and ``derivatives`` on its PlantConstants):

- :func:`valve_inputs`: the paper's u over the whole record for a parameter set, from the
  commands alone (delay line, clamp, dead zone, spool lag, conductance per direction), from
  each bag's start (valve at rest) and across the segments of a bag (a missed period holds
  the last command, as the plant does);
- :func:`free_run`: per window (``starts``, ``lengths``) the open-loop simulation from the
  state at its start, advanced period by period with that u: the simulated y (plus the
  position sensor's offset), p1, p2 at each sample of the window (its first: the start);
- :func:`model_rates`: dx/dt of the model (eqs. 2-5) at given states and u.

The free run integrates each period with a FIXED number of RK4 sub-steps
(:data:`FIXED_SUBSTEPS`), not the plant's adaptive count: the adaptive count changes in
jumps with the parameters, which would make the simulation error a step function of them
and its finite-difference Jacobian meaningless. The constants that fix it come from
``plant_constants`` with a rate limit so small that every period asks for more sub-steps
than the cap, so the cap is the count.
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.signal import savgol_filter

from pneumatic_plant import simulator, valve_dynamics
from pneumatic_plant.model import AxisParameters

from .data import IdentificationData

#: RK4 sub-steps per period of the free run (module docstring).
FIXED_SUBSTEPS = 4
#: The rate limit that makes every period ask for more than FIXED_SUBSTEPS sub-steps.
_FORCING_RATE_LIMIT = 1e-9
#: Width (s) and order of the Savitzky-Golay filter L of the equation fit's rates.
SMOOTHING_WINDOW = 0.021
SMOOTHING_ORDER = 3
#: s: width of the filter of the measured states (a free run's start, the point where a
#: rate is evaluated): short, for the model's rates are steep functions of the state and
#: a wide filter biases it where a command step bends the pressures (docs/identification.md).
STATE_WINDOW = 0.005
#: s after a bag's first sample before a free-run window or a pressure-rate sample is
#: used: a bag recorded mid-run starts with the valve's state (spool, delay line) unknown,
#: and :func:`valve_inputs` starts it at rest; it must exceed a few spool lags
#: (docs/identification.md).
VALVE_WARMUP = 0.1


def fixed_constants(params: AxisParameters, period: float) -> simulator.PlantConstants:
    """The PlantConstants of ``params`` with FIXED_SUBSTEPS sub-steps in every period."""
    return simulator.plant_constants(params, period, _FORCING_RATE_LIMIT, FIXED_SUBSTEPS)


def window_samples(period: float, window: float = SMOOTHING_WINDOW) -> int:
    """The filter's length in samples: odd, at least SMOOTHING_ORDER + 2."""
    n = max(SMOOTHING_ORDER + 2, int(round(window / period)))
    return n if n % 2 else n + 1


def smoothed(data: IdentificationData, values: np.ndarray, deriv: int = 0,
             window: float = SMOOTHING_WINDOW) -> np.ndarray:
    """``values`` (one per sample) through the Savitzky-Golay filter per segment (its
    ``deriv``-th derivative, per s); NaN in segments shorter than the filter."""
    n = window_samples(data.period, window)
    out = np.full(len(data), np.nan)
    for a, b in data.segments():
        if b - a >= n:
            out[a:b] = savgol_filter(values[a:b], n, SMOOTHING_ORDER, deriv=deriv,
                                     delta=data.period)
    return out


def measured_states(data: IdentificationData) -> np.ndarray:
    """(n, 4) measured (y, dy, p1, p2) of every sample through the STATE_WINDOW filter."""
    return np.column_stack([smoothed(data, column, window=STATE_WINDOW) for column in
                            (data.position, data.velocity, data.pressure_1, data.pressure_2)])


def valve_inputs(params: AxisParameters, data: IdentificationData) -> np.ndarray:
    """The paper's u (m^3/(s Pa)) held over each sample's period (module docstring)."""
    kv = valve_dynamics.valve_constants(params, data.period)
    index = data.index
    gaps = np.ones(len(data), dtype=np.int64)
    gaps[1:] = np.diff(index)
    gaps[0] = 0
    gaps[1:][np.diff(data.bag) != 0] = 0            # a new bag: the valve at rest
    return _kernels()[0](kv, valve_dynamics.delay_buffer(kv), data.voltage, gaps)


def free_run(params: AxisParameters, offset: float, period: float, u: np.ndarray,
             starts: np.ndarray, lengths: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """(sum(lengths), 3) simulated (y + offset, p1, p2), window after window: window w
    starts at sample ``starts[w]`` from the measured state ``x0[w]`` (y as measured, so
    the offset is taken off first) and runs ``lengths[w]`` samples on ``u``."""
    start_states = np.array(x0, dtype=float, copy=True)
    start_states[:, 0] -= offset
    out = _kernels()[1](fixed_constants(params, period), u, np.asarray(starts, np.int64),
                        np.asarray(lengths, np.int64), start_states)
    out[:, 0] += offset
    return out


def model_rates(params: AxisParameters, u: np.ndarray, states: np.ndarray) -> np.ndarray:
    """(n, 4) dx/dt of the model at ``states`` (n, 4) for ``u`` (n,)."""
    return _kernels()[2](simulator.plant_constants(params, 1e-3), u,
                         np.ascontiguousarray(states, dtype=float))


def valve_settled(data: IdentificationData, warmup: float = VALVE_WARMUP) -> np.ndarray:
    """Per sample, whether it lies at least ``warmup`` s after its bag's first sample (the
    valve's state from :func:`valve_inputs` is then the bag's, not the assumed rest)."""
    index = data.index
    first = np.full(len(data), 0, dtype=np.int64)
    for number in np.unique(data.bag):
        mine = data.bag == number
        first[mine] = index[mine][0]
    return index - first >= int(round(warmup / data.period))


def tile_windows(data: IdentificationData, horizon: float, mask: np.ndarray | None = None,
                 shortest: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(starts, lengths): each segment (or each run of ``mask`` within one), from
    :func:`valve_settled` on, cut into windows of ``horizon`` s, the last kept if at least
    ``shortest`` of a horizon long."""
    settled = valve_settled(data)
    mask = settled if mask is None else (np.asarray(mask, dtype=bool) & settled)
    n = max(2, int(round(horizon / data.period)))
    runs = []
    for a, b in data.segments():
        inside = np.concatenate(([False], mask[a:b], [False])).astype(np.int8)
        edges = np.flatnonzero(np.diff(inside))
        runs += [(a + int(s), a + int(e)) for s, e in zip(edges[::2], edges[1::2])]
    starts, lengths = [], []
    for a, b in runs:
        for s in range(a, b, n):
            length = min(n, b - s)
            if length >= max(2, shortest * n):
                starts.append(s)
                lengths.append(length)
    return np.array(starts, dtype=np.int64), np.array(lengths, dtype=np.int64)


@functools.cache
def _kernels():
    """(valve run, free run, model rates), compiled at first use and cached on disk."""
    import numba

    from pneumatic_plant import compiled
    compiled.register()
    delay_step, valve_step = valve_dynamics.delay_step, valve_dynamics.valve_step
    advance, derivatives = simulator.advance, simulator.derivatives

    def run_valve(kv, delay, voltage, gaps):
        n = voltage.shape[0]
        u = np.empty(n)
        spool = 0.0
        index = 0
        last = 0.0
        for i in range(n):
            if gaps[i] == 0:                       # a bag's start: valve at rest
                spool = 0.0
                index = 0
                for j in range(delay.shape[0]):
                    delay[j] = 0.0
            for _ in range(gaps[i] - 1):           # missed periods hold the last command
                held, index = delay_step(kv, delay, index, last)
                _, spool = valve_step(kv, spool, held)
            delayed, index = delay_step(kv, delay, index, voltage[i])
            u[i], spool = valve_step(kv, spool, delayed)
            last = voltage[i]
        return u

    def run_free(constants, u, starts, lengths, x0):
        out = np.empty((lengths.sum(), 3))
        row = 0
        for w in range(starts.shape[0]):
            state = (x0[w, 0], x0[w, 1], x0[w, 2], x0[w, 3])
            for j in range(lengths[w]):
                out[row, 0] = state[0]
                out[row, 1] = state[2]
                out[row, 2] = state[3]
                row += 1
                state, _ = advance(constants, state, u[starts[w] + j])
        return out

    def rates(constants, u, states):
        n = states.shape[0]
        out = np.empty((n, 4))
        for i in range(n):
            d = derivatives(constants, (states[i, 0], states[i, 1], states[i, 2],
                                        states[i, 3]), u[i])
            for j in range(4):
                out[i, j] = d[j]
        return out

    jit = numba.njit(cache=True, error_model='numpy')
    return jit(run_valve), jit(run_free), jit(rates)
