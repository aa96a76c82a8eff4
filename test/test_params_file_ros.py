"""Bad parameter files and parameters, as every ROS node meets them (issue 10, items 6, 8).

A --params-file that is missing, not YAML, not a mapping or without ros__parameters stops
each node with one line naming the file and the problem, exit code 2 (before rclpy.init,
whose own failure is a traceback). A value of the wrong kind stops the node naming the
parameter; a parameter the node does not have is named in a warning.
"""
import signal
import subprocess
import time

import pytest

from ros_harness import NodeProcess

pytestmark = pytest.mark.ros

NODES = (('pneumatic_plant', 'plant_node'), ('pneumatic_plant', 'driver_node'),
         ('pneumatic_controllers', 'reference_node'), ('pneumatic_controllers', 'pid_node'),
         ('pneumatic_controllers', 'fl_node'), ('pneumatic_controllers', 'smc_node'),
         ('pneumatic_eval', 'evaluator_node'))
BAD_FILES = {       # name: (contents or None for no file, what the message says)
    'missing': (None, 'No such file or directory'),
    'syntax': ('plant_node:\n  ros__parameters: [\n', 'is not valid YAML'),
    'not_a_mapping': ('- plant_node\n', 'expected a mapping of node names'),
    'no_ros_parameters': ('plant_node:\n  rate_hz: 500.0\n', 'has no ros__parameters'),
}
START_TIMEOUT = 120.0     # s for a process to finish on a busy machine


def finished(process, timeout=START_TIMEOUT):
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.stop(signal.SIGKILL)
        return None


def test_a_bad_params_file_stops_every_node_with_one_line_naming_it(ros_domain, tmp_path):
    runs = []
    for kind, (text, problem) in BAD_FILES.items():
        path = tmp_path / f'{kind}.yaml'
        if text is not None:
            path.write_text(text)
        for package, name in NODES:
            process = NodeProcess(package, name, ['--ros-args', '--params-file', str(path)],
                                  ros_domain, tmp_path / kind)
            runs.append((kind, path, problem, name, process))
    failures = []
    for kind, path, problem, name, process in runs:
        code, lines = finished(process), process.output().strip().splitlines()
        if code != 2 or len(lines) != 1 or str(path) not in lines[0] or problem not in lines[0]:
            failures.append(f'{name}, {kind}: exit {code}, output {lines[-6:]}')
    assert not failures, '\n'.join(failures)


@pytest.mark.parametrize('override, message', [
    ('lockstep_subscribers:=1.5', '"lockstep_subscribers" = 1.5 is not an integer'),
    ('rate_hz:=fast', '"rate_hz" = \'fast\' is not a float'),
    ('clock_mode:=5', '"clock_mode" = 5 is not a string'),
])
def test_a_value_of_the_wrong_kind_stops_the_node_naming_it(ros_domain, tmp_path, override,
                                                            message):
    process = NodeProcess('pneumatic_plant', 'plant_node', ['--ros-args', '-p', override],
                          ros_domain, tmp_path)
    code = finished(process)
    output = process.output()
    assert code == 2 and message in output and 'Traceback' not in output, (code, output)


def test_an_integer_for_a_float_stays_accepted(ros_domain, tmp_path):
    process = NodeProcess('pneumatic_controllers', 'reference_node',
                          ['--ros-args', '-p', 'publish_period:=1', '-p', 'horizon:=2'],
                          ros_domain, tmp_path)
    wait_for_output(process, 'Sine reference on reference')
    assert process.stop(signal.SIGINT) == 0, process.output()


def wait_for_output(process, text, timeout=START_TIMEOUT):
    """Wait until ``process`` has printed ``text`` (its log file is the only channel)."""
    deadline = time.monotonic() + timeout
    while text not in process.output():
        assert process.poll() is None, process.output()
        assert time.monotonic() < deadline, f'no "{text}" within {timeout:g} s'
        time.sleep(0.05)


def test_a_parameter_no_part_of_the_node_reads_is_named_in_a_warning(ros_domain, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('reference_node:\n  ros__parameters:\n    sine_amplitud: 0.1\n'
                      '    sine_bias: 0.3\n')
    process = NodeProcess('pneumatic_controllers', 'reference_node', [
        '--ros-args', '-p', 'model.mas:=5.8', '--params-file', str(params)],
        ros_domain, tmp_path)
    for name in ('model.mas', 'sine_amplitud'):
        wait_for_output(process, f'parameter "{name}" was given but reference_node has no '
                                 'such parameter: ignored')
    assert process.stop(signal.SIGINT) == 0
    output = process.output()
    assert 'sine_bias' not in output and '[WARN]' in output, output
