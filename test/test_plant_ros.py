"""plant_node over real topics: lockstep equals the offline core, realtime counters."""
import math
import os
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger

from pneumatic_common import contract
from pneumatic_common.params import load_parameters
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.simulator import Simulator

pytestmark = pytest.mark.ros


def scripted_voltage(k):
    """An open-loop command sequence with both signs, a hold and a full-range burst."""
    if k < 150:
        return 6.0 * math.sin(2 * math.pi * k / 100.0)
    if k < 250:
        return -10.0
    if k < 300:
        return 0.0
    return 3.0 + 0.5 * (k % 7)


MS = 1_000_000


class SampleCollector:
    """Collects state and pressure messages by stamp and answers each new sample.

    ``answer_latest``: answer from a best-effort, depth-1 subscription (the newest sample
    when this process runs), not from the recording one, which a loaded machine can leave
    seconds behind (a realtime plant drops a command that comes too late,
    docs/interfaces.md). ``latest_stamp`` and ``latest_state`` (y, dy) are then those of
    the newest sample seen.
    """

    def __init__(self, ros, answer=None, answer_latest=False):
        self.states, self.pressures = {}, [{}, {}]
        self.diagnostics = []
        self.answer = answer
        self.sent = 0
        self.latest_stamp = self.latest_state = None
        self._answer_latest = answer_latest
        node = ros.node
        self.command_pub = node.create_publisher(
            JointState, contract.COMMAND_TOPIC, contract.sample_publisher_qos())
        node.create_subscription(JointState, contract.STATE_TOPIC, self._on_state,
                                 contract.recorder_subscriber_qos())
        # Answering the newest sample, the pressures are not recorded (a third of the load).
        for i, topic in enumerate(() if answer_latest else contract.PRESSURE_TOPICS):
            node.create_subscription(
                FluidPressure, topic,
                lambda msg, i=i: self.pressures[i].__setitem__(
                    contract.stamp_to_ns(msg.header.stamp), msg.fluid_pressure),
                contract.recorder_subscriber_qos())
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                 self.diagnostics.append, 10)
        if answer_latest:
            node.create_subscription(
                JointState, contract.STATE_TOPIC, self._on_latest,
                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._answered = set()

    def _on_state(self, msg):
        stamp = contract.stamp_to_ns(msg.header.stamp)
        self.states[stamp] = (msg.position[0], msg.velocity[0], msg.effort[0])
        if not self._answer_latest:
            self._maybe_answer(stamp)

    def _on_latest(self, msg):
        self.latest_stamp = contract.stamp_to_ns(msg.header.stamp)
        self.latest_state = (msg.position[0], msg.velocity[0])
        self._maybe_answer(self.latest_stamp)

    def _maybe_answer(self, stamp):
        first = stamp not in self._answered
        self._answered.add(stamp)
        # Answer only once the plant subscribes to our commands (a command sent before
        # discovery completes is lost); ``sent`` numbers the commands the plant can see.
        if first and self.answer is not None and self.command_pub.get_subscription_count():
            voltage = self.answer(self.sent, stamp)
            if voltage is not None:
                self.send(stamp, voltage)
                self.sent += 1

    def send(self, stamp, voltage):
        cmd = JointState(name=[contract.VALVE_NAME], effort=[voltage])
        contract.set_stamp(cmd.header.stamp, stamp)
        self.command_pub.publish(cmd)

    def plant_values(self):
        """{key: value} of the latest plant_node status on /diagnostics."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name.startswith('plant_node'):
                    return {kv.key: kv.value for kv in status.values}
        return None


def test_lockstep_states_equal_the_offline_core_sample_for_sample(ros, launch):
    samples = 400
    collector = SampleCollector(ros, answer=lambda k, stamp: scripted_voltage(stamp // 1_000_000))
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args',
                   '-p', 'clock_mode:=lockstep', '-p', 'lockstep_subscribers:=1')
    assert ros.spin_until(lambda: len(collector.states) > samples and all(
        len(p) > samples for p in collector.pressures), timeout=60), plant.output()

    params = AxisParameters.from_parameters(load_parameters('plant_node'))
    sim = Simulator(params, 1e-3)
    stamps = sorted(collector.states)[:samples + 1]
    assert stamps == [k * 1_000_000 for k in range(samples + 1)]
    for k, stamp in enumerate(stamps):
        y, velocity, force = collector.states[stamp]
        expected = sim.state
        assert (y, velocity) == expected[:2], f'sample {k}'
        assert (collector.pressures[0][stamp], collector.pressures[1][stamp]) == expected[2:]
        assert force == sim.net_force()
        sim.step(scripted_voltage(k))
    assert max(collector.states[s][0] for s in stamps) > params.initial_position + 0.01
    assert ros.node.count_publishers(contract.BY_ROLE['applied'].topic) == 0   # opt-in


def test_lockstep_valve_applied_is_the_voltage_held_before_each_sample(ros, launch):
    """publish_applied: sample k+1 goes with the command that answered sample k, the voltage
    the model was stepped with over the period between them; sample 0 with 0 V."""
    samples = 300
    applied = {}
    # Made before the sample subscriptions the plant's start waits for: the plant has matched
    # it when it starts (one participant's endpoints are discovered in order), so valve/applied
    # of sample 0, published once, reaches it.
    ros.node.create_subscription(
        JointState, contract.BY_ROLE['applied'].topic,
        lambda msg: applied.__setitem__(contract.stamp_to_ns(msg.header.stamp), msg.effort[0]),
        contract.recorder_subscriber_qos())
    SampleCollector(ros, answer=lambda k, stamp: scripted_voltage(stamp // MS))
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args',
                   '-p', 'clock_mode:=lockstep', '-p', 'lockstep_subscribers:=1',
                   '-p', 'publish_applied:=true')
    assert ros.spin_until(lambda: all(k * MS in applied for k in range(samples + 1)),
                          timeout=60), plant.output()
    assert applied[0] == 0.0
    assert [applied[(k + 1) * MS] for k in range(samples)] == [scripted_voltage(k)
                                                               for k in range(samples)]


def test_realtime_counters_and_rate_on_diagnostics(ros, launch):
    ros.client(Trigger, contract.RESET_SERVICE)              # before the node (ros_harness)
    # With a 5 s command timeout every command of this process counts, however loaded the
    # machine (a command taken later than command_timeout after its sample is dropped: the
    # next test; 0.5 s was exceeded at a load average of 30).
    plan = [5.0] * 150 + [float('nan')] * 5 + [25.0, -30.0] * 4 + [2.0] * 50  # then silence
    period = MS
    collector = SampleCollector(
        ros, answer=lambda k, stamp: plan[k] if k < len(plan) else None, answer_latest=True)
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'command_timeout:=5.0',
                   '-p', 'diagnostics_period:=0.1')

    def counters():
        values = collector.plant_values()
        done = values and int(values['command_timeouts']) >= 1 and \
            int(values['commands_received']) >= len(plan)
        return values if done else None

    assert ros.spin_until(lambda: counters() is not None, timeout=60), \
        ({k: v for k, v in (collector.plant_values() or {}).items() if k.startswith("command")},
         collector.sent, plant.output())
    values = counters()
    assert int(values['commands_received']) == len(plan)
    assert (values['unmatched_commands'], values['stale_commands']) == ('0', '0'), values
    assert int(values['commands_nonfinite']) == 5
    assert int(values['commands_clamped']) == 8
    assert int(values['command_timeouts']) == 1

    # Every period is either published or counted as missed, on the 1 ms grid.
    stamps = sorted(collector.states)
    assert all((b - a) % period == 0 for a, b in zip(stamps, stamps[1:]))
    published, missed = int(values['samples_published']), int(values['missed_periods'])
    assert published + missed == int(values['sample_index']) + 1
    seen = [s for s in stamps if s <= float(values['sample_time_s']) * 1e9 + 1]
    gaps = sum((b - a) // period - 1 for a, b in zip(seen, seen[1:]))
    assert gaps <= missed
    assert float(values['rate_hz']) == 1000.0

    # The valve was driven: the piston moved; a reset puts it back exactly at rest.
    params = AxisParameters.from_parameters(load_parameters('plant_node'))
    assert max(s[0] for s in collector.states.values()) > params.initial_position + 1e-3
    assert ros.call(Trigger, contract.RESET_SERVICE, Trigger.Request(), 10).success
    at_rest = (params.initial_position, params.initial_velocity)
    # The newest sample (the recording subscription may be seconds behind).
    assert ros.spin_until(lambda: collector.latest_state == at_rest, timeout=10)


@pytest.mark.parametrize('override, name', [
    ('clock_mode:=sometimes', 'clock_mode'),
    ('rate_hz:=0.0', 'rate_hz'),
    ('model.mass:=-5.8', 'model.mass'),
    ('cpu_affinity:=4096', 'cpu_affinity'),
])
def test_bad_parameter_stops_the_node_naming_it(launch, override, name):
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', override)
    assert plant.wait(timeout=30) == 2
    assert f'"{name}"' in plant.output()


def test_cpu_affinity_pins_every_thread_of_the_node(ros, launch):
    cpu = max(os.sched_getaffinity(0))
    collector = SampleCollector(ros, answer=lambda k, stamp: 0.0)
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', f'cpu_affinity:={cpu}')
    assert ros.spin_until(lambda: len(collector.states) > 20, timeout=30), plant.output()
    tasks = Path(f'/proc/{plant.pid}/task')
    allowed = {tid.name: os.sched_getaffinity(int(tid.name)) for tid in tasks.iterdir()}
    assert len(allowed) > 3                      # the loop, the executor's and DDS threads
    assert all(cpus == {cpu} for cpus in allowed.values()), allowed
    assert f'pinned to CPU {cpu}' in plant.output()


@pytest.mark.parametrize('mode, reliability', [('lockstep', ReliabilityPolicy.RELIABLE),
                                               ('realtime', ReliabilityPolicy.BEST_EFFORT)])
def test_command_subscription_is_reliable_in_lockstep_only(ros, launch, mode, reliability):
    """In lockstep a lost command would be answered by the controller's stale-timeout 0 V
    for the very sample the plant waits for; in realtime, acknowledgements would only add
    work to the loop's path (docs/interfaces.md, QoS)."""
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', f'clock_mode:={mode}',
                   '-p', 'lockstep_subscribers:=1')

    def plant_subscription():
        topic = '/' + contract.COMMAND_TOPIC
        infos = [i for i in ros.node.get_subscriptions_info_by_topic(topic)
                 if i.node_name == 'plant_node']
        return infos[0] if infos else None

    assert ros.spin_until(plant_subscription, timeout=30), plant.output()
    assert plant_subscription().qos_profile.reliability == reliability


