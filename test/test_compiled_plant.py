"""The plant compiled by numba (pneumatic_plant.compiled) against the readable model: the
same numbers within 1e-9 m and 1e-3 Pa in every flow regime, with each effect on. Unit
tests, no ROS; numba compiles each wrapper once for the module (cached on disk outside src/).
"""
import math
import os
import random
from dataclasses import replace
from pathlib import Path

import numba
import numpy as np
import pytest

from pneumatic_common.params import load_parameters
from pneumatic_plant import compiled, model, rk4, sensor_model, simulator, valve_dynamics
from pneumatic_plant.model import AxisParameters

PERIOD = 1e-3
POSITION_TOLERANCE = 1e-9   # m
PRESSURE_TOLERANCE = 1e-3   # Pa

compiled.register()         # before the wrappers below are made: numba's cache directory


@numba.njit(cache=True)
def compiled_advance(k, state, u):
    return simulator.advance(k, state, u)


@numba.njit(cache=True)
def compiled_derivatives(params, state, u):
    return model.derivatives(params, state, u)


@numba.njit(cache=True)
def compiled_run(k, kv, ks, state, volts, draws):
    """The plant's chain per period (delay, valve, RK4, sensors) over ``volts``: the true
    states, the measured ones and the sub-steps."""
    n = len(volts)
    states = np.empty((n, 4))
    measured = np.empty((n, 4))
    substeps = np.empty(n, dtype=np.int64)
    buffer = valve_dynamics.delay_buffer(kv, 0.0)
    index = 0
    spool = 0.0
    for i in range(n):
        delayed, index = valve_dynamics.delay_step(kv, buffer, index, volts[i])
        u, spool = valve_dynamics.valve_step(kv, spool, delayed)
        state, substeps[i] = simulator.advance(k, state, u)
        states[i, 0], states[i, 1], states[i, 2], states[i, 3] = state
        seen = sensor_model.measure(ks, state, draws[i, 0], draws[i, 1], draws[i, 2])
        measured[i, 0], measured[i, 1], measured[i, 2], measured[i, 3] = seen
    return states, measured, substeps


@pytest.fixture(scope='module')
def axis():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


#: name -> changes to the configured axis: each effect alone, then all at once.
EFFECTS = {
    'defaults': {},
    'dead zone': {'dead_zone': 0.4},
    'spool lag': {'spool_time_constant': 6e-3},
    'asymmetric': {'negative_conductance_ratio': 0.7},
    'delay': {'transport_delay_samples': 2},
    'leak': {'leakage_conductance': 3e-11},
    'friction': {'coulomb_friction': 15.0, 'stribeck_friction': 8.0},
    'all': {'dead_zone': 0.3, 'spool_time_constant': 4e-3, 'negative_conductance_ratio': 1.3,
            'transport_delay_samples': 1, 'leakage_conductance': 2e-11,
            'position_noise': 2e-6, 'pressure_noise': 300.0, 'position_resolution': 1e-6,
            'pressure_resolution': 20.0},
}
#: Open loop: full valve into both end stops, small and middling openings (choked,
#: subsonic), reversals while moving, a closed valve, dwelling at the stops (laminar).
STAIRCASE = [(0.4, 10.0), (0.3, -2.0), (0.5, -10.0), (0.2, 0.0), (0.3, 3.0), (0.2, 0.5),
             (0.4, -0.3), (0.5, 6.0), (0.3, -1.0), (0.6, -10.0), (0.3, 1.5), (0.2, -4.0)]


def staircase():
    volts = []
    for seconds, voltage in STAIRCASE:
        volts += [voltage] * round(seconds / PERIOD)
    return volts + [4.0 * math.sin(2 * math.pi * 5.0 * k * PERIOD) for k in range(300)]


