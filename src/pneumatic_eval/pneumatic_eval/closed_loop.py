"""A controller and the simulated axis in one loop, without ROS (the lockstep loop's twin).

Sample k is the state at t_k = k * period as the sensors report it (pneumatic_plant.sensor_model:
noise and quantisation, off by default); the controller answers it with the reference at
t_k (plus, when given, the dither of stamp k * period_ns, :mod:`pneumatic_controllers.dither`:
what controller_node adds), and the voltage goes through the valve (Simulator.step: delay
line, range, dead zone, spool lag, conductance) and is held over [t_k, t_{k+1}] (what
plant_node does in lockstep).
Times are computed as the nodes compute them (integer-ns stamps; t_k = stamp / 1e9,
dt = period_ns * 1e-9), so a lockstep run over ROS gives the same commands bit for bit.
pneumatic_eval.fast_loop.run_fast is the same loop compiled.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from pneumatic_plant import sensor_model
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.simulator import Simulator


@dataclass
class LoopResult:
    """Per-sample arrays of one run: time s, reference and true position m, error
    e = y_d - y m, voltage V, and each controller term by name (``saturated`` and
    ``invalid`` among them). ``failure``: None, or why the run stopped early (the plant's
    state became non-finite; the samples after it are NaN)."""

    t: np.ndarray
    y_d: np.ndarray
    y: np.ndarray
    error: np.ndarray
    voltage: np.ndarray
    terms: dict
    failure: str | None = None
    #: With ``run(..., measured=True)``: per sample (y m, dy m/s, p1 Pa, p2 Pa) as the
    #: sensors reported it (the plant's published sample; before any velocity estimator),
    #: an array (steps, 4); else None.
    measured: np.ndarray | None = None

    @property
    def saturated(self) -> np.ndarray:
        """Per sample, whether the law's output was limited (its ``saturated`` term)."""
        return self.terms['saturated'] > 0.5

    def steady_state(self, after: float = 1.0) -> tuple[float, float]:
        """(max |e|, RMS e) in m over t >= ``after`` s."""
        tail = self.error[self.t >= after]
        return float(np.max(np.abs(tail))), float(np.sqrt(np.mean(tail * tail)))


#: How many (profile, sample grid) references :func:`reference_samples` keeps.
REFERENCE_CACHE_SIZE = 8
_REFERENCES: OrderedDict = OrderedDict()


def _frozen(value):
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    hash(value)
    return value


def _profile_key(profile):
    """A value key of ``profile`` (its class and attributes), or None if it has none."""
    try:
        return (type(profile).__module__, type(profile).__qualname__,
                tuple(sorted((name, _frozen(value)) for name, value in vars(profile).items())))
    except TypeError:
        return None


def reference_samples(profile: Any, period_ns: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(t s, reference): the sample times t_k = k period_ns / 1e9 and ``profile.evaluate``
    at each, an array (steps, 4) of (y_d, dy_d, ddy_d, dddy_d). A profile is a function of t
    alone; the result is kept for an equal profile (same class and attributes) and grid."""
    key = _profile_key(profile)
    if key is not None and (key, period_ns, steps) in _REFERENCES:
        _REFERENCES.move_to_end((key, period_ns, steps))
        return _REFERENCES[key, period_ns, steps]
    t = np.array([k * period_ns / 1e9 for k in range(steps)])
    reference = np.array([profile.evaluate(float(time)) for time in t], dtype=float)
    reference = reference.reshape(steps, 4)
    t.setflags(write=False)
    reference.setflags(write=False)
    if key is not None:
        _REFERENCES[key, period_ns, steps] = (t, reference)
        while len(_REFERENCES) > REFERENCE_CACHE_SIZE:
            _REFERENCES.popitem(last=False)
    return t, reference


def failure_message(done: int, period_ns: int) -> str:
    """Why a run stopped after ``done`` samples."""
    return f'the plant state became non-finite at t = {done * period_ns / 1e9:g} s'


def run(controller: Any, profile: Any, params: AxisParameters, duration: float,
        period: float = 1e-3, initial_state: Any = None,
        velocity_estimator: Any = None, seed: int = 0, dither: Any = None,
        measured: bool = False) -> LoopResult:
    """Simulate ``duration`` s; returns a :class:`LoopResult`.

    :param controller: any control law of pneumatic_controllers (``update(sample,
        reference, dt)``).
    :param profile: reference profile (``evaluate(t)``; :func:`reference_samples`).
    :param params: AxisParameters of the simulated plant, its effects included (the
        controller may have its own).
    :param duration: s simulated; ``period``: s per sample.
    :param initial_state: (y m, dy m/s, p1 Pa, p2 Pa), or None for the parameters' initial state.
    :param velocity_estimator: when given, the controller sees its estimate instead of
        the simulated velocity (a rig that measures position only).
    :param seed: seed of the sensor noise (pneumatic_plant.sensor_model.Sensors: numpy's
        ``RandomState(seed)`` stream, as plant_node draws it); an integer in [0, 2**32).
    :param dither: a :class:`pneumatic_controllers.dither.Dither` added to each command
        (:meth:`~pneumatic_controllers.dither.Dither.add`, as controller_node adds it), or
        None.
    :param measured: also return the sensors' samples (:attr:`LoopResult.measured`).
    """
    period_ns = round(period * 1e9)
    simulator = Simulator(params, period_ns * 1e-9)
    simulator.reset(initial_state)
    steps = int(round(duration / period))
    t, reference = reference_samples(profile, period_ns, steps)
    references = reference.tolist()
    sensors = sensor_model.Sensors(params, seed)
    y, voltage = np.full(steps, math.nan), np.full(steps, math.nan)
    terms = {name: np.full(steps, math.nan) for name in controller.term_names()}
    samples = np.full((steps, 4), math.nan) if measured else None
    state = simulator.state
    failure = None
    for k in range(steps):
        dt = period_ns * 1e-9 if k else 0.0
        ref = tuple(references[k])
        sample = sensors.read(k, state)
        if measured:
            samples[k] = sample
        if velocity_estimator is not None:
            sample = (sample[0], velocity_estimator.update(sample[0], dt), sample[2], sample[3])
        u, values = controller.update(sample, ref, dt)
        if dither is not None:
            u = dither.add(u, k * period_ns, values['invalid'])
        voltage[k] = u
        for name, value in values.items():
            terms[name][k] = value
        y[k] = state[0]
        state = simulator.step(u)
        if not math.isfinite(state[0] + state[1] + state[2] + state[3]):
            failure = failure_message(k + 1, period_ns)
            break
    y_d = reference[:, 0].copy()
    return LoopResult(t.copy(), y_d, y, y_d - y, voltage, terms, failure, samples)
