"""The effects of a real axis (docs/model.md, "Effects of a real axis"): each does what the
page says, and with the defaults nothing changes, bit for bit. Unit tests, no ROS."""
import math
from dataclasses import replace

import numpy as np
import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_plant import model, rk4, sensor_model, valve_dynamics
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.plant_settings import PlantSettings
from pneumatic_plant.simulator import Simulator

PERIOD = 1e-3
#: (duration s, voltage V) held: both directions, small and full openings, end stops.
PROFILE = [(0.3, 10.0), (0.2, -2.0), (0.4, -10.0), (0.1, 0.0), (0.2, 3.0), (0.2, 0.4),
           (0.3, -0.3), (0.3, 6.0), (0.2, -1.0)]


@pytest.fixture(scope='module')
def axis():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


def profile_volts():
    volts = []
    for seconds, voltage in PROFILE:
        volts += [voltage] * round(seconds / PERIOD)
    return volts + [4.0 * math.sin(2 * math.pi * 5.0 * k * PERIOD) for k in range(300)]


def run(params, volts, sim=None):
    sim = sim or Simulator(params, PERIOD)
    return np.array([sim.step(v) for v in volts])


# -- the defaults ---------------------------------------------------------------------
def test_the_configured_axis_has_every_effect_off(axis):
    assert (axis.dead_zone, axis.spool_time_constant, axis.negative_conductance_ratio,
            axis.transport_delay_samples, axis.leakage_conductance) == (0.0, 0.0, 1.0, 0, 0.0)
    assert (axis.position_noise, axis.pressure_noise, axis.position_resolution,
            axis.pressure_resolution) == (0.0, 0.0, 0.0, 0.0)
    assert type(axis.transport_delay_samples) is int
    assert axis == AxisParameters(**{f: getattr(axis, f) for f in (
        'piston_area_1', 'piston_area_2', 'mass', 'atmospheric_pressure', 'viscous_friction',
        'coulomb_friction', 'stribeck_friction', 'stribeck_velocity',
        'friction_smoothing_velocity', 'adiabatic_index', 'dead_volume_1', 'dead_volume_2',
        'stroke', 'gas_constant', 'temperature', 'air_density', 'supply_pressure',
        'critical_pressure_ratio', 'laminar_pressure_ratio', 'end_stop_stiffness',
        'end_stop_damping', 'end_stop_damping_depth', 'initial_position', 'initial_velocity',
        'initial_pressure_1', 'initial_pressure_2', 'voltage_max', 'conductance_max')})


def test_with_the_defaults_the_valve_chain_changes_nothing_bit_for_bit(axis):
    """The Simulator (delay line, dead zone, lag, conductance per direction) gives exactly
    the states of the bare kernel fed u = C_max V / voltage_max of the clamped voltage."""
    volts = profile_volts() + [25.0] * 30 + [-40.0] * 30
    states = run(axis, volts)
    k = rk4.plant_constants(axis, PERIOD)
    state, bare = axis.initial_state(), []
    for v in volts:
        v = min(axis.voltage_max, max(-axis.voltage_max, v))
        state, _ = rk4.advance(k, state, axis.conductance_max * v / axis.voltage_max)
        bare.append(state)
    assert states.tobytes() == np.array(bare).tobytes()


def test_with_the_defaults_the_model_has_no_leak_and_a_symmetric_valve(axis):
    for u in (3e-8, -3e-8, 0.0):
        for p1, p2 in ((5e5, 2e5), (1.2e5, 5.9e5)):
            m1, m2 = model.chamber_flows(axis, u, p1, p2)
            if u >= 0.0:
                plain = (model.orifice_flow(axis, u, axis.supply_pressure, p1),
                         -model.orifice_flow(axis, u, p2, axis.atmospheric_pressure))
            else:
                plain = (-model.orifice_flow(axis, -u, p1, axis.atmospheric_pressure),
                         model.orifice_flow(axis, -u, axis.supply_pressure, p2))
            assert (m1, m2) == plain
    volts = np.linspace(-10.0, 10.0, 41)
    assert np.array_equal(axis.valve.conductance(volts), 1e-7 * volts / 10.0)
    assert axis.valve.conductance(-4.0) == 1e-7 * -4.0 / 10.0


def test_sensors_at_their_defaults_report_the_state_itself(axis):
    ks = sensor_model.sensor_constants(axis)
    state = (0.123456789, -0.3, 345678.9, 123456.7)
    assert sensor_model.is_exact(ks)
    assert sensor_model.measure(ks, state, 1.0, -2.0, 0.5) == state
    sensors = sensor_model.Sensors(axis, seed=1)
    assert sensors.read(0, state) is state


