"""A controller and the simulated axis in one loop, without ROS (the lockstep loop's twin).

Sample k is the state at t_k = k * period; the controller answers it with the reference at
t_k, and the voltage is held over [t_k, t_{k+1}] (what plant_node does in lockstep). Times
are computed as the nodes compute them (integer-ns stamps; t_k = stamp / 1e9, dt = period_ns
* 1e-9), so a lockstep run over ROS gives the same commands bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pneumatic_plant.model import AxisParameters
from pneumatic_plant.simulator import Simulator


@dataclass
class LoopResult:
    """Per-sample arrays of one run: time s, reference and measured position m,
    error e = y_d - y m, voltage V, and each controller term by name."""

    t: np.ndarray
    y_d: np.ndarray
    y: np.ndarray
    error: np.ndarray
    voltage: np.ndarray
    terms: dict

    def steady_state(self, after: float = 1.0) -> tuple[float, float]:
        """(max |e|, RMS e) in m over t >= ``after`` s."""
        tail = self.error[self.t >= after]
        return float(np.max(np.abs(tail))), float(np.sqrt(np.mean(tail * tail)))


def run(controller: Any, profile: Any, params: AxisParameters, duration: float,
        period: float = 1e-3, initial_state: Any = None,
        velocity_estimator: Any = None) -> LoopResult:
    """Simulate ``duration`` s; returns a :class:`LoopResult`.

    :param controller: any control law of pneumatic_controllers (``update(sample,
        reference, dt)``).
    :param profile: reference profile (``evaluate(t)``).
    :param params: AxisParameters of the simulated plant (the controller may have its own).
    :param duration: s simulated; ``period``: s per sample.
    :param initial_state: (y m, dy m/s, p1 Pa, p2 Pa), or None for the parameters' initial state.
    :param velocity_estimator: when given, the controller sees its estimate instead of
        the simulated velocity (a rig that measures position only).
    """
    period_ns = round(period * 1e9)
    simulator = Simulator(params, period_ns * 1e-9)
    simulator.reset(initial_state)
    steps = int(round(duration / period))
    t = np.array([k * period_ns / 1e9 for k in range(steps)])
    y_d, y, voltage = np.empty(steps), np.empty(steps), np.empty(steps)
    terms = {name: np.empty(steps) for name in controller.term_names()}
    state = simulator.state
    for k in range(steps):
        dt = period_ns * 1e-9 if k else 0.0
        reference = profile.evaluate(float(t[k]))
        sample = state
        if velocity_estimator is not None:
            sample = (state[0], velocity_estimator.update(state[0], dt), state[2], state[3])
        u, values = controller.update(sample, reference, dt)
        voltage[k] = u
        for name, value in values.items():
            terms[name][k] = value
        y_d[k], y[k] = reference[0], state[0]
        state = simulator.step(u)
    return LoopResult(t, y_d, y, y_d - y, voltage, terms)
