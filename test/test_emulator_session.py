"""The recording pipeline's bag figures (pneumatic_eval.identification.emulator_session) on
bags written offline: the samples, missed periods, segments and unanswered samples of a bag
with a gap and a command missing; the driver's counters from a recorded /diagnostics status;
the emulator's counters from its status line.
"""
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message

from pneumatic_common import contract
from pneumatic_eval import synthetic
from pneumatic_eval.identification import data as data_module
from pneumatic_eval.identification import emulator_session
from pneumatic_eval.mcap_recorder import BagRecorder, QosProfile

MS = 1_000_000


def test_a_clean_bag_has_every_period_and_command(tmp_path):
    bag = tmp_path / 'bag'
    synthetic.write_synthetic_bag(bag, duration_s=2.0)
    stats = emulator_session.bag_statistics(bag, {'lost_messages': {}, 'missing_topics': []})
    assert stats['samples'] == 2000 and stats['period_s'] == 1e-3
    assert stats['missed_periods'] == 0 and stats['segments'] == 1
    assert stats['unanswered'] == 0 and stats['longest_gap_periods'] == 0
    assert stats['stamp_step_p1_ms'] == stats['stamp_step_p99_ms'] == 1.0
    assert stats['lost_messages'] == {} and stats['missing_topics'] == []
    assert emulator_session.driver_counters(bag) == {}


def _bag_with_gap(directory, n, skip, unanswered, diagnostics=None):
    """n samples 1 ms apart (none for ``skip``, no command for ``unanswered``), each command
    received 0.3 ms after its sample; ``diagnostics``: a DiagnosticArray written last."""
    templates = synthetic._templates()
    qos = [QosProfile.from_rclpy(contract.sample_publisher_qos())]
    recorder = BagRecorder(directory)
    topics = [contract.STATE_TOPIC, contract.COMMAND_TOPIC, *contract.PRESSURE_TOPICS]
    channel = {t: recorder.add_topic('/' + t, contract.TOPIC_TYPES[t], qos) for t in topics}
    start = 5 * 10 ** 9
    reference = recorder.add_topic('/reference', contract.TOPIC_TYPES['reference'],
                                   [QosProfile.from_rclpy(contract.reference_publisher_qos())])
    flat = np.full(synthetic.REFERENCE_POINTS, 0.3)
    zeros = np.zeros(synthetic.REFERENCE_POINTS)
    recorder.write(reference, templates['reference'].fill(start, y=flat, dy=zeros, ddy=zeros,
                                                          dddy=zeros), start, start)
    for k in range(n):
        if k in skip:
            continue
        stamp = start + k * MS
        recorder.write(channel[contract.STATE_TOPIC],
                       templates['state'].fill(stamp, y=0.3, dy=0.0, effort=0.0),
                       stamp + 100_000, stamp)
        for topic in contract.PRESSURE_TOPICS:
            recorder.write(channel[topic], templates['pressure'].fill(stamp, p=3e5),
                           stamp + 100_000, stamp)
        if k not in unanswered:
            recorder.write(channel[contract.COMMAND_TOPIC],
                           templates['command'].fill(stamp, v=1.0), stamp + 300_000, stamp)
    if diagnostics is not None:
        topic = recorder.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
                                   [QosProfile.from_rclpy(contract.diagnostics_qos())])
        end = start + n * MS
        recorder.write(topic, serialize_message(diagnostics), end, end)
    recorder.close()
    return directory


def test_a_gap_and_a_missing_command_are_counted(tmp_path):
    bag = _bag_with_gap(tmp_path / 'bag', 1000, skip={400, 401, 402}, unanswered={10, 11})
    stats = emulator_session.bag_statistics(bag)
    loaded = data_module.load([bag])
    assert stats['samples'] == len(loaded) == 997
    assert stats['missed_periods'] == 3 and stats['longest_gap_periods'] == 3
    assert stats['segments'] == 2
    assert stats['unanswered'] == 2
    assert np.isclose(stats['command_delay_p50_ms'], 0.3)
    assert 'lost_messages' not in stats           # no report given


def test_driver_counters_come_from_its_last_status(tmp_path):
    def status(name, **values):
        return DiagnosticStatus(name=name, values=[KeyValue(key=k, value=str(v))
                                                   for k, v in values.items()])
    array = DiagnosticArray(status=[status('pid_node: control', stale_commands=99),
                                    status('driver_node: device link', stale_commands=7,
                                           late_commands=12, command_echo_p99_s=0.0011,
                                           stream='running')])
    bag = _bag_with_gap(tmp_path / 'bag', 20, skip=set(), unanswered=set(), diagnostics=array)
    counters = emulator_session.driver_counters(bag)
    assert counters['stale_commands'] == 7.0 and counters['late_commands'] == 12.0
    assert counters['command_echo_p99_s'] == 0.0011
    assert 'stream' not in counters and 'frames_lost' not in counters


def test_emulator_counts_come_from_its_last_status_line(tmp_path):
    (tmp_path / 'device_emulator.log').write_text(
        'device_emulator: listening on 127.0.0.1:47300\n'
        'device_emulator: t=1.074 s y=0.2500 m frames=924 commands=26 missed=150\n'
        'device_emulator: t=60.9 s y=0.3000 m v=+0.000 m/s enabled=0 tripped=0 frames=61945 '
        'commands=60297 watchdog_trips=0 missed=70\n')
    counts = emulator_session.emulator_counts(tmp_path)
    assert counts['frames'] == 61945 and counts['missed'] == 70
    assert counts['watchdog_trips'] == 0 and 't' not in counts
    assert emulator_session.emulator_counts(tmp_path / 'none') == {}
