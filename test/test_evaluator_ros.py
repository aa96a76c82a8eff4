"""evaluator_node over real topics: nothing lost, the bag closes, online index = offline."""
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pneumatic_common import cdr, contract
from pneumatic_eval import bag_metadata, bag_reader
from pneumatic_eval.polled_subscription import PolledSubscription
from pneumatic_eval.processes import executable

pytestmark = pytest.mark.ros


class Diagnostics:
    """The latest key-values of every status on /diagnostics, by status-name prefix."""

    def __init__(self, ros):
        self.latest = {}
        ros.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                     self._on_array, 50)

    def _on_array(self, msg):
        for status in msg.status:
            self.latest[status.name.split(':')[0]] = {kv.key: kv.value for kv in status.values}

    def value(self, node, key, default=None):
        return self.latest.get(node, {}).get(key, default)


def recorded_counts(bag):
    """{topic: messages} as rosbags reads them, deserializing every message."""
    counts = {}
    with AnyReader([Path(bag)]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


def analyze_json(bag, tmp_path):
    out = tmp_path / 'analyze.json'
    result = subprocess.run([executable('pneumatic_eval', 'analyze'), str(bag), '--json',
                             str(out)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return json.loads(out.read_text())[0]


def clock_values(bag):
    """The /clock values (ns) the bag recorded, in order."""
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic == '/clock']
        return np.array([reader.deserialize(raw, c.msgtype).clock.sec * 1_000_000_000
                         + reader.deserialize(raw, c.msgtype).clock.nanosec
                         for c, _, raw in reader.messages(connections=connections)])


def log_times(bag):
    """(log times in file order, {topic: (log times, publish times)}) of every message."""
    order, per_topic = [], {}
    with open(Path(bag) / f'{Path(bag).name}_0.mcap', 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            order.append(message.log_time)
            logs, stamps = per_topic.setdefault(channel.topic, ([], []))
            logs.append(message.log_time)
            stamps.append(message.publish_time)
    return np.array(order), {topic: (np.array(logs), np.array(stamps))
                             for topic, (logs, stamps) in per_topic.items()}


def plant_reports(bag):
    """(samples_published, sample_time_s) of each plant_node report the bag recorded."""
    reports = []
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic == '/diagnostics']
        for connection, _, raw in reader.messages(connections=connections):
            for status in reader.deserialize(raw, connection.msgtype).status:
                if status.name.startswith('plant_node'):
                    values = {kv.key: kv.value for kv in status.values}
                    reports.append((int(values['samples_published']),
                                    float(values['sample_time_s'])))
    return reports


def assert_nothing_lost_between_reports(bag, reports):
    """Between the first and the last plant report in the bag, the samples the plant says it
    published are the samples the bag holds, on each of the three sample topics. (Before
    the first report the evaluator may not yet have matched the plant's publishers.) For
    the realtime plant, which publishes each sample once."""
    assert len(reports) >= 3, reports
    trial = bag_reader.read_bag(bag).trial
    grid = np.unique(trial.state.stamp_ns)

    def stamp(published, seconds):
        """The stamp of the report's last sample: the recorded stamp nearest to
        sample_time_s (a float of about 0.2 us resolution at today's epoch)."""
        if published == 0:
            return -1
        nearest = grid[np.argmin(np.abs(grid - round(seconds * 1e9)))]
        assert abs(nearest - seconds * 1e9) < 0.5e6, (nearest, seconds)
        return nearest

    # Reports from the first recorded state on (the recorder subscribes to state last).
    reports = [(n, t) for n, t in reports if n and round(t * 1e9) >= grid[0] + 0.5e6]
    assert len(reports) >= 2, reports
    (first, first_s), (last, last_s) = reports[0], reports[-1]
    first_ns, last_ns = stamp(first, first_s), stamp(last, last_s)
    for name, stamps in (('state', trial.state.stamp_ns),
                         ('chamber_1', trial.pressure_1.stamp_ns),
                         ('chamber_2', trial.pressure_2.stamp_ns)):
        inside = int(np.sum((stamps > first_ns) & (stamps <= last_ns)))
        assert inside == last - first, (name, inside, last - first)
    return last - first


def test_lockstep_trial_is_recorded_whole_and_online_equals_offline(ros, launch, tmp_path):
    bag = tmp_path / 'lockstep'
    sim_time = ('-p', 'use_sim_time:=true')
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                       '-p', 'duration:=1.0', *sim_time)
    launch('pneumatic_controllers', 'pid_node', '--ros-args')
    launch('pneumatic_controllers', 'reference_node', '--ros-args', *sim_time)
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'clock_mode:=lockstep',
                   '-p', 'duration:=1.0', '-p', 'lockstep_subscribers:=2',
                   '-p', 'diagnostics_period:=0.1')
    # The evaluator ends the trial by itself at 1 s of sample time, as the plant does.
    assert evaluator.wait(timeout=120) == 0, evaluator.output()
    assert plant.wait(timeout=30) == 0, plant.output()
    report = json.loads((bag / 'report.json').read_text())
    assert report['end_reason'] == 'duration reached'
    counts = recorded_counts(bag)          # rosbags deserializes every message
    assert counts == report['recorded_messages']
    # The plant starts once the evaluator subscribes to state: every sample of the trial,
    # 0 to 1 s on the 1 ms grid, is in the bag. (The other topics may match a little later;
    # from their first message on, nothing is missing either.)
    grid = np.arange(1001) * 1_000_000
    recording = bag_reader.read_bag(bag)
    assert np.array_equal(np.unique(recording.trial.state.stamp_ns), grid)
    per_stamp = {'/clock': clock_values(bag)}
    for topic, samples in (('/state', recording.trial.state),
                           ('/chamber_1/pressure', recording.trial.pressure_1),
                           ('/chamber_2/pressure', recording.trial.pressure_2),
                           ('/valve/command', recording.trial.command)):
        per_stamp[topic] = samples.stamp_ns
    for topic, stamps in per_stamp.items():
        assert np.array_equal(np.unique(stamps), grid[grid >= stamps.min()]), topic
    # The plant publishes clock, state and both pressures of a sample together, a re-sent
    # sample too: once all four matched, each stamp is recorded as often on every one.
    start = max(per_stamp[t].min() for t in ('/clock', '/chamber_1/pressure',
                                              '/chamber_2/pressure'))
    multiplicity = {t: np.unique(per_stamp[t][per_stamp[t] >= start], return_counts=True)[1]
                    for t in ('/clock', '/state', '/chamber_1/pressure', '/chamber_2/pressure')}
    for topic, counted in multiplicity.items():
        assert np.array_equal(counted, multiplicity['/state']), topic
    # Log time = the simulated time of the last /clock received before the message: on
    # every topic a /clock value, in order. (How far it runs ahead of a sample's stamp
    # depends on the transports: /clock, a fixed-size type, may travel by Fast DDS data
    # sharing and the samples by shared memory; it is printed, not asserted.)
    _, per_topic = log_times(bag)
    clock_logs = per_topic['/clock'][0]
    assert np.all(np.diff(clock_logs) >= 0)
    for topic in ('/state', '/chamber_1/pressure', '/chamber_2/pressure', '/valve/command'):
        logs, stamps = per_topic[topic]
        assert np.all(np.diff(logs) >= 0), topic
        taken = logs > 0                      # 0 before the evaluator's first /clock
        logs, stamps = logs[taken], stamps[taken]
        assert np.all(np.isin(logs, clock_logs)), topic
        ahead = np.percentile((logs - stamps) * 1e-6, [50, 99, 100])
        print(f'{topic}: log time - stamp p50 / p99 / max {ahead[0]:.0f} / {ahead[1]:.0f} / '
              f'{ahead[2]:.0f} ms')
    final = [published for published, seconds in plant_reports(bag) if seconds == 1.0]
    if final:        # the plant's last report, sent as it stops, made it into the bag
        assert max(final) == counts['/state']
    # The index the node computed online is the one analyze computes from the bag.
    offline = analyze_json(bag, tmp_path)
    assert report['metrics'] == offline['metrics']
    assert offline['parameters_from'] == dict.fromkeys(bag_metadata.RECORDED, 'bag')
    assert report['metrics']['samples'] == 1001
    assert report['metrics']['unmatched_command'] == 0
    assert 0.0 < report['metrics']['I_eu'] < 0.1


