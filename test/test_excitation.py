"""The identification excitation (issue 14, item 1): config/excitation.yaml's PID-held
multisine with a dither, run offline as the nodes run it (identification.excitation_run),
visits what the grey-box fit needs on the nominal and on the hidden axis, without touching
an end stop; the coverage figures (identification.coverage) on data of known answer; the
dither offline is controller_node's (and, over ROS in lockstep, the same commands)."""
from pathlib import Path

import numpy as np
import pytest

from pneumatic_common.params import default_files, load_parameters
from pneumatic_controllers import laws, profiles
from pneumatic_controllers.dither import OFF, Dither
from pneumatic_eval import closed_loop
from pneumatic_eval.identification import coverage as cov
from pneumatic_eval.identification import excitation_run
from pneumatic_plant.model import AxisParameters

ROOT = Path(__file__).resolve().parents[1]
EXCITATION = ROOT / 'config' / 'excitation.yaml'
HIDDEN = ROOT / 'test' / 'identification' / 'hidden_axis.yaml'
DURATION = 60.0          # s: the recommended record (three periods of the multisine)
#: m: the least distance to an end stop the excitation keeps (the driver's soft limits
#: act at 10 mm; the reference itself keeps 50 mm).
MARGIN = 0.03


def axis(*files):
    return AxisParameters.from_parameters(load_parameters('plant_node', default_files()
                                                          + [Path(f) for f in files]))


@pytest.fixture(scope='module')
def nominal():
    return axis()


# -- the dither offline is the node's ---------------------------------------------------
class NodeDither:
    """A law with controller_node's step after it: ``settings.dither.add(voltage, stamp,
    terms['invalid'])`` at the sample's stamp (k * period_ns in lockstep)."""

    def __init__(self, law, dither, period_ns=1_000_000):
        self.law, self.dither, self.period_ns, self.k = law, dither, period_ns, 0

    def term_names(self):
        return self.law.term_names()

    def update(self, sample, reference, dt):
        voltage, terms = self.law.update(sample, reference, dt)
        voltage = self.dither.add(voltage, self.k * self.period_ns, terms['invalid'])
        self.k += 1
        return voltage, terms


def pid():
    return laws.build('pid', load_parameters('pid_node'))


def test_without_a_dither_the_loop_is_bit_identical_and_with_one_it_adds_the_nodes_value(
        nominal):
    profile = profiles.from_parameters(load_parameters('reference_node'))
    plain = closed_loop.run(pid(), profile, nominal, 1.0)
    off = closed_loop.run(pid(), profile, nominal, 1.0, dither=OFF)
    np.testing.assert_array_equal(plain.voltage, off.voltage)
    np.testing.assert_array_equal(plain.y, off.y)
    assert plain.measured is None

    dither = Dither(1.0, 0.02, seed=1, voltage_max=nominal.voltage_max)
    on = closed_loop.run(pid(), profile, nominal, 1.0, dither=dither, measured=True)
    as_node = closed_loop.run(NodeDither(pid(), dither), profile, nominal, 1.0)
    np.testing.assert_array_equal(on.voltage, as_node.voltage)
    np.testing.assert_array_equal(on.y, as_node.y)
    assert np.max(np.abs(on.voltage - plain.voltage)) > 0.5          # it acts
    np.testing.assert_array_equal(on.measured[:, 0], on.y)           # exact sensors


def test_measured_samples_are_the_noisy_sensor_readings(nominal):
    from dataclasses import replace
    noisy = replace(nominal, position_noise=1e-5, pressure_noise=300.0)
    run = closed_loop.run(pid(), profiles.Hold(0.25), noisy, 0.2, measured=True, seed=3)
    assert 5e-6 < np.std(run.measured[:, 0] - run.y) < 2e-5
    again = closed_loop.run(pid(), profiles.Hold(0.25), noisy, 0.2, measured=True, seed=3)
    np.testing.assert_array_equal(run.measured, again.measured)


