"""The Valve: the one voltage <-> u map, and the same floating-point operations as before it."""
from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest

from pneumatic_common.params import load_parameters
from pneumatic_plant import model
from pneumatic_plant.model import AxisParameters, Valve


@pytest.fixture(scope='module')
def axis():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


def test_the_axis_parameters_give_their_valve(axis):
    assert axis.valve == Valve(voltage_max=axis.voltage_max,
                               conductance_max=axis.conductance_max)
    other = replace(axis, conductance_max=2e-7).valve
    assert other.conductance(10.0) == pytest.approx(2e-7)
    with pytest.raises(FrozenInstanceError):
        axis.valve.conductance_max = 1.0


@pytest.mark.parametrize('voltage_max, conductance_max', [(10.0, 1e-7), (7.5, 3.3e-8),
                                                          (24.0, 1.7e-6)])
def test_every_conversion_is_bit_for_bit_the_formula_it_replaces(voltage_max, conductance_max):
    """u = C_max * V / voltage_max and V = u * voltage_max / C_max, in that order of
    operations, on scalars and arrays (the lockstep figures depend on the last bit)."""
    valve = Valve(voltage_max, conductance_max)
    rng = np.random.default_rng(12)
    volts = np.concatenate((rng.uniform(-voltage_max, voltage_max, 5000),
                            [0.0, -0.0, voltage_max, -voltage_max, np.nan, np.inf]))
    expected_u = conductance_max * volts / voltage_max
    np.testing.assert_array_equal(valve.conductance(volts), expected_u)
    for v in volts[:200]:
        assert valve.conductance(float(v)) == conductance_max * float(v) / voltage_max
    u = rng.uniform(-conductance_max, conductance_max, 5000)
    np.testing.assert_array_equal(valve.voltage(u), u * voltage_max / conductance_max)
    for c in u[:200]:
        assert valve.voltage(float(c)) == float(c) * voltage_max / conductance_max


def test_the_model_functions_are_the_valve(axis):
    for volts in (-10.0, -7.3, 0.0, 0.1, 4.0, 10.0):
        assert model.voltage_to_conductance(axis, volts) == axis.valve.conductance(volts)
        u = axis.valve.conductance(volts)
        assert model.conductance_to_voltage(axis, u) == axis.valve.voltage(u)
        assert axis.valve.voltage(u) == pytest.approx(volts, rel=1e-15, abs=1e-15)