def test_in_lockstep_the_recorder_subscribes_to_state_only_once_it_hears_the_rest(ros,
                                                                                  launch,
                                                                                  tmp_path):
    """The lockstep plant starts when its state has lockstep_subscribers readers, and the
    reference of t = 0 and the first commands are not sent again once time moves on: a
    recorder whose reference subscription matched after the controller's (a busy
    machine) lost the first 50 ms of reference, and make demo's SMC index changed. In
    lockstep the recorder subscribes to state only
    once the pressures, commands, reference and /clock each have a matched publisher."""
    bag = tmp_path / 'gated'
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                       '-p', 'use_sim_time:=true')
    qos = contract.sample_publisher_qos()
    node = ros.node
    from rosgraph_msgs.msg import Clock
    state_pub = node.create_publisher(JointState, contract.STATE_TOPIC, qos)
    others = [node.create_publisher(FluidPressure, topic, qos)
              for topic in contract.PRESSURE_TOPICS]
    others.append(node.create_publisher(JointState, contract.COMMAND_TOPIC, qos))
    others.append(node.create_publisher(Clock, contract.CLOCK_TOPIC,
                                        contract.clock_publisher_qos()))
    # Every stream but the reference is heard: the recorder must not take state yet.
    assert ros.spin_until(lambda: all(p.get_subscription_count() for p in others), 30), \
        evaluator.output()
    assert state_pub.get_subscription_count() == 0
    reference_pub = node.create_publisher(JointTrajectory, contract.REFERENCE_TOPIC,
                                          contract.reference_publisher_qos())
    assert ros.spin_until(lambda: state_pub.get_subscription_count() == 1, 30), \
        evaluator.output()
    assert reference_pub.get_subscription_count() == 1
    assert evaluator.stop(signal.SIGTERM) == 0, evaluator.output()


