"""The controllers over real topics, in lockstep with plant_node and reference_node.

Each test starts reference_node (use_sim_time) and one controller node, waits until their
endpoints are discovered, then starts plant_node in lockstep for a fixed simulated
duration, and records state, reference and valve commands from the test process. Run with
``-s`` to see the tracking figures.
"""
import math

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

import ros_harness

from pneumatic_common import contract
from pneumatic_common.params import load_parameters
from pneumatic_common.reference_buffer import ReferenceBuffer
from pneumatic_controllers import laws, pid
from pneumatic_controllers.profiles import Sine
from pneumatic_eval import closed_loop, paper
from pneumatic_plant.model import AxisParameters

pytestmark = pytest.mark.ros

MS = 1_000_000
#: Points in one reference message, from config/nodes.yaml: [0, horizon] at sample_period.
HORIZON_POINTS = round(load_parameters('reference_node')['horizon']
                       / load_parameters('reference_node')['sample_period']) + 1
TRIAL_HISTORY_DEPTH = 20000     # > every message of one topic in the longest trial here
#: node -> the largest error the paper reports for its law (PID: the conclusions' 5.7 mm).
PAPER_MAX_ERROR = {laws.node_name(name): figures.get('max_error_conclusions_m',
                                                     figures['max_error_m'])
                   for name, figures in paper.REPORTED.items()}


class LoopRecorder:
    """Records, by stamp, the first command for each sample, the states and the reference.

    At the loop's pace (several thousand messages a second) this Python subscriber falls
    behind; with 1000-message histories (the contract's depth before it became 10000) the oldest messages were then lost.
    Its reader histories are deep enough for a whole trial, so the middleware takes in and
    acknowledges every message as it arrives and the callbacks catch up afterwards. (With
    rclpy's EventsExecutor an occasional single message was still missing, so this uses
    the SingleThreadedExecutor.)
    """

    def __init__(self, ros):
        self.node = node = rclpy.create_node('controller_test_recorder', context=ros.context)
        self.executor = SingleThreadedExecutor(context=ros.context)
        self.executor.add_node(node)
        self.commands, self.positions, self.pressures = {}, {}, ({}, {})
        self.command_count = 0
        self.reference = ReferenceBuffer()
        self.diagnostics = {}
        qos = contract.control_subscriber_qos(reliable=True, depth=TRIAL_HISTORY_DEPTH)
        self._subscriptions = [
            node.create_subscription(JointState, contract.COMMAND_TOPIC, self._on_command, qos),
            node.create_subscription(JointState, contract.STATE_TOPIC, self._on_state, qos),
            *(node.create_subscription(
                FluidPressure, topic, lambda msg, store=store: store.__setitem__(
                    contract.stamp_to_ns(msg.header.stamp), msg.fluid_pressure), qos)
              for topic, store in zip(contract.PRESSURE_TOPICS, self.pressures)),
            # As deep as the sample topics: with the contract's depth 10 a recorder 0.5 s
            # behind lost reference messages, and the error was then taken against a
            # reference interpolated across the gap (62 mm "max |e|" under load).
            node.create_subscription(JointTrajectory, contract.REFERENCE_TOPIC,
                                     self._on_reference, qos),
            node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                     self._on_diagnostics, 10),
        ]

    def spin_until(self, predicate, timeout):
        """Serve this recorder until ``predicate()``; False if ``timeout`` s pass first."""
        return ros_harness.spin_until(self.executor, predicate, timeout)

    def matched(self):
        """The controller's commands and the reference reach this recorder."""
        command, _, _, _, reference, _ = self._subscriptions
        return command.get_publisher_count() >= 1 and reference.get_publisher_count() >= 1

    def _on_command(self, msg):
        self.command_count += 1
        self.commands.setdefault(contract.stamp_to_ns(msg.header.stamp), msg.effort[0])

    def _on_state(self, msg):
        self.positions[contract.stamp_to_ns(msg.header.stamp)] = msg.position[0]

    def _on_reference(self, msg):
        start = contract.stamp_to_ns(msg.header.stamp)
        points = msg.points
        self.reference.insert(
            [start + p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
             for p in points],
            [p.positions[0] for p in points], [p.velocities[0] for p in points],
            [p.accelerations[0] for p in points], [p.effort[0] for p in points])

    def _on_diagnostics(self, msg):
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def close(self):
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()


