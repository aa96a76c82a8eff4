"""The controllers over real topics, in lockstep with plant_node and reference_node.

Each test starts reference_node (use_sim_time) and one controller node, waits until their
endpoints are discovered, then starts plant_node in lockstep for a fixed simulated
duration, and records state, reference and valve commands from the test process. Run with
``-s`` to see the tracking figures.
"""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory

from pneumatic_plant import interfaces
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.params import load_parameters
from pneumatic_controllers import closed_loop, feedback_linearization, pid, sliding_mode
from pneumatic_controllers.profiles import Sine
from pneumatic_controllers.trajectory import ReferenceBuffer

pytestmark = pytest.mark.ros

MS = 1_000_000
NODE_ARGS = ('-p', 'executor:=single_threaded')
LAWS = {'pid_node': pid, 'fl_node': feedback_linearization, 'smc_node': sliding_mode}
PAPER_MAX_ERROR = {'pid_node': 5.7e-3, 'fl_node': 1.5e-3, 'smc_node': 0.4e-3}


class LoopRecorder:
    """Records, by stamp, the first command for each sample, the states and the reference."""

    def __init__(self, ros):
        self.ros = ros
        self.commands, self.positions, self.pressures = {}, {}, ({}, {})
        self.command_count = 0
        self.reference = ReferenceBuffer()
        self.diagnostics = {}
        node = ros.node
        qos = interfaces.recorder_subscriber_qos()
        self._subscriptions = [
            node.create_subscription(JointState, interfaces.COMMAND_TOPIC, self._on_command, qos),
            node.create_subscription(JointState, interfaces.STATE_TOPIC, self._on_state, qos),
            *(node.create_subscription(
                FluidPressure, topic, lambda msg, store=store: store.__setitem__(
                    interfaces.stamp_to_ns(msg.header.stamp), msg.fluid_pressure), qos)
              for topic, store in zip(interfaces.PRESSURE_TOPICS, self.pressures)),
            node.create_subscription(JointTrajectory, interfaces.REFERENCE_TOPIC,
                                     self._on_reference, interfaces.reference_qos()),
            node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS_TOPIC,
                                     self._on_diagnostics, 10),
        ]

    def _on_command(self, msg):
        self.command_count += 1
        self.commands.setdefault(interfaces.stamp_to_ns(msg.header.stamp), msg.effort[0])

    def _on_state(self, msg):
        self.positions[interfaces.stamp_to_ns(msg.header.stamp)] = msg.position[0]

    def _on_reference(self, msg):
        start = interfaces.stamp_to_ns(msg.header.stamp)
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
        for subscription in self._subscriptions:
            self.ros.node.destroy_subscription(subscription)


def run_lockstep(ros, launch, law, duration):
    """One lockstep trial of ``duration`` s; returns (recorder, [commands of stamps 0, 1 ms, ...])."""
    recorder = LoopRecorder(ros)
    node = ros.node
    reference = launch('pneumatic_controllers', 'reference_node', '--ros-args',
                       '-p', 'use_sim_time:=true', *NODE_ARGS)
    controller = launch('pneumatic_controllers', law, '--ros-args', *NODE_ARGS)
    discovered = ros.spin_until(
        lambda: node.count_publishers(interfaces.COMMAND_TOPIC) >= 1
        and node.count_publishers(interfaces.REFERENCE_TOPIC) >= 1
        and node.count_subscribers(interfaces.STATE_TOPIC) >= 2, timeout=60)  # ours + its
    assert discovered, reference.output() + controller.output()
    # The plant starts once the controller and this recorder subscribe to its samples.
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'clock_mode:=lockstep',
                   '-p', 'lockstep_subscribers:=2', '-p', f'duration:={duration}', *NODE_ARGS)
    steps = round(duration * 1000)
    done = ros.spin_until(lambda: all(k * MS in recorder.commands for k in range(steps))
                          and plant.process.poll() is not None, timeout=30 + 20 * duration)
    assert done, (len(recorder.commands), plant.output(), controller.output())
    assert plant.wait(10) == 0, plant.output()
    ros.spin_until(lambda: f'{law}: control' in recorder.diagnostics, timeout=5)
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
    """The same loop without ROS (pneumatic_controllers.closed_loop)."""
    plant = AxisParameters.from_parameters(load_parameters('plant_node'))
    controller = LAWS[law].from_parameters(load_parameters(law))
    result = closed_loop.run(controller, Sine(0.15, 1.0, 0.25), plant, duration)
    return result.voltage.tolist()


@pytest.mark.parametrize('law', ['pid_node', 'fl_node', 'smc_node'])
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


def test_two_lockstep_runs_give_identical_command_sequences(ros, launch):
    # The sliding mode chatters at the sample rate: the first differing bit anywhere in
    # the loop would show within a few samples.
    first = run_lockstep(ros, launch, 'smc_node', 2.0)[1]
    second = run_lockstep(ros, launch, 'smc_node', 2.0)[1]
    assert len(first) == 2000
    assert first == second