def test_realtime_1khz_nothing_lost(ros, launch, tmp_path):
    bag = tmp_path / 'realtime'
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}')
    launch('pneumatic_controllers', 'pid_node', '--ros-args')
    launch('pneumatic_controllers', 'reference_node', '--ros-args')
    # 6 s: the recorder subscribes to state only once the other streams have delivered.
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'duration:=6.0',
                   '-p', 'diagnostics_period:=0.25')
    assert plant.wait(timeout=60) == 0, plant.output()
    assert evaluator.stop(signal.SIGINT) == 0, evaluator.output()
    assert assert_nothing_lost_between_reports(bag, plant_reports(bag)) > 1000
    report = json.loads((bag / 'report.json').read_text())
    assert report['metrics'] == analyze_json(bag, tmp_path)['metrics']
    # Log time = when the middleware received the message (system clock, as the plant's
    # stamps): after its stamp, in order on each topic, and the bag in receive order across
    # topics (each take is merged; the last 5 ms wait for the next take, since a message is
    # stamped a little before it can be taken; a longer lag leaves an inversion).
    order, per_topic = log_times(bag)
    for topic in ('/state', '/chamber_1/pressure', '/chamber_2/pressure', '/valve/command'):
        logs, stamps = per_topic[topic]
        assert np.all(np.diff(logs) >= 0), topic
        assert np.all((logs - stamps >= 0) & (logs - stamps < 1_000_000_000)), topic
    assert np.sum(np.diff(order) < 0) <= 1e-3 * len(order)