def test_realtime_drops_and_counts_commands_that_answer_no_recent_sample(ros, launch):
    """As a driver does (docs/interfaces.md): a command whose stamp is an hour ahead, zero,
    or 5 s old answers no recent sample (unmatched); one answering a sample published more
    than command_timeout ago is stale. Neither moves the valve."""
    collector = SampleCollector(ros, answer_latest=True)     # answers nothing itself
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'command_timeout:=0.001',
                   '-p', 'diagnostics_period:=0.1')
    # In realtime the plant takes commands best effort: one sent before the plant's reader
    # has matched our writer is lost, though our writer may already see the reader. Wait for
    # the plant's own side (its /diagnostics ``command_publishers``).
    assert ros.spin_until(lambda: collector.latest_stamp is not None
                          and int((collector.plant_values() or {}).get(
                              'command_publishers', 0)) >= 1,
                          timeout=30), plant.output()
    now = collector.latest_stamp
    for stamp in (now + 3600 * 1000 * MS, 0, now - 5000 * MS):
        collector.send(stamp, 10.0)
    # A sample 50 ms older than the newest seen was published more than command_timeout
    # ago, and is still one of the plant's last 1000.
    old = collector.latest_stamp
    assert ros.spin_until(lambda: collector.latest_stamp >= old + 50 * MS, timeout=30)
    collector.send(old, 10.0)

    def counters():
        values = collector.plant_values()
        return values if values and int(values['commands_received']) >= 4 else None

    assert ros.spin_until(lambda: counters() is not None, timeout=30), plant.output()
    values = counters()
    # The valve stayed closed: every sample, up to one well after the last command, at rest.
    after = collector.latest_stamp + 20 * MS
    assert ros.spin_until(lambda: collector.states and max(collector.states) >= after,
                          timeout=30)
    params = AxisParameters.from_parameters(load_parameters('plant_node'))
    at_rest = (params.initial_position, params.initial_velocity)
    moved = [s for s, state in sorted(collector.states.items()) if state[:2] != at_rest]
    assert not moved, f'the piston moved from t = {moved[0] * 1e-9:.3f} s'
    assert (values['commands_received'], values.get('unmatched_commands'),
            values.get('stale_commands'), values['commands_nonfinite']) == ('4', '3', '1', '0')
