"""The recorder, the bag reader, the bench and the controllers' sample joining take their
streams from the contract's one table (pneumatic_common.contract.STREAMS), each under the
contract's role names."""
from pneumatic_common import contract
from pneumatic_controllers import sample_sync
from pneumatic_eval import bag_reader, evaluator_node, trial, trial_end
from pneumatic_eval.bench import realtime as bench_realtime, stats as bench_stats


def test_the_recorder_records_every_stream_of_the_table():
    assert list(evaluator_node.STREAMS) == [s.role for s in contract.STREAMS]
    for stream in contract.STREAMS:
        topic, cls, offered = evaluator_node.STREAMS[stream.role]
        assert (topic, cls, offered) == (stream.topic, stream.message_class(),
                                         stream.publisher_qos)


def test_the_bag_reader_and_the_trial_read_the_trial_streams_of_the_table():
    assert [role for role, _, _ in bag_reader.ROLES] == list(contract.TRIAL_ROLES)
    assert all(type_name == contract.BY_ROLE[role].type_name
               for role, type_name, _ in bag_reader.ROLES)
    assert [role for role, _, required in bag_reader.ROLES if not required] == \
        ['pressure_1', 'pressure_2']
    assert trial.CONTRACT_ROLES == contract.TRIAL_ROLES
    # the optional valve/applied: read on request, never required
    assert bag_reader.EXTRA_ROLES == (('applied', contract.BY_ROLE['applied'].type_name,
                                       False),)


def test_nothing_waits_for_the_optional_applied_stream():
    """valve/applied is recorded (the recorder takes every stream) but neither gates the
    start of the state subscription nor the end of the trial, in either clock mode."""
    for roles in (trial_end.LOCKSTEP_FIRST_ROLES, trial_end.REALTIME_FIRST_ROLES,
                  trial_end.CATCH_UP_ROLES, trial_end.INDEX_ROLES):
        assert 'applied' not in roles
    for lockstep in (True, False):
        assert 'applied' not in trial_end.state_waits_for(lockstep, lambda role: False,
                                                          lambda role: False)


def test_the_bench_and_the_sample_joining_use_the_sample_roles():
    assert bench_stats.SAMPLE_TOPICS == ('state', 'chamber_1/pressure', 'chamber_2/pressure')
    assert bench_stats.COMMAND_TOPIC == 'valve/command'
    assert sample_sync.PARTS == ('state', 'pressure_1', 'pressure_2')

    class Stamps:
        def __init__(self, ns):
            self.stamp_ns = ns

    class Trial:
        state, pressure_1, pressure_2, command = (Stamps(k) for k in range(4))
    assert bench_realtime.recorded_stamps(Trial()) == {
        'state': 0, 'chamber_1/pressure': 1, 'chamber_2/pressure': 2, 'valve/command': 3}