def readable_period(params, state, u):
    """One period of the readable reference: model.derivatives, simulator.substeps, RK4."""
    n = simulator.substeps(params, state, u, PERIOD)
    h = PERIOD / n
    x = tuple(state)
    for _ in range(n):
        k1 = model.derivatives(params, x, u)
        k2 = model.derivatives(params, [a + 0.5 * h * d for a, d in zip(x, k1)], u)
        k3 = model.derivatives(params, [a + 0.5 * h * d for a, d in zip(x, k2)], u)
        k4 = model.derivatives(params, [a + h * d for a, d in zip(x, k3)], u)
        x = tuple(a + h / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
                  for a, d1, d2, d3, d4 in zip(x, k1, k2, k3, k4))
    return x, n


def readable_valve(params, volts):
    """u of each period, from docs/model.md's voltage chain written out: delay N, clamp,
    dead zone, s_k = s_{k-1} + (1 - exp(-T/tau)) (v_k - s_{k-1}), Valve.conductance."""
    n, limit, dz = params.transport_delay_samples, params.voltage_max, params.dead_zone
    tau = params.spool_time_constant
    spool, out = 0.0, []
    for i in range(len(volts)):
        v = volts[i - n] if i >= n else 0.0
        v = min(limit, max(-limit, v))
        v = 0.0 if abs(v) <= dz else v - math.copysign(dz, v)
        spool = v if tau == 0.0 else spool + (1.0 - math.exp(-PERIOD / tau)) * (v - spool)
        out.append(params.valve.conductance(spool))
    return out


def assert_close(fast, slow, what):
    fast, slow = np.asarray(fast), np.asarray(slow)
    assert np.abs(fast[..., 0] - slow[..., 0]).max() <= POSITION_TOLERANCE, what
    assert np.abs(fast[..., 2:4] - slow[..., 2:4]).max() <= PRESSURE_TOLERANCE, what


def random_states(params, count, seed):
    """States over every flow regime: anywhere in the stroke and into both end stops, at
    any speed, pressures from below p_atm to above p_s (reverse flow), a third of them at
    the port pressures (laminar branch); with valve openings of both signs and closed."""
    rng = random.Random(seed)
    p_s, p_atm = params.supply_pressure, params.atmospheric_pressure
    for i in range(count):
        y = rng.choice([rng.uniform(0.0, params.stroke), rng.uniform(-2e-4, 0.0),
                        params.stroke + rng.uniform(0.0, 2e-4)])
        p1, p2 = rng.uniform(0.8 * p_atm, 1.05 * p_s), rng.uniform(0.8 * p_atm, 1.05 * p_s)
        if i % 3 == 0:
            p1 = p_s * (1 - rng.uniform(-1e-3, 2e-3))
            p2 = p_atm * (1 + rng.uniform(-1e-3, 2e-3))
        u = rng.uniform(-1.0, 1.0) * params.conductance_max
        yield (y, rng.uniform(-1.5, 1.5), p1, p2), rng.choice([u, -u, 0.0])


def test_numba_cache_is_outside_the_sources():
    cache = Path(numba.config.CACHE_DIR).resolve()
    assert cache == compiled.cache_directory().resolve()
    source = Path(model.__file__).resolve().parents[2]         # src/
    assert source not in cache.parents
    if os.environ.get('NUMBA_CACHE_DIR'):
        assert Path(os.environ['NUMBA_CACHE_DIR']).resolve() in cache.parents
    compiled.register()                                        # idempotent
    assert numba.config.CACHE_DIR == str(cache)


