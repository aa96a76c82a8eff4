"""The shell commands (pneumatic_plant.commands) against running nodes: estop,
reset_estop, lifecycle, param_get, param_set; their output line and exit code.

A driver with no board behind it is enough for the e-stop latch and the lifecycle state
(it starts unconfigured); the e-stop acting on the valve and the transitions on a live
link are tested in test_driver_ros.py. Commands that must find their node get a timeout a
loaded machine meets; those that must not find one get a short one.
"""
import pytest

from pneumatic_plant.commands.client import EXIT_REFUSED, EXIT_UNREACHABLE, EXIT_USAGE

pytestmark = pytest.mark.ros

TIMEOUT = 60.0      # s for a command to find a node that runs (discovery on a busy machine)
ABSENT = 3.0        # s for a command to give up on a node that does not exist


@pytest.fixture
def command(launch):
    """command(name, *args, timeout=TIMEOUT) -> (exit code, output without trailing space)."""
    def run(name, *args, timeout=TIMEOUT):
        process = launch('pneumatic_plant', name, '--timeout', str(timeout), *args)
        return process.wait(timeout + 60.0), process.output().strip()
    return run


def test_param_set_changes_a_running_controllers_gain_and_a_bad_value_is_refused(
        launch, command):
    launch('pneumatic_controllers', 'smc_node')
    assert command('param_get', 'smc_node', 'lambda') == (
        0, 'param_get: /smc_node: lambda = 150.0')
    assert command('param_set', 'smc_node', 'lambda', '120') == (
        0, 'param_set: /smc_node: lambda = 120 (was 150.0)')
    assert command('param_get', 'smc_node', 'lambda', 'k_s') == (
        0, 'param_get: /smc_node: lambda = 120\n/smc_node: k_s = 25.0')
    # The node validates the new value as a whole and says why it refuses it.
    code, out = command('param_set', 'smc_node', 'lambda', '-5')
    assert code == EXIT_REFUSED
    assert out == ('param_set: /smc_node refused lambda = -5: parameter "lambda" = -5.0: '
                   'must be > 0'), out
    code, out = command('param_set', 'smc_node', 'lamda', '5')
    assert (code, out) == (EXIT_REFUSED, "param_set: /smc_node has no parameter 'lamda'")
    code, out = command('param_set', 'smc_node', 'lambda', '{a: 1}')
    assert code == EXIT_USAGE and 'is not a parameter value' in out, out
    assert command('param_get', 'smc_node', 'lambda') == (
        0, 'param_get: /smc_node: lambda = 120')


def test_a_second_axis_is_reached_through_its_namespace(launch, command):
    driver = launch('pneumatic_plant', 'driver_node', '--ros-args', '-r', '__ns:=/axis2',
                    '-p', 'local_port:=0')
    assert command('lifecycle', 'driver_node', '--namespace', '/axis2') == (
        0, 'lifecycle: /axis2/driver_node: unconfigured')
    assert command('lifecycle', '/axis2/driver_node') == (
        0, 'lifecycle: /axis2/driver_node: unconfigured')
    code, out = command('estop', '--ros-args', '-r', '__ns:=/axis2')
    assert code == 0 and out.startswith('estop: /axis2/estop: e-stop latched'), out
    # No board answers this driver: the reset is refused, with the driver's reason.
    code, out = command('reset_estop', '-n', '/axis2')
    assert code == EXIT_REFUSED
    assert out.startswith('reset_estop: /axis2/reset_estop refused: no valid sensor frame'), out
    # The first axis's names do not exist.
    code, out = command('estop', timeout=ABSENT)
    assert code == EXIT_UNREACHABLE and out.startswith(
        f'estop: no service /estop within {ABSENT:g} s'), out
    assert driver.poll() is None


@pytest.mark.parametrize('args', [
    ('estop',), ('reset_estop',), ('lifecycle', 'nobody'), ('lifecycle', 'nobody', 'activate'),
    ('param_get', 'nobody', 'x'), ('param_set', 'nobody', 'x', '1'),
])
def test_a_command_without_its_node_says_so_in_one_line_and_exits_3(command, args):
    code, out = command(*args, timeout=ABSENT)
    assert code == EXIT_UNREACHABLE, out
    assert len(out.splitlines()) == 1 and f'within {ABSENT:g} s' in out, out


@pytest.mark.parametrize('args, words', [
    (('lifecycle', 'driver_node', 'fly'), "invalid choice: 'fly'"),
    (('estop', '--ros-args', '--timeout', '1'), 'options of estop go before --ros-args'),
    (('estop', '--ros-args', '-r', '__ns:=not a namespace'), 'bad'),
])
def test_bad_usage_exits_2_in_one_line(command, args, words):
    code, out = command(*args, timeout=ABSENT)
    assert code == EXIT_USAGE and words in out, out
    assert 'Traceback' not in out
