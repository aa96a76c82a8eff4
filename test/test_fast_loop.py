"""pneumatic_eval.fast_loop.run_fast (the compiled closed loop) against closed_loop.run (the
readable Python loop): the same trial, the same positions, with the plant's effects off and
on; its noise reproducible from the seed; a law without a kernel refused.

The loops are compiled once per law for the module (numba's cache under
pneumatic_plant.compiled.cache_directory() keeps them for the next run).
"""
from dataclasses import replace

import numpy as np
import pytest

from pneumatic_common.params import load_parameters
from pneumatic_controllers import laws, profiles
from pneumatic_controllers.controller import Controller, clamp
from pneumatic_eval import closed_loop, fast_loop
from pneumatic_plant.model import AxisParameters

LAWS = ('pid', 'fl', 'smc')
#: The paper's trial as compare runs it: config's reference (the 1 Hz sine), 5 s.
DURATION = 5.0
#: Every plant effect but the noise, each well inside the default study's ranges.
EFFECTS = dict(dead_zone=0.2, spool_time_constant=0.005, negative_conductance_ratio=0.8,
               transport_delay_samples=2, leakage_conductance=2e-11,
               position_resolution=1e-6, pressure_resolution=10.0)
NOISE = dict(position_noise=2e-5, pressure_noise=500.0)


@pytest.fixture(scope='module')
def plant():
    return AxisParameters.from_parameters(load_parameters('plant_node'))


@pytest.fixture(scope='module')
def profile():
    return profiles.from_parameters(load_parameters('reference_node'))


def build(name):
    return laws.build(name, load_parameters(laws.section(name)))


@pytest.fixture(scope='module')
def compiled(plant, profile):
    """Each law's loop compiled, once for the module."""
    for name in LAWS:
        assert fast_loop.warm_up(build(name), plant)


def assert_same_run(fast, slow):
    assert fast.failure is None and slow.failure is None
    np.testing.assert_array_equal(fast.t, slow.t)
    np.testing.assert_array_equal(fast.y_d, slow.y_d)
    assert np.max(np.abs(fast.y - slow.y)) <= 1e-9
    assert set(fast.terms) == set(slow.terms)
    assert np.array_equal(fast.saturated, slow.saturated)


@pytest.mark.parametrize('name', LAWS)
def test_the_compiled_loop_gives_the_python_loops_positions_with_the_effects_off(
        name, plant, profile, compiled):
    fast = fast_loop.run_fast(build(name), profile, plant, DURATION)
    slow = closed_loop.run(build(name), profile, plant, DURATION)
    assert_same_run(fast, slow)
    assert np.max(np.abs(fast.voltage - slow.voltage)) <= 1e-6
    assert fast.terms['invalid'].max() == 0.0


@pytest.mark.parametrize('name', LAWS)
def test_the_compiled_loop_gives_the_python_loops_positions_with_the_effects_on(
        name, plant, profile, compiled):
    effects = replace(plant, **EFFECTS)
    fast = fast_loop.run_fast(build(name), profile, effects, DURATION)
    slow = closed_loop.run(build(name), profile, effects, DURATION)
    assert_same_run(fast, slow)
    # the effects act: the run differs from the plant without them
    plain = fast_loop.run_fast(build(name), profile, plant, DURATION)
    assert np.max(np.abs(fast.y - plain.y)) > 1e-5


def test_fl_carrying_the_dead_zone_inverts_it_alike_in_both_loops(plant, profile, compiled):
    """FL inverts the dead zone of the model it carries (feedback_linearization): the
    compiled kernel does as the Python one, and the inverse acts."""
    effects = replace(plant, **EFFECTS)
    values = dict(load_parameters(laws.section('fl')), **{'valve.dead_zone': EFFECTS['dead_zone']})
    fast = fast_loop.run_fast(laws.build('fl', values), profile, effects, DURATION)
    slow = closed_loop.run(laws.build('fl', values), profile, effects, DURATION)
    assert_same_run(fast, slow)
    blind = fast_loop.run_fast(build('fl'), profile, effects, DURATION)

    def steady_error(run):
        return np.max(np.abs(run.y_d - run.y)[run.t > 1.0])
    assert steady_error(fast) < 0.6 * steady_error(blind)


