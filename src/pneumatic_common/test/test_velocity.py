"""Velocity estimate from position: filtered backward difference over actual stamp gaps."""
import math

import pytest

from pneumatic_common.velocity import VelocityEstimator


def test_one_step_by_hand():
    estimator = VelocityEstimator(50.0)
    assert estimator.update(0.25, 0.0) == 0.0          # first sample: at rest
    tau = 1.0 / (2.0 * math.pi * 50.0)
    a = 1.0 - math.exp(-1e-3 / tau)                    # 0.270
    # raw = (0.2501 - 0.25) / 1e-3 = 0.1 m/s
    assert estimator.update(0.2501, 1e-3) == pytest.approx(a * 0.1)


def test_converges_to_a_constant_velocity_with_irregular_stamps():
    estimator = VelocityEstimator(50.0)
    t, y = 0.0, 0.1
    estimator.update(y, 0.0)
    for k in range(200):
        dt = 1e-3 if k % 3 else 2.5e-3                  # a late sample now and then
        t += dt
        estimate = estimator.update(0.1 + 0.3 * t, dt)
    assert estimate == pytest.approx(0.3, rel=1e-9)


def test_bad_input_keeps_the_estimate():
    estimator = VelocityEstimator(50.0)
    estimator.update(0.0, 0.0)
    value = estimator.update(0.001, 1e-3)
    assert estimator.update(math.nan, 1e-3) == value
    assert estimator.update(0.002, 0.0) == value
