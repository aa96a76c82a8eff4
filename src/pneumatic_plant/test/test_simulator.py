"""The fixed-period integrator: accuracy against a stiff reference solver, the fast path
against the readable model, physical behaviour and repeatability.

Run with ``-s`` to see the accuracy figures that docs/model.md quotes.
"""
import math
import random
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pneumatic_common.params import load_parameters
from pneumatic_plant import model, simulator
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.simulator import Simulator

PERIOD = 1e-3

#: Open-loop test profile, (duration s, voltage V) held: full valve into both end stops and
#: dwelling there (laminar flow in the small chamber), small and middling openings (choked
#: and subsonic flow), a closed valve, and voltage reversals while the piston moves.
STAIRCASE = [(0.4, 10.0), (0.3, -2.0), (0.5, -10.0), (0.2, 0.0), (0.3, 3.0), (0.2, 0.5),
             (0.4, -0.3), (0.5, 6.0), (0.3, -1.0), (0.6, -10.0), (0.3, 1.5), (0.5, 10.0),
             (0.2, -4.0)]
#: ... then a 5 Hz, 4 V sine for 0.3 s, a new voltage every period.
SINE_SECONDS = 0.3


@pytest.fixture(scope='module')
def axis():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


@pytest.fixture(scope='module')
def reference(axis):
    """The stiff solver's answer to :func:`accuracy_profile` (about 5 s to compute)."""
    return reference_solution(axis, accuracy_profile())


def accuracy_profile():
    """5 s of valve voltages, one per period."""
    volts = []
    for seconds, voltage in STAIRCASE:
        volts += [voltage] * round(seconds / PERIOD)
    volts += [4.0 * math.sin(2 * math.pi * 5.0 * k * PERIOD)
              for k in range(round(SINE_SECONDS / PERIOD))]
    return volts


def simulate(params, volts, **options):
    """(states after each period, sub-steps of each period) as arrays."""
    sim = Simulator(params, PERIOD, **options)
    states, substeps = [], []
    for voltage in volts:
        states.append(sim.step(voltage))
        substeps.append(sim.last_substeps)
    return np.array(states), np.array(substeps)


def reference_solution(params, volts):
    """model.derivatives integrated by Radau at rtol 1e-9 under the same zero-order hold:
    one solve_ivp per run of equal voltages, sampled at every period's end."""
    x = np.array(params.initial_state())
    out, start = [], 0
    while start < len(volts):
        end = start
        while end < len(volts) and volts[end] == volts[start]:
            end += 1
        u = model.voltage_to_conductance(params, volts[start])
        times = np.arange(1, end - start + 1) * PERIOD
        solution = solve_ivp(lambda t, s: model.derivatives(params, s, u), (0.0, times[-1]),
                             x, method='Radau', t_eval=times, rtol=1e-9,
                             atol=[1e-11, 1e-9, 1e-4, 1e-4])
        assert solution.success, solution.message
        out.append(solution.y.T)
        x = solution.y[:, -1]
        start = end
    return np.vstack(out)


def flow_regimes(params, volts, states):
    """Per sample and chamber: the valve's pressure ratio r = min/max(p, port) while the
    valve is open (NaN when closed); the ports follow the sign of the command."""
    volts = np.asarray(volts)
    p_s, p_atm = params.supply_pressure, params.atmospheric_pressure
    ports = np.where(volts[:, None] >= 0.0, [p_s, p_atm], [p_atm, p_s])
    pressures = states[:, 2:4]
    ratio = np.minimum(pressures, ports) / np.maximum(pressures, ports)
    return np.where(volts[:, None] != 0.0, ratio, np.nan)


