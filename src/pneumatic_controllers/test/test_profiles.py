"""Reference profiles: analytic derivatives, the paper's sine, validation."""
import math

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers import profiles


def numeric_derivative(f, t, h=1e-6):
    return (f(t + h) - f(t - h)) / (2.0 * h)


@pytest.mark.parametrize('profile', [
    profiles.Sine(0.15, 1.0, 0.25),
    profiles.Steps([0.25, 0.35, 0.15], 1.0, 0.3),
    profiles.Multisine([0.1, 0.2, 0.3, 0.5, 0.8, 1.3, 2.1], 0.2, 0.3),
])
def test_each_derivative_is_the_derivative_of_the_one_before(profile):
    for t in (0.13, 1.05, 1.21, 2.17):
        values = profile.evaluate(t)
        for order in range(3):
            slope = numeric_derivative(lambda s: profile.evaluate(s)[order], t)
            assert values[order + 1] == pytest.approx(slope, rel=1e-5, abs=1e-6)


def test_paper_sine_starts_at_the_bias_moving_at_094_m_per_s():
    y, dy, ddy, dddy = profiles.Sine(0.15, 1.0, 0.25).evaluate(0.0)
    assert y == 0.25
    assert dy == pytest.approx(0.15 * 2.0 * math.pi)      # 0.942 m/s
    assert ddy == 0.0
    assert dddy == pytest.approx(-0.15 * (2.0 * math.pi) ** 3)


def test_steps_blend_is_septic_with_zero_derivatives_at_both_ends():
    steps = profiles.Steps([0.25, 0.35], 1.0, 0.3)
    assert steps.evaluate(0.5) == (0.25, 0.0, 0.0, 0.0)
    start, end = steps.evaluate(1.0), steps.evaluate(1.3)
    assert start[0] == pytest.approx(0.25) and end[0] == pytest.approx(0.35)
    for values in (start, end):
        assert values[1:] == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    # mid-blend: g(0.5) = 35/16 - 84/32 + 70/64 - 20/128 = 0.5; g'(0.5) = 140/8 - 420/16
    # + 420/32 - 140/64 = 2.1875, so dy = 0.1 * 2.1875 / 0.3 m/s
    mid = steps.evaluate(1.15)
    assert mid[0] == pytest.approx(0.30)
    assert mid[1] == pytest.approx(0.1 * 2.1875 / 0.3)
    assert steps.evaluate(5.0) == (0.35, 0.0, 0.0, 0.0)


def test_default_config_builds_the_paper_sine():
    profile = profiles.from_parameters(load_parameters('reference_node'))
    assert isinstance(profile, profiles.Sine)
    assert (profile.amplitude, profile.frequency, profile.bias) == (0.15, 1.0, 0.25)


@pytest.mark.parametrize('change, name', [
    ({'profile': 'ramp'}, 'profile'),
    ({'sine_frequency': 0.0}, 'sine_frequency'),
    ({'sine_amplitude': -1.0}, 'sine_amplitude'),
    ({'profile': 'steps', 'step_blend': 2.0}, 'step_blend'),
    ({'profile': 'steps', 'step_positions': []}, 'step_positions'),
    ({'profile': 'hold', 'hold_position': float('nan')}, 'hold_position'),
    ({'profile': 'multisine', 'multisine_frequencies': []}, 'multisine_frequencies'),
    ({'profile': 'multisine', 'multisine_frequencies': 'fast'}, 'multisine_frequencies'),
    ({'profile': 'multisine', 'multisine_frequencies': [0.1, -0.2]}, 'multisine_frequencies'),
    ({'profile': 'multisine', 'multisine_frequencies': [0.1, 0.0005]},
     'multisine_frequencies'),
    ({'profile': 'multisine', 'multisine_frequencies': [0.1, 0.1]}, 'multisine_frequencies'),
    ({'profile': 'multisine', 'multisine_amplitude': 0.0}, 'multisine_amplitude'),
    ({'profile': 'multisine', 'multisine_bias': float('inf')}, 'multisine_bias'),
])
def test_bad_parameters_name_themselves(change, name):
    values = dict(load_parameters('reference_node'), **change)
    with pytest.raises(ConfigError, match=f'"{name}"'):
        profiles.from_parameters(values)


@pytest.mark.parametrize('frequencies', [
    [0.1, 0.2, 0.3, 0.5, 0.8, 1.3, 2.1],
    [0.25, 0.75, 1.5],
    [1.0],
])
def test_multisine_stays_in_its_bounds_and_reaches_them(frequencies):
    """bounds() is bias +/- amplitude exactly: no sample of a whole period beyond it, and
    both ends reached where a dense grid puts them."""
    import numpy as np
    profile = profiles.Multisine(frequencies, 0.2, 0.3)
    low, high = profile.bounds()
    assert (low, high) == (0.3 - 0.2, 0.3 + 0.2)
    period = 1.0 / (math.gcd(*(round(f * 1000) for f in frequencies)) / 1000)
    t = np.linspace(0.0, period, 2_000_001)
    y = np.array([profile.evaluate(float(s))[0] for s in t[::50]])
    dense = profile._offset + profile._scale * profile._sum(t, 0)
    assert low - 1e-12 <= min(y.min(), dense.min())
    assert max(y.max(), dense.max()) <= high + 1e-12
    assert high - dense.max() < 1e-9 and dense.min() - low < 1e-9     # both ends reached


def test_multisine_has_schroeder_phases_and_a_lower_peak_than_aligned_phases():
    import numpy as np
    profile = profiles.Multisine([0.1, 0.2, 0.3, 0.4], 0.1, 0.3)
    # consecutive harmonics: phi_k = -pi k (k - 1) / N, k = 1 .. N
    assert profile.phases == pytest.approx([-math.pi * k * (k - 1) / 4 for k in range(1, 5)])
    t = np.linspace(0.0, 10.0, 100_001)
    aligned = np.max(np.abs(sum(np.cos(2 * math.pi * f * t) for f in profile.frequencies)))
    assert max(-profile.extremes[0], profile.extremes[1]) < 0.8 * aligned


def test_the_node_config_builds_a_multisine_inside_the_stroke():
    values = dict(load_parameters('reference_node'), profile='multisine')
    profile = profiles.from_parameters(values)
    assert isinstance(profile, profiles.Multisine)
    low, high = profile.bounds()
    assert 0.0 < low < high < load_parameters('plant_node')['model.stroke']
    # integers are numbers too (a params file may write [1, 2])
    as_int = profiles.from_parameters(dict(values, multisine_frequencies=[1, 2]))
    assert as_int.frequencies == (1.0, 2.0)
