"""The model's equations, term by term (eqs. 2-7 and docs/model.md)."""
import math
import random
from dataclasses import replace

import pytest

from pneumatic_common.params import load_parameters
from pneumatic_plant import model
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.step_rates import step_rates, stiffness


@pytest.fixture(scope='module')
def axis():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


def test_valve_voltage_maps_linearly_to_the_papers_u(axis):
    assert model.voltage_to_conductance(axis, axis.voltage_max) == axis.conductance_max
    assert model.voltage_to_conductance(axis, -axis.voltage_max) == -axis.conductance_max
    assert model.voltage_to_conductance(axis, 0.0) == 0.0
    assert model.voltage_to_conductance(axis, 2.5) == pytest.approx(0.25 * axis.conductance_max)
    for volts in (-7.3, 0.1, 4.0):
        u = model.voltage_to_conductance(axis, volts)
        assert model.conductance_to_voltage(axis, u) == pytest.approx(volts, rel=1e-15)


def test_flow_function_branches(axis):
    b, r_lam = axis.critical_pressure_ratio, axis.laminar_pressure_ratio
    phi = lambda r: model.flow_function(r, b, r_lam)  # noqa: E731
    assert phi(0.0) == phi(0.3) == phi(b) == 1.0                   # choked
    r = 0.8                                                        # subsonic (ISO 6358)
    assert phi(r) == pytest.approx(math.sqrt(1.0 - ((r - b) / (1.0 - b)) ** 2), rel=1e-15)
    assert phi(1.0) == 0.0                                         # no flow without a drop
    # laminar branch: linear in r, down to 0 at r = 1
    r1, r2 = r_lam + 2e-4, r_lam + 6e-4
    assert phi(r1) / phi(r2) == pytest.approx((1.0 - r1) / (1.0 - r2), rel=1e-12)
    grid = [i / 20000 for i in range(20001)]
    values = [phi(r) for r in grid]
    assert all(0.0 <= v <= 1.0 for v in values)
    assert all(a >= c for a, c in zip(values, values[1:]))         # never increases with r


def test_flow_function_is_continuous_at_b_and_at_the_laminar_ratio(axis):
    b, r_lam = axis.critical_pressure_ratio, axis.laminar_pressure_ratio
    phi = lambda r: model.flow_function(r, b, r_lam)  # noqa: E731
    for eps in (1e-6, 1e-9, 1e-12):
        assert abs(phi(b + eps) - phi(b)) < 10 * eps
        # |phi'| is below 70 on both sides of the laminar ratio
        assert abs(phi(r_lam + eps) - phi(r_lam - eps)) < 140 * eps
    assert phi(r_lam) == pytest.approx(phi(math.nextafter(r_lam, 1.0)), rel=1e-12)


def test_orifice_flow_is_zero_at_equal_pressures_and_antisymmetric(axis):
    c = axis.conductance_max
    for p in (1e5, 3.3e5, 6e5):
        assert model.orifice_flow(axis, c, p, p) == 0.0
    rng = random.Random(1)
    for _ in range(2000):
        a, b = rng.uniform(0.5e5, 7e5), rng.uniform(0.5e5, 7e5)
        assert model.orifice_flow(axis, c, a, b) == -model.orifice_flow(axis, c, b, a)
        assert (model.orifice_flow(axis, c, a, b) > 0.0) == (a > b)
    # choked: C rho0 p_up, whatever the downstream pressure below b * p_up
    assert model.orifice_flow(axis, c, 6e5, 1e5) == pytest.approx(c * axis.air_density * 6e5)
    assert model.orifice_flow(axis, c, 6e5, 1e5) == model.orifice_flow(axis, c, 6e5, 3e5)
    assert model.orifice_flow(axis, 0.5 * c, 6e5, 5e5) == pytest.approx(
        0.5 * model.orifice_flow(axis, c, 6e5, 5e5), rel=1e-15)