def test_rk4_matches_a_stiff_reference_solver_over_5_s(axis, reference):
    volts = accuracy_profile()
    assert len(volts) == 5000
    states, substeps = simulate(axis, volts)

    # the profile visits every flow regime and both end stops (in the reference solution)
    ratio = flow_regimes(axis, volts, reference)
    b, r_lam = axis.critical_pressure_ratio, axis.laminar_pressure_ratio
    for chamber in (0, 1):
        r = ratio[:, chamber]
        assert np.sum(r <= b) >= 20, 'choked flow not visited'
        assert np.sum((r > b) & (r <= r_lam)) >= 20, 'subsonic flow not visited'
        assert np.sum(r > r_lam) >= 20, 'laminar flow not visited'
    assert np.sum(reference[:, 0] < 0.0) >= 20, 'end stop at y = 0 not reached'
    assert np.sum(reference[:, 0] > axis.stroke) >= 20, 'end stop at y = L not reached'

    error = np.abs(states - reference)
    print(f'\nRK4 vs Radau over 5 s: max |dy| {error[:, 0].max():.2e} m, '
          f'max |dp1| {error[:, 2].max():.2f} Pa, max |dp2| {error[:, 3].max():.2f} Pa, '
          f'{substeps.mean():.2f} sub-steps per period on average, {substeps.max()} at most')
    assert error[:, 0].max() < 1e-5
    assert error[:, 2:4].max() < 100.0


def test_fast_derivatives_match_model_derivatives(axis):
    rough = replace(axis, coulomb_friction=15.0, stribeck_friction=8.0)
    rng = random.Random(3)
    p_s, p_atm = axis.supply_pressure, axis.atmospheric_pressure
    for params in (axis, rough):
        sim = Simulator(params, PERIOD)
        for i in range(1000):
            y = rng.choice([rng.uniform(0.0, axis.stroke), rng.uniform(-2e-4, 0.0),
                            axis.stroke + rng.uniform(0.0, 2e-4)])
            p1, p2 = rng.uniform(0.8 * p_atm, 1.05 * p_s), rng.uniform(0.8 * p_atm, 1.05 * p_s)
            if i % 3 == 0:   # near the port pressures: the laminar branch
                p1 = p_s * (1 - rng.uniform(-1e-3, 2e-3))
                p2 = p_atm * (1 + rng.uniform(-1e-3, 2e-3))
            state = (y, rng.uniform(-1.5, 1.5), p1, p2)
            u = rng.uniform(-1.0, 1.0) * axis.conductance_max
            for u in (u, -u, 0.0):
                fast = sim.derivatives(state, u)
                slow = model.derivatives(params, state, u)
                # relative to the size of the terms summed, as cancellation can leave a
                # derivative much smaller than its terms
                tolerance = 1e-12 * scale(params, state)
                assert all(math.isclose(f, s, rel_tol=1e-12, abs_tol=tolerance)
                           for f, s in zip(fast, slow)), (state, u, fast, slow)


def scale(params, state):
    """Magnitude of the largest term of dp/dt at ``state`` (Pa/s), for tolerances."""
    y, v, p1, p2 = state
    v1, v2 = model.chamber_volumes(params, y)
    flow = (params.conductance_max * params.air_density * params.gas_constant
            * params.temperature * params.supply_pressure)
    return params.adiabatic_index * (flow + params.piston_area_1 * (abs(v) + 1) * max(p1, p2)) \
        / min(v1, v2)


def test_fast_substep_rule_matches_the_readable_rule(axis):
    volts = accuracy_profile()
    sim = Simulator(axis, PERIOD)
    for voltage in volts[::3]:
        state = sim.state
        u = model.voltage_to_conductance(axis, sim.clamp_voltage(voltage))
        sim.step(voltage)
        assert sim.last_substeps == simulator.substeps(axis, state, u, PERIOD)
    rng = random.Random(4)
    for _ in range(3000):
        state = (rng.uniform(-1e-4, axis.stroke + 1e-4), rng.uniform(-1.2, 1.2),
                 rng.uniform(0.9e5, 6.1e5), rng.uniform(0.9e5, 6.1e5))
        voltage = rng.uniform(-axis.voltage_max, axis.voltage_max)
        sim.reset(state)
        sim.step(voltage)
        u = model.voltage_to_conductance(axis, voltage)
        assert sim.last_substeps == simulator.substeps(axis, state, u, PERIOD)