def run_lockstep(ros, launch, law, duration, behind=False, command=None):
    """One lockstep trial of ``duration`` s; returns (recorder, [commands of stamps 0, 1 ms, ...]).

    ``law``: the controller's node name, also its executable unless ``command`` (the
    executable and its arguments) is given.

    ``behind``: the recorder takes no message until the plant has finished (a recorder
    that falls behind on a loaded machine, at its worst)."""
    recorder = LoopRecorder(ros)
    node = recorder.node
    reference = launch('pneumatic_controllers', 'reference_node', '--ros-args',
                       '-p', 'use_sim_time:=true')
    controller = launch('pneumatic_controllers', *(command or (law,)))
    discovered = recorder.spin_until(
        lambda: recorder.matched() and node.count_subscribers(contract.STATE_TOPIC) >= 2,
        timeout=60)  # state: ours and the controller's
    assert discovered, reference.output() + controller.output()
    # The plant starts once the controller and this recorder subscribe to its samples.
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'clock_mode:=lockstep',
                   '-p', 'lockstep_subscribers:=2', '-p', f'duration:={duration}')
    steps = round(duration * 1000)
    if behind:
        assert plant.wait(30 + 20 * duration) == 0, plant.output()
    done = recorder.spin_until(lambda: len(recorder.commands) >= steps
                          and len(recorder.positions) >= steps
                          and plant.process.poll() is not None, timeout=30 + 20 * duration)
    missing = [k for k in range(steps)
               if k * MS not in recorder.commands or k * MS not in recorder.positions]
    assert done and not missing, (
        f'{len(recorder.commands)} commands, {len(recorder.positions)} states recorded; '
        f'missing samples {missing[:5]}...{missing[-5:]}', plant.output(), controller.output())
    assert plant.wait(10) == 0, plant.output()
    recorder.spin_until(lambda: f'{law}: control' in recorder.diagnostics, timeout=5)
    for process in (controller, reference):
        assert process.stop() == 0, process.output()
    recorder.close()
    return recorder, [recorder.commands[k * MS] for k in range(steps)]


def steady_state_error(recorder, steps):
    stamps = np.arange(steps, dtype=np.int64) * MS
    y_d = recorder.reference.sample_many(stamps)[0]
    assert not np.isnan(y_d).any(), 'the recorded reference does not cover every sample'
    error = y_d - np.array([recorder.positions[int(s)] for s in stamps])
    tail = error[stamps >= 1000 * MS]
    return float(np.abs(tail).max()), float(np.sqrt(np.mean(tail ** 2)))


def offline_commands(law, duration):
    """The same loop without ROS (pneumatic_eval.closed_loop)."""
    plant = AxisParameters.from_parameters(load_parameters('plant_node'))
    controller = laws.build(law.removesuffix('_node'), load_parameters(law))
    result = closed_loop.run(controller, Sine(0.15, 1.0, 0.25), plant, duration)
    return result.voltage.tolist()


@pytest.mark.parametrize('law', sorted(PAPER_MAX_ERROR))
def test_each_controller_tracks_the_paper_sine_in_lockstep(ros, launch, law):
    duration = 5.0
    recorder, commands = run_lockstep(ros, launch, law, duration)
    peak, rms = steady_state_error(recorder, len(commands))
    counters = recorder.diagnostics.get(f'{law}: control', {})
    print(f'\n{law} over ROS, lockstep, 5 s of the paper sine: after 1 s max|e| = '
          f'{peak * 1e3:.3f} mm, RMS e = {rms * 1e3:.3f} mm; '
          f'{recorder.command_count} command messages for {len(commands)} samples; '
          f'controller counters: {counters}')
    assert all(math.isfinite(v) and abs(v) <= 10.0 for v in commands)
    assert peak < PAPER_MAX_ERROR[law]
    # The node adds nothing to the law: the commands are those of the ROS-free loop.
    assert commands == offline_commands(law, duration)
    assert counters.get('invalid_samples') == '0'


def test_in_lockstep_controller_node_runs_a_law_by_name_as_its_own_node_does(ros, launch):
    # controller_node -p law:=fl under fl_node's name: the commands of fl's ROS-free loop.
    _, commands = run_lockstep(ros, launch, 'fl_node', 2.0, command=(
        'controller_node', '--ros-args', *laws.node_arguments('fl')))
    assert commands == offline_commands('fl_node', 2.0)


