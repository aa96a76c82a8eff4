"""identify's core on simulated data: a plant that differs from the nominal one (the hidden
test plant of issue 14, with the emulator's sensor noise) driven by the identification
excitation offline (identification.excitation_run, config/excitation.yaml), 60 s: the first
40 s fitted, the rest held out. Also: the segment rule, the held-out split, the separability
warnings, the params file.
"""
import dataclasses

import numpy as np
import pytest

from pneumatic_common.params import default_files, load_parameters
from pneumatic_eval.identification import cli, data as data_module, parameters as P
from pneumatic_eval.identification import report, rig_file, simulation, simulation_fit
from pneumatic_eval.identification.data import IdentificationError
from pneumatic_eval.identification.excitation_run import run_excitation
from pneumatic_plant.model import AxisParameters

#: The hidden test plant (issue 14; test/identification/hidden_axis.yaml), over the nominal.
HIDDEN = dict(mass=7.5, viscous_friction=300.0, coulomb_friction=20.0,
              conductance_max=0.8e-7, negative_conductance_ratio=1.125, dead_zone=0.3,
              spool_time_constant=5e-3, dead_volume_1=1.8e-5, dead_volume_2=2.2e-5,
              supply_pressure=5.8e5)
NOISE = dict(position_noise=1e-5, pressure_noise=300.0, position_resolution=1e-6,
             pressure_resolution=50.0)
DURATION, HOLDOUT = 60.0, 1.0 / 3.0

#: Relative tolerance per parameter of the noisy 60 s run: 4x the largest error measured,
#: at least 0.5 % (test_recovers_the_hidden_plant gives the measurements).
TOLERANCE = {'model.mass': 0.005, 'model.viscous_friction': 0.005,
             'model.coulomb_friction': 0.01, 'valve.conductance_max': 0.005,
             'valve.negative_conductance_ratio': 0.005,
             'model.critical_pressure_ratio': 0.005, 'valve.dead_zone': 0.01,
             'valve.spool_time_constant': 0.005, 'model.dead_volume_1': 0.02,
             'model.dead_volume_2': 0.02, 'model.supply_pressure': 0.005}
#: The largest |error| / standard error allowed (measured: 2.9 at most).
Z_LIMIT = 4.0
#: The base model of the fit: the nominal one, its critical pressure ratio moved off the
#: hidden plant's (which keeps the nominal 0.582), so that b has to be found too.
BASE_CHANGES = dict(critical_pressure_ratio=0.5)


def nominal() -> AxisParameters:
    return AxisParameters.from_parameters(load_parameters('plant_node', default_files()))


def hidden(noise: bool = True) -> AxisParameters:
    return dataclasses.replace(nominal(), **HIDDEN, **(NOISE if noise else {}))


def excitation_data(plant: AxisParameters, duration: float = DURATION, seed: int = 0):
    run = run_excitation(plant, duration, seed=seed)
    return data_module.from_arrays(run['period'], run['position'], run['velocity'],
                                   run['pressure_1'], run['pressure_2'], run['voltage'])


@pytest.fixture(scope='module')
def identified():
    """identify on 60 s of the excitation on the noisy hidden plant."""
    base = dataclasses.replace(nominal(), **BASE_CHANGES)
    return cli.identify(excitation_data(hidden()), HOLDOUT, base, P.DEFAULT_FREE)


def test_recovers_the_hidden_plant(identified):
    """Every parameter free by default comes back within TOLERANCE of the hidden value
    and within Z_LIMIT of its (cluster-robust) standard error; the transport delay is 0.

    Measured on this set-up (60 s of config/excitation.yaml on the hidden plant, 40 s
    fitted, base b = 0.5), noise seeds 0-7: the largest relative errors were M 0.025 %,
    B 0.019 %, F_c 0.15 %, C_max 0.021 %, ratio 0.008 %, b 0.061 %, dead zone 0.15 %,
    tau 0.07 %, V10 0.47 %, V20 0.47 %, p_s 0.005 %, and |error| / SE at most 2.9. Without
    noise the errors are of the same size (V10 0.19 %, V20 0.18 %, F_c 0.06 %): they are
    mostly the method's bias (filtered start states of the windows, 4 fixed RK4 sub-steps
    against the plant's adaptive ones), not noise. The tolerance is 4x the largest error,
    at least 0.5 %: clear of seed flukes and of small retunings of the excitation, and
    still far below the distance of every base value from the hidden one (3.4 % for p_s,
    14 % for b, 100 % for the dead zone), so a wrong model, delay or sign convention fails.
    """
    truth = hidden()
    errors = {}
    for row in identified['parameters']:
        true = P.value_of(truth, row['key'])
        errors[row['key']] = (row['estimate'] / true - 1.0,
                              (row['estimate'] - true) / row['standard_error'])
    assert set(errors) == set(P.DEFAULT_FREE)
    wrong = {k: e for k, e in errors.items()
             if abs(e[0]) > TOLERANCE[k] or abs(e[1]) > Z_LIMIT}
    assert not wrong, f'(relative error, z) outside tolerance: {wrong}'
    assert identified['transport_delay_samples'] == 0


