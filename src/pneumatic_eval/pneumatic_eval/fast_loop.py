"""closed_loop.run compiled: a law's fast kernel and the plant kernels in one numba loop.

Same semantics as :func:`pneumatic_eval.closed_loop.run` (sample k is the state at
t_k = k * period as the sensors report it, the law answers it with the reference at t_k,
the voltage goes through the delay line and the valve and is held over [t_k, t_{k+1}];
integer-ns times, dt = 0 on the first sample), from the same source: the law's
:class:`~pneumatic_controllers.controller.FastKernel`, pneumatic_plant.simulator.advance,
pneumatic_plant.valve_dynamics and pneumatic_plant.sensor_model, compiled by numba
(pneumatic_plant.compiled.register). Sensor noise is drawn inside the loop from numba's
``np.random`` seeded with ``seed``: the stream numpy's ``RandomState(seed).standard_normal``
gives, which pneumatic_plant.sensor_model.Sensors (closed_loop.run, plant_node) draws, so
the loops agree with noise on too.

The loop is compiled once per law kernel (update function) and process, and cached on disk
(pneumatic_plant.compiled.cache_directory); the law's gains, its model and the plant's
parameters are arguments, so every parameter draw reuses it (:func:`warm_up` compiles it
ahead). A run whose plant state becomes non-finite stops there, as closed_loop.run does
(LoopResult.failure). A law without a kernel (``fast_kernel()`` None) raises
:class:`NoFastKernel`: run it with closed_loop.run. docs/performance.md, "The compiled
closed loop", gives the speed.
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import math
from typing import Any

import numpy as np

from pneumatic_controllers import laws
from pneumatic_plant import sensor_model, simulator, valve_dynamics
from pneumatic_plant.model import AxisParameters

from .closed_loop import LoopResult, failure_message, reference_samples


class NoFastKernel(ValueError):
    """The law has no fast kernel (its ``fast_kernel()`` returns None)."""


def run_fast(law: Any, profile: Any, plant_params: AxisParameters, duration: float,
             period: float = 1e-3, seed: int = 0, initial_state: Any = None) -> LoopResult:
    """Simulate ``duration`` s of ``law`` on the plant ``plant_params``, compiled.

    :param law: a control law whose ``fast_kernel()`` gives a FastKernel (the paper's three);
        its memory is taken as it is (a new law: reset) and left unchanged.
    :param profile: reference profile (``evaluate(t)``), evaluated once per sample time
        and kept for the next run with equal settings (:func:`reference_samples`).
    :param plant_params: AxisParameters of the simulated plant, effects included.
    :param duration: s simulated; ``period``: s per sample.
    :param seed: seed of the sensor noise, an integer in [0, 2**32).
    :param initial_state: (y m, dy m/s, p1 Pa, p2 Pa), or None for the parameters' own.
    :raises NoFastKernel: the law has no kernel.
    """
    kernel = laws.fast_kernel(law)
    if kernel is None:
        raise NoFastKernel(f'law {type(law).__name__} has no fast kernel (fast_kernel() '
                           'returns None): run it with pneumatic_eval.closed_loop.run')
    from pneumatic_plant import compiled
    period_ns = round(period * 1e9)
    steps = int(round(duration / period))
    t, reference = reference_samples(profile, period_ns, steps)
    loop, stamp = _compiled_loop(kernel.update, tuple(kernel.functions))
    state = tuple(float(x) for x in (initial_state if initial_state is not None
                                     else plant_params.initial_state()))
    plant = compiled.as_tuple(plant_params)     # every field of its declared type
    constants = simulator.plant_constants(plant, period_ns * 1e-9)
    valve = valve_dynamics.valve_constants(plant, period_ns * 1e-9)
    sensors = sensor_model.sensor_constants(plant)
    law_params = compiled.as_tuple(kernel.params) if kernel.params is not None else None
    names = tuple(law.term_names())
    y, voltage, terms, done, returned = loop(
        law_params, kernel.gains, tuple(kernel.memory), constants, valve, sensors,
        valve_dynamics.delay_buffer(valve), state, reference, period_ns,
        int(seed), len(names))
    if returned != stamp:
        raise RuntimeError('the compiled loop does not match the sources it was built from')
    y_d = reference[:, 0].copy()
    failure = failure_message(done, period_ns) if done < steps else None
    return LoopResult(t.copy(), y_d, y, y_d - y, voltage,
                      {name: terms[:, j] for j, name in enumerate(names)}, failure)


def warm_up(law: Any, plant_params: AxisParameters, period: float = 1e-3) -> bool:
    """Compile :func:`run_fast`'s loop for ``law`` (or load it from numba's cache) with one
    sample, so that later runs start at once; a study does this in its client process
    before its workers start, which then load the loop from the cache. False (nothing
    done) for a law without a kernel."""
    if laws.fast_kernel(law) is None:
        return False
    from pneumatic_controllers.profiles import Hold
    run_fast(law, Hold(plant_params.initial_position), plant_params, period, period)
    return True


def _source_stamp(functions: tuple) -> int:
    """A 63-bit digest of the law's functions' sources. The cache directory's name digests
    this suite's sources (pneumatic_plant.compiled.cache_directory); a plug-in law's module
    lies outside it, and numba's cache notices edits of the loop's own file only, so the
    stamp, a closure constant of the loop, is part of numba's cache key."""
    digest = hashlib.sha256()
    for function in functions:
        digest.update(inspect.getsource(function).encode())
    return int.from_bytes(digest.digest()[:8], 'little') >> 1


