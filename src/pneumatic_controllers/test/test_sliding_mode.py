"""Sliding mode, eqs. (17)-(22): hand-computed S, u_eq, u_s with the paper's tuning."""
import math
from dataclasses import replace

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers.sliding_mode import SlidingMode, SlidingModeGains
from pneumatic_plant.model import AxisParameters

A, M, B = 4.9087e-4, 5.8, 240.0
LAM, K_S, PHI, N0, D1, D2 = 150.0, 25.0, 4.0, 926.8, 405.8, 17.27


@pytest.fixture
def axis():
    return AxisParameters.from_parameters(load_parameters('smc_node'))


@pytest.fixture
def gains():
    return SlidingModeGains.from_parameters(load_parameters('smc_node'), voltage_max=10.0)


def test_default_config_is_the_papers_tuning(gains):
    assert (gains.lambda_, gains.k_s, gains.phi, gains.n0, gains.d1, gains.d2) == (
        LAM, K_S, PHI, N0, D1, D2)


def test_outside_the_boundary_layer_by_hand(axis, gains):
    y, dy, p1, p2 = 0.3, 0.5, 4e5, 3e5
    y_d, dy_d, ddy_d, dddy_d = 0.31, 0.4, 1.0, 2.0
    ddy = (A * (p1 - p2) - B * dy) / M                       # eq. (3): -12.226 m/s^2
    s = (ddy - ddy_d) + 2 * LAM * (dy - dy_d) + LAM ** 2 * (y - y_d)   # -208.2 m/s^2
    u_s = -K_S * -1.0                                        # sat(S / phi) = -1
    u_eq = (dddy_d + D2 * ddy + D1 * dy - 2 * LAM * (ddy - ddy_d)
            - LAM ** 2 * (dy - dy_d)) / N0                   # 1.85 V
    wide = replace(gains, u_clamp_min=-100.0, u_clamp_max=100.0)
    voltage, terms = SlidingMode(axis, wide).update((y, dy, p1, p2), (y_d, dy_d, ddy_d, dddy_d), 1e-3)
    assert terms['ddy'] == pytest.approx(ddy, rel=1e-12)
    assert terms['S'] == pytest.approx(s, rel=1e-12)
    assert terms['u_s'] == u_s == 25.0
    assert terms['u_eq'] == pytest.approx(u_eq, rel=1e-12)
    assert voltage == pytest.approx(u_eq + u_s, rel=1e-12)
    assert terms['in_boundary_layer'] == 0.0
    # with the valve's limits, the same sample saturates at +10 V
    voltage, terms = SlidingMode(axis, gains).update((y, dy, p1, p2), (y_d, dy_d, ddy_d, dddy_d), 1e-3)
    assert voltage == 10.0 and terms['saturated'] == 1.0


def test_inside_the_boundary_layer_the_switching_term_is_linear(axis, gains):
    # On the reference in position and velocity, 1 m/s^2 behind in acceleration: S = -1,
    # sat(S/phi) = -0.25, u_s = 6.25 V; u_eq = (d2 ddy + d1 dy + 2 lambda) / n0.
    y, dy, p1, p2 = 0.3, 0.2, 3.6e5, 3.5e5
    ddy = (A * (p1 - p2) - B * dy) / M
    voltage, terms = SlidingMode(axis, replace(gains, u_clamp_min=-100.0, u_clamp_max=100.0)).update(
        (y, dy, p1, p2), (y, dy, ddy + 1.0, 0.0), 1e-3)
    assert terms['S'] == pytest.approx(-1.0, rel=1e-9)
    assert terms['u_s'] == pytest.approx(6.25, rel=1e-9)
    assert terms['u_eq'] == pytest.approx((D2 * ddy + D1 * dy + 2 * LAM * 1.0) / N0, rel=1e-9)
    assert terms['in_boundary_layer'] == 1.0
    assert voltage == pytest.approx(terms['u_eq'] + 6.25, rel=1e-12)


def test_invalid_input_gives_zero_volts(axis, gains):
    voltage, terms = SlidingMode(axis, gains).update((0.3, 0.0, 3e5, math.inf), (0.3, 0, 0, 0), 1e-3)
    assert voltage == 0.0 and terms['invalid'] == 1.0


@pytest.mark.parametrize('change, name', [
    ({'lambda': 0.0}, 'lambda'),
    ({'phi': -1.0}, 'phi'),
    ({'k_s': -5.0}, 'k_s'),
    ({'n0': 0.0}, 'n0'),
    ({'d1': float('nan')}, 'd1'),
    ({'u_clamp_min': -20.0}, 'u_clamp_min'),
])
def test_bad_parameters_name_themselves(change, name):
    values = dict(load_parameters('smc_node'), **change)
    with pytest.raises(ConfigError, match=f'"{name}"'):
        SlidingModeGains.from_parameters(values, voltage_max=10.0)


def test_the_axis_model_gives_n0_d1_d2_of_the_linearised_axis_by_hand(axis, gains):
    # Mid-stroke, both chambers at (p_s + p_atm) / 2 = 3.5e5 Pa, at rest (eqs. 11-15):
    # d2 = B / M, d1 = gamma p0 (A1^2 / V1 + A2^2 / V2) / M, and n0 = gamma R T (A1 m1 / V1
    # - A2 m2 / V2) / M per volt, chamber 1 filling from p_s (ratio 0.5833, just above
    # b = 0.582: subsonic), chamber 2 exhausting to p_atm (ratio 0.286: choked).
    gamma, rt, p0, ps, pa, b = 1.4, 287.05 * 293.15, 3.5e5, 6e5, 1e5, 0.582
    volume = 1.5e-5 + A * 0.3
    per_volt = 1e-7 / 10.0 * 1.204                       # C_max / V_max * rho0
    m1 = per_volt * ps * math.sqrt(1.0 - ((p0 / ps - b) / (1.0 - b)) ** 2)
    m2 = -per_volt * p0 * 1.0
    n0 = gamma * rt * (A * m1 / volume - A * m2 / volume) / M
    d1 = gamma * p0 * 2.0 * A * A / volume / M
    kernel = SlidingMode(axis, replace(gains, nominal_model='axis'))._kernel_gains()
    assert (kernel.n0, kernel.d1, kernel.d2) == pytest.approx((n0, d1, B / M), rel=1e-9)
    assert kernel.n0 == pytest.approx(702.8, rel=1e-3)    # the order of the paper's 926.8
    # 'gains' (the default) keeps the parameters n0, d1, d2 whatever the axis
    paper = SlidingMode(axis, gains)._kernel_gains()
    assert (paper.n0, paper.d1, paper.d2) == (N0, D1, D2)


def test_with_the_axis_model_a_new_axis_reaches_u_eq(axis, gains):
    heavier = replace(axis, mass=2.0 * axis.mass, viscous_friction=axis.viscous_friction)
    axis_gains = replace(gains, nominal_model='axis')
    law = SlidingMode(axis, axis_gains)
    before = law._kernel_gains()
    law.params = heavier
    after = law._kernel_gains()
    assert after.n0 == pytest.approx(before.n0 / 2.0, rel=1e-12)
    assert after.d1 == pytest.approx(before.d1 / 2.0, rel=1e-12)
    assert after.d2 == pytest.approx(before.d2 / 2.0, rel=1e-12)


def test_an_unknown_nominal_model_is_refused_by_name():
    values = dict(load_parameters('smc_node'), nominal_model='linear')
    with pytest.raises(ConfigError, match='nominal_model'):
        SlidingModeGains.from_parameters(values, voltage_max=10.0)