def test_the_identified_model_predicts_the_held_out_part(identified):
    """The free run of the identified model on the held-out 20 s stays within a few
    sensor-noise levels (0.1 mm, 0.01 bar RMS; measured: 0.06 mm, 0.003 bar), far below
    the base model's (tens of mm, half a bar)."""
    mine, base = identified['held_out']['identified'], identified['held_out']['base']
    assert mine['rms']['position_m'] < 1e-4
    assert max(mine['rms']['pressure_1_Pa'], mine['rms']['pressure_2_Pa']) < 1e3
    assert base['rms']['position_m'] > 50 * mine['rms']['position_m']
    assert not [w for w in identified['warnings'] if 'not determined' in w]


def test_warns_about_what_the_data_cannot_separate():
    """A position offset trades exactly with the dead volumes when no end stop is touched
    (V10 + A1 (y - offset) = (V10 - A1 offset) + A1 y): freeing it must warn, naming the
    parameters and the excitation that separates them, with infinite standard errors (not
    the small ones a pseudo-inverse would give), while the others stay determined."""
    data = excitation_data(hidden(noise=False), duration=20.0)
    result = cli.identify(data, 0.25, nominal(), P.DEFAULT_FREE + ('position_offset',))
    named = [w for w in result['warnings']
             if 'position_offset' in w and 'model.dead_volume_1' in w and 'end stop' in w
             and 'cannot be separated' in w]
    assert named, result['warnings']
    errors = {r['key']: r['standard_error'] for r in result['parameters']}
    assert np.isinf(errors['position_offset']) and np.isinf(errors['model.dead_volume_1'])
    assert all(np.isfinite(errors[k]) for k in ('model.mass', 'valve.conductance_max'))
    assert 'WARNINGS' in report.text(result)


def test_finds_the_transport_delay():
    """A plant whose valve acts 2 periods late: the pressure fit's grid picks 2 (20 s of
    data; measured on 60 s with noise: the delay found and every estimate within 0.5 %)."""
    plant = dataclasses.replace(hidden(noise=False), transport_delay_samples=2)
    result = cli.identify(excitation_data(plant, duration=20.0), 0.25, nominal(),
                          P.DEFAULT_FREE)
    assert result['transport_delay_samples'] == 2
    mass = next(r for r in result['parameters'] if r['key'] == 'model.mass')
    assert mass['estimate'] == pytest.approx(plant.mass, rel=TOLERANCE['model.mass'])


def test_period_indices_follow_absolute_deadlines():
    """k_i = max(k_{i-1} + 1, round((stamp_i - stamp_0) / period)): stamps jittered by up
    to +/-0.3 periods (receive times) do not drift, missed periods are jumps, two samples
    stamped close together stay consecutive; the period is found to 0.1 % despite the
    jitter."""
    ms = 1_000_000
    ideal = np.delete(np.arange(3000), [700, 1500, 1501])
    jitter = np.random.RandomState(1).uniform(0.0, 0.3, ideal.size)   # late receipts
    stamps = np.rint((ideal + jitter) * ms).astype(np.int64)
    stamps[2000] = stamps[1999] + 10_000           # a burst: received right after the last
    period, index = data_module.period_indices(stamps)
    assert period == pytest.approx(1e-3, rel=1e-3)
    expected = ideal.copy()
    assert index.tolist()[:2000] == expected.tolist()[:2000]
    assert index[2000] == index[1999] + 1 and index.tolist()[2001:] == expected.tolist()[2001:]
    assert np.count_nonzero(np.diff(index) > 1) == 2


def test_segments_and_held_commands():
    """A missed period or a non-finite sample starts a new segment; an unanswered sample
    holds the previous command."""
    n = 10
    ones = np.ones(n)
    index = np.array([0, 1, 2, 4, 5, 6, 7, 8, 9, 10])
    position = 0.1 + 1e-3 * index                  # 1 m/s, as the velocity says
    pressure = 3e5 * ones
    pressure[6] = np.nan
    voltage = np.arange(n, dtype=float)
    answered = np.ones(n, dtype=bool)
    answered[[0, 4]] = False
    data = data_module.from_arrays(1e-3, position, ones, pressure, pressure, voltage,
                                   answered=answered, index=index)
    assert len(data) == n - 1
    assert data.segments() == [(0, 3), (3, 6), (6, 9)]
    assert data.voltage.tolist()[:5] == [0.0, 1.0, 2.0, 3.0, 3.0]
    assert data.answered.tolist()[:5] == [False, True, True, True, False]
    assert np.allclose(data.time[:4], [0.0, 1e-3, 2e-3, 4e-3])


