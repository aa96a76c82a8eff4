"""Each control law against the simulated axis (ROS-free), asserting what the design promises.

Run with ``-s`` to see the tracking figures (docs/controllers.md quotes them).
"""
import numpy as np
import pytest

from pneumatic_common.params import load_parameters
from pneumatic_common.velocity import VelocityEstimator
from pneumatic_controllers import feedback_linearization, pid, sliding_mode
from pneumatic_controllers.profiles import Hold, Sine, Steps
from pneumatic_eval import closed_loop
from pneumatic_plant.model import AxisParameters

PAPER_SINE = Sine(0.15, 1.0, 0.25)
BUILDERS = {'pid': pid.from_parameters, 'fl': feedback_linearization.from_parameters,
            'smc': sliding_mode.from_parameters}
#: Max |e| the paper reports for the sine (PID: 5 mm in section III, 5.7 mm in IV).
PAPER_MAX_ERROR = {'pid': 5.7e-3, 'fl': 1.5e-3, 'smc': 0.4e-3}


@pytest.fixture(scope='module')
def plant():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


def controller(name, **changes):
    return BUILDERS[name](dict(load_parameters(f'{name}_node'), **changes))


def report(label, result, voltage_to_conductance):
    peak, rms = result.steady_state(after=1.0)
    u = result.voltage * voltage_to_conductance
    index = np.sqrt(np.mean(result.error ** 2 + u ** 2))
    print(f'\n{label}: after 1 s max|e| = {peak * 1e3:.3f} mm, RMS e = {rms * 1e3:.3f} mm; '
          f'0-5 s I(e,u) = {index:.4g} (u in m^3/(s Pa)); '
          f'valve saturated {np.mean(result.terms["saturated"]) * 100:.1f} % of samples')
    return peak


@pytest.mark.parametrize('name', ['pid', 'fl', 'smc'])
def test_paper_sine_is_tracked_at_least_as_well_as_the_paper_reports(name, plant):
    result = closed_loop.run(controller(name), PAPER_SINE, plant, duration=5.0)
    peak = report(f'{name} (paper tuning, 1 kHz)', result, plant.conductance_max / plant.voltage_max)
    assert result.terms['invalid'].max() == 0.0
    assert peak < PAPER_MAX_ERROR[name]


@pytest.mark.parametrize('name, bound', [('pid', 5.7e-3), ('fl', 1.5e-3), ('smc', 1.5e-3)])
def test_paper_sine_with_velocity_estimated_from_position(name, bound, plant):
    # controller.velocity_filter_cutoff 50 Hz. The paper has no such case; the bound is its
    # PID figure for the PID and its exact-linearization figure for the two model-based
    # laws. FL (k_v = 11200 1/s^2) loses most to the filter's lag.
    result = closed_loop.run(controller(name), PAPER_SINE, plant, duration=5.0,
                             velocity_estimator=VelocityEstimator(50.0))
    peak = report(f'{name} (velocity estimated, 50 Hz)', result,
                  plant.conductance_max / plant.voltage_max)
    assert peak < bound


def test_exact_linearization_error_decays_with_the_dominant_pole(plant):
    # Matched model, 2 cm below a held reference, at rest: e''' + 206 e'' + 11200 e' +
    # 60000 e = 0, so after the -100 poles have died out (t > 0.2 s: e^-20) the error is
    # c e^{-6 t}: log|e| falls with slope -6 1/s, time constant 1/6 s.
    start = (0.23, 0.0, plant.initial_pressure_1, plant.initial_pressure_2)
    result = closed_loop.run(controller('fl'), Hold(0.25), plant, duration=1.0,
                             initial_state=start)
    window = (result.t >= 0.2) & (result.t <= 0.8)
    slope = np.polyfit(result.t[window], np.log(np.abs(result.error[window])), 1)[0]
    print(f'\nFL from a 2 cm offset: time constant {-1.0 / slope:.5f} s (designed 1/6 s)')
    assert result.terms['saturated'].max() == 0.0      # the linear regime the design assumes
    assert -1.0 / slope == pytest.approx(1.0 / 6.0, rel=0.1)