def test_a_recorder_that_falls_behind_still_gets_the_whole_reference(ros, launch):
    recorder, commands = run_lockstep(ros, launch, 'fl_node', 2.0, behind=True)
    stamps = np.array(recorder.reference.stamps())
    assert stamps[0] == 0 and stamps[-1] >= len(commands) * MS
    assert (np.diff(stamps) == MS).all(), 'the recorded reference has gaps'
    peak, _ = steady_state_error(recorder, len(commands))
    assert peak < PAPER_MAX_ERROR['fl_node']


def test_two_lockstep_runs_give_identical_command_sequences(ros, launch):
    # The sliding mode chatters at the sample rate: the first differing bit anywhere in
    # the loop would show within a few samples.
    first = run_lockstep(ros, launch, 'smc_node', 2.0)[1]
    second = run_lockstep(ros, launch, 'smc_node', 2.0)[1]
    assert len(first) == 2000
    assert first == second


class ScriptedPlant:
    """The test process in the plant's place: publishes samples part by part, and a reference."""

    def __init__(self, ros):
        node = ros.node
        qos = contract.sample_publisher_qos()
        self.state_pub = node.create_publisher(JointState, contract.STATE_TOPIC, qos)
        self.pressure_pubs = [node.create_publisher(FluidPressure, topic, qos)
                              for topic in contract.PRESSURE_TOPICS]
        self.reference_pub = node.create_publisher(JointTrajectory, contract.REFERENCE_TOPIC,
                                                   contract.reference_publisher_qos())
        self.commands, self.terms = [], []
        self.command_sub = node.create_subscription(
            JointState, contract.COMMAND_TOPIC,
            lambda msg: self.commands.append((contract.stamp_to_ns(msg.header.stamp),
                                              msg.effort[0])), contract.recorder_subscriber_qos())
        self.terms_sub = node.create_subscription(
            JointState, '/pid_node/terms', lambda msg: self.terms.append(msg), 10)

    def matched(self):
        return all(p.get_subscription_count() >= 1 for p in
                   (self.state_pub, *self.pressure_pubs, self.reference_pub)) \
            and self.command_sub.get_publisher_count() >= 1 \
            and self.terms_sub.get_publisher_count() >= 1

    def publish_reference(self, profile, points):
        self.reference_pub.publish(ros_harness.reference_trajectory(profile, points, MS))

    def publish(self, stamp, part, sample):
        y, dy, p1, p2 = sample
        if part == 'state':
            msg = JointState(name=[contract.JOINT_NAME], position=[y], velocity=[dy])
            contract.set_stamp(msg.header.stamp, stamp)
            self.state_pub.publish(msg)
        else:
            index = contract.SAMPLE_ROLES.index(part) - 1     # pressure_1 -> 0
            msg = FluidPressure(fluid_pressure=(p1, p2)[index])
            contract.set_stamp(msg.header.stamp, stamp)
            self.pressure_pubs[index].publish(msg)


def set_parameter(ros, name, value):
    """SetParameters on pid_node; returns the rcl_interfaces SetParametersResult."""
    return ros.call(SetParameters, '/pid_node/set_parameters', SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()]), 10).results[0]