def test_a_recorder_started_at_once_after_one_was_killed_records_every_stream(ros, launch,
                                                                              tmp_path):
    """Issue 10, item 1: kill -9 a recorder of a running realtime loop and start another at
    once. The killed recorder's readers stay matched until Fast DDS's lease (20 s) ends,
    and meanwhile each writer's first message reached a new reader 0.3-4.8 s after the match
    (plain rclpy, here; about 0 s after a clean stop). A 1 s trial used to give up on a
    stream that had not come 1 s after the first sample and report it missing; it now
    waits for every trial stream (start_timeout) and then records 1 s of all of them."""
    diagnostics = Diagnostics(ros)
    launch('pneumatic_controllers', 'smc_node', '--ros-args')
    launch('pneumatic_controllers', 'reference_node', '--ros-args')
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'duration:=120.0')
    first = launch('pneumatic_eval', 'evaluator_node', '--ros-args',
                   '-p', f'output:={tmp_path / "killed"}', '-p', 'metrics_period:=0.1')
    assert ros.spin_until(lambda: int(diagnostics.value('evaluator_node', 'recorded '
                                                        '/valve/command', '0')) > 500,
                          timeout=60), diagnostics.latest
    first.process.kill()
    first.process.wait()
    bag = tmp_path / 'restarted'
    second = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                    '-p', 'duration:=1.0')
    assert second.wait(timeout=90) == 0, second.output()
    report = json.loads((bag / 'report.json').read_text())
    assert report['missing_topics'] == [], report['warnings']
    assert report['metrics']['I_eu'] is not None
    assert plant.poll() is None, plant.output()


def test_polled_subscription_keeps_messages_until_taken_in_order(ros):
    node = ros.node
    qos = contract.recorder_subscriber_qos()
    polled = PolledSubscription(node, JointState, 'polled_test', qos)
    assert polled.topic_name == '/polled_test'
    pub = node.create_publisher(JointState, 'polled_test', qos)
    assert ros.spin_until(lambda: pub.get_subscription_count() == 1, 30)
    sent = []
    for k in range(50):
        msg = JointState(name=[contract.JOINT_NAME], position=[float(k)])
        contract.set_stamp(msg.header.stamp, k)
        sent.append(time.time_ns())
        pub.publish(msg)
    taken = []
    assert ros.spin_until(lambda: polled.take(taken, 'tag') >= 0 and len(taken) >= 50, 30)
    assert [cdr.header_stamp_ns(data) for _, _, data in taken] == list(range(50))
    assert {tag for _, tag, _ in taken} == {'tag'}
    received = np.array([t for t, _, _ in taken])
    assert np.all(received >= np.array(sent)) and np.all(np.diff(received) >= 0)
    assert polled.take(taken) == 0 and len(taken) == 50
    polled.destroy()


def _sample_publishers(ros):
    """(state, command, reference, pressure_1, pressure_2) publishers."""
    qos = contract.sample_publisher_qos()
    node = ros.node
    return (node.create_publisher(JointState, contract.STATE_TOPIC, qos),
            node.create_publisher(JointState, contract.COMMAND_TOPIC, qos),
            node.create_publisher(JointTrajectory, contract.REFERENCE_TOPIC,
                                  contract.reference_publisher_qos()),
            *(node.create_publisher(FluidPressure, topic, qos)
              for topic in contract.PRESSURE_TOPICS))


def _publish(ros, publishers, first, last):
    """Samples first..last-1 (1 ms apart) with their pressures and commands, and a
    reference covering them. A realtime recorder subscribes to state only once every other
    trial stream has delivered a message: if state has no subscriber yet, the reference and
    the first sample's pressures and command go first, and the states once it has one."""
    state_pub, command_pub, reference_pub, *pressure_pubs = publishers
    reference = JointTrajectory(joint_names=[contract.JOINT_NAME])
    contract.set_stamp(reference.header.stamp, first * 1_000_000)
    for k in range(last - first):
        point = JointTrajectoryPoint(positions=[0.25], velocities=[0.0], accelerations=[0.0],
                                     effort=[0.0])
        point.time_from_start.nanosec = k * 1_000_000
        reference.points.append(point)
    reference_pub.publish(reference)
    unsubscribed = state_pub.get_subscription_count() == 0
    for k in range(first, last):
        state = JointState(name=[contract.JOINT_NAME], position=[0.25 + 1e-3 * (k % 2)],
                           velocity=[0.0], effort=[0.0])
        contract.set_stamp(state.header.stamp, k * 1_000_000)
        command = JointState(name=[contract.VALVE_NAME], effort=[1.0])
        command.header.stamp = state.header.stamp
        for pub in pressure_pubs:
            pressure = FluidPressure(fluid_pressure=3.5e5)
            pressure.header.stamp = state.header.stamp
            pub.publish(pressure)
        command_pub.publish(command)
        if unsubscribed:
            assert ros.spin_until(lambda: state_pub.get_subscription_count() > 0, 30)
            unsubscribed = False
        state_pub.publish(state)