# -- the excitation file ------------------------------------------------------------------
def test_the_excitation_file_builds_a_multisine_in_the_stroke_and_a_dithered_pid(nominal):
    profile, law, dither, period = excitation_run.excitation_parts(EXCITATION)
    assert isinstance(profile, profiles.Multisine)
    low, high = profile.bounds()
    assert low >= 0.05 - 1e-12 and high <= nominal.stroke - 0.05 + 1e-12
    assert dither.amplitude > nominal.dead_zone and dither.amplitude > 0.3   # the hidden dz
    assert dither.voltage_max == nominal.voltage_max
    assert period == 1e-3
    # the PID is pid_node's (config/nodes.yaml), nothing else changed
    assert type(law) is type(pid())


@pytest.fixture(scope='module', params=['nominal', 'hidden'])
def excited(request):
    plant = axis() if request.param == 'nominal' else axis(HIDDEN)
    run = excitation_run.run_excitation(plant, DURATION, seed=0, excitation=EXCITATION)
    return request.param, plant, run


def test_the_excitation_keeps_off_the_end_stops_and_visits_what_the_fit_needs(excited):
    name, plant, run = excited
    c = cov.coverage(plant, run['position'], run['velocity'], run['pressure_1'],
                     run['pressure_2'], run['voltage'], run['period'])
    y = run['true_position']
    print(f'\n{name}:\n{cov.coverage_text(c)}')
    assert y.min() > MARGIN and y.max() < plant.stroke - MARGIN
    assert c['position_max'] - c['position_min'] > 0.4                 # over the stroke
    assert c['velocity_min'] < -0.5 and c['velocity_max'] > 0.5         # both signs
    assert c['low_velocity_share'] > 0.01                               # Coulomb vs viscous
    assert c['valve_open_positive_share'] > 0.3 and c['valve_open_negative_share'] > 0.3
    assert c['small_voltage_share'] > 0.05                              # around the dead zone
    for i in (1, 2):
        for regime in cov.REGIMES:
            assert c[f'chamber_{i}_{regime}'] > 0.02, (i, regime)
        assert c[f'chamber_{i}_pressure_min'] < 0.05                    # near p_atm
        assert c[f'chamber_{i}_pressure_max'] > 0.95                    # near p_s
    assert c['acceleration_max'] > 10.0 and c['acceleration_min'] < -10.0
    # fast voltage changes: the dither switches the command by 2 V every 20 ms or so
    steps = np.abs(np.diff(run['voltage']))
    assert np.count_nonzero(steps > 1.5) > DURATION / 0.02 / 4
    if plant.dead_zone:
        assert c['valve_closed_share'] > 0.02


def test_the_run_is_the_sensors_view_and_reproducible(excited):
    name, plant, run = excited
    assert run['time'][1] - run['time'][0] == pytest.approx(run['period'])
    if plant.position_noise:
        noise = run['position'] - run['true_position']
        assert 0.5 * plant.position_noise < np.std(noise) < 2.0 * plant.position_noise
    else:
        np.testing.assert_array_equal(run['position'], run['true_position'])
    again = excitation_run.run_excitation(plant, 1.0, seed=0, excitation=EXCITATION)
    np.testing.assert_array_equal(again['voltage'], run['voltage'][:1000])


# -- coverage on data of known answer ------------------------------------------------------
def test_coverage_counts_each_regime_by_the_pressure_ratio_against_b(nominal):
    from dataclasses import replace
    params = replace(nominal, dead_zone=0.3)
    p_s, p_atm, b = params.supply_pressure, params.atmospheric_pressure, \
        params.critical_pressure_ratio
    # sample: V, p1, p2
    rows = [(5.0, 0.5 * b * p_s, 1.5 * p_atm / b),      # 1 fills choked, 2 exhausts choked
            (5.0, 0.9 * p_s, 1.1 * p_atm),              # 1 fills subsonic, 2 exhausts subsonic
            (-5.0, 1.1 * p_atm, 0.5 * b * p_s),         # 1 exhausts subsonic, 2 fills choked
            (0.2, 3e5, 3e5)]                             # closed (dead zone)
    v, p1, p2 = (np.array(col) for col in zip(*rows))
    y = np.array([0.1, 0.2, 0.3, 0.5])
    dy = np.array([-0.5, 0.01, 0.0, 0.7])
    c = cov.coverage(params, y, dy, p1, p2, v)
    assert c['chamber_1_filling_choked'] == 0.25 and c['chamber_1_filling_subsonic'] == 0.25
    assert c['chamber_1_exhausting_subsonic'] == 0.25 and c['chamber_1_exhausting_choked'] == 0
    assert c['chamber_2_exhausting_choked'] == 0.25
    assert c['chamber_2_exhausting_subsonic'] == 0.25
    assert c['chamber_2_filling_choked'] == 0.25 and c['chamber_2_filling_subsonic'] == 0
    assert c['valve_open_positive_share'] == 0.5 and c['valve_open_negative_share'] == 0.25
    assert c['valve_closed_share'] == 0.25 and c['small_voltage_share'] == 0.25
    assert (c['position_min'], c['position_max']) == (0.1, 0.5)
    assert c['stroke_margin'] == pytest.approx(0.1)
    assert (c['velocity_min'], c['velocity_max']) == (-0.5, 0.7)
    assert c['low_velocity_share'] == 0.25                              # 0.01 m/s only
    assert c['chamber_1_pressure_min'] == pytest.approx(0.1 * p_atm / (p_s - p_atm))
    text = cov.coverage_text(c)
    assert 'filling choked 25.0 %' in text and 'margin to an end stop 100 mm' in text


