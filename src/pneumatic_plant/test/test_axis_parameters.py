"""config/axis.yaml and the validation of the model's parameters (AxisParameters)."""
import math
from dataclasses import fields, replace

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_plant.axis_schema import AXIS_SCHEMA
from pneumatic_plant.model import PARAMETER_NAMES, AxisParameters


@pytest.fixture(scope='module')
def axis():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


def test_axis_yaml_holds_every_physical_parameter_with_the_papers_values(axis):
    values = load_parameters('plant_node')
    for field in fields(AxisParameters):
        assert PARAMETER_NAMES[field.name] in values, PARAMETER_NAMES[field.name]
    # section II of the paper
    assert (axis.piston_area_1, axis.piston_area_2) == (4.9087e-4, 4.9087e-4)
    assert (axis.mass, axis.atmospheric_pressure, axis.viscous_friction) == (5.8, 1e5, 240.0)
    assert (axis.adiabatic_index, axis.stroke, axis.gas_constant) == (1.4, 0.6, 287.05)
    assert (axis.dead_volume_1, axis.dead_volume_2) == (1.5e-5, 1.5e-5)
    assert (axis.temperature, axis.air_density) == (293.15, 1.204)
    assert axis.critical_pressure_ratio == 0.582
    # nonlinear friction is off by default (the paper's F_FRNL "not considered")
    assert axis.coulomb_friction == 0.0 and axis.stribeck_friction == 0.0


def test_every_node_gets_the_same_physics():
    assert (AxisParameters.from_parameters(load_parameters('plant_node'))
            == AxisParameters.from_parameters(load_parameters('smc_node')))


@pytest.mark.parametrize('field, value, message', [
    ('mass', -5.8, '"model.mass" = -5.8: must be > 0'),
    ('mass', 0.0, '"model.mass" = 0.0: must be > 0'),
    ('stroke', -0.6, '"model.stroke"'),
    ('dead_volume_2', 0.0, '"model.dead_volume_2"'),
    ('viscous_friction', -1.0, '"model.viscous_friction" = -1.0: must be >= 0'),
    ('supply_pressure', 1e5, '"model.supply_pressure" = 100000.0: must exceed'),
    ('supply_pressure', 0.5e5, '"model.supply_pressure"'),
    ('critical_pressure_ratio', 1.2, '"model.critical_pressure_ratio"'),
    ('laminar_pressure_ratio', 0.5, '"model.laminar_pressure_ratio"'),
    ('adiabatic_index', 0.9, '"model.adiabatic_index"'),
    ('piston_area_2', 1e-3, '"model.piston_area_2"'),
    ('initial_position', 0.7, '"model.initial_position"'),
    ('initial_pressure_1', 7e5, '"model.initial_pressure_1"'),
    ('temperature', math.nan, '"model.temperature" = nan: must be finite'),
    ('conductance_max', -1e-7, '"valve.conductance_max"'),
    ('voltage_max', 0.0, '"valve.voltage_max"'),
])
def test_validate_names_the_bad_parameter(axis, field, value, message):
    with pytest.raises(ConfigError) as error:
        replace(axis, **{field: value}).validate()
    assert message in str(error.value)


def test_from_parameters_validates_and_names_missing_values():
    values = load_parameters('plant_node')
    with pytest.raises(ConfigError, match='"model.mass" = -1.0: must be > 0'):
        AxisParameters.from_parameters(dict(values, **{'model.mass': -1.0}))
    del values['valve.conductance_max']
    with pytest.raises(ConfigError, match='"valve.conductance_max" is not set'):
        AxisParameters.from_parameters(values)


def test_the_axis_schema_describes_every_axis_parameter_with_its_si_unit():
    assert AXIS_SCHEMA.names() == tuple(PARAMETER_NAMES[f.name] for f in fields(AxisParameters))
    units = {p.name: p.unit for p in AXIS_SCHEMA}
    assert (units['model.mass'], units['model.piston_area_1'], units['model.supply_pressure'],
            units['model.dead_volume_1'], units['valve.voltage_max'],
            units['valve.conductance_max']) == ('kg', 'm^2', 'Pa', 'm^3', 'V', 'm^3/(s Pa)')
    dimensionless = {'model.adiabatic_index', 'model.critical_pressure_ratio',
                     'model.laminar_pressure_ratio', 'valve.negative_conductance_ratio'}
    assert {name for name, unit in units.items() if not unit} == dimensionless
    assert all(p.description and not p.read_only for p in AXIS_SCHEMA)
    # a whole number of periods is an int; every other axis parameter a double
    assert {p.name for p in AXIS_SCHEMA if p.type != 'double'} == {
        'valve.transport_delay_samples'}
    assert AXIS_SCHEMA['valve.transport_delay_samples'].type == 'int'
    AXIS_SCHEMA.validate(load_parameters('plant_node'))


@pytest.mark.parametrize('param', [p for p in AXIS_SCHEMA if p._lower() is not None],
                         ids=lambda p: p.name)
def test_a_value_below_a_lower_bound_of_the_schema_is_refused_naming_it(param):
    bound, inclusive = param._lower()
    bad = bound - 1.0 if inclusive else bound
    values = dict(load_parameters('plant_node'), **{param.name: bad})
    with pytest.raises(ConfigError, match=f'^parameter "{param.name}" = '):
        AxisParameters.from_parameters(values)


def test_an_integer_is_taken_for_an_axis_double_and_gives_the_same_parameters(axis):
    values = dict(load_parameters('plant_node'), **{'model.stroke': 1, 'model.mass': 6})
    as_int = AxisParameters.from_parameters(values)
    assert as_int == replace(axis, stroke=1.0, mass=6.0)
    assert isinstance(as_int.stroke, float) and isinstance(as_int.mass, float)