def boundary_layer_entry(result, phi):
    """(index of the first sample with |S| <= phi, whether |S| <= phi at every later one)."""
    inside = np.abs(result.terms['S']) <= phi
    first = int(np.argmax(inside))
    return first, bool(inside[first] and inside[first:].all())


def test_sliding_surface_enters_the_boundary_layer_and_stays(plant):
    # The paper's tuning at a 10 kHz loop: S reaches |S| <= phi = 4 m/s^2 and stays there.
    # (At 1 kHz the boundary layer's slope k_s / phi = 6.25 V per m/s^2 times the axis'
    # gain of about 0.7 m/s^2 per V and sample makes the sampled loop chatter around the
    # surface, in and out of the layer: see the next test and docs/controllers.md.)
    smc = controller('smc')
    result = closed_loop.run(smc, PAPER_SINE, plant, duration=5.0, period=1e-4)
    first, stays = boundary_layer_entry(result, smc.gains.phi)
    print(f'\nSMC paper tuning at 10 kHz: |S| <= phi from t = {result.t[first]:.4f} s, '
          f'stays: {stays}, max|S| after = {np.abs(result.terms["S"][first:]).max():.2f} m/s^2')
    assert result.t[first] < 0.5 and stays


def test_sliding_surface_at_1khz_stays_in_a_layer_wide_enough_for_the_sample_rate(plant):
    smc = controller('smc', phi=20.0)   # k_s / phi = 1.25 V per m/s^2: loop gain ~0.9 < 2
    result = closed_loop.run(smc, PAPER_SINE, plant, duration=5.0)
    first, stays = boundary_layer_entry(result, smc.gains.phi)
    report('smc phi = 20 (1 kHz)', result, plant.conductance_max / plant.voltage_max)
    assert result.t[first] < 0.5 and stays
    paper = closed_loop.run(controller('smc'), PAPER_SINE, plant, duration=5.0)
    first, stays = boundary_layer_entry(paper, 4.0)
    outside = np.mean(np.abs(paper.terms['S'][first:]) > 4.0)
    print(f'SMC paper tuning at 1 kHz: after first entry {outside * 100:.0f} % of samples '
          f'have |S| > phi (max {np.abs(paper.terms["S"][first:]).max():.1f} m/s^2): chattering')


def test_pid_antiwindup_reduces_the_overshoot_of_a_saturating_step(plant):
    # Step 0.25 -> 0.45 m: P alone asks 250 V/m * 0.2 m = 50 V, the valve gives 10 V for
    # about 0.1-0.2 s. With the paper's Ki (18 V/(m s)) the integral hardly grows in that
    # time (overshoot 2 mm without anti-windup); with Ki = 1000 V/(m s) (conductance
    # 1e-5, 55 times the paper's) windup dominates, and that is where anti-windup matters.
    overshoot = {}
    for strategy in ('none', 'back_calculation', 'conditional_integration'):
        law = controller('pid', gains_unit='volt', p=250.0, i=1000.0, d=25.0,
                         antiwindup_strategy=strategy)
        result = closed_loop.run(law, Steps([0.45], 1.0, 1.0), plant, duration=2.0)
        overshoot[strategy] = result.y.max() - 0.45
        assert result.terms['saturated'].any()
        assert abs(result.error[-1]) < 1e-4          # each settles
    print('\nPID step 0.25 -> 0.45 m, Ki = 1000 V/(m s): overshoot ' + ', '.join(
        f'{k} {v * 1e3:.1f} mm' for k, v in overshoot.items()))
    assert overshoot['back_calculation'] < 0.8 * overshoot['none']
    assert overshoot['conditional_integration'] < 0.8 * overshoot['none']