def _recorded(ros, diagnostics, count):
    """Wait until the evaluator reports ``count`` states, pressures and commands recorded
    (the streams come from four writers: one may arrive later than another)."""
    topics = ('/state', '/valve/command', *('/' + t for t in contract.PRESSURE_TOPICS))
    assert ros.spin_until(lambda: all(
        diagnostics.value('evaluator_node', f'recorded {topic}') == str(count)
        for topic in topics), timeout=30), diagnostics.latest


def _matched(ros, publishers):
    """Every publisher but state's (subscribed last: :func:`_publish`) has a subscriber."""
    return ros.spin_until(lambda: all(p.get_subscription_count() for p in publishers
                                      if p.topic_name != '/' + contract.STATE_TOPIC), 30)


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_signal_closes_the_bag_with_its_summary_and_report(ros, launch, tmp_path, sig):
    bag = tmp_path / 'signal'
    diagnostics = Diagnostics(ros)
    publishers = _sample_publishers(ros)
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                       '-p', 'metrics_period:=0.1')
    assert _matched(ros, publishers), evaluator.output()
    _publish(ros, publishers, 0, 300)
    _recorded(ros, diagnostics, 300)
    assert evaluator.stop(sig) == 0, evaluator.output()
    with open(bag / 'signal_0.mcap', 'rb') as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert summary is not None and summary.statistics.message_count >= 601
    report = json.loads((bag / 'report.json').read_text())
    assert report['end_reason'] == 'stopped'
    assert report['metrics']['samples'] == 300 and report['metrics']['unmatched_command'] == 0
    assert report['metrics']['max_abs_error_m'] == pytest.approx(1e-3)
    assert (bag / 'metadata.yaml').is_file()


def test_duration_of_sample_time_ends_the_trial(ros, launch, tmp_path):
    bag = tmp_path / 'timed'
    diagnostics = Diagnostics(ros)
    publishers = _sample_publishers(ros)
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                       '-p', 'duration:=0.2', '-p', 'metrics_period:=0.1')
    assert _matched(ros, publishers), evaluator.output()
    _publish(ros, publishers, 0, 150)
    _recorded(ros, diagnostics, 150)
    assert evaluator.poll() is None          # 149 ms of samples: not yet
    _publish(ros, publishers, 150, 400)           # it stops recording at 200 ms
    assert evaluator.wait(timeout=30) == 0, evaluator.output()
    report = json.loads((bag / 'report.json').read_text())
    assert report['end_reason'] == 'duration reached'
    # In realtime the duration counts from the first sample at which the commands and the
    # reference are in (here the reference, received after some of the samples, arrives
    # in the first 150 ms): the trial ends 200 ms after that, before the last sample sent.
    stamps = bag_reader.read_bag(bag).trial.state.stamp_ns
    assert stamps[0] == 0 and 200_000_000 <= stamps[-1] <= 350_000_000


