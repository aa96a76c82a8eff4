"""Each node's parameters as ROS sees them (issue 12, item 4): declared with the descriptor
of the node's schema (description with unit, range, read-only, as ``ros2 param describe``
shows), validated as a set at start and on every runtime change, an integer taken for a
double and a double refused for an integer."""
import importlib
import math

import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, SetParameters
from rclpy.parameter import Parameter

from pneumatic_common.params import load_parameters
from pneumatic_common.realtime import NODE_SCHEMA

START_TIMEOUT = 60.0      # s for a node to come up on a busy machine


def describe_client(ros, node):
    """The node's describe_parameters client (ros_harness: made before the node starts)."""
    ros.client(DescribeParameters, f'/{node}/describe_parameters')


def describe(ros, node, names):
    """The descriptors of ``names`` on ``node``."""
    return ros.call(DescribeParameters, f'/{node}/describe_parameters',
                    DescribeParameters.Request(names=names), START_TIMEOUT).descriptors


def set_parameter(ros, name, value):
    """(successful, reason) of SetParameters ``name`` = ``value`` on plant_node."""
    result = ros.call(SetParameters, '/plant_node/set_parameters', SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()]), START_TIMEOUT).results[0]
    return result.successful, result.reason


@pytest.mark.ros
def test_plant_node_declares_its_parameters_with_the_schema_and_validates_changes(ros, launch):
    describe_client(ros, 'plant_node')
    ros.client(SetParameters, '/plant_node/set_parameters')
    # Lockstep: the plant waits for a controller and publishes nothing meanwhile.
    launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'clock_mode:=lockstep',
           '-p', 'lockstep_subscribers:=1')
    rate, subscribers, mode, mass, conductance = describe(
        ros, 'plant_node', ['rate_hz', 'lockstep_subscribers', 'clock_mode', 'model.mass',
                            'valve.conductance_max'])
    assert rate.description == 'sample rate [Hz]' and rate.read_only
    assert rate.additional_constraints == 'double, in (0, 10000] Hz'
    assert [(r.from_value, r.to_value) for r in rate.floating_point_range] == [(0.0, 10000.0)]
    assert [r.from_value for r in subscribers.integer_range] == [0]
    assert not subscribers.read_only and subscribers.type == ParameterType.PARAMETER_INTEGER
    assert mode.read_only and 'one of realtime, lockstep' in mode.additional_constraints
    # The axis (pneumatic_plant.model.AXIS_SCHEMA): SI unit, range; a running plant takes
    # a change from its next step.
    assert mass.description == 'M, moving mass [kg]' and not mass.read_only
    assert mass.additional_constraints == 'double, > 0 kg'
    assert [(r.from_value, r.to_value) for r in mass.floating_point_range] == [(0.0, math.inf)]
    assert conductance.description.endswith('[m^3/(s Pa)]')

    # Runtime changes: the whole set is validated; a refusal says why.
    assert set_parameter(ros, 'command_timeout', 1) == (True, '')       # int for a double
    assert set_parameter(ros, 'command_timeout', 0.0) == (
        False, 'parameter "command_timeout" = 0.0: must be finite and > 0 s')
    assert set_parameter(ros, 'lockstep_subscribers', 1.5) == (
        False, 'parameter "lockstep_subscribers" = 1.5 is not an integer')
    successful, reason = set_parameter(ros, 'lockstep_subscribers', -3)
    assert not successful and 'lockstep_subscribers' in reason      # rclpy: out of range
    successful, reason = set_parameter(ros, 'rate_hz', 500.0)
    assert not successful and 'read-only' in reason
    assert set_parameter(ros, 'model.mass', 6) == (True, '')            # int for a double
    assert set_parameter(ros, 'model.supply_pressure', 50000.0) == (
        False, 'parameter "model.supply_pressure" = 50000.0: must exceed '
               'model.atmospheric_pressure')
    successful, reason = set_parameter(ros, 'model.mass', -1.0)
    assert not successful and 'model.mass' in reason                # rclpy: out of range


