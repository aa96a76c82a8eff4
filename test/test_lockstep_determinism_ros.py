"""Lockstep is deterministic on any machine load: no wall-clock timeout acts on the trial.

One lockstep trial as ``compare`` runs it (evaluator_node recording, a controller,
reference_node and plant_node in lockstep; the controller started as compare starts it,
without use_sim_time) is run twice: once with nothing of ours beside it, and once beside
one busy process per core with the plant stopped (SIGSTOP) for longer than every
wall-clock timeout of the control path several times mid-trial (the controller's
``stale_timeout``, the plant's ``lockstep_resend_period``) - any slow plant: a heavier
model, a debugger, a loaded machine. The recorded bytes of ``state``, both pressures and
``valve/command`` must be the same, message for message.

A lockstep plant re-sends an unanswered sample (same stamp, same bytes) and the
controller answers a re-sent sample with the command it computed for it, so how many
copies of a message a bag holds depends on wall time; the bytes may not. Each topic is
therefore compared as its sequence of stamps with the bytes of each, and every copy of a
stamp must have the bytes of the first. The evaluator's figures (report.json) must be
equal too.
"""
import json
import os
import signal
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rclpy.duration import Duration as RclDuration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from pneumatic_common import cdr, contract
from ros_harness import busy_processes, stop_busy

pytestmark = pytest.mark.ros

DURATION = 2.0                     # s of simulated time
CONTROLLER = 'smc_node'            # chatters at the sample rate: a changed bit shows at once
PAUSE = 0.3                        # s of wall time the plant is stopped each time
PAUSE_AT_S = (0.4, 0.9, 1.4)       # simulated times at which it is stopped
COMPARED = ('/' + contract.STATE_TOPIC, *('/' + t for t in contract.PRESSURE_TOPICS),
            '/' + contract.COMMAND_TOPIC)


def start_trial(launch, bag):
    """compare's lockstep trial (pneumatic_eval.compare.run_trial); returns
    (evaluator, plant, [the other nodes])."""
    sim_time = ('-p', 'use_sim_time:=true')
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args',
                       '-p', f'output:={bag}', '-p', f'duration:={DURATION}', *sim_time)
    others = [launch('pneumatic_controllers', CONTROLLER, '--ros-args',
                     '-p', 'controller.lockstep_command_subscribers:=2'),
              launch('pneumatic_controllers', 'reference_node', '--ros-args', *sim_time)]
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'clock_mode:=lockstep',
                   '-p', f'duration:={DURATION}', '-p', 'lockstep_subscribers:=2')
    return evaluator, plant, others