def test_controller_node_answers_each_sample_once_whatever_the_order(ros, launch):
    plant = ScriptedPlant(ros)
    ros.client(SetParameters, '/pid_node/set_parameters')     # before the node (ros_harness)
    controller = launch('pneumatic_controllers', 'pid_node', '--ros-args',
                        '-p', 'controller.stale_timeout:=1.0',
                        '-p', 'controller.diagnostics_decimation:=1')
    assert ros.spin_until(plant.matched, timeout=60), controller.output()
    profile = Sine(0.15, 1.0, 0.25)
    law = pid.from_parameters(load_parameters('pid_node'))   # the node's law, offline

    def expect(stamp, sample, dt):
        return law.update(sample, profile.evaluate(stamp / 1e9), dt)[0]

    samples = {k: (0.25 + 0.001 * k, 0.01 * k, 3.5e5 + 100.0 * k, 3.5e5 - 50.0 * k)
               for k in range(6)}
    # Sample 0 part by part in a shuffled order, re-sent (with the reference) as the plant
    # does until it is answered: the node's own subscriptions may match after ours.
    for _ in range(20):
        plant.publish_reference(profile, 100)
        for part in ('pressure_2', 'state', 'pressure_1'):
            plant.publish(0, part, samples[0])
        if ros.spin_until(lambda: plant.commands, timeout=0.5):
            break
    assert plant.commands, controller.output()
    assert plant.commands[0] == (0, expect(0, samples[0], 0.0))
    answers = len(plant.commands)

    def new_commands():
        """Commands after the warm-up, without further repeats of sample 0."""
        return [c for c in plant.commands[answers:] if c[0] != 0]

    # Samples 1 and 2 interleaved; sample 2's last part only once 1 is answered (were 2
    # complete first, 1 would be dropped as superseded: topics do not keep an order).
    for stamp, part in ((MS, 'state'), (2 * MS, 'pressure_1'), (MS, 'pressure_2'),
                        (2 * MS, 'state'), (MS, 'pressure_1')):
        plant.publish(stamp, part, samples[stamp // MS])
    assert ros.spin_until(lambda: len(new_commands()) >= 1, timeout=10), controller.output()
    plant.publish(2 * MS, 'pressure_2', samples[2])
    assert ros.spin_until(lambda: len(new_commands()) >= 2, timeout=10), controller.output()
    expected = [(MS, expect(MS, samples[1], 1e-3)), (2 * MS, expect(2 * MS, samples[2], 1e-3))]
    assert new_commands() == expected

    # A re-sent sample (even with other values) gets the cached command, the law untouched.
    for part in ('state', 'pressure_1', 'pressure_2'):
        plant.publish(MS, part, samples[5])
    assert ros.spin_until(lambda: len(new_commands()) >= 3, timeout=10)
    assert new_commands()[2] == expected[0]
    for part in ('state', 'pressure_1', 'pressure_2'):
        plant.publish(3 * MS, part, samples[3])
    assert ros.spin_until(lambda: len(new_commands()) >= 4, timeout=10)
    assert new_commands()[3] == (3 * MS, expect(3 * MS, samples[3], 1e-3))

    # NaN in a pressure: 0 V, and the law's memory is unchanged (checked by sample 5).
    bad = (samples[4][0], samples[4][1], math.nan, samples[4][3])
    for part in ('state', 'pressure_1', 'pressure_2'):
        plant.publish(4 * MS, part, bad)
    assert ros.spin_until(lambda: len(new_commands()) >= 5, timeout=10)
    assert new_commands()[4] == (4 * MS, 0.0)
    for part in ('state', 'pressure_1', 'pressure_2'):
        plant.publish(5 * MS, part, samples[5])
    assert ros.spin_until(lambda: len(new_commands()) >= 6, timeout=10)
    assert new_commands()[5] == (5 * MS, expect(5 * MS, samples[5], 1e-3))

    # Terms: one JointState per sample (decimation 1), stamped with the sample.
    def terms_of(stamp):
        return [m for m in plant.terms if contract.stamp_to_ns(m.header.stamp) == stamp]

    assert ros.spin_until(lambda: terms_of(5 * MS), timeout=10)
    assert [len(terms_of(k * MS)) for k in range(1, 6)] == [1] * 5   # none for the repeat
    terms = terms_of(MS)[0]
    assert list(terms.name)[:4] == ['error', 'p_term', 'i_term', 'd_term']
    assert terms.position[1] == pytest.approx(250.0 * (profile.evaluate(1e-3)[0] - samples[1][0]))

    # Runtime parameters: a bad value is refused with the reason, a good one is taken.
    result = set_parameter(ros, 'p', -1.0)       # outside its descriptor's range: rclpy says so
    assert not result.successful and 'Parameter p out of range' in result.reason, result.reason
    result = set_parameter(ros, 'antiwindup_strategy', 'clamp')
    assert not result.successful and 'back_calculation' in result.reason
    assert set_parameter(ros, 'antiwindup_strategy', 'back_calculation').successful

    # No sample for stale_timeout: one 0 V command, stamped with the last sample answered.
    assert ros.spin_until(lambda: len(new_commands()) >= 7, timeout=10), controller.output()
    assert new_commands()[6] == (5 * MS, 0.0)
    assert ros.spin_until(lambda: 'no sample for 1 s' in controller.output(), timeout=10)

    # Bytes that do not decode (the subscriptions are raw): dropped and counted, no command.
    counters = {}
    ros.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, lambda msg: [
        counters.update({kv.key: kv.value for kv in s.values}) for s in msg.status
        if s.name == 'pid_node: control'], 10)
    reference = JointTrajectory(joint_names=[contract.JOINT_NAME], points=[
        JointTrajectoryPoint(positions=[0.2], velocities=[0.0], accelerations=[0.0],
                             effort=[0.0], time_from_start=Duration(nanosec=k * MS))
        for k in range(10)])
    plant.state_pub.publish(b'\x00\x01\x00\x00\x07\x00')            # truncated header
    plant.pressure_pubs[0].publish(b'\xff\xff\x00\x00' + bytes(32))   # not plain CDR
    plant.reference_pub.publish(serialize_message(reference)[:200])  # cut mid-point
    assert ros.spin_until(lambda: counters.get('malformed_messages') == '2'
                          and counters.get('references_rejected') == '1', timeout=10), counters
    assert len(new_commands()) == 7
    assert 'reference message rejected' in controller.output()


@pytest.mark.parametrize('known_by', ['clock_publisher', 'use_sim_time'])
def test_in_lockstep_the_stale_timeout_never_answers_with_0_v(ros, launch, known_by):
    """A lockstep plant that is slow (here: silent for 20 stale timeouts) gets no 0 V
    the law did not compute: in lockstep no wall-clock timeout acts (docs/controllers.md).
    The controller knows lockstep from a /clock publisher, or from use_sim_time."""
    plant = ScriptedPlant(ros)
    args = ['-p', 'controller.stale_timeout:=0.05']
    if known_by == 'use_sim_time':
        args += ['-p', 'use_sim_time:=true']
    else:
        ros.node.create_publisher(Clock, contract.CLOCK_TOPIC,
                                  contract.clock_publisher_qos())
    controller = launch('pneumatic_controllers', 'pid_node', '--ros-args', *args)
    reports = []
    ros.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, lambda msg: [
        reports.append({kv.key: kv.value for kv in s.values}) for s in msg.status
        if s.name == 'pid_node: control'], 10)
    assert ros.spin_until(plant.matched, timeout=60), controller.output()
    profile = Sine(0.15, 1.0, 0.25)
    sample = (0.2, 0.0, 3.5e5, 3.5e5)
    law = pid.from_parameters(load_parameters('pid_node'))
    expected = (0, law.update(sample, profile.evaluate(0.0), 0.0)[0])
    assert expected[1] != 0.0
    for _ in range(20):            # re-sent until answered, as the lockstep plant does
        plant.publish_reference(profile, 100)
        for part in ('state', 'pressure_1', 'pressure_2'):
            plant.publish(0, part, sample)
        if ros.spin_until(lambda: plant.commands, timeout=0.5):
            break
    # Two reports later (1 s each) the node has waited 20 x stale_timeout at least.
    seen = len(reports)
    assert ros.spin_until(lambda: len(reports) >= seen + 2, timeout=30), controller.output()
    assert plant.commands and set(plant.commands) == {expected}, plant.commands
    assert reports[-1]['stale_events'] == '0'
    assert 'no sample for' not in controller.output()


