"""A control law from a distribution of its own runs in compare beside a paper law.

test/plugin_law/ is that distribution: one module (a PD law on the reference one sample
ahead, a law with a preview), one entry point in the group ``pneumatic_controllers.laws``
and its parameter section in a file of its own. The test installs it with pip, offline,
into a temporary directory on the nodes' PYTHONPATH (the venv stays as it was), and runs
compare in lockstep with ``--controllers pd_preview,smc --params-file``: nothing of the
suite is edited. It checks that the law tracked, that its commands are those of the same
loop without ROS with the preview sampled on the grid, that smc through the generic node
still gives the commands of its ROS-free loop, and that the paper's columns say n/a for the
law the paper does not treat.
"""
import importlib
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory

from pneumatic_common import contract
from pneumatic_common.params import load_parameters
from pneumatic_controllers import laws
from pneumatic_controllers.profiles import Sine
from pneumatic_eval import bag_reader, closed_loop, paper
from pneumatic_eval.processes import NodeProcess, executable, ros_environment
from ros_harness import reference_trajectory
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.simulator import Simulator

PLUGIN = Path(__file__).resolve().parent / 'plugin_law'
TRIAL_S = 1.5
MS = 1_000_000


def install_plugin(target: Path) -> None:
    """pip-install a copy of test/plugin_law into ``target`` (no index, no build isolation:
    the venv's setuptools and wheel build it; a copy, since setuptools builds in the source
    directory)."""
    source = target.parent / 'plugin_source'
    shutil.copytree(PLUGIN, source, ignore=shutil.ignore_patterns('__pycache__'))
    result = subprocess.run(
        [sys.executable, '-m', 'pip', 'install', '--no-deps', '--no-build-isolation',
         '--no-index', '--disable-pip-version-check', '--target', str(target), str(source)],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def recorded_commands(bag: Path) -> dict:
    """stamp ns -> the first recorded command voltage for it."""
    command = bag_reader.read_bag(bag).trial.command
    commands = {}
    for stamp, voltage in zip(command.stamp_ns.tolist(), command.voltage.tolist()):
        commands.setdefault(stamp, voltage)
    return commands


def offline_with_preview(law, profile, params, steps):
    """closed_loop.run's loop, the law given the reference on its preview grid."""
    points, spacing_ns = law.preview()[0], round(law.preview()[1] * 1e9)
    simulator = Simulator(params, MS * 1e-9)
    simulator.reset(None)
    state, voltages = simulator.state, []
    for k in range(steps):
        dt = MS * 1e-9 if k else 0.0
        preview = tuple(profile.evaluate((k * MS + j * spacing_ns) / 1e9) for j in range(points))
        voltage, _ = law.update(state, preview[0], dt, preview)
        voltages.append(voltage)
        state = simulator.step(voltage)
    return voltages


@pytest.fixture(scope='module')
def plugin_site(tmp_path_factory):
    """The directory test/plugin_law is installed into (once for this module)."""
    target = tmp_path_factory.mktemp('plugin') / 'site-packages'
    install_plugin(target)
    return target


def plugin_environment(domain, site):
    env = ros_environment(domain)
    env['PYTHONPATH'] = os.pathsep.join([str(site), *filter(None, [env.get('PYTHONPATH')])])
    return env


def plugin_law(site):
    """The installed plug-in's factory, and its law built from its parameter file."""
    sys.path.insert(0, str(site))
    try:
        factory = importlib.import_module('pd_preview_law').from_parameters
    finally:
        sys.path.remove(str(site))
    values = load_parameters(laws.section('pd_preview'), [PLUGIN / 'pd_preview.yaml'])
    return factory, values


@pytest.mark.ros
def test_a_law_of_another_distribution_runs_in_compare_beside_smc(ros_domain, tmp_path,
                                                                  plugin_site):
    target = plugin_site
    env = plugin_environment(ros_domain, target)
    out = tmp_path / 'compare'
    result = subprocess.run(
        [executable('pneumatic_eval', 'compare'), '--out', str(out), '--controllers',
         'pd_preview,smc', '--duration', str(TRIAL_S), '--params-file',
         str(PLUGIN / 'pd_preview.yaml')],
        env=env, capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Traceback' not in result.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert list(summary['controllers']) == ['pd_preview', 'smc']

    entry = summary['controllers']['pd_preview']
    print(f'\npd_preview: I(e,u) {entry["I_eu"]}, max |e| {entry["max_abs_error_m"]} m, '
          f'after 1 s {entry["steady_max_abs_error_m"]} m; '
          f'smc: I(e,u) {summary["controllers"]["smc"]["I_eu"]}')
    assert entry['incomplete'] is None
    assert math.isfinite(entry['I_eu']) and entry['I_eu'] > 0
    # Tracked: the start-up (the sine starts at 0.94 m/s, the piston at rest) within a few
    # cm, as for every law; after the first period within 1 cm (the sine spans 0.3 m).
    assert entry['max_abs_error_m'] < 0.05
    assert entry['steady_max_abs_error_m'] < 0.01

    # The paper has no figure for it: n/a with the reason, the paper laws' figures as before.
    assert summary['paper']['pd_preview']['I_eu'] is None
    reason = summary['paper']['pd_preview']['unavailable']['I_eu']
    assert 'paper reports no figure' in reason
    row = next(line for line in result.stdout.splitlines() if line.startswith('pd_preview'))
    assert 'n/a [' in row, row
    assert f'pd_preview: n/a: {reason}' in result.stdout
    assert summary['paper']['smc'] == paper.REPORTED['smc']

    # The node handed the law the reference one sample ahead, on the grid.
    params = AxisParameters.from_parameters(load_parameters('plant_node'))
    profile = Sine(0.15, 1.0, 0.25)
    steps = round(TRIAL_S * 1000)
    factory, values = plugin_law(target)
    ours = recorded_commands(out / 'pd_preview' / 'bag')
    expected = offline_with_preview(factory(values), profile, params, steps)
    assert [ours.get(k * MS) for k in range(steps)] == expected

    # smc through controller_node -p law:=smc: the commands of its ROS-free loop.
    smc = recorded_commands(out / 'smc' / 'bag')
    offline = closed_loop.run(laws.build('smc', load_parameters('smc_node')), profile,
                              params, TRIAL_S).voltage.tolist()
    assert [smc.get(k * MS) for k in range(steps)] == offline


@pytest.mark.ros
def test_an_unknown_law_stops_controller_node_naming_the_installed_ones(launch):
    process = launch('pneumatic_controllers', 'controller_node', '--ros-args',
                     '-p', 'law:=lqr')
    assert process.wait(30) == 2
    output = process.output()
    assert 'Traceback' not in output
    line = next(line for line in output.splitlines() if '[FATAL]' in line)
    assert 'parameter "law"' in line and "'lqr'" in line
    assert all(name in line for name in ('fl', 'pid', 'smc')), line


class ScriptedPlant:
    """The test process in the plant's place: samples and reference messages by hand."""

    def __init__(self, node):
        qos = contract.sample_publisher_qos()
        self.state = node.create_publisher(JointState, contract.STATE_TOPIC, qos)
        self.pressures = [node.create_publisher(FluidPressure, topic, qos)
                          for topic in contract.PRESSURE_TOPICS]
        self.reference = node.create_publisher(JointTrajectory, contract.REFERENCE_TOPIC,
                                               contract.reference_publisher_qos())
        self.commands, self.diagnostics = {}, []
        self.command_sub = node.create_subscription(
            JointState, contract.COMMAND_TOPIC, lambda msg: self.commands.setdefault(
                contract.stamp_to_ns(msg.header.stamp), msg.effort[0]),
            contract.recorder_subscriber_qos())
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, lambda msg: [
            self.diagnostics.append({kv.key: kv.value for kv in s.values})
            for s in msg.status if s.name == 'pd_preview_node: control'], 10)

    def counter(self, name):
        """The last reported value of the controller's counter ``name`` (-1: none yet)."""
        return int(self.diagnostics[-1][name]) if self.diagnostics else -1

    def matched(self):
        return all(p.get_subscription_count() >= 1 for p in (self.state, *self.pressures,
                                                             self.reference)) \
            and self.command_sub.get_publisher_count() >= 1

    def publish_reference(self, profile, points):
        self.reference.publish(reference_trajectory(profile, points, MS))

    def publish_sample(self, stamp, sample):
        y, dy, p1, p2 = sample
        msg = JointState(name=[contract.JOINT_NAME], position=[y], velocity=[dy])
        contract.set_stamp(msg.header.stamp, stamp)
        self.state.publish(msg)
        for publisher, pressure in zip(self.pressures, (p1, p2)):
            part = FluidPressure(fluid_pressure=pressure)
            contract.set_stamp(part.header.stamp, stamp)
            publisher.publish(part)


@pytest.mark.ros
def test_a_sample_waits_until_the_reference_covers_its_preview(ros, ros_domain, tmp_path,
                                                               plugin_site):
    controller = NodeProcess(
        [executable('pneumatic_controllers', 'controller_node'), '--ros-args',
         '--params-file', str(PLUGIN / 'pd_preview.yaml'), *laws.node_arguments('pd_preview'),
         '-p', 'controller.stale_timeout:=1.0'],
        plugin_environment(ros_domain, plugin_site), tmp_path / 'controller.log')
    try:
        plant = ScriptedPlant(ros.node)
        assert ros.spin_until(plant.matched, timeout=60), controller.output()
        factory, values = plugin_law(plugin_site)
        law = factory(values)                    # the node's law, offline
        profile = Sine(0.15, 1.0, 0.25)
        samples = {0: (0.25, 0.0, 3.5e5, 3.5e5), 5 * MS: (0.251, 0.02, 3.6e5, 3.4e5)}
        # Sample 0 needs the reference at 0 and 1 ms; re-sent (with the reference) until
        # answered, as the plant does: the node's subscriptions may match after ours.
        for _ in range(20):
            plant.publish_reference(profile, 6)          # covers [0, 5 ms]
            plant.publish_sample(0, samples[0])
            if ros.spin_until(lambda: 0 in plant.commands, timeout=0.5):
                break
        ref = [profile.evaluate(k * MS / 1e9) for k in range(7)]
        assert plant.commands.get(0) == law.update(samples[0], ref[0], 0.0, ref[0:2])[0]
        assert ros.spin_until(lambda: plant.counter('samples_answered') >= 1, timeout=10)
        waits = plant.counter('waits_for_reference')
        # Sample 5 ms needs 6 ms, beyond the reference: it waits (and says so) ...
        plant.publish_sample(5 * MS, samples[5 * MS])
        assert ros.spin_until(lambda: plant.counter('waits_for_reference') > waits,
                              timeout=10), controller.output()
        assert 5 * MS not in plant.commands
        # ... until a reference covers its horizon; then it gets the preview on the grid.
        plant.publish_reference(profile, 11)             # covers [0, 10 ms]
        assert ros.spin_until(lambda: 5 * MS in plant.commands, timeout=10), \
            controller.output()
        assert plant.commands[5 * MS] == law.update(samples[5 * MS], ref[5], 0.005,
                                                    ref[5:7])[0]
    finally:
        assert controller.stop() == 0, controller.output()