# -- dead zone -------------------------------------------------------------------------
def test_dead_zone_gives_no_flow_inside_the_band_and_shifts_the_voltage_outside(axis):
    zoned = replace(axis, dead_zone=0.5)
    kv = valve_dynamics.valve_constants(zoned, PERIOD)
    for v in (0.0, 0.3, -0.3, 0.5, -0.5):
        assert valve_dynamics.valve_step(kv, 0.0, v) == (0.0, 0.0)
    assert valve_dynamics.dead_zone(kv, 2.0) == 1.5
    assert valve_dynamics.dead_zone(kv, -2.0) == -1.5
    assert valve_dynamics.dead_zone(kv, 12.0) == 11.5          # before the clamp
    assert valve_dynamics.valve_step(kv, 0.0, 12.0)[1] == 9.5  # clamped first
    # in the band nothing moves; outside it the axis answers V - dz
    sim = Simulator(zoned, PERIOD)
    sim.reset((0.3, 0.0, 4e5, 4e5))
    assert run(zoned, [0.45] * 300 + [-0.45] * 300, sim)[-1].tolist() == [0.3, 0.0, 4e5, 4e5]
    volts = [2.0] * 200 + [-3.0] * 200
    assert run(zoned, volts).tobytes() == run(axis, [v - math.copysign(0.5, v)
                                                     for v in volts]).tobytes()


def test_dead_zone_must_be_below_the_valve_range(axis):
    with pytest.raises(ConfigError, match='"valve.dead_zone" = 10.0: must be below'):
        replace(axis, dead_zone=10.0).validate()
    with pytest.raises(ConfigError, match='"valve.dead_zone"'):
        replace(axis, dead_zone=-0.1).validate()


# -- spool lag ---------------------------------------------------------------------------
@pytest.mark.parametrize('tau', [0.5e-3, 3e-3, 10e-3])
def test_spool_lag_step_response_after_n_periods_is_one_minus_exp(axis, tau):
    lagged = replace(axis, spool_time_constant=tau)
    sim = Simulator(lagged, PERIOD)
    for n in range(1, 41):
        sim.step(4.0)
        assert sim.spool == pytest.approx(4.0 * (1.0 - math.exp(-n * PERIOD / tau)),
                                          rel=1e-12, abs=1e-15)
    sim.reset()
    assert sim.spool == 0.0


def test_spool_lag_holds_its_voltage_over_each_period(axis):
    """The lagged valve is the bare kernel fed the spool's voltage of each period."""
    lagged = replace(axis, spool_time_constant=4e-3)
    volts = profile_volts()[:800]
    states = run(lagged, volts)
    gain = 1.0 - math.exp(-PERIOD / 4e-3)
    k, state, spool = rk4.plant_constants(lagged, PERIOD), lagged.initial_state(), 0.0
    for v, expected in zip(volts, states):
        spool = spool + gain * (v - spool)
        state, _ = rk4.advance(k, state, 1e-7 * spool / 10.0)
        assert state == tuple(expected)
    assert not np.array_equal(states, run(axis, volts))


# -- asymmetric conductance ---------------------------------------------------------------
def test_asymmetric_conductance_scales_only_the_negative_direction(axis):
    valve = replace(axis, negative_conductance_ratio=0.6).valve
    assert valve.conductance(5.0) == axis.valve.conductance(5.0)
    assert valve.conductance(-5.0) == pytest.approx(0.6 * axis.valve.conductance(-5.0),
                                                    rel=1e-15)
    volts = np.linspace(-10.0, 10.0, 21)
    np.testing.assert_allclose(valve.conductance(volts),
                               np.where(volts < 0, 0.6, 1.0) * 1e-7 * volts / 10.0, rtol=1e-15)
    for u in (-6e-8, -1e-9, 0.0, 2e-8):      # voltage() inverts conductance(), both signs
        assert valve.conductance(valve.voltage(u)) == pytest.approx(u, rel=1e-14, abs=1e-30)
    np.testing.assert_allclose(valve.voltage(valve.conductance(volts)), volts, rtol=1e-14)


def test_asymmetric_conductance_scales_the_flow_for_a_negative_command(axis):
    asym = replace(axis, negative_conductance_ratio=0.6)
    for p1, p2 in ((5e5, 2e5), (1.5e5, 3e5), (5.99e5, 1.001e5)):
        slow = model.chamber_flows(asym, asym.valve.conductance(-5.0), p1, p2)
        full = model.chamber_flows(axis, axis.valve.conductance(-5.0), p1, p2)
        assert slow == pytest.approx((0.6 * full[0], 0.6 * full[1]), rel=1e-12)
        assert (model.chamber_flows(asym, asym.valve.conductance(5.0), p1, p2)
                == model.chamber_flows(axis, axis.valve.conductance(5.0), p1, p2))
    # in the simulation -5 V of the weaker direction acts as -3 V of the symmetric valve
    np.testing.assert_allclose(run(asym, [-5.0] * 400), run(axis, [-3.0] * 400),
                               rtol=1e-9, atol=1e-12)