def test_in_lockstep_no_command_goes_out_before_every_expected_subscriber_matched(ros, launch):
    """A subscriber (a recorder) can see the command publisher before the publisher sees
    it; a command published in between never reaches it, and in lockstep nothing sends it
    again: the first commands of a compare trial went missing from its bag on a loaded
    machine. With controller.lockstep_command_subscribers = 2 the controller answers no
    sample while its command publisher has matched fewer, so the second subscriber also
    receives the first command."""
    plant = ScriptedPlant(ros)
    controller = launch('pneumatic_controllers', 'pid_node', '--ros-args',
                        '-p', 'use_sim_time:=true',
                        '-p', 'controller.lockstep_command_subscribers:=2')
    assert ros.spin_until(plant.matched, timeout=60), controller.output()
    profile = Sine(0.15, 1.0, 0.25)
    sample = (0.24, 0.0, 3.5e5, 3.5e5)

    def send_sample_0():
        plant.publish_reference(profile, 100)
        for part in ('state', 'pressure_1', 'pressure_2'):
            plant.publish(0, part, sample)

    # One matched subscriber of the two: sample 0 waits, re-sent as a lockstep plant does,
    # until the controller says it waits for the command subscribers.
    counters = {}
    ros.node.create_subscription(
        DiagnosticArray, contract.DIAGNOSTICS_TOPIC, lambda msg: counters.update(
            {kv.key: kv.value for s in msg.status if s.name == 'pid_node: control'
             for kv in s.values}), 10)
    for _ in range(100):
        send_sample_0()
        if ros.spin_until(lambda: int(counters.get('waits_for_command_subscribers', 0)) > 0,
                          timeout=0.2):
            break
    assert int(counters.get('waits_for_command_subscribers', 0)) > 0, controller.output()
    assert plant.commands == [], 'a command went out with one subscriber of two matched'
    # The second subscriber: once matched, the re-sent sample is answered, and both get it.
    second = []
    ros.node.create_subscription(
        JointState, contract.COMMAND_TOPIC,
        lambda msg: second.append(contract.stamp_to_ns(msg.header.stamp)),
        contract.recorder_subscriber_qos())
    for _ in range(100):
        send_sample_0()
        if ros.spin_until(lambda: plant.commands and second, timeout=0.2):
            break
    assert plant.commands and plant.commands[0][0] == 0, controller.output()
    assert second and second[0] == 0