def test_in_realtime_state_is_subscribed_once_every_other_stream_has_delivered(ros, launch,
                                                                              tmp_path):
    """A recorder started beside a running loop (or at once after one was killed) gets each
    publisher's first message at its own time, seconds apart (issue 10, item 1: a restarted
    recorder recorded 0 commands, its trial over before the first came). It subscribes to
    state, which starts the trial, only once the pressures, the commands and the reference
    have each delivered a message, so the trial holds ``duration`` s of answered samples
    whatever the delays (here the commands come 300 samples late)."""
    bag = tmp_path / 'late_commands'
    diagnostics = Diagnostics(ros)
    publishers = _sample_publishers(ros)
    state_pub, command_pub, reference_pub, *pressure_pubs = publishers
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                       '-p', 'duration:=0.5', '-p', 'metrics_period:=0.1')
    assert _matched(ros, publishers), evaluator.output()
    pressure_1 = '/' + contract.PRESSURE_TOPICS[0]
    for k in range(300):                      # no command yet: 300 ms
        for pub in pressure_pubs:
            pressure = FluidPressure(fluid_pressure=3.5e5)
            contract.set_stamp(pressure.header.stamp, k * 1_000_000)
            pub.publish(pressure)
    assert ros.spin_until(lambda: diagnostics.value('evaluator_node', f'recorded {pressure_1}')
                          == '300', timeout=30), diagnostics.latest
    assert diagnostics.value('evaluator_node', 'waiting_for') == '/valve/command, /reference'
    assert state_pub.get_subscription_count() == 0     # the trial has not started
    assert evaluator.poll() is None
    _publish(ros, publishers, 300, 1100)      # answered from 300 ms on: it ends at ~800 ms
    assert evaluator.wait(timeout=30) == 0, evaluator.output()
    report = json.loads((bag / 'report.json').read_text())
    assert report['end_reason'] == 'duration reached'
    assert report['missing_topics'] == []
    recorded = bag_reader.read_bag(bag).trial
    assert recorded.state.stamp_ns[0] >= 300_000_000
    assert recorded.state.stamp_ns[-1] - recorded.state.stamp_ns[0] >= 500_000_000
    assert recorded.command.stamp_ns[-1] >= recorded.state.stamp_ns[0] + 500_000_000


def test_a_trial_without_commands_reports_the_missing_topic_and_no_index(ros, launch,
                                                                        tmp_path):
    """State, both pressures and the reference recorded, valve/command never: the report
    names the missing topic, I(e,u) is null, /diagnostics says ERROR, and the node still
    exits 0 (compare turns missing_topics into its exit code)."""
    bag = tmp_path / 'no_commands'
    diagnostics = Diagnostics(ros)
    levels = []
    ros.node.create_subscription(
        DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
        lambda msg: levels.extend((s.level, s.message) for s in msg.status
                                  if s.name.startswith('evaluator_node')), 50)
    state_pub, _, reference_pub, *pressure_pubs = _sample_publishers(ros)
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                       '-p', 'metrics_period:=0.1', '-p', 'start_timeout:=1.0')
    assert _matched(ros, [state_pub, reference_pub, *pressure_pubs]), evaluator.output()
    # No command ever: after start_timeout the recorder subscribes to state anyway.
    assert ros.spin_until(lambda: state_pub.get_subscription_count() > 0, 30), evaluator.output()
    reference = JointTrajectory(joint_names=[contract.JOINT_NAME])
    for k in range(300):
        point = JointTrajectoryPoint(positions=[0.25], velocities=[0.0], accelerations=[0.0],
                                     effort=[0.0])
        point.time_from_start.nanosec = k * 1_000_000
        reference.points.append(point)
    reference_pub.publish(reference)
    for k in range(300):
        state = JointState(name=[contract.JOINT_NAME], position=[0.25], velocity=[0.0],
                           effort=[0.0])
        contract.set_stamp(state.header.stamp, k * 1_000_000)
        state_pub.publish(state)
        for pub in pressure_pubs:
            pressure = FluidPressure(fluid_pressure=3.5e5)
            pressure.header.stamp = state.header.stamp
            pub.publish(pressure)
    assert ros.spin_until(lambda: diagnostics.value('evaluator_node', 'recorded /state')
                          == '300', timeout=30), diagnostics.latest
    assert diagnostics.value('evaluator_node', 'missing_topics') == 'command'
    assert diagnostics.value('evaluator_node', 'I_eu') == \
        "n/a: /valve/command missing (the evaluator's warnings say why)"
    assert ros.spin_until(lambda: any(level == DiagnosticStatus.ERROR
                                      and 'missing /valve/command' in message
                                      for level, message in levels), timeout=10), levels
    assert evaluator.stop(signal.SIGINT) == 0, evaluator.output()
    report = json.loads((bag / 'report.json').read_text())
    assert report['missing_topics'] == ['command']
    topic_warnings = [w for w in report['warnings'] if not w.startswith('the recorder fell')]
    assert len(topic_warnings) == 1 and '/valve/command missing' in topic_warnings[0]
    assert report['metrics']['I_eu'] is None
    assert report['metrics']['samples'] == 300 and report['metrics']['unmatched_command'] == 300
    assert '/valve/command missing' in evaluator.output()
    assert re.search(r'no message on .*/valve/command.* after 1 s: subscribing to state anyway',
                     evaluator.output())