def test_positive_command_fills_chamber_1_and_exhausts_chamber_2(axis):
    """Eqs. (6)/(7) with m2 > 0 into chamber 2 and eq. (5) as implemented: chamber 2 is
    filled when the command is negative and exhausted when it is positive."""
    u = model.voltage_to_conductance(axis, 5.0)
    for p1, p2 in ((2e5, 2e5), (3.5e5, 3.5e5), (5.5e5, 1.5e5), (1.2e5, 5.8e5)):
        m1, m2 = model.chamber_flows(axis, u, p1, p2)
        assert m1 > 0.0 > m2
        m1, m2 = model.chamber_flows(axis, -u, p1, p2)
        assert m1 < 0.0 < m2
        state = (0.3, 0.0, p1, p2)
        _, _, dp1, dp2 = model.derivatives(axis, state, u)
        assert dp1 > 0.0 > dp2
        _, _, dp1, dp2 = model.derivatives(axis, state, -u)
        assert dp1 < 0.0 < dp2
    assert model.chamber_flows(axis, 0.0, 2e5, 5e5) == (0.0, 0.0)
    # filling from p_s and exhausting to p_atm are the same orifice law
    m1, m2 = model.chamber_flows(axis, u, 4e5, 3e5)
    assert m1 == model.orifice_flow(axis, u, axis.supply_pressure, 4e5)
    assert m2 == -model.orifice_flow(axis, u, 3e5, axis.atmospheric_pressure)


def test_valve_never_drives_a_pressure_out_of_atmosphere_to_supply(axis):
    """At p = p_atm or p = p_s (or beyond) the valve's part of dp/dt points back inside;
    only the piston's compression or expansion term can take a pressure out."""
    rng = random.Random(2)
    p_atm, p_s = axis.atmospheric_pressure, axis.supply_pressure
    for _ in range(500):
        u = rng.uniform(-1.0, 1.0) * axis.conductance_max
        y, v = rng.uniform(0.0, axis.stroke), rng.uniform(-1.0, 1.0)
        for p in (p_atm, p_s, p_atm * rng.uniform(0.9, 1.0), p_s * rng.uniform(1.0, 1.1)):
            other = rng.uniform(p_atm, p_s)
            v1, v2 = model.chamber_volumes(axis, y)
            gamma = axis.adiabatic_index
            _, _, dp1, _ = model.derivatives(axis, (y, v, p, other), u)
            _, _, _, dp2 = model.derivatives(axis, (y, v, other, p), u)
            valve1 = dp1 + gamma / v1 * axis.piston_area_1 * v * p
            valve2 = dp2 - gamma / v2 * axis.piston_area_2 * v * p
            scale = 1e-9 * gamma / min(v1, v2) * axis.piston_area_1 * p
            if p <= p_atm:
                assert valve1 >= -scale and valve2 >= -scale
            if p >= p_s:
                assert valve1 <= scale and valve2 <= scale


def test_pneumatic_force_is_eq_3(axis):
    assert model.pneumatic_force(axis, 3.5e5, 3.5e5) == 0.0
    a1, a2 = axis.piston_area_1, axis.piston_area_2
    assert model.pneumatic_force(axis, 6e5, 1e5) == pytest.approx(a1 * 6e5 - a2 * 1e5)
    rod = replace(axis, piston_area_2=0.5 * a1)
    assert model.pneumatic_force(rod, 3e5, 3e5) == pytest.approx(
        a1 * 3e5 - 0.5 * a1 * 3e5 - 0.5 * a1 * axis.atmospheric_pressure)


def test_friction_is_viscous_by_default_and_coulomb_stribeck_optional(axis):
    for v in (-1.0, -1e-4, 0.0, 0.3):
        assert model.friction_force(axis, v) == axis.viscous_friction * v
    rough = replace(axis, coulomb_friction=20.0, stribeck_friction=10.0)
    fast, creep = 0.5, 1e-5
    assert model.friction_force(rough, fast) == pytest.approx(240.0 * fast + 20.0, rel=1e-9)
    assert model.friction_force(rough, -fast) == -model.friction_force(rough, fast)
    # at the breakaway scale (v_eps << v << v_stribeck) the peak is Fc + Fs
    v = 20 * rough.friction_smoothing_velocity * 0.25
    assert model.friction_force(rough, v) - 240.0 * v == pytest.approx(
        (20.0 + 10.0 * math.exp(-(v / rough.stribeck_velocity) ** 2)), rel=1e-3)
    # smoothed through zero velocity: continuous, no jump of the full Coulomb force
    assert abs(model.friction_force(rough, creep)) < 0.5


def test_end_stops_push_out_only_and_are_continuous_at_contact(axis):
    stop = model.end_stop_force
    assert stop(axis, 0.0, -1.0) == stop(axis, axis.stroke, 1.0) == 0.0
    assert stop(axis, 0.3, 5.0) == 0.0
    assert stop(axis, -1e-6, 0.0) == pytest.approx(axis.end_stop_stiffness * 1e-6)
    assert stop(axis, axis.stroke + 1e-6, 0.0) == pytest.approx(
        -axis.end_stop_stiffness * 1e-6, rel=1e-6)
    # damping ramps in over end_stop_damping_depth: the force is continuous at contact
    assert stop(axis, -1e-12, -1.0) < 1e-2
    deep = -2 * axis.end_stop_damping_depth
    assert stop(axis, deep, -1.0) == pytest.approx(
        axis.end_stop_stiffness * -deep + axis.end_stop_damping)
    # leaving the stop fast, the damper would pull: the force is clipped at 0
    assert stop(axis, -1e-6, 1.0) == 0.0
    assert stop(axis, axis.stroke + 1e-6, -1.0) == 0.0