def test_a_restarted_plant_gets_a_fresh_law_whichever_part_comes_first(ros, launch):
    """Stamps jumping back (a lockstep plant restarted), seen first on a pressure: the law's
    memory and the old run's reference points are dropped, so the new run's first sample is
    answered as a fresh law answers it. The controller runs as in lockstep
    (use_sim_time): this process, slow on a loaded machine, is not a dead sensor stream."""
    plant = ScriptedPlant(ros)
    controller = launch('pneumatic_controllers', 'pid_node', '--ros-args',
                        '-p', 'use_sim_time:=true')
    assert ros.spin_until(plant.matched, timeout=60), controller.output()
    profile = Sine(0.15, 1.0, 0.25)
    sample = (0.24, 0.0, 3.5e5, 3.5e5)
    # The first run: samples at 0..149 ms (the PID integrates), re-sent until answered.
    for _ in range(20):
        plant.publish_reference(profile, 300)
        for part in ('state', 'pressure_1', 'pressure_2'):
            plant.publish(0, part, sample)
        if ros.spin_until(lambda: plant.commands, timeout=0.5):
            break
    assert plant.commands, controller.output()
    # Samples travel best effort (the contract): as a lockstep plant does, a sample not
    # answered is sent again (the controller answers a repeat with the same command).
    for k in range(1, 150):
        for _ in range(20):
            for part in ('state', 'pressure_1', 'pressure_2'):
                plant.publish(k * MS, part, sample)
            if ros.spin_until(lambda: plant.commands[-1][0] == k * MS, timeout=0.5):
                break
        assert plant.commands[-1][0] == k * MS, k
    # The restart: stamp 0 again, its pressures before its state.
    fresh = pid.from_parameters(load_parameters('pid_node'))
    expected = fresh.update(sample, profile.evaluate(0.0), 0.0)[0]
    answered = len(plant.commands)
    # The new run's reference is re-sent while its first sample waits, as reference_node
    # does while simulated time stands still (one message around the restart was once not
    # enough: docs/controllers.md, restarts).
    def restart_answers():        # a late repeat of the last sample's command may come first
        return [command for command in plant.commands[answered:] if command[0] == 0]
    for _ in range(20):
        plant.publish_reference(profile, 100)
        for part in ('pressure_1', 'pressure_2', 'state'):
            plant.publish(0, part, sample)
        if ros.spin_until(restart_answers, timeout=0.5):
            break
    assert restart_answers(), controller.output()
    assert restart_answers()[0] == (0, expected)
    assert 'the plant restarted' in controller.output()