def test_importing_the_model_and_the_simulator_does_not_import_numba():
    import subprocess
    import sys
    code = ('import sys; import pneumatic_plant.model, pneumatic_plant.simulator, '
            'pneumatic_plant.valve_dynamics, pneumatic_plant.sensor_model, '
            'pneumatic_plant.plant_node; print("numba" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == 'False'


def test_as_tuple_has_the_fields_of_the_parameters(axis):
    params = compiled.as_tuple(replace(axis, transport_delay_samples=3))
    assert params._fields == tuple(f for f in AxisParameters.__dataclass_fields__)
    assert params.mass == axis.mass and params.transport_delay_samples == 3
    assert type(params.transport_delay_samples) is int and type(params.mass) is float


@pytest.mark.parametrize('effect', ['defaults', 'leak', 'friction'])
def test_compiled_derivatives_are_the_models(axis, effect):
    params = replace(axis, **EFFECTS[effect])
    as_tuple = compiled.as_tuple(params)
    for state, u in random_states(params, 600, seed=11):
        fast = compiled_derivatives(as_tuple, state, u)
        slow = model.derivatives(params, state, u)
        assert all(math.isclose(f, s, rel_tol=1e-12, abs_tol=1e-6)
                   for f, s in zip(fast, slow)), (state, u, fast, slow)


@pytest.mark.parametrize('effect', ['defaults', 'leak', 'friction'])
def test_compiled_advance_agrees_with_the_readable_model_in_every_regime(axis, effect):
    """One period from states of every regime: the same sub-steps and the same state."""
    params = replace(axis, **EFFECTS[effect])
    k = rk4.plant_constants(params, PERIOD)
    for state, u in random_states(params, 300, seed=12):
        (fast, n_fast), (slow, n_slow) = compiled_advance(k, state, u), readable_period(
            params, state, u)
        assert n_fast == n_slow, (state, u)
        assert_close(fast, slow, (state, u))


@pytest.mark.parametrize('effect', list(EFFECTS))
def test_compiled_plant_follows_the_readable_model_over_a_trajectory(axis, effect):
    """The whole chain over 4.8 s of the staircase (both valve signs, choked, subsonic and
    laminar flow, both end stops): compiled against the readable valve chain + RK4 on
    model.derivatives, period by period from the same state, and the whole run against the
    Python Simulator."""
    params = replace(axis, **EFFECTS[effect])
    volts = staircase()
    k = rk4.plant_constants(params, PERIOD)
    kv = valve_dynamics.valve_constants(params, PERIOD)
    ks = sensor_model.sensor_constants(params)
    draws = np.random.default_rng(3).standard_normal((len(volts), 3))
    states, measured, substeps = compiled_run(k, kv, ks, params.initial_state(),
                                              np.array(volts), draws)
    # period by period against the readable reference (every third period, to keep the
    # test short), from the same state
    us = readable_valve(params, volts)
    for i in range(0, len(volts), 3):
        previous = tuple(states[i - 1]) if i else params.initial_state()
        slow, n = readable_period(params, previous, us[i])
        assert substeps[i] == n, i
        assert_close(states[i], slow, (effect, i))
    # the regimes were visited
    p_s, p_atm = params.supply_pressure, params.atmospheric_pressure
    u = np.array(us)
    ports = np.where(u[:, None] >= 0.0, [p_s, p_atm], [p_atm, p_s])
    ratio = np.minimum(states[:, 2:4], ports) / np.maximum(states[:, 2:4], ports)
    open_valve = u[:, None] != 0.0
    b, r_lam = params.critical_pressure_ratio, params.laminar_pressure_ratio
    assert np.sum(open_valve & (ratio <= b)) >= 40, 'choked'
    assert np.sum(open_valve & (ratio > b) & (ratio <= r_lam)) >= 40, 'subsonic'
    assert np.sum(open_valve & (ratio > r_lam)) >= 40, 'laminar'
    assert np.sum(u > 0) >= 500 and np.sum(u < 0) >= 500, 'both valve signs'
    assert np.sum(states[:, 0] < 0.0) >= 5 and np.sum(states[:, 0] > params.stroke) >= 5
    # against the Python Simulator and sensor model over the whole run
    sim = simulator.Simulator(params, PERIOD)
    python = np.array([sim.step(v) for v in volts])
    assert_close(states, python, effect)
    seen = np.array([sensor_model.measure(ks, tuple(s), *d) for s, d in zip(python, draws)])
    np.testing.assert_allclose(measured[:, 1], seen[:, 1], rtol=0, atol=1e-9)
    assert_close(measured, seen, effect)
