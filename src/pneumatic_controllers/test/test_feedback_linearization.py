"""Exact linearization, eqs. (9)-(16): the paper's gains, hand-computed alpha/beta/u."""
import math
from dataclasses import replace

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers.feedback_linearization import (FeedbackLinearization,
                                                          FeedbackLinearizationGains,
                                                          gains_from_poles)
from pneumatic_plant import valve_dynamics
from pneumatic_plant.model import AxisParameters, conductance_to_voltage

# The paper's constants (section II) and ours from config/axis.yaml, written out by hand.
A, M, B, GAMMA = 4.9087e-4, 5.8, 240.0, 1.4
R, T, RHO0 = 287.05, 293.15, 1.204
P_S, P_ATM, CRIT = 6e5, 1e5, 0.582
C_MAX, V_MAX = 1e-7, 10.0


def phi(r):
    """ISO 6358 flow function, subsonic branch (all ratios here are below 0.999)."""
    return 1.0 if r <= CRIT else math.sqrt(1.0 - ((r - CRIT) / (1.0 - CRIT)) ** 2)


@pytest.fixture
def axis():
    return AxisParameters.from_parameters(load_parameters('fl_node'))


@pytest.fixture
def gains():
    return FeedbackLinearizationGains.from_parameters(load_parameters('fl_node'))


def test_paper_poles_give_the_paper_gains(gains):
    # (s + 6)(s + 100)^2 = s^3 + 206 s^2 + 11200 s + 60000
    assert gains_from_poles([-6.0, -100.0, -100.0]) == pytest.approx((206.0, 11200.0, 60000.0))
    assert (gains.k_a, gains.k_v, gains.k_y) == pytest.approx((206.0, 11200.0, 60000.0))


def test_direct_gains_override_the_poles():
    values = dict(load_parameters('fl_node'), k_a=100.0, k_v=3000.0, k_y=20000.0)
    gains = FeedbackLinearizationGains.from_parameters(values)
    assert (gains.k_a, gains.k_v, gains.k_y) == (100.0, 3000.0, 20000.0)


# State at mid-stroke y = 0.3 m moving at 0.5 m/s, p1 = 4 bar, p2 = 3 bar (absolute).
Y, DY, P1, P2 = 0.3, 0.5, 4e5, 3e5
V1 = V2 = 1.5e-5 + A * 0.3                   # V10 + A1 y = V20 + A2 (L - y), m^3
DDY = (A * (P1 - P2) - B * DY) / M           # eq. (3): (49.087 - 120) / 5.8 = -12.226 m/s^2
ALPHA = (-A * A * GAMMA * DY * P1 / V1 - A * A * GAMMA * DY * P2 / V2 - B * DDY) / M


def test_filling_chamber_1_by_hand(axis, gains):
    reference = (0.31, 0.4, 1.0, 2.0)
    # v = 2 + 206 (1 - ddy) + 11200 (0.4 - 0.5) + 60000 (0.31 - 0.3) = 2206.6 m/s^3 > alpha
    v = 2.0 + 206.0 * (1.0 - DDY) + 11200.0 * (0.4 - 0.5) + 60000.0 * (0.31 - 0.3)
    assert v - ALPHA > 0.0
    # u >= 0: chamber 1 from supply (p1/p_s = 0.667 > b: subsonic), chamber 2 to atmosphere
    # (p_atm/p2 = 0.333: choked)
    psi1, psi2 = P_S * phi(P1 / P_S), P2 * phi(P_ATM / P2)
    beta = (A * GAMMA * R * T * RHO0 * psi1 / V1 + A * GAMMA * R * T * RHO0 * psi2 / V2) / M
    u_conductance = (v - ALPHA) / beta
    voltage, terms = FeedbackLinearization(axis, gains).update((Y, DY, P1, P2), reference, 1e-3)
    assert terms['ddy'] == pytest.approx(DDY, rel=1e-12)
    assert terms['alpha'] == pytest.approx(ALPHA, rel=1e-12)
    assert terms['v'] == pytest.approx(v, rel=1e-12)
    assert terms['beta'] == pytest.approx(beta, rel=1e-12)
    assert terms['u_conductance'] == pytest.approx(u_conductance, rel=1e-12)
    assert voltage == pytest.approx(u_conductance * V_MAX / C_MAX, rel=1e-12)   # 0.26 V
    assert terms['saturated'] == 0.0 and terms['beta_floored'] == 0.0


