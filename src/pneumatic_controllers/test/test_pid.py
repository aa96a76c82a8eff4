"""PID, eq. (8): hand-computed updates, anti-windup, validation, invalid input."""
import math
from dataclasses import replace

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers.pid import Pid, PidGains
from pneumatic_plant.model import AxisParameters

P1 = P2 = 3.5e5
GAINS = PidGains(p=250.0, i=18.0, d=25.0)


def at(y, y_d):
    """(sample, reference) with position y and desired position y_d, other values unused."""
    return (y, 0.0, P1, P2), (y_d, 0.0, 0.0, 0.0)


def test_paper_gains_in_conductance_units_become_volts():
    values = load_parameters('pid_node')
    gains = PidGains.from_parameters(values, AxisParameters.from_parameters(values))
    # u = C_max V / V_max with C_max = 1e-7 m^3/(s Pa) at 10 V: V = u * 10 / 1e-7
    assert gains.p == pytest.approx(2.5e-6 * 10.0 / 1e-7)     # 250 V/m
    assert gains.i == pytest.approx(1.8e-7 * 10.0 / 1e-7)     # 18 V/(m s)
    assert gains.d == pytest.approx(2.5e-7 * 10.0 / 1e-7)     # 25 V s/m
    assert gains.antiwindup_strategy == 'none'
    volt = PidGains.from_parameters(dict(values, gains_unit='volt', p=250.0), AxisParameters.from_parameters(values))
    assert volt.p == 250.0


def test_two_updates_by_hand():
    pid = Pid(GAINS)
    # first sample: e = 0.25 - 0.24 = 0.01 m; no integral yet (dt = 0), no derivative
    u, terms = pid.update(*at(0.24, 0.25), 0.0)
    assert (terms['p_term'], terms['i_term'], terms['d_term']) == pytest.approx((2.5, 0.0, 0.0))
    assert u == pytest.approx(2.5) and terms['saturated'] == 0.0
    # second: e = 0.2505 - 0.241 = 0.0095; P = 250 * 0.0095 = 2.375;
    # I = 18 * 0.0095 * 1e-3 = 1.71e-4; D = 25 * (0.0095 - 0.01) / 1e-3 = -12.5
    u, terms = pid.update(*at(0.241, 0.2505), 1e-3)
    assert terms['p_term'] == pytest.approx(2.375)
    assert terms['i_term'] == pytest.approx(1.71e-4)
    assert terms['d_term'] == pytest.approx(-12.5)
    assert terms['u_unsat'] == pytest.approx(2.375 + 1.71e-4 - 12.5)
    assert u == -10.0 and terms['saturated'] == 1.0


def test_filtered_derivative_and_derivative_on_measurement():
    # Tf = 4 ms: D = (Tf * 0 + 25 * (0.0095 - 0.01)) / (Tf + 1e-3) = -0.0125 / 0.005 = -2.5
    pid = Pid(replace(GAINS, derivative_filter_time_constant=0.004))
    pid.update(*at(0.24, 0.25), 0.0)
    assert pid.update(*at(0.241, 0.2505), 1e-3)[1]['d_term'] == pytest.approx(-2.5)
    # on measurement: D = 25 * (-(0.241 - 0.24)) / 1e-3 = -25, whatever the reference does
    pid = Pid(replace(GAINS, derivative_on_measurement=True))
    pid.update(*at(0.24, 0.25), 0.0)
    assert pid.update(*at(0.241, 0.30), 1e-3)[1]['d_term'] == pytest.approx(-25.0)


def test_integral_clamp_and_deadband():
    pid = Pid(replace(GAINS, i=1000.0, i_clamp_min=-0.5, i_clamp_max=0.5))
    pid.update(*at(0.20, 0.21), 0.0)
    for _ in range(100):             # 1000 * 0.01 * 1e-3 = 0.01 V per sample, clamped at 0.5
        _, terms = pid.update(*at(0.20, 0.21), 1e-3)
    assert terms['i_term'] == 0.5
    pid = Pid(replace(GAINS, error_deadband=1e-3))
    u, terms = pid.update(*at(0.25, 0.2505), 0.0)
    assert terms['error'] == 0.0 and u == 0.0