def test_a_gap_the_stamps_hide_starts_a_segment_at_the_jump():
    """A receiver that stalls with the device stamps the frames from before the device's
    stall together with the first after it: the indices put the missed periods before the
    bunch, and the samples read as consecutive jump. The jump the velocities do not explain
    starts a new segment there (and one the velocities do explain, a fast stroke, does not);
    without it a free-run window would start 55 periods off."""
    n = 400
    true_index = np.concatenate((np.arange(200), np.arange(255, 255 + n - 200)))
    velocity = np.full(n, 0.65)                          # m/s
    position = 0.1 + velocity * true_index * 1e-3
    read_index = np.concatenate((np.arange(197), 252 + np.arange(n - 197)))   # bunched
    pressure = np.full(n, 3e5)
    data = data_module.from_arrays(1e-3, position, velocity, pressure, pressure,
                                   np.zeros(n), index=read_index)
    assert data.segments() == [(0, 197), (197, 200), (200, n)]
    fast = data_module.from_arrays(1e-3, position[:200], velocity[:200], pressure[:200],
                                   pressure[:200], np.zeros(200))
    assert fast.segments() == [(0, 200)]


def test_a_bag_recorded_mid_run_is_simulated_from_where_the_valve_has_settled():
    """A recorder started while the loop runs gives a bag whose first sample finds the
    spool mid-way (here a 20 ms spool lag, the dither switching): the valve's state is run
    from rest at the bag's start, so no window or pressure-rate sample is taken in the
    first simulation.VALVE_WARMUP s. With the true parameters the free runs then stay at
    the sensor-noise level (without the rule: 2.6 mm and 0.053 bar RMS over this record,
    measured)."""
    plant = dataclasses.replace(hidden(noise=False), spool_time_constant=0.02)
    run = run_excitation(plant, 3.0, seed=0)
    cut = slice(1537, None)                      # mid-stroke, the valve open, spool moving
    data = data_module.from_arrays(run['period'], *(run[k][cut] for k in (
        'position', 'velocity', 'pressure_1', 'pressure_2', 'voltage')))
    settled = simulation.valve_settled(data)
    assert not settled[:round(simulation.VALVE_WARMUP / data.period)].any()
    assert settled[round(simulation.VALVE_WARMUP / data.period):].all()
    starts, _ = simulation.tile_windows(data, simulation_fit.HORIZON)
    assert starts[0] * data.period >= simulation.VALVE_WARMUP
    errors = simulation_fit.free_run_error(data, plant)['rms']
    assert errors['position_m'] < 0.1e-3 and errors['pressure_1_Pa'] < 1e3, errors


def test_split_holds_out_the_end_of_each_bag():
    data = data_module.concatenate([
        data_module.from_arrays(1e-3, np.ones(100), np.zeros(100), np.ones(100),
                                np.ones(100), np.zeros(100), source=name)
        for name in ('a', 'b')])
    fit, held = data_module.split(data, 0.25)
    assert len(fit) == 150 and len(held) == 50
    assert held.bag.tolist() == [0] * 25 + [1] * 25
    assert held.time.min() == pytest.approx(0.075)
    assert len(held.segments()) == 2
    with pytest.raises(IdentificationError):
        data_module.split(data, 1.0)


def test_the_params_file_loads_as_an_axis(identified, tmp_path):
    """The written file is a complete axis (alone and over config/), its values the
    estimates, every float with a decimal point (a ROS double parameter refuses 300)."""
    path = rig_file.write(tmp_path / 'rig.yaml', identified['params'],
                          cli.identified_values(identified),
                          {r['key']: r['standard_error'] for r in identified['parameters']},
                          ['bag_a'])
    alone = AxisParameters.from_parameters(load_parameters('plant_node', [path]))
    over = AxisParameters.from_parameters(load_parameters('fl_node', default_files() + [path]))
    assert alone == over == identified['params']
    text = path.read_text()
    written = ('viscous_friction: '
               f"{rig_file.yaml_float(identified['params'].viscous_friction)}  # identified")
    assert written + ' from bag_a: +/-' in text
    for line in text.splitlines():
        if ':' in line and not line.lstrip().startswith('#'):
            value = line.split(':', 1)[1].split('#')[0].strip()
            if value and 'transport_delay_samples' not in line:
                assert '.' in value, line
    assert rig_file.yaml_float(300.0) == '300.0' and rig_file.yaml_float(1e-5) == '1.0e-05'


def test_cluster_robust_covariance_of_independent_windows():
    """With one residual per cluster the sandwich is the heteroskedasticity-robust
    covariance: for J = identity columns it is diag(r^2) (times G/(G-1))."""
    jac = np.vstack([np.eye(2)] * 2)
    r = np.array([1.0, 2.0, 3.0, 4.0])
    cov = simulation_fit.robust_covariance(jac, r, np.arange(4))
    expected = np.diag([(1 + 9) / 4.0, (4 + 16) / 4.0]) * 4 / 3
    assert np.allclose(cov, expected)