@pytest.mark.parametrize('options', [
    dict(antiwindup_strategy='back_calculation'),
    dict(antiwindup_strategy='conditional_integration', derivative_on_measurement=True),
    dict(antiwindup_strategy='back_calculation', tracking_time_constant=0.05,
         derivative_filter_time_constant=0.002, i_clamp_min=-2.0, i_clamp_max=2.0,
         error_deadband=1e-4),
])
def test_the_pid_options_are_the_same_compiled(options, plant, compiled):
    # a saturating step with a large Ki, where the anti-windup strategies act
    values = dict(load_parameters('pid_node'), gains_unit='volt', p=250.0, i=1000.0, d=25.0,
                  **options)
    step = profiles.Steps([0.45], 1.0, 1.0)
    fast = fast_loop.run_fast(laws.build('pid', values), step, plant, 2.0)
    slow = closed_loop.run(laws.build('pid', values), step, plant, 2.0)
    assert_same_run(fast, slow)
    assert fast.saturated.any()
    np.testing.assert_allclose(fast.terms['i_term'], slow.terms['i_term'], rtol=0, atol=1e-9)


def test_each_effect_alone_is_applied_alike_by_both_loops(plant, profile, compiled):
    for name, value in EFFECTS.items():
        effect = replace(plant, **{name: value})
        fast = fast_loop.run_fast(build('smc'), profile, effect, 1.0)
        slow = closed_loop.run(build('smc'), profile, effect, 1.0)
        assert np.max(np.abs(fast.y - slow.y)) <= 1e-9, name


@pytest.mark.parametrize('noise', [NOISE, {'pressure_noise': 500.0}])
def test_sensor_noise_is_reproducible_from_the_seed_and_the_python_loops_stream(
        noise, plant, profile, compiled):
    noisy = replace(plant, **noise)
    first = fast_loop.run_fast(build('smc'), profile, noisy, 1.0, seed=7)
    again = fast_loop.run_fast(build('smc'), profile, noisy, 1.0, seed=7)
    other = fast_loop.run_fast(build('smc'), profile, noisy, 1.0, seed=8)
    np.testing.assert_array_equal(first.y, again.y)
    np.testing.assert_array_equal(first.voltage, again.voltage)
    assert np.max(np.abs(first.y - other.y)) > 1e-7
    # the law saw noisy samples (SMC's ddy comes from the pressures)
    assert np.max(np.abs(first.terms['ddy'] - closed_loop.run(
        build('smc'), profile, plant, 1.0).terms['ddy'])) > 1e-3
    slow = closed_loop.run(build('smc'), profile, noisy, 1.0, seed=7)
    assert np.max(np.abs(first.y - slow.y)) <= 1e-9
    # the whole seed range of a study (uint32)
    top = fast_loop.run_fast(build('smc'), profile, noisy, 0.2, seed=2**32 - 1)
    assert np.max(np.abs(top.y - closed_loop.run(build('smc'), profile, noisy, 0.2,
                                                 seed=2**32 - 1).y)) <= 1e-9


def test_the_law_memory_and_the_trial_are_left_as_they_were(plant, profile, compiled):
    law = build('pid')
    first = fast_loop.run_fast(law, profile, plant, 1.0)
    assert law.fast_kernel().memory == law._memory
    second = fast_loop.run_fast(law, profile, plant, 1.0)
    np.testing.assert_array_equal(first.y, second.y)


class Bang(Controller):
    """A plug-in law without a fast kernel."""

    TERM_NAMES = ()

    def _update(self, sample, reference, dt):
        u = clamp(1e3 * (reference[0] - sample[0]), -10.0, 10.0)
        return u, {'saturated': float(abs(u) == 10.0)}


def test_a_law_without_a_kernel_is_refused_by_run_fast_and_runs_in_python(plant, profile):
    with pytest.raises(fast_loop.NoFastKernel, match='Bang has no fast kernel.*closed_loop.run'):
        fast_loop.run_fast(Bang(), profile, plant, 0.1)
    assert fast_loop.warm_up(Bang(), plant) is False
    assert closed_loop.run(Bang(), profile, plant, 0.1).failure is None