def test_a_bag_cut_by_kill_9_is_made_whole_by_repair_bag(ros, launch, tmp_path):
    """SIGKILL leaves the file after its last complete chunk, without summary or
    metadata.yaml; repair_bag recovers every message of the complete chunks, and rosbags
    and mcap's reader open the bag again."""
    bag = tmp_path / 'killed'
    diagnostics = Diagnostics(ros)
    publishers = _sample_publishers(ros)
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', f'output:={bag}',
                       '-p', 'metrics_period:=0.1', '-p', 'chunk_size:=65536',
                       '-p', 'valve.conductance_max:=2e-7')
    assert _matched(ros, publishers), evaluator.output()
    _publish(ros, publishers, 0, 2000)
    _recorded(ros, diagnostics, 2000)
    evaluator.process.kill()
    evaluator.process.wait()
    mcap = bag / 'killed_0.mcap'
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(Exception):
        with AnyReader([bag]):
            pass
    result = subprocess.run([executable('pneumatic_eval', 'repair_bag'), str(bag)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'repaired' in result.stdout and (bag / 'killed_0.mcap.cut').is_file()
    counts = recorded_counts(bag)
    # Every message of the cut file's complete chunks is back (what a scan of the cut file
    # finds), and only the open chunk is lost: at most 64 KiB, ~650 states or commands or
    # ~950 pressures (of the 2000 samples' 8000 messages, all recorded before the kill).
    cut = bag_reader.read_bag(bag / 'killed_0.mcap.cut')
    assert cut.truncated
    assert {t: counts.get(t, 0) for t in cut.message_counts} == cut.message_counts
    topics = ('/state', '/valve/command', *('/' + t for t in contract.PRESSURE_TOPICS))
    recovered = sum(counts.get(topic, 0) for topic in topics)
    assert 8000 - 1000 < recovered < 8000, counts
    with open(mcap, 'rb') as f:
        assert make_reader(f, validate_crcs=True).get_summary().statistics.message_count == sum(
            counts.values())
    stamps = bag_reader.read_bag(bag).trial.state.stamp_ns
    assert np.array_equal(stamps, np.arange(stamps.size) * 1_000_000)
    # The valve it recorded with survives the kill and the repair (analyze uses it).
    assert bag_metadata.recorded_parameters(bag) == {
        'valve.conductance_max': 2e-7, 'valve.voltage_max': 10.0, 'steady_state_after': 1.0}


@pytest.mark.parametrize('override, name', [
    ('compression:=gzip', 'compression'),
    ('metrics_period:=0.0', 'metrics_period'),
    ('metrics_cpu_share:=1.5', 'metrics_cpu_share'),
    ('take_period:=5.0', 'take_period'),
])
def test_bad_parameter_stops_the_node_naming_it(launch, override, name):
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args', '-p', override)
    assert evaluator.wait(timeout=30) == 2
    assert f'"{name}"' in evaluator.output()


def test_existing_bag_is_not_overwritten(launch, tmp_path):
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'taken' / 'keep.txt').write_text('mine')
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args',
                       '-p', f'output:={tmp_path / "taken"}')
    assert evaluator.wait(timeout=30) == 2
    assert '"output"' in evaluator.output() and 'not empty' in evaluator.output()
    assert (tmp_path / 'taken' / 'keep.txt').read_text() == 'mine'


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))