def test_derivatives_are_eqs_2_to_5(axis):
    y, v, p1, p2 = 0.2, 0.4, 4e5, 2e5
    u = model.voltage_to_conductance(axis, 3.0)
    dy, dv, dp1, dp2 = model.derivatives(axis, (y, v, p1, p2), u)
    a, gamma = axis.piston_area_1, axis.adiabatic_index
    rt = axis.gas_constant * axis.temperature
    v1 = axis.dead_volume_1 + a * y
    v2 = axis.dead_volume_2 + a * (axis.stroke - y)
    m1 = u * axis.air_density * axis.supply_pressure * model.flow_function(
        p1 / axis.supply_pressure, axis.critical_pressure_ratio, axis.laminar_pressure_ratio)
    m2 = -u * axis.air_density * p2 * model.flow_function(
        axis.atmospheric_pressure / p2, axis.critical_pressure_ratio,
        axis.laminar_pressure_ratio)
    assert dy == v
    assert dv == pytest.approx((a * p1 - a * p2 - axis.viscous_friction * v) / axis.mass)
    assert dp1 == pytest.approx(-gamma / v1 * (v * p1 * a - rt * m1), rel=1e-12)      # (4)
    assert dp2 == pytest.approx(gamma / v2 * (v * p2 * a + rt * m2), rel=1e-12)       # (5)


def test_valve_closed_and_piston_at_rest_is_an_equilibrium(axis):
    assert model.derivatives(axis, axis.initial_state(), 0.0) == (0.0, 0.0, 0.0, 0.0)
    assert model.derivatives(axis, (0.1, 0.0, 5e5, 5e5), 0.0) == (0.0, 0.0, 0.0, 0.0)


def test_step_rates_see_laminar_flow_and_end_stops(axis):
    u = axis.conductance_max
    quiet = step_rates(axis, axis.initial_state(), 0.0, 1e-3)
    assert quiet.contact == 0.0 and quiet.settled == 0.0
    assert quiet.transient < 100.0                       # one sub-step per ms is plenty
    # chamber 1 a hair below supply and chamber 2 at atmosphere: both on the laminar branch
    settled = step_rates(axis, (0.3, 0.0, axis.supply_pressure * (1 - 2e-4),
                                      axis.atmospheric_pressure * (1 + 2e-4)), u, 1e-3)
    assert settled.settled > 1e3 and settled.contact == 0.0
    # the slope of the laminar branch, through the smallest chamber volume
    at_stop = step_rates(axis, (0.0, 0.0, axis.atmospheric_pressure,
                                      axis.supply_pressure), -u, 1e-3)
    laminar_slope = model.flow_function_slope(1.0, axis.critical_pressure_ratio,
                                              axis.laminar_pressure_ratio)
    assert at_stop.settled >= (axis.adiabatic_index / axis.dead_volume_1 * u
                               * axis.air_density * axis.gas_constant * axis.temperature
                               * laminar_slope)
    assert at_stop.contact >= math.sqrt(axis.end_stop_stiffness / axis.mass)
    # moving towards the stop at 1 m/s, 0.5 mm away: contact is within the period
    approaching = step_rates(axis, (0.5e-3, -1.0, 3e5, 3e5), 0.0, 1e-3)
    assert approaching.contact > math.sqrt(axis.end_stop_stiffness / axis.mass)
    assert stiffness(axis, (0.5e-3, -1.0, 3e5, 3e5), 0.0, 1e-3) == max(
        approaching.transient, approaching.settled, approaching.contact)


def test_chamber_volumes_include_the_dead_volumes(axis):
    assert model.chamber_volumes(axis, 0.0) == (
        axis.dead_volume_1, axis.dead_volume_2 + axis.piston_area_2 * axis.stroke)
    v1, v2 = model.chamber_volumes(axis, axis.stroke)
    assert v2 == axis.dead_volume_2
    assert v1 == pytest.approx(axis.dead_volume_1 + axis.piston_area_1 * axis.stroke)
    # deep in a stop the volume stays positive
    assert min(model.chamber_volumes(axis, -1.0)) > 0.0
