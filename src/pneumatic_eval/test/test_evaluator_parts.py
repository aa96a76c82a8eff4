"""The evaluator's ROS-free parts: when a trial ends (trial_end), the takes in receive order
with their loss accounting (receive_order), and what it reports (evaluator_report)."""
import json
import time
from types import SimpleNamespace

import pytest

from pneumatic_common import diagnostics
from pneumatic_eval import evaluator_report, metrics, receive_order
from pneumatic_eval.trial_end import TrialEnd

MS = 1_000_000


def _last(**stamps):
    last = {role: None for role in ('state', 'pressure_1', 'pressure_2', 'command',
                                    'reference', 'clock', 'diagnostics')}
    last.update(stamps)
    return last


def test_realtime_duration_counts_from_the_first_sample_with_command_and_reference():
    end = TrialEnd()
    assert not end.on_state(0, _last(), duration=1.0, lockstep=False, now=0.0)
    assert end.end_stamp is None                  # no command, no reference yet
    end.on_state(200 * MS, _last(command=190 * MS, reference=0), 1.0, False, 0.1)
    assert end.end_stamp == 1200 * MS
    assert not end.ending
    assert end.on_state(1200 * MS, _last(command=1190 * MS, reference=0), 1.0, False, 5.0)
    assert end.ending and end.ending_since == 5.0


def test_realtime_without_a_command_stream_ends_duration_after_the_first_sample():
    end = TrialEnd()
    end.on_state(100 * MS, _last(), 1.0, False, 0.0)
    end.on_state(900 * MS, _last(reference=0), 1.0, False, 0.0)
    assert end.end_stamp is None
    end.on_state(1100 * MS, _last(reference=0), 1.0, False, 0.0)
    assert end.end_stamp == 2100 * MS             # from the limit, first + duration


def test_lockstep_counts_from_the_first_sample_and_waits_for_every_stream():
    end = TrialEnd()
    end.on_state(0, _last(), 1.0, True, 0.0)
    assert end.end_stamp == 1000 * MS
    assert end.on_state(1000 * MS, _last(), 1.0, True, 1.0)
    last = _last(pressure_1=1000 * MS, pressure_2=1000 * MS)
    assert end.verdict(last, end_timeout=2.0, lockstep=True, now=2.0) is None   # no command
    verdict = end.verdict(last, end_timeout=2.0, lockstep=True, now=3.5)
    assert verdict.incomplete and verdict.reason == 'incomplete: end_timeout'
    assert verdict.late == 'command did not reach the end of the trial within 2 s'
    last['command'] = 1000 * MS
    assert end.verdict(last, 2.0, True, 3.5) == ('duration reached', '', False)


def test_realtime_stops_waiting_after_end_timeout_without_failing():
    end = TrialEnd()
    end.on_state(0, _last(command=0, reference=0), 1.0, False, 0.0)
    end.on_state(1000 * MS, _last(command=0, reference=0), 1.0, False, 10.0)
    last = _last(pressure_1=1000 * MS, pressure_2=999 * MS, command=1000 * MS)
    assert end.verdict(last, 0.5, False, 10.4) is None
    verdict = end.verdict(last, 0.5, False, 10.6)
    assert verdict.reason == 'duration reached' and not verdict.incomplete
    assert verdict.late.startswith('pressure_2 did not reach')
    assert TrialEnd().verdict(last, 0.5, False, 99.0) is None     # not at its end yet


class _Subscription:
    """A PolledSubscription's take: appends (receive time, role, bytes) of its messages."""

    def __init__(self, messages, lag_ns=0, lost=0):
        self.messages, self.lag_ns = list(messages), lag_ns
        self.gaps = SimpleNamespace(lost=lost)

    def take(self, held, role):
        held.extend((received, role, data) for received, data in self.messages)
        taken, self.messages = len(self.messages), []
        return taken


def test_takes_hand_on_in_receive_order_across_topics_and_hold_the_newest():
    now = time.time_ns()
    old, new = now - 10 * receive_order.RECEIVE_ORDER_WINDOW_NS, now + 10**9
    subs = {'state': _Subscription([(old + 3, b's3'), (new, b's-new')], lag_ns=7),
            'command': _Subscription([(old + 1, b'c1'), (old + 4, b'c4')], lag_ns=9),
            'diagnostics': _Subscription([(old + 2, b'd2')], lag_ns=10**12)}
    order, written = receive_order.ReceiveOrder(), []
    order.take(subs, lambda role, data, received: written.append((received, role, data)))
    assert [data for _, _, data in written] == [b'c1', b'd2', b's3', b'c4']
    assert order.held == [(new, 'state', b's-new')]
    assert order.max_lag_ns == 9                     # /diagnostics' lag is not counted
    order.take(subs, lambda role, data, received: written.append((received, role, data)),
               final=True)
    assert written[-1] == (new, 'state', b's-new') and order.held == []


def test_a_write_that_fails_loses_no_taken_message():
    order = receive_order.ReceiveOrder()
    subs = {'state': _Subscription([(1, b'a'), (2, b'b'), (3, b'c')])}
    seen = []

    def write(role, data, received):
        if data == b'b':
            raise OSError('disk full')
        seen.append(data)

    with pytest.raises(OSError):
        order.take(subs, write, final=True)
    assert seen == [b'a'] and [data for _, _, data in order.held] == [b'b', b'c']


def test_losses_are_counted_per_topic_without_diagnostics():
    subs = {'state': _Subscription([], lost=3), 'command': _Subscription([], lost=0),
            'diagnostics': _Subscription([], lost=5)}
    topics = {'state': '/state', 'command': '/valve/command', 'diagnostics': '/diagnostics'}
    assert receive_order.lost_messages(subs, topics) == {'/state': 3}


def _recorder(tmp_path):
    return SimpleNamespace(message_count=12, directory=tmp_path,
                           counts=lambda: {'/state': 10, '/valve/command': 2})


def test_the_status_is_an_error_while_a_topic_is_missing_and_names_it(tmp_path):
    m = metrics.TrialMetrics({spec.name: float('nan') for spec in metrics.METRICS} | {
        'samples': 0, 'non_finite_position': 0, 'non_finite_voltage': 0})
    complete = SimpleNamespace(missing=['command'], warnings=['no command'])
    topics = {'command': '/valve/command', 'state': '/state'}
    level, message, values = evaluator_report.status(
        m, complete, recorder=_recorder(tmp_path), topics=topics, lost={},
        max_lag_ns=0, undecodable=0, warnings=['w2'])
    assert level == diagnostics.ERROR and message == 'missing /valve/command: no index'
    assert values['missing_topics'] == 'command' and values['warnings'] == 'no command; w2'
    assert str(values['I_eu']).startswith('n/a')
    assert values['recorded /state'] == 10 and values['recorded_messages'] == 12


def test_loss_warnings_name_each_topic_the_late_answers_and_the_lag():
    lines = evaluator_report.loss_warnings({'/state': 4}, max_lag_ns=6 * 10**9, late='late!')
    assert lines[0].startswith('/state: 4 messages published and never recorded')
    assert lines[1] == 'late!' and lines[2].startswith('the recorder fell 6.00 s behind')
    assert evaluator_report.loss_warnings({}, max_lag_ns=10**9) == []


def test_the_report_is_written_whole_with_nan_as_null(tmp_path):
    path = evaluator_report.write_report(tmp_path, {'metrics': {'I_eu': float('nan')}})
    assert path == tmp_path / evaluator_report.REPORT_NAME
    assert json.loads(path.read_text()) == {'metrics': {'I_eu': None}}
    assert not path.with_suffix('.tmp').exists()