def test_fast_path_integrates_the_readable_model(axis):
    """The simulator's trajectory equals RK4 on model.derivatives with the same sub-steps."""
    volts = accuracy_profile()[:1500]
    states, substeps = simulate(axis, volts)
    x = axis.initial_state()
    for k, voltage in enumerate(volts):
        u = model.voltage_to_conductance(axis, voltage)
        n = simulator.substeps(axis, x, u, PERIOD)
        assert n == substeps[k]
        h = PERIOD / n
        for _ in range(n):
            k1 = model.derivatives(axis, x, u)
            k2 = model.derivatives(axis, [a + 0.5 * h * d for a, d in zip(x, k1)], u)
            k3 = model.derivatives(axis, [a + 0.5 * h * d for a, d in zip(x, k2)], u)
            k4 = model.derivatives(axis, [a + h * d for a, d in zip(x, k3)], u)
            x = tuple(a + h / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
                      for a, d1, d2, d3, d4 in zip(x, k1, k2, k3, k4))
        assert states[k][0] == pytest.approx(x[0], rel=1e-11, abs=1e-13)
        assert states[k][1] == pytest.approx(x[1], rel=1e-9, abs=1e-10)
        assert states[k][2:] == pytest.approx(x[2:], rel=1e-11)


def test_valve_closed_and_piston_at_rest_nothing_moves(axis):
    sim = Simulator(axis, PERIOD)
    for _ in range(2000):
        state = sim.step(0.0)
    assert state == axis.initial_state()
    # also off the home position, with any equal pressures (A1 = A2)
    sim.reset((0.5, 0.0, 5e5, 5e5))
    for _ in range(2000):
        state = sim.step(0.0)
    assert state == (0.5, 0.0, 5e5, 5e5)