def test_coverage_refuses_arrays_of_different_lengths(nominal):
    with pytest.raises(ValueError, match='one length'):
        cov.coverage(nominal, [0.1, 0.2], [0.0], [2e5], [2e5], [0.0])


def test_the_command_line_prints_the_coverage_and_refuses_a_bad_file(capsys, tmp_path):
    assert excitation_run.main(['--duration', '2']) == 0
    assert 'chamber 2' in capsys.readouterr().out
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    model:\n      mass: -1.0\n')
    assert excitation_run.main(['--plant', str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '"model.mass"' in err


# -- over ROS -------------------------------------------------------------------------------
@pytest.mark.ros
def test_in_lockstep_the_nodes_with_the_excitation_file_give_the_offline_commands(ros, launch):
    """reference_node and pid_node with ``--params-file config/excitation.yaml`` (the
    multisine's list parameter declared and taken; the dither in controller_node) against
    plant_node in lockstep: the commands of :func:`excitation_run.run_excitation`, bit for
    bit."""
    from test_controllers_ros import MS, LoopRecorder
    from pneumatic_common import contract
    duration = 2.0
    recorder = LoopRecorder(ros)
    files = ('--params-file', str(EXCITATION))
    reference = launch('pneumatic_controllers', 'reference_node', '--ros-args', *files,
                       '-p', 'use_sim_time:=true')
    controller = launch('pneumatic_controllers', 'pid_node', '--ros-args', *files)
    assert recorder.spin_until(
        lambda: recorder.matched()
        and recorder.node.count_subscribers(contract.STATE_TOPIC) >= 2, timeout=60), \
        reference.output() + controller.output()
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args', '-p', 'clock_mode:=lockstep',
                   '-p', 'lockstep_subscribers:=2', '-p', f'duration:={duration}')
    steps = round(duration * 1000)
    done = recorder.spin_until(lambda: len(recorder.commands) >= steps
                               and plant.process.poll() is not None, timeout=30 + 20 * duration)
    assert done, (len(recorder.commands), plant.output(), controller.output())
    assert plant.wait(10) == 0, plant.output()
    for process in (controller, reference):
        assert process.stop() == 0, process.output()
    recorder.close()
    commands = [recorder.commands[k * MS] for k in range(steps)]
    offline = excitation_run.run_excitation(axis(), duration, excitation=EXCITATION)
    assert commands == offline['voltage'].tolist()
    profile, law, _, period = excitation_run.excitation_parts(EXCITATION)
    undithered = closed_loop.run(law, profile, axis(), duration, period=period)
    assert commands != undithered.voltage.tolist()           # the node added the dither
    assert 'Multisine reference' in reference.output()


@pytest.mark.ros
def test_a_bad_multisine_frequency_stops_reference_node_naming_the_parameter(launch):
    process = launch('pneumatic_controllers', 'reference_node', '--ros-args',
                     '-p', 'profile:=multisine', '-p', 'multisine_frequencies:=[0.1, 0.0005]')
    assert process.wait(timeout=60) == 2
    output = process.output()
    assert 'parameter "multisine_frequencies"' in output and 'Traceback' not in output, output
