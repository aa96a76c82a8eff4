"""The topic contract's one table (docs/interfaces.md) and the lists derived from it."""
from rclpy.qos import ReliabilityPolicy

from pneumatic_common import contract

#: The contract as docs/interfaces.md states it: role, topic, type, joint, field.
DOCUMENTED = (
    ('state', 'state', 'sensor_msgs/msg/JointState', 'piston', 'position'),
    ('pressure_1', 'chamber_1/pressure', 'sensor_msgs/msg/FluidPressure', None,
     'fluid_pressure'),
    ('pressure_2', 'chamber_2/pressure', 'sensor_msgs/msg/FluidPressure', None,
     'fluid_pressure'),
    ('command', 'valve/command', 'sensor_msgs/msg/JointState', 'valve', 'effort'),
    ('applied', 'valve/applied', 'sensor_msgs/msg/JointState', 'valve', 'effort'),
    ('reference', 'reference', 'trajectory_msgs/msg/JointTrajectory', 'piston', 'positions'),
    ('clock', '/clock', 'rosgraph_msgs/msg/Clock', None, 'clock'),
    ('diagnostics', '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', None, 'status'),
)


def test_the_table_is_the_documented_contract():
    assert tuple((s.role, s.topic, s.type_name, s.joint, s.field)
                 for s in contract.STREAMS) == DOCUMENTED


def test_every_list_of_streams_derives_from_the_table():
    assert contract.SAMPLE_ROLES == ('state', 'pressure_1', 'pressure_2')
    assert contract.TRIAL_ROLES == ('state', 'pressure_1', 'pressure_2', 'command',
                                    'reference')
    assert contract.TOPIC_TYPES == {topic: type_name for _, topic, type_name, _, _ in DOCUMENTED}
    assert (contract.STATE_TOPIC, contract.PRESSURE_TOPICS, contract.COMMAND_TOPIC,
            contract.REFERENCE_TOPIC, contract.CLOCK_TOPIC, contract.DIAGNOSTICS_TOPIC) == (
        'state', ('chamber_1/pressure', 'chamber_2/pressure'), 'valve/command', 'reference',
        '/clock', '/diagnostics')
    assert contract.BY_ROLE['pressure_2'].topic == 'chamber_2/pressure'
    # The applied voltage is optional: neither a sample part nor a trial stream.
    applied = contract.BY_ROLE['applied']
    assert (contract.APPLIED_TOPIC, applied.sample, applied.trial) == (
        'valve/applied', False, False)


def test_each_stream_names_its_message_class_and_qos():
    for stream in contract.STREAMS:
        cls = stream.message_class()
        assert f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}' == stream.type_name
    state = contract.BY_ROLE['state']
    assert state.publisher_qos().depth == contract.SAMPLE_HISTORY_DEPTH
    assert state.publisher_qos().reliability == ReliabilityPolicy.RELIABLE
    # a controller takes the sample's parts best effort; the reference reliably
    assert state.subscriber_qos().reliability == ReliabilityPolicy.BEST_EFFORT
    assert contract.BY_ROLE['reference'].subscriber_qos().reliability == \
        ReliabilityPolicy.RELIABLE
    assert contract.BY_ROLE['reference'].publisher_qos().depth == \
        contract.REFERENCE_HISTORY_DEPTH