def test_symmetric_command_gives_a_mirrored_response(axis):
    centre = axis.stroke / 2
    symmetric = replace(axis, initial_position=centre)
    assert axis.piston_area_1 == axis.piston_area_2 and axis.dead_volume_1 == axis.dead_volume_2
    volts = [3.0] * 200 + [10.0] * 600 + [-1.0] * 300 + [0.0] * 100 + \
        [6.0 * math.sin(2 * math.pi * 3 * k * PERIOD) for k in range(600)]
    plus, _ = simulate(symmetric, volts)
    minus, _ = simulate(symmetric, [-v for v in volts])
    assert plus[:, 0].max() > axis.stroke           # the mirror includes both end stops
    assert plus[:, 0].max() - centre == pytest.approx(centre - minus[:, 0].min(), rel=1e-6)
    np.testing.assert_allclose(plus[:, 0] - centre, -(minus[:, 0] - centre), rtol=0, atol=1e-9)
    np.testing.assert_allclose(plus[:, 1], -minus[:, 1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(plus[:, 2], minus[:, 3], rtol=1e-9)
    np.testing.assert_allclose(plus[:, 3], minus[:, 2], rtol=1e-9)


def test_pressures_stay_between_atmosphere_and_supply(axis):
    """With the valve commanded anywhere in +-10 V, the pressures stay within
    [p_atm, p_s] but for the piston's own compression and expansion: the valve alone never
    drives a pressure out (test_model), a moving piston can (the air cushion of
    docs/model.md), by well under 1 % of p_s here."""
    p_atm, p_s = axis.atmospheric_pressure, axis.supply_pressure
    states, _ = simulate(axis, accuracy_profile())
    pressures = states[:, 2:4]
    print(f'\npressures in [{pressures.min():.0f}, {pressures.max():.0f}] Pa')
    assert pressures.min() >= p_atm - 0.01 * p_s
    assert pressures.max() <= p_s * 1.01
    # with the piston at rest against a stop the pressures only relax towards their ports
    sim = Simulator(axis, PERIOD)
    sim.reset((axis.stroke + 2.45e-6, 0.0, p_s, p_atm))
    for voltage in [2.0] * 300 + [9.0] * 300 + [0.5] * 300:
        _, _, p1, p2 = sim.step(voltage)
        assert p_atm - 1.0 <= p1 <= p_s + 1.0 and p_atm - 1.0 <= p2 <= p_s + 1.0


def test_end_stops_hold_the_piston_within_a_tenth_of_a_millimetre(axis):
    """Full valve from stop to stop: the piston hits at its top speed (about
    A (p_s - p_atm) / B = 1.02 m/s) and penetrates less than 0.1 mm (docs/model.md: about
    v sqrt(M / k) / e for the near-critically damped contact). An impact lasts under 1 ms,
    so each is watched through a second simulator sampling every 10 us."""
    sim = Simulator(axis, PERIOD)
    sim.reset((0.0, 0.0, axis.atmospheric_pressure, axis.supply_pressure))
    fine = Simulator(axis, 1e-5)
    penetration, speed = [], 0.0
    for voltage, approaching in ((10.0, lambda y: y > axis.stroke - 0.01),
                                 (-10.0, lambda y: y < 0.01)):
        while not approaching(sim.state[0]):
            speed = max(speed, abs(sim.step(voltage)[1]))
        fine.reset(sim.state)
        path = np.array([fine.step(voltage)[0] for _ in range(3000)])   # 30 ms
        penetration.append(path.max() - axis.stroke if voltage > 0 else -path.min())
        for _ in range(100):                   # the coarse run through the impact
            sim.step(voltage)
        for _ in range(400):                   # then the valve holds the piston at the stop
            y = sim.step(voltage)[0]
            assert abs(y - (axis.stroke if voltage > 0 else 0.0)) < 1e-5
    print(f'\nend stops: top speed {speed:.3f} m/s, penetration {penetration[0] * 1e3:.4f} mm '
          f'at L, {penetration[1] * 1e3:.4f} mm at 0')
    assert speed > 1.0
    assert 0.0 < penetration[0] < 1e-4 and 0.0 < penetration[1] < 1e-4


def test_two_runs_of_the_same_input_are_bit_identical(axis):
    volts = accuracy_profile()[::2]
    first, _ = simulate(axis, volts)
    second, _ = simulate(axis, volts)
    assert first.tobytes() == second.tobytes()
    sim = Simulator(axis, PERIOD)
    again = [sim.step(v) for v in volts[:500]]
    sim.reset()
    assert [sim.step(v) for v in volts[:500]] == again


def test_step_clamps_the_voltage_and_rejects_nan(axis):
    high, low = Simulator(axis, PERIOD), Simulator(axis, PERIOD)
    for _ in range(50):
        assert high.step(50.0) == low.step(axis.voltage_max)
    assert high.clamp_voltage(-1e9) == -axis.voltage_max
    assert high.step(np.float64(3.0)) == low.step(3.0)
    assert type(high.state[0]) is float
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match='finite'):
            high.step(bad)
    assert high.steps == 51 and high.time == pytest.approx(0.051)


def test_new_parameters_take_effect_at_the_next_step(axis):
    sim = Simulator(axis, PERIOD)
    for _ in range(100):
        sim.step(4.0)
    state = sim.state
    stronger = replace(axis, supply_pressure=8e5)
    sim.params = stronger
    fresh = Simulator(stronger, PERIOD)
    fresh.reset(state)
    assert [sim.step(4.0) for _ in range(100)] == [fresh.step(4.0) for _ in range(100)]
    assert sim.params is stronger


def test_simulator_rejects_bad_settings(axis):
    with pytest.raises(ValueError, match='period'):
        Simulator(axis, 0.0)
    with pytest.raises(ValueError, match='rate_step_limit'):
        Simulator(axis, PERIOD, rate_step_limit=3.0)
    with pytest.raises(ValueError, match='max_substeps'):
        Simulator(axis, PERIOD, max_substeps=0)


def test_a_smaller_step_limit_shrinks_the_error(axis, reference):
    """The differences to the reference are integration error: with rate_step_limit / 4
    (about 4x the sub-steps) they shrink by more than 4x (less than RK4's 256x, as the
    end-stop impacts cost the method its order)."""
    volts = accuracy_profile()
    coarse, n_coarse = simulate(axis, volts)
    fine, n_fine = simulate(axis, volts, rate_step_limit=0.25)
    assert 3.0 < n_fine.mean() / n_coarse.mean() < 5.0
    for column in (0, 2, 3):
        assert (np.abs(fine - reference)[:, column].max()
                < 0.25 * np.abs(coarse - reference)[:, column].max())
