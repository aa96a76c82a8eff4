"""The shell commands' parts that need no ROS graph: value parsing and usage errors
(the commands against running nodes: test/test_commands_ros.py)."""
import pytest

from pneumatic_plant.commands import lifecycle, param
from pneumatic_plant.commands.client import EXIT_USAGE, CommandError


@pytest.mark.parametrize('text, value', [
    ('120', 120), ('2.5', 2.5), ('-5', -5), ('true', True), ('False', False),
    ('smc', 'smc'), ('[1, 2]', [1, 2]), ('[0.5, 1.5]', [0.5, 1.5]), ('', ''),
    ('a: b: c', 'a: b: c'),   # not YAML: kept as text
])
def test_values_are_read_as_ros2_param_set_reads_them(text, value):
    parsed = param.parse_value(text)
    assert parsed == value and type(parsed) is type(value)


@pytest.mark.parametrize('text', ['{a: 1}', '[1, a]', '[1, 2.5]'])
def test_a_value_no_parameter_can_hold_is_a_usage_error(text):
    with pytest.raises(CommandError) as info:
        param.parse_value(text)
    assert info.value.code == EXIT_USAGE


@pytest.mark.parametrize('argv', [
    [], ['driver_node', 'fly'], ['driver_node', '--timeout', '0'],
    ['driver_node', '--ros-args', '--timeout', '1'],
])
def test_bad_usage_exits_2_before_any_ros_call(argv, capsys):
    with pytest.raises(SystemExit) as info:
        lifecycle.main(argv)
    assert info.value.code == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith('usage: lifecycle') and 'Traceback' not in err