def test_conditional_integration_freezes_the_integral_while_saturated():
    pid = Pid(replace(GAINS, antiwindup_strategy='conditional_integration'))
    pid.update(*at(0.15, 0.25), 0.0)           # P = 250 * 0.1 = 25 V > 10 V
    _, terms = pid.update(*at(0.15, 0.25), 1e-3)
    assert terms['i_term'] == 0.0 and terms['saturated'] == 1.0
    # e = 1e-4 m; the D kick 25 * (1e-4 - 0.1) / 1e-3 saturates u at -10 V, and e * u_unsat < 0
    # (the error drives u out of that limit), so the integral runs: 18 * 1e-4 * 1e-3
    _, terms = pid.update(*at(0.2499, 0.25), 1e-3)
    assert terms['saturated'] == 1.0 and terms['u_unsat'] < -10.0
    assert terms['i_term'] == pytest.approx(18.0 * 1e-4 * 1e-3)


def test_back_calculation_by_hand():
    pid = Pid(replace(GAINS, antiwindup_strategy='back_calculation'))
    t_t = math.sqrt(25.0 / 18.0)               # control_toolbox default sqrt(d / i), s
    pid.update(*at(0.15, 0.25), 0.0)           # dt = 0: no integration, no correction
    _, terms = pid.update(*at(0.15, 0.25), 1e-3)
    # integral 18 * 0.1 * 1e-3 = 1.8e-3 V; u_unsat = 25 + 1.8e-3; u = 10
    assert terms['i_term'] == pytest.approx(1.8e-3)
    stored = 1.8e-3 + 1e-3 / t_t * (10.0 - (25.0 + 1.8e-3))
    _, terms = pid.update(*at(0.15, 0.25), 1e-3)
    assert terms['i_term'] == pytest.approx(stored + 1.8e-3)


def test_invalid_input_gives_zero_volts_and_leaves_the_memory_alone():
    pid, twin = Pid(GAINS), Pid(GAINS)
    for controller in (pid, twin):
        controller.update(*at(0.24, 0.25), 0.0)
    u, terms = pid.update((0.24, 0.0, math.nan, P2), (0.25, 0.0, 0.0, 0.0), 1e-3)
    assert u == 0.0 and terms['invalid'] == 1.0
    u, terms = pid.update(*at(0.24, math.inf), 1e-3)
    assert u == 0.0 and terms['invalid'] == 1.0
    assert pid.update(*at(0.241, 0.25), 1e-3) == twin.update(*at(0.241, 0.25), 1e-3)


def test_reset_forgets_the_integral():
    pid = Pid(GAINS)
    pid.update(*at(0.24, 0.25), 0.0)
    pid.update(*at(0.24, 0.25), 1e-3)
    pid.reset()
    assert pid.update(*at(0.24, 0.25), 0.0)[1]['i_term'] == 0.0


@pytest.mark.parametrize('change, name', [
    ({'antiwindup_strategy': 'clamping'}, 'antiwindup_strategy'),
    ({'p': -1.0}, 'p'),
    ({'i_clamp_min': 1.0, 'i_clamp_max': -1.0}, 'i_clamp_min'),
    ({'u_clamp_max': 12.0}, 'u_clamp_max'),
    ({'u_clamp_min': 5.0, 'u_clamp_max': 5.0}, 'u_clamp_min'),
    ({'gains_unit': 'bar'}, 'gains_unit'),
    ({'derivative_on_measurement': 'yes'}, 'derivative_on_measurement'),
    ({'d': float('nan')}, 'd'),
])
def test_bad_parameters_name_themselves(change, name):
    values = dict(load_parameters('pid_node'), **change)
    with pytest.raises(ConfigError, match=f'"{name}"'):
        PidGains.from_parameters(values, AxisParameters.from_parameters(values))


def test_unknown_strategy_lists_the_valid_ones():
    with pytest.raises(ConfigError, match='none, back_calculation, conditional_integration'):
        replace(GAINS, antiwindup_strategy='clamp').validate()