def test_exhausting_chamber_1_by_hand(axis, gains):
    reference = (0.29, 0.5, DDY, 0.0)
    v = 60000.0 * (0.29 - 0.3)               # -600 m/s^3: the other terms vanish
    assert v - ALPHA < 0.0
    # u < 0: chamber 1 to atmosphere (p_atm/p1 = 0.25: choked), chamber 2 from supply
    # (p2/p_s = 0.5: choked)
    psi1, psi2 = P1 * phi(P_ATM / P1), P_S * phi(P2 / P_S)
    beta = GAMMA * R * T * RHO0 * A * (psi1 / V1 + psi2 / V2) / M
    voltage, terms = FeedbackLinearization(axis, gains).update((Y, DY, P1, P2), reference, 1e-3)
    assert terms['beta'] == pytest.approx(beta, rel=1e-12)
    assert voltage == pytest.approx((v - ALPHA) / beta * V_MAX / C_MAX, rel=1e-12)
    assert voltage < 0.0


@pytest.mark.parametrize('reference', [(0.31, 0.4, 1.0, 2.0), (0.29, 0.5, DDY, 0.0)])
def test_a_carried_dead_zone_is_inverted_so_the_valve_gives_u(axis, gains, reference):
    # The valve maps V to V - sign(V) dz past its dead zone (pneumatic_plant.valve_dynamics):
    # FL carrying dz = 0.3 V commands 0.3 V more in the direction of u, and the conductance
    # the valve then gives is eq. (9)'s u.
    carried = replace(axis, dead_zone=0.3, negative_conductance_ratio=1.125)
    voltage, terms = FeedbackLinearization(carried, gains).update((Y, DY, P1, P2), reference,
                                                                  1e-3)
    u = terms['u_conductance']
    plain = conductance_to_voltage(carried, u)
    assert voltage == pytest.approx(plain + math.copysign(0.3, u), rel=1e-12)
    kv = valve_dynamics.valve_constants(carried, 1e-3)
    assert valve_dynamics.valve_step(kv, 0.0, voltage)[0] == pytest.approx(u, rel=1e-12)


def test_the_dead_zone_inverse_keeps_zero_at_zero():
    assert valve_dynamics.dead_zone_inverse(0.3, 0.0) == 0.0
    assert valve_dynamics.dead_zone_inverse(0.0, -1.25) == -1.25


def test_beta_is_floored_where_both_chambers_reach_their_limits(axis, gains):
    # p1 = p_s, p2 = p_atm: ddy = A (p_s - p_atm) / M = 42.3 m/s^2, alpha = -B ddy / M;
    # v = -206 ddy + 60000 (0.5 - 0.3) > alpha asks for u >= 0, where no flow is possible
    # (chamber 1 is at supply, chamber 2 at atmosphere): beta = 0
    controller = FeedbackLinearization(axis, gains)
    p_mid = 0.5 * (P_S + P_ATM)
    v_mid = 1.5e-5 + A * 0.3
    beta_ref = GAMMA * R * T * RHO0 * A * (P_S * phi(p_mid / P_S) + p_mid * phi(P_ATM / p_mid)) / v_mid / M
    voltage, terms = controller.update((0.3, 0.0, P_S, P_ATM), (0.5, 0.0, 0.0, 0.0), 1e-3)
    assert terms['beta_floored'] == 1.0
    assert terms['beta'] == pytest.approx(0.01 * beta_ref, rel=1e-12)
    assert voltage == 10.0 and terms['saturated'] == 1.0


def test_invalid_input_gives_zero_volts(axis, gains):
    voltage, terms = FeedbackLinearization(axis, gains).update(
        (Y, math.nan, P1, P2), (0.3, 0.0, 0.0, 0.0), 1e-3)
    assert voltage == 0.0 and terms['invalid'] == 1.0


@pytest.mark.parametrize('change, name', [
    ({'poles': [-6.0, 100.0, -100.0]}, 'poles'),
    ({'poles': [-6.0, -100.0]}, 'poles'),
    ({'poles': ['fast', -100.0, -100.0]}, 'poles'),
    ({'k_a': 206.0}, 'k_a'),
    ({'k_a': 1.0, 'k_v': 1.0, 'k_y': 5.0}, 'k_y'),
    ({'beta_min_fraction': 0.0}, 'beta_min_fraction'),
    ({'u_clamp_min': 3.0, 'u_clamp_max': -3.0}, 'u_clamp_min'),
])
def test_bad_parameters_name_themselves(change, name):
    values = dict(load_parameters('fl_node'), **change)
    with pytest.raises(ConfigError, match=f'"{name}"'):
        FeedbackLinearizationGains.from_parameters(values, voltage_max=10.0)
