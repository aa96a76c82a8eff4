"""trial.completeness: which contract topics a trial lacks, and the criterion's edges."""
import numpy as np

from pneumatic_eval import trial
from pneumatic_plant.model import Valve


def _trial(samples=1000, pressures=1.0, commands=1.0, reference=True):
    """A trial of ``samples`` 1 ms samples; the streams answer the first given share."""
    stamps = np.arange(samples, dtype=np.int64) * 1_000_000
    built = trial.TrialBuilder()
    built.add('state', stamps, stamps, np.full(samples, 0.25))
    for role, share in (('pressure_1', pressures), ('pressure_2', pressures),
                        ('command', commands)):
        n = int(round(share * samples))
        built.add(role, stamps[:n], stamps[:n], np.full(n, 3e5 if role != 'command' else 1.0))
    if reference:
        built.add_reference(trial.ReferenceSegment(0, stamps, np.full(samples, 0.25),
                                                   np.zeros(samples), np.zeros(samples),
                                                   np.zeros(samples)))
    recorded = built.trial()
    return recorded, trial.evaluate(recorded, Valve(10.0, 1e-7), buffer=built.buffer)


def test_a_complete_trial_misses_nothing():
    complete = trial.completeness(*_trial())
    assert complete.missing == [] and complete.warnings == []
    assert complete.shares == {role: 1.0 for role in trial.CONTRACT_ROLES}


def test_no_command_at_all_is_missing_with_the_reason():
    complete = trial.completeness(*_trial(commands=0.0), topics={'command': '/valve/command'})
    assert complete.missing == ['command']
    assert len(complete.warnings) == 1
    assert complete.warnings[0].startswith('/valve/command missing: 0 of 1000 samples')


def test_the_threshold_between_missing_incomplete_and_complete():
    below = trial.completeness(*_trial(commands=trial.MISSING_SHARE - 0.01))
    at = trial.completeness(*_trial(commands=trial.MISSING_SHARE))
    partial = trial.completeness(*_trial(commands=0.5))
    assert below.missing == ['command']
    assert at.missing == [] and 'command incomplete: 100 of 1000' in at.warnings[0]
    assert partial.missing == [] and partial.shares['command'] == 0.5
    assert trial.completeness(*_trial(commands=trial.INCOMPLETE_SHARE)).warnings == []


def test_missing_pressures_reference_and_state():
    assert trial.completeness(*_trial(pressures=0.0)).missing == ['pressure_1', 'pressure_2']
    assert trial.completeness(*_trial(reference=False)).missing == ['reference']
    nothing = trial.completeness(*_trial(samples=0, reference=False))
    assert nothing.missing == ['state'] and len(nothing.warnings) == 1


def _timed_trial(delays_ms):
    """1 ms samples, each answered by a command received ``delays_ms[k]`` after its stamp."""
    delays = np.asarray(delays_ms, dtype=np.float64)
    stamps = np.arange(delays.size, dtype=np.int64) * 1_000_000
    built = trial.TrialBuilder()
    built.add('state', stamps, stamps, np.full(delays.size, 0.25))
    built.add('command', stamps + np.round(delays * 1e6).astype(np.int64), stamps,
              np.ones(delays.size))
    return built.trial()


def test_a_loop_that_answers_within_a_period_is_not_late():
    share, p99, warning = trial.late_commands(_timed_trial(np.full(1000, 0.4)))
    assert share == 0.0 and p99 == 400_000 and warning is None


def test_a_loop_late_for_more_than_one_percent_is_said_to_be_too_slow():
    delays = np.full(1000, 0.4)
    delays[:20] = 3.0                                   # 2 % answered after 3 ms
    share, _, warning = trial.late_commands(_timed_trial(delays), '/valve/command')
    assert share == 0.02
    assert warning.startswith('/valve/command: 2.0% of the commands came more than one '
                              'sample period (1 ms)') and 'too slow' in warning
    delays[10:20] = 0.4                                 # 1 %: at the limit, not beyond
    assert trial.late_commands(_timed_trial(delays))[2] is None


def test_a_trial_without_commands_has_no_timing():
    assert trial.late_commands(_timed_trial([]))[2] is None