def test_the_reference_buffer_stays_bounded_without_samples(ros, launch):
    """A controller left running with a reference but no plant keeps at most ~1 s of it."""
    plant = ScriptedPlant(ros)
    controller = launch('pneumatic_controllers', 'pid_node', '--ros-args')
    assert ros.spin_until(plant.matched, timeout=60), controller.output()
    counters = {}
    ros.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, lambda msg: [
        counters.update({kv.key: kv.value for kv in s.values}) for s in msg.status
        if s.name == 'pid_node: control'], 10)
    # 3 s of reference, 1 ms points, in one message (a burst of messages could overwrite
    # each other in the subscription's history of 10 before the node takes them).
    msg = JointTrajectory(joint_names=[contract.JOINT_NAME])
    msg.points = [JointTrajectoryPoint(positions=[0.25], velocities=[0.0], accelerations=[0.0],
                                       effort=[0.0], time_from_start=Duration(
                                           sec=j // 1000, nanosec=(j % 1000) * MS))
                  for j in range(3000)]
    plant.reference_pub.publish(msg)
    assert ros.spin_until(lambda: counters.get('references_received') == '1'
                          and counters.get('reference_points') is not None, timeout=20), \
        str(counters)
    assert ros.spin_until(lambda: int(counters['reference_points']) <= 1001, timeout=10), \
        str(counters)
    assert int(counters['reference_points']) >= 1000      # the newest second is kept


def test_reference_node_follows_clock_from_the_first_tick(ros, launch):
    node = ros.node
    clock_pub = node.create_publisher(Clock, contract.CLOCK_TOPIC,
                                      contract.clock_publisher_qos())
    messages = []
    subscription = node.create_subscription(JointTrajectory, contract.REFERENCE_TOPIC,
                                            messages.append, contract.reference_subscriber_qos())
    reference = launch('pneumatic_controllers', 'reference_node', '--ros-args',
                       '-p', 'use_sim_time:=true')
    # /clock has two subscribers in the node: rclpy's time source and the node's own.
    assert ros.spin_until(lambda: clock_pub.get_subscription_count() >= 2
                          and subscription.get_publisher_count() >= 1, timeout=60)

    def tick(ns):
        msg = Clock()
        contract.set_stamp(msg.clock, ns)
        clock_pub.publish(msg)

    tick(0)
    assert ros.spin_until(lambda: messages, timeout=10), reference.output()
    first = messages[0]
    assert contract.stamp_to_ns(first.header.stamp) == 0
    assert list(first.joint_names) == [contract.JOINT_NAME]
    offsets = [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
               for p in first.points]
    assert offsets == [k * MS for k in range(HORIZON_POINTS)]   # [0, horizon] every 1 ms
    sine = Sine(0.15, 1.0, 0.25)
    for k in (0, 37, HORIZON_POINTS - 1):
        point = first.points[k]
        assert (point.positions[0], point.velocities[0], point.accelerations[0],
                point.effort[0]) == sine.evaluate(k * MS / 1e9)   # effort carries the jerk
    # Time stands still: the message is sent again (wall clock), unchanged.
    assert ros.spin_until(lambda: len(messages) >= 2, timeout=10)
    assert messages[1].points == first.points
    # The next message when /clock passes publish_period (0.05 s), ahead by the horizon.
    count = len(messages)
    tick(30 * MS)
    tick(61 * MS)
    assert ros.spin_until(lambda: any(contract.stamp_to_ns(m.header.stamp) == 61 * MS
                                      for m in messages[count:]), timeout=10)
    latest = [m for m in messages if contract.stamp_to_ns(m.header.stamp) == 61 * MS][0]
    assert len(latest.points) == HORIZON_POINTS


@pytest.mark.parametrize('package_node, args, words', [
    ('pid_node', ['-p', 'antiwindup_strategy:=clamp'],
     ['"antiwindup_strategy"', 'none, back_calculation, conditional_integration']),
    ('fl_node', ['-p', 'poles:=[-6.0, 100.0, -100.0]'], ['"poles"']),
    ('smc_node', ['-p', 'controller.velocity_source:=encoder'], ['"controller.velocity_source"']),
    ('reference_node', ['-p', 'sine_bias:=0.5'], ['"profile"', 'model.stroke']),
])
def test_a_bad_parameter_stops_the_node_with_its_name(launch, package_node, args, words):
    process = launch('pneumatic_controllers', package_node, '--ros-args', *args)
    assert process.wait(30) == 2
    output = process.output()
    assert all(word in output for word in words), output


def test_reference_node_in_realtime_publishes_on_the_system_clock_grid(ros, launch):
    messages = []
    subscription = ros.node.create_subscription(JointTrajectory, contract.REFERENCE_TOPIC,
                                                messages.append, contract.reference_subscriber_qos())
    reference = launch('pneumatic_controllers', 'reference_node')
    assert ros.spin_until(lambda: len(messages) >= 2, timeout=60), reference.output()
    assert subscription.get_publisher_count() == 1
    stamps = [contract.stamp_to_ns(m.header.stamp) for m in messages[:2]]
    assert all(stamp % MS == 0 for stamp in stamps)                 # the 1 ms grid
    assert stamps[1] > stamps[0] > 10 ** 18         # system time (after 2001), not from 0
    for msg in messages[:2]:
        last = msg.points[-1].time_from_start
        assert last.sec * 1_000_000_000 + last.nanosec >= (HORIZON_POINTS - 1) * MS  # horizon