@pytest.mark.ros
def test_a_controller_declares_its_laws_parameters_with_the_laws_schema(ros, launch):
    """The law's schema (its factory's ``SCHEMA``) reaches ``ros2 param describe``,
    beside controller.* and the axis; a runtime change is still the law's to validate."""
    describe_client(ros, 'smc_node')
    launch('pneumatic_controllers', 'smc_node')
    lam, k_s, stroke, source = describe(ros, 'smc_node', ['lambda', 'k_s', 'model.stroke',
                                                          'controller.velocity_source'])
    assert lam.description == 'lambda, slope of the sliding surface S (eq. 17) [1/s]'
    assert lam.additional_constraints == 'double, finite and > 0 1/s'
    assert [(r.from_value, r.to_value) for r in lam.floating_point_range] == [(0.0, math.inf)]
    assert k_s.description.endswith('[V]') and stroke.description == 'L, cylinder stroke [m]'
    assert 'one of measured, estimated' in source.additional_constraints


@pytest.mark.ros
@pytest.mark.parametrize('package, node, override, message', [
    ('pneumatic_plant', 'plant_node', 'model.dead_volume_1:=0.0',
     'parameter "model.dead_volume_1" = 0.0: must be > 0 m^3'),
    ('pneumatic_controllers', 'smc_node', 'lambda:=-5.0',
     'parameter "lambda" = -5.0: must be finite and > 0 1/s'),
])
def test_a_bad_axis_or_gain_stops_the_node_with_the_schema_message(launch, package, node,
                                                                   override, message):
    process = launch(package, node, '--ros-args', '-p', override)
    assert process.wait(timeout=START_TIMEOUT) == 2
    output = process.output()
    assert message in output and 'Traceback' not in output, output


@pytest.mark.ros
@pytest.mark.parametrize('override, message', [
    ('rate_hz:=-5.0', 'parameter "rate_hz" = -5.0: must be in (0, 10000] Hz'),
    ('lockstep_subscribers:=-1', 'parameter "lockstep_subscribers" = -1: must be >= 0'),
    ('realtime_priority:=120', 'parameter "realtime_priority" = 120: must be in [0, 99]'),
])
def test_a_value_outside_the_range_stops_the_node_with_the_schema_message(launch, override,
                                                                          message):
    """rclpy would refuse it with an exception of its own (the descriptor's range); the
    schema names it first, in the project's words."""
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', override)
    assert plant.wait(timeout=START_TIMEOUT) == 2
    output = plant.output()
    assert message in output and 'Traceback' not in output, output


@pytest.mark.parametrize('module, node', [
    ('pneumatic_plant.plant_settings', 'plant_node'),
    ('pneumatic_plant.driver_settings', 'driver_node'),
    ('pneumatic_plant.device_emulator', 'device_emulator'),
    ('pneumatic_controllers.reference_node', 'reference_node'),
    ('pneumatic_controllers.controller_settings', 'pid_node'),
    ('pneumatic_controllers.pid', 'pid_node'),
    ('pneumatic_controllers.feedback_linearization', 'fl_node'),
    ('pneumatic_controllers.sliding_mode', 'smc_node'),
    ('pneumatic_controllers.profiles', 'reference_node'),
    ('pneumatic_eval.evaluator_settings', 'evaluator_node'),
])
def test_every_described_parameter_has_its_value_in_config_and_it_validates(module, node):
    """Each node's schema and config/nodes.yaml agree: every parameter described is set
    there (no schema carries a default of its own) and its value passes."""
    schema = importlib.import_module(module).SCHEMA
    values = load_parameters(node)
    assert set(schema.names()) <= set(values), set(schema.names()) - set(values)
    schema.validate(values)
    assert all(param.description for param in schema)


def test_the_parameters_every_node_has_are_read_only():
    assert set(NODE_SCHEMA.read_only()) == {'executor', 'realtime_priority', 'lock_memory',
                                            'cpu_affinity'}