_REGISTERED: set = set()


@functools.cache
def _compiled_loop(update, functions: tuple):
    """(the numba dispatcher of the loop around ``update``, its source stamp); compiled at
    the first call with each argument types, cached on disk under
    pneumatic_plant.compiled.cache_directory() (set by compiled.register)."""
    import numba
    from numba.extending import register_jitable

    from pneumatic_plant import compiled
    compiled.register()
    for function in functions:
        if function not in _REGISTERED:
            register_jitable(function)
            _REGISTERED.add(function)
    stamp = _source_stamp(functions)
    measure, delay_step, valve_step = (sensor_model.measure, valve_dynamics.delay_step,
                                       valve_dynamics.valve_step)
    advance, isfinite, nan = simulator.advance, math.isfinite, math.nan

    def fast_loop(law_params, gains, memory, constants, valve, sensors, delay, state,
                  reference, period_ns, seed, n_terms):
        steps = reference.shape[0]
        y = np.full(steps, nan)
        voltage = np.full(steps, nan)
        terms = np.full((steps, n_terms), nan)
        np.random.seed(seed)
        spool = 0.0
        index = 0
        period_s = period_ns * 1e-9
        n_y = n_p1 = n_p2 = 0.0
        done = steps
        for k in range(steps):
            dt = period_s if k else 0.0
            ref = (reference[k, 0], reference[k, 1], reference[k, 2], reference[k, 3])
            # sensor_model.normal_draws' order: n_y, n_p1, n_p2, none for a noise that is off
            if sensors.position_noise:
                n_y = np.random.standard_normal()
            if sensors.pressure_noise:
                n_p1 = np.random.standard_normal()
                n_p2 = np.random.standard_normal()
            sample = measure(sensors, state, n_y, n_p1, n_p2)
            # Controller.update's rule: a non-finite input or result gives 0 V, `invalid`,
            # and the memory as it was.
            u = 0.0
            answered = False
            if isfinite(sample[0] + sample[1] + sample[2] + sample[3] + ref[0] + ref[1]
                        + ref[2] + ref[3] + dt) and dt >= 0.0:
                answer, new_memory, values = update(law_params, gains, memory, sample, ref,
                                                    dt)
                total = answer
                for value in values:
                    total += value
                if isfinite(total):
                    answered = True
                    u = answer
                    memory = new_memory
                    for j in range(n_terms - 1):
                        terms[k, j] = values[j]
                    terms[k, n_terms - 1] = 0.0      # invalid
            if not answered:
                terms[k, n_terms - 2] = 0.0          # saturated
                terms[k, n_terms - 1] = 1.0          # invalid
            voltage[k] = u
            y[k] = state[0]
            delayed, index = delay_step(valve, delay, index, u)
            conductance, spool = valve_step(valve, spool, delayed)
            state, _ = advance(constants, state, conductance)
            if not isfinite(state[0] + state[1] + state[2] + state[3]):
                done = k + 1
                break
        return y, voltage, terms, done, stamp

    return numba.njit(cache=True, error_model='numpy')(fast_loop), stamp