# -- leakage -------------------------------------------------------------------------------
def test_leak_flows_from_the_higher_to_the_lower_chamber(axis):
    leaky = replace(axis, leakage_conductance=2e-11)
    for u in (0.0, 3e-8, -3e-8):
        for p1, p2 in ((5e5, 2e5), (1.5e5, 4e5)):
            m1, m2 = model.chamber_flows(leaky, u, p1, p2)
            n1, n2 = model.chamber_flows(axis, u, p1, p2)
            leak = 2e-11 * (p1 - p2)
            assert (m1, m2) == pytest.approx((n1 - leak, n2 + leak), rel=1e-13)
            assert (m1 < n1) == (p1 > p2)
    assert model.chamber_flows(leaky, 0.0, 5e5, 2e5) == pytest.approx((-6e-6, 6e-6))


def test_leak_conserves_the_mass_in_a_closed_valve(axis):
    """Isothermal (gamma = 1), so the mass of chamber i is p_i V_i / (R T) whatever the
    piston does: with the valve closed the leak moves mass from the higher pressure to the
    lower, and the total stays as it was."""
    leaky = replace(axis, leakage_conductance=2e-11, adiabatic_index=1.0)
    rt = axis.gas_constant * axis.temperature

    def masses(state):
        v1, v2 = model.chamber_volumes(leaky, state[0])
        return state[2] * v1 / rt, state[3] * v2 / rt

    sim = Simulator(leaky, PERIOD)
    sim.reset((0.3, 0.0, 5e5, 2e5))
    start = masses(sim.state)
    previous = start
    for _ in range(500):
        now = masses(sim.step(0.0))
        assert now[0] < previous[0] and now[1] > previous[1]
        previous = now
    assert sum(now) == pytest.approx(sum(start), rel=1e-9)
    assert start[0] - now[0] > 1e-3 * start[0]          # a visible amount moved
    # the same run without the leak moves no mass at all
    tight = replace(leaky, leakage_conductance=0.0)
    sim = Simulator(tight, PERIOD)
    sim.reset((0.3, 0.0, 5e5, 2e5))
    for _ in range(500):
        state = sim.step(0.0)
    assert masses(state) == pytest.approx(start, rel=1e-9)


def test_leak_is_in_the_fast_kernel_as_in_the_model(axis):
    leaky = replace(axis, leakage_conductance=3e-11)
    k = rk4.plant_constants(leaky, PERIOD)
    for state in ((0.3, 0.2, 5e5, 2e5), (0.01, -0.5, 1.3e5, 5.5e5)):
        for u in (0.0, 4e-8, -4e-8):
            assert rk4.derivatives(k, state, u) == pytest.approx(
                model.derivatives(leaky, state, u), rel=1e-12, abs=1e-6)


# -- transport delay -----------------------------------------------------------------------
@pytest.mark.parametrize('samples', [1, 2, 5])
def test_delay_shifts_the_response_by_exactly_n_samples(axis, samples):
    delayed = replace(axis, transport_delay_samples=samples)
    volts = profile_volts()[:900]
    late = run(delayed, volts)
    assert late.tobytes() == run(axis, [0.0] * samples + volts[:-samples]).tobytes()


def test_reset_clears_the_delay_line_and_the_spool(axis):
    params = replace(axis, transport_delay_samples=3, spool_time_constant=5e-3, dead_zone=0.2)
    sim = Simulator(params, PERIOD)
    volts = profile_volts()[:400]
    first = run(params, volts, sim)
    assert sim.spool != 0.0
    sim.reset()
    assert sim.spool == 0.0
    assert run(params, volts, sim).tobytes() == first.tobytes()


def test_a_new_delay_takes_effect_with_the_last_command_held(axis):
    sim = Simulator(axis, PERIOD)
    for _ in range(10):
        sim.step(2.0)
    sim.params = replace(axis, transport_delay_samples=2)
    reference = Simulator(axis, PERIOD)
    reference.reset(sim.state)
    assert [sim.step(-1.0) for _ in range(5)] == [reference.step(v) for v in
                                                   (2.0, 2.0, -1.0, -1.0, -1.0)]


