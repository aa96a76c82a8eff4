"""The parameter files and their validation: load_parameters and AxisParameters."""
import math
from dataclasses import fields, replace

import pytest

from pneumatic_plant.model import PARAMETER_NAMES, AxisParameters
from pneumatic_plant.params import ConfigError, load_parameters, read_file, require


@pytest.fixture(scope='module')
def axis():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_load_parameters_merges_wildcard_and_node_sections_and_flattens(tmp_path):
    first = write(tmp_path, 'a.yaml', '''
/**:
  ros__parameters:
    model: {mass: 1.0, stroke: 0.5}
    valve:
      limits: {voltage_max: 10.0}
plant_node:
  ros__parameters:
    model: {mass: 2.0}
    rate_hz: 1000.0
other_node:
  ros__parameters:
    model: {mass: 9.0}
''')
    second = write(tmp_path, 'b.yaml', '''
/plant_node:
  ros__parameters:
    model: {stroke: 0.7}
''')
    values = load_parameters('plant_node', [first, second])
    assert values == {'model.mass': 2.0, 'model.stroke': 0.7,
                      'valve.limits.voltage_max': 10.0, 'rate_hz': 1000.0}
    # a node without a section of its own gets the wildcard values only
    assert load_parameters('unknown_node', [first]) == {
        'model.mass': 1.0, 'model.stroke': 0.5, 'valve.limits.voltage_max': 10.0}


def test_malformed_parameter_files_name_the_file(tmp_path):
    bad_yaml = write(tmp_path, 'bad.yaml', 'model: [unclosed\n')
    with pytest.raises(ConfigError, match='bad.yaml is not valid YAML'):
        read_file(bad_yaml)
    no_params = write(tmp_path, 'flat.yaml', 'plant_node:\n  model: {mass: 1.0}\n')
    with pytest.raises(ConfigError, match='node "plant_node" has no ros__parameters'):
        read_file(no_params)
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        read_file(tmp_path / 'missing.yaml')


def test_require_names_a_missing_or_ill_typed_parameter():
    with pytest.raises(ConfigError, match='"model.mass" is not set'):
        require({}, 'model.mass')
    with pytest.raises(ConfigError, match='"model.mass" = \'heavy\' is not a float'):
        require({'model.mass': 'heavy'}, 'model.mass')
    with pytest.raises(ConfigError, match='"model.mass" = True is not a float'):
        require({'model.mass': True}, 'model.mass')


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


def test_require_bool_takes_booleans_and_their_text_only():
    # bool('false') would be True: a command-line "false" must mean False.
    assert require({'flag': False}, 'flag', bool) is False
    assert require({'flag': 'false'}, 'flag', bool) is False
    assert require({'flag': 'True'}, 'flag', bool) is True
    for bad in (1, 0.0, 'no', None):
        with pytest.raises(ConfigError, match='"flag"'):
            require({'flag': bad}, 'flag', bool)


def test_durations_must_be_finite_and_positive():
    from types import SimpleNamespace
    from pneumatic_plant.params import check_durations
    check_durations(SimpleNamespace(a=0.5, b=1e-6), ('a', 'b'))
    for bad in (0.0, -1.0, float('inf'), float('nan')):
        with pytest.raises(ConfigError, match=r'"x\.a" = .*must be > 0 s'):
            check_durations(SimpleNamespace(a=bad), ('a',), prefix='x.')


def test_require_takes_a_value_of_its_kind_only_an_integer_also_for_a_float():
    # issue 10, 8: -p lockstep_subscribers:=1.5 ran with 1.
    assert require({'n': 3}, 'n', int) == 3
    for bad, shown in ((1.5, '1.5'), (2.0, '2.0'), ('3', "'3'"), (True, 'True')):
        with pytest.raises(ConfigError, match=f'"n" = {shown} is not an integer'):
            require({'n': bad}, 'n', int)
    assert require({'x': 2}, 'x') == 2.0 and isinstance(require({'x': 2}, 'x'), float)
    with pytest.raises(ConfigError, match='"x" = \'2.5\' is not a float'):
        require({'x': '2.5'}, 'x')
    assert require({'s': 'lockstep'}, 's', str) == 'lockstep'
    with pytest.raises(ConfigError, match='"s" = 5 is not a string'):
        require({'s': 5}, 's', str)


def test_an_exponent_without_sign_is_a_float_as_rcl_reads_it(tmp_path):
    path = write(tmp_path, 'f.yaml', 'n:\n  ros__parameters:\n    a: 1.0e5\n    b: 1e-6\n'
                 '    c: 10\n    d: "1.0e5"\n')
    assert read_file(path) == {'n': {'a': 1e5, 'b': 1e-6, 'c': 10, 'd': '1.0e5'}}


@pytest.mark.parametrize('text, message', [
    ('plant_node: [\n', r'is not valid YAML: .*\(line 2, column 1\)$'),
    ('- a\n- b\n', 'expected a mapping of node names'),
    ('plant_node:\n  a: 1\n', 'node "plant_node" has no ros__parameters'),
    ('plant_node:\n  ros__parameters:\n', 'ros__parameters must be a mapping'),
    ('plant_node:\n  ros__parameters: {a: 1}\n  other: 2\n',
     'only ros__parameters may be given, not other'),
    ('plant_node:\n  ros__parameters: {a: [1, x]}\n', r'"a" mixes types in one list \(int, str\)'),
    ('plant_node:\n  ros__parameters: {a: [1, 2.5]}\n', r'mixes types in one list \(float, int\)'),
])
def test_a_file_rcl_cannot_parse_is_refused_in_one_line_naming_it(tmp_path, text, message):
    """Each of these makes rclpy.init fail with "Couldn't parse params file" (checked with
    rclpy 7.1.6): read_file says why first, in one line naming the file (issue 10, 6)."""
    path = write(tmp_path, 'bad.yaml', text)
    with pytest.raises(ConfigError, match=message) as error:
        read_file(path)
    assert str(path) in str(error.value) and '\n' not in str(error.value)


def test_files_rcl_accepts_are_read(tmp_path):
    nested = write(tmp_path, 'ns.yaml', '/rig:\n  driver_node:\n    ros__parameters: {a: 1}\n'
                   'lab:\n  cell:\n    plant_node:\n      ros__parameters: {b: [1, 2]}\n')
    assert read_file(nested) == {'/rig/driver_node': {'a': 1},
                                 '/lab/cell/plant_node': {'b': [1, 2]}}
    assert read_file(write(tmp_path, 'empty.yaml', '')) == {}