def recorded_streams(bag):
    """{topic: [(stamp ns, bytes), ...]} of the compared topics, one entry per stamp in
    the order recorded; raises AssertionError when two copies of a stamp differ."""
    files = sorted(Path(bag).glob('*.mcap'))
    assert len(files) == 1, f'{bag}: {files}'
    streams = {topic: [] for topic in COMPARED}
    first = {topic: {} for topic in COMPARED}
    copies = 0
    with open(files[0], 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            if channel.topic not in streams:
                continue
            stamp = cdr.header_stamp_ns(message.data)
            seen = first[channel.topic]
            if stamp in seen:
                copies += 1
                assert seen[stamp] == message.data, (
                    f'{channel.topic}: two different messages for the sample at '
                    f't = {stamp * 1e-9:.3f} s')
                continue
            seen[stamp] = message.data
            streams[channel.topic].append((stamp, message.data))
    return streams, copies


def run_trial(launch, bag, ros=None, timeout=120.0):
    """Run one trial into ``bag``; with ``ros``, stop the plant for PAUSE s whenever its
    /clock first reaches each of PAUSE_AT_S. Returns the number of pauses made."""
    evaluator, plant, others = start_trial(launch, bag)
    pauses = 0
    if ros is not None:
        now = {'ns': -1}
        ros.node.create_subscription(
            Clock, contract.CLOCK_TOPIC,
            lambda msg: now.__setitem__('ns', contract.stamp_to_ns(msg.clock)),
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        for at_s in PAUSE_AT_S:
            assert ros.spin_until(lambda: now['ns'] >= at_s * 1e9 or plant.poll() is not None,
                                  timeout=timeout), plant.output()
            assert plant.poll() is None, 'the trial ended before the plant was paused'
            os.kill(plant.pid, signal.SIGSTOP)
            time.sleep(PAUSE)               # the fault itself: a plant that does not run
            os.kill(plant.pid, signal.SIGCONT)
            pauses += 1
    assert evaluator.wait(timeout) == 0, evaluator.output()
    assert plant.wait(30) == 0, plant.output()
    for process in others:        # the next trial starts with fresh nodes
        process.stop()
    return pauses


def test_a_lockstep_trial_records_the_same_bytes_idle_and_beside_a_busy_process_per_core(
        ros, launch, tmp_path):
    run_trial(launch, tmp_path / 'idle')
    idle, idle_copies = recorded_streams(tmp_path / 'idle')

    load = busy_processes()
    try:
        pauses = run_trial(launch, tmp_path / 'busy', ros=ros)
    finally:
        stop_busy(load)
    busy, busy_copies = recorded_streams(tmp_path / 'busy')

    samples = round(DURATION * 1000) + 1
    reports = [json.loads((tmp_path / run / 'report.json').read_text())
               for run in ('idle', 'busy')]
    print('\nI(e,u) idle', reports[0]['metrics']['I_eu'], 'busy', reports[1]['metrics']['I_eu'])
    print(f'lockstep {CONTROLLER}, {DURATION:g} s: {samples} samples; idle {idle_copies} '
          f're-sent copies, busy ({load.count} busy processes, {pauses} pauses of {PAUSE:g} s) '
          f'{busy_copies}')
    assert pauses == len(PAUSE_AT_S)
    for topic in COMPARED:
        assert [s for s, _ in idle[topic]] == [k * 1_000_000 for k in range(samples)], topic
        differing = [s for (s, a), (_, b) in zip(idle[topic], busy[topic]) if a != b]
        assert len(busy[topic]) == len(idle[topic]) and not differing, (
            f'{topic}: {len(idle[topic])} vs {len(busy[topic])} samples; first differing at '
            f't = {differing[0] * 1e-9 if differing else None} s')
    assert reports[0]['metrics'] == reports[1]['metrics']


def test_in_lockstep_the_end_timeout_stops_the_evaluator_with_an_error_not_a_shorter_trial(
        ros, launch, tmp_path):
    """Under use_sim_time the commands not reaching the end of the trial within end_timeout
    is an error (exit 1, end_reason incomplete), not a trial reported as complete."""
    evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args',
                       '-p', f'output:={tmp_path / "bag"}', '-p', 'duration:=0.01',
                       '-p', 'end_timeout:=1.0', '-p', 'use_sim_time:=true')
    qos = contract.sample_publisher_qos()
    node = ros.node
    clock = node.create_publisher(Clock, contract.CLOCK_TOPIC, contract.clock_publisher_qos())
    state = node.create_publisher(JointState, contract.STATE_TOPIC, qos)
    pressures = [node.create_publisher(FluidPressure, t, qos) for t in contract.PRESSURE_TOPICS]
    command = node.create_publisher(JointState, contract.COMMAND_TOPIC, qos)
    publishers = (clock, state, *pressures, command)
    assert ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers),
                          timeout=60), evaluator.output()
    # Samples 0..20 ms, the commands only up to 5 ms; the states last, once the evaluator
    # has everything else, so that it sees the end of the trial with the others behind.
    for k in range(21):
        stamp = k * 1_000_000
        msg = Clock()
        contract.set_stamp(msg.clock, stamp)
        clock.publish(msg)
        for pub in pressures:
            msg = FluidPressure(fluid_pressure=3.5e5)
            contract.set_stamp(msg.header.stamp, stamp)
            pub.publish(msg)
        if k <= 5:
            msg = JointState(name=[contract.VALVE_NAME], effort=[1.0])
            contract.set_stamp(msg.header.stamp, stamp)
            command.publish(msg)
    for pub in (clock, *pressures, command):
        assert pub.wait_for_all_acked(RclDuration(seconds=30))
    for k in range(21):
        msg = JointState(name=[contract.JOINT_NAME], position=[0.25], velocity=[0.0])
        contract.set_stamp(msg.header.stamp, k * 1_000_000)
        state.publish(msg)
    assert evaluator.wait(60) == 1, evaluator.output()
    assert 'the trial is incomplete' in evaluator.output()
    report = json.loads((tmp_path / 'bag' / 'report.json').read_text())
    assert report['end_reason'] == 'incomplete: end_timeout'