def test_the_delay_is_a_whole_number_of_periods(axis):
    values = load_parameters('plant_node')
    for bad in (1.5, -1):
        with pytest.raises(ConfigError, match='"valve.transport_delay_samples"'):
            AxisParameters.from_parameters(dict(values,
                                                **{'valve.transport_delay_samples': bad}))
    two = AxisParameters.from_parameters(dict(values, **{'valve.transport_delay_samples': 2}))
    assert two.transport_delay_samples == 2


# -- sensors ---------------------------------------------------------------------------------
def test_noise_has_the_configured_standard_deviation_and_no_bias(axis):
    noisy = replace(axis, position_noise=2e-5, pressure_noise=300.0)
    ks = sensor_model.sensor_constants(noisy)
    rng = np.random.default_rng(7)
    state = (0.25, 0.4, 4e5, 2e5)
    draws = rng.standard_normal((20000, 3))
    readings = np.array([sensor_model.measure(ks, state, *n) for n in draws])
    n = len(readings)
    assert np.all(readings[:, 1] == 0.4)                 # the velocity passes unchanged
    for column, sigma in ((0, 2e-5), (2, 300.0), (3, 300.0)):
        error = readings[:, column] - state[column]
        assert abs(error.mean()) < 4.0 * sigma / math.sqrt(n)
        assert error.std() == pytest.approx(sigma, rel=0.03)
    # the two pressures get independent draws
    assert abs(np.corrcoef(readings[:, 2], readings[:, 3])[0, 1]) < 0.05


def test_quantisation_rounds_to_the_resolution(axis):
    coarse = replace(axis, position_resolution=1e-5, pressure_resolution=50.0)
    ks = sensor_model.sensor_constants(coarse)
    rng = np.random.default_rng(8)
    for _ in range(2000):
        state = (rng.uniform(0, 0.6), rng.uniform(-1, 1), rng.uniform(1e5, 6e5),
                 rng.uniform(1e5, 6e5))
        y, v, p1, p2 = sensor_model.measure(ks, state, 0.0, 0.0, 0.0)
        assert v == state[1]
        for got, true, q in ((y, state[0], 1e-5), (p1, state[2], 50.0), (p2, state[3], 50.0)):
            assert abs(got - true) <= 0.5 * q * (1 + 1e-9)
            assert abs(got / q - round(got / q)) < 1e-6
    assert sensor_model.quantise(0.125, 0.25) == 0.0      # round half to even
    assert sensor_model.quantise(0.375, 0.25) == 0.5


def test_noise_is_drawn_once_per_sample_and_repeats_with_the_seed(axis):
    noisy = replace(axis, position_noise=1e-4, pressure_noise=100.0)
    state = axis.initial_state()
    first, again = sensor_model.Sensors(noisy, 5), sensor_model.Sensors(noisy, 5)
    a = [first.read(stamp, state) for stamp in (0, 0, 1, 1, 2)]
    assert a[0] == a[1] and a[2] == a[3] and len({a[0], a[2], a[4]}) == 3
    assert [again.read(stamp, state) for stamp in (0, 1, 2)] == [a[0], a[2], a[4]]
    assert sensor_model.Sensors(noisy, 6).read(0, state) != a[0]
    first.forget()
    assert first.read(2, state) != a[4]                  # a reset sample is drawn anew


def test_the_noise_stream_is_numpys_random_state_in_the_order_y_p1_p2(axis):
    """The stream the offline loops draw (closed_loop, fast_loop): RandomState(seed)
    standard normals, n_y then n_p1, n_p2 per sample; none for a noise that is off."""
    state = axis.initial_state()
    both = replace(axis, position_noise=1e-4, pressure_noise=100.0)
    stream = np.random.RandomState(9).standard_normal(30)
    sensors = sensor_model.Sensors(both, 9)
    for i in range(10):
        n_y, n_p1, n_p2 = stream[3 * i:3 * i + 3]
        assert sensors.read(i, state) == (state[0] + 1e-4 * n_y, state[1],
                                          state[2] + 100.0 * n_p1, state[3] + 100.0 * n_p2)
    pressures_only = sensor_model.Sensors(replace(axis, pressure_noise=100.0), 9)
    y, _, p1, p2 = pressures_only.read(0, state)
    assert (y, p1, p2) == (state[0], state[2] + 100.0 * stream[0], state[3] + 100.0 * stream[1])


def test_plant_node_takes_a_noise_seed():
    values = load_parameters('plant_node')
    assert PlantSettings.from_parameters(values).noise_seed == 0
    assert PlantSettings.from_parameters(dict(values, noise_seed=42)).noise_seed == 42
    for bad in (-1, 2 ** 32):
        with pytest.raises(ConfigError, match='"noise_seed"'):
            PlantSettings.from_parameters(dict(values, noise_seed=bad))
