"""The parameter files and their reading: config_dir, load_parameters, read_file, require."""
from pathlib import Path

import ament_index_python.packages as ament_packages
import pytest

from pneumatic_common import params
from pneumatic_common.params import ConfigError, load_parameters, read_file, require

#: config/ of this source checkout (src/pneumatic_common/test/ -> the workspace root).
CHECKOUT_CONFIG = Path(__file__).resolve().parents[3] / 'config'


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


def test_require_bool_takes_booleans_and_their_text_only():
    # bool('false') would be True: a command-line "false" must mean False.
    assert require({'flag': False}, 'flag', bool) is False
    assert require({'flag': 'false'}, 'flag', bool) is False
    assert require({'flag': 'True'}, 'flag', bool) is True
    for bad in (1, 0.0, 'no', None):
        with pytest.raises(ConfigError, match='"flag"'):
            require({'flag': bad}, 'flag', bool)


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


def _share_with_config(tmp_path):
    share = tmp_path / 'share' / 'pneumatic_common'
    (share / 'config').mkdir(parents=True)
    (share / 'config' / 'axis.yaml').write_text('/**:\n  ros__parameters: {}\n')
    return share


def _not_indexed(name):
    raise ament_packages.PackageNotFoundError(f"package '{name}' not found")


def test_config_dir_is_the_environment_variable_first(tmp_path, monkeypatch):
    monkeypatch.setenv(params.CONFIG_DIR_ENV, str(tmp_path / 'mine'))
    monkeypatch.setattr(ament_packages, 'get_package_share_directory',
                        lambda name: str(_share_with_config(tmp_path)))
    assert params.config_dir() == tmp_path / 'mine'


def test_config_dir_is_the_installed_share_through_the_ament_index(tmp_path, monkeypatch):
    monkeypatch.delenv(params.CONFIG_DIR_ENV, raising=False)
    share = _share_with_config(tmp_path)
    asked = []
    monkeypatch.setattr(ament_packages, 'get_package_share_directory',
                        lambda name: asked.append(name) or str(share))
    assert params.config_dir() == share / 'config'
    assert asked == ['pneumatic_common']


def test_config_dir_falls_back_to_the_source_checkout(tmp_path, monkeypatch):
    monkeypatch.delenv(params.CONFIG_DIR_ENV, raising=False)
    monkeypatch.setattr(ament_packages, 'get_package_share_directory', _not_indexed)
    assert params.config_dir() == CHECKOUT_CONFIG
    # an installed share without the files does not count either
    monkeypatch.setattr(ament_packages, 'get_package_share_directory',
                        lambda name: str(tmp_path / 'empty'))
    assert params.config_dir() == CHECKOUT_CONFIG


def test_without_any_config_dir_the_error_names_all_three_places(tmp_path, monkeypatch):
    monkeypatch.delenv(params.CONFIG_DIR_ENV, raising=False)
    monkeypatch.setattr(ament_packages, 'get_package_share_directory', _not_indexed)
    module = tmp_path / 'ws' / 'src' / 'pneumatic_common' / 'pneumatic_common' / 'params.py'
    monkeypatch.setattr(params, '__file__', str(module))
    with pytest.raises(ConfigError) as error:
        params.config_dir()
    message = str(error.value)
    assert params.CONFIG_DIR_ENV in message
    assert "pneumatic_common is not in the ament index (\"package 'pneumatic_common' not " \
           "found\")" in message
    assert str(tmp_path / 'ws' / 'config' / 'axis.yaml') in message
