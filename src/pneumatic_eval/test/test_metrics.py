"""I(e, u) and the trial metrics against a case worked out by hand."""
import math

import numpy as np
import pytest

from pneumatic_eval import metrics, trial
from pneumatic_eval.trial import ReferenceSegment, Trial, TrialBuilder
from pneumatic_plant.model import Valve

C_MAX, V_MAX = 1e-7, 10.0
VALVE = Valve(voltage_max=V_MAX, conductance_max=C_MAX)
S = 1_000_000_000
# Samples at 0, 1, 2 and 4 s (uneven on purpose); y_d = 0, so e = -y.
STAMPS = np.array([0, 1, 2, 4]) * S
Y = np.array([0.01, 0.02, 0.0, 0.01])
Y_D = np.zeros(4)
VOLTS = np.array([1.0, -1.0, 0.0, 2.0])     # u = C_max V / V_max = 1e-8 V


def test_hand_computed_trial():
    m = metrics.trial_metrics(STAMPS, Y, Y_D, VOLTS, VALVE)
    # e^2 + u^2 at the samples: 1e-4 + 1e-16, 4e-4 + 1e-16, 0, 1e-4 + 4e-16.
    # Trapezoids: [0,1] 2.5e-4 + 1e-16, [1,2] 2e-4 + 5e-17, [2,4] 1e-4 + 4e-16; T = 4 s.
    assert m.I_eu == pytest.approx(math.sqrt((5.5e-4 + 5.5e-16) / 4), rel=1e-12)
    assert m.rms_error_m == pytest.approx(math.sqrt(5.5e-4 / 4), rel=1e-12)
    assert m.max_abs_error_m == 0.02
    assert m.steady_max_abs_error_m == 0.02          # samples from t = 1 s on
    # V^2 trapezoids: 1, 0.5, 4 -> 5.5 V^2 s over 4 s.
    assert m.rms_voltage_v == pytest.approx(math.sqrt(5.5 / 4), rel=1e-12)
    assert m.max_abs_voltage_v == 2.0
    assert (m.samples, m.used_samples, m.duration_s) == (4, 4, 4.0)
    assert (m.unmatched_command, m.uncovered_reference, m.non_finite_position,
            m.non_finite_voltage) == (0, 0, 0, 0)
    later = metrics.trial_metrics(STAMPS, Y, Y_D, VOLTS, VALVE, steady_state_after=1.5)
    assert later.steady_max_abs_error_m == 0.01      # samples at 2 and 4 s


def test_index_squared_is_the_sum_of_the_mean_squares():
    rng = np.random.default_rng(3)
    stamps = np.cumsum(rng.integers(500_000, 1_500_000, 1000))
    y, volts = rng.normal(0, 1e-3, 1000), rng.normal(0, 3, 1000)
    m = metrics.trial_metrics(stamps, y, np.zeros(1000), volts, VALVE)
    rms_u = C_MAX * m.rms_voltage_v / V_MAX
    assert m.I_eu ** 2 == pytest.approx(m.rms_error_m ** 2 + rms_u ** 2, rel=1e-12)


def test_a_gap_drops_its_intervals():
    volts = VOLTS.copy()
    volts[2] = np.nan                                # no command answered the sample at 2 s
    m = metrics.trial_metrics(STAMPS, Y, Y_D, volts, VALVE)
    assert m.I_eu == pytest.approx(math.sqrt(2.5e-4 + 1e-16), rel=1e-12)   # [0, 1] only
    assert m.duration_s == 1.0
    assert m.unmatched_command == 1 and m.used_samples == 3
    assert m.rms_error_m == pytest.approx(math.sqrt(5.5e-4 / 4), rel=1e-12)  # e is complete
    assert m.rms_voltage_v == pytest.approx(1.0)


def test_non_finite_samples_are_counted_and_excluded():
    y = Y.copy()
    y[1] = np.inf
    volts = VOLTS.copy()
    volts[3] = np.nan
    matched = np.array([True, True, True, True])     # the command at 4 s said NaN
    y_d = Y_D.copy()
    y_d[0] = np.nan                                  # the reference did not cover 0 s
    m = metrics.trial_metrics(STAMPS, y, y_d, volts, VALVE, command_matched=matched)
    assert (m.non_finite_position, m.non_finite_voltage, m.uncovered_reference,
            m.unmatched_command) == (1, 1, 1, 0)
    assert math.isnan(m.I_eu) and m.duration_s == 0.0
    assert m.max_abs_error_m == 0.01                 # samples at 2 and 4 s
    assert m.rms_error_m == pytest.approx(math.sqrt(1e-4 / 2))              # [2, 4]


def test_running_index_ends_at_the_index():
    t, running = metrics.running_index(STAMPS, Y, Y_D, VOLTS, VALVE)
    assert list(t) == [0.0, 1.0, 2.0, 4.0]
    assert math.isnan(running[0])
    assert running[1] == pytest.approx(math.sqrt(2.5e-4 + 1e-16), rel=1e-12)
    assert running[-1] == pytest.approx(metrics.trial_metrics(
        STAMPS, Y, Y_D, VOLTS, VALVE).I_eu, rel=1e-12)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match='strictly increasing'):
        metrics.trial_metrics(STAMPS[::-1], Y, Y_D, VOLTS, VALVE)
    with pytest.raises(ValueError, match='same length'):
        metrics.trial_metrics(STAMPS, Y[:3], Y_D, VOLTS, VALVE)
    empty = metrics.trial_metrics([], [], [], [], VALVE)
    assert empty.samples == 0 and math.isnan(empty.I_eu)


def test_duplicates_and_matching_keep_the_first_received():
    stamps, (values,), duplicates = trial.first_by_stamp([3, 1, 3, 2, 1], [30, 10, 31, 20, 11])
    assert stamps.tolist() == [1, 2, 3] and values.tolist() == [10, 20, 30] and duplicates == 2
    voltage, hit = trial.match_by_stamp(np.array([1, 2, 3, 9]), [3, 1, 3], [3.0, 1.0, 3.5])
    assert voltage[0] == 1.0 and voltage[2] == 3.0      # 3.0 came before 3.5
    assert math.isnan(voltage[1]) and math.isnan(voltage[3])
    assert hit.tolist() == [True, False, True, False]


def test_evaluate_uses_the_reference_and_the_commands():
    segment = ReferenceSegment(0, STAMPS, np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4))
    builder = TrialBuilder()
    for k in range(4):
        builder.add("state", k, int(STAMPS[k]), float(Y[k]))
        builder.add('command', k, int(STAMPS[k]), float(VOLTS[k]))
    builder.add('state', 9, int(STAMPS[1]), 99.0)    # a lockstep re-send: counts once
    builder.add_reference(segment)
    online = trial.evaluate(builder.trial(), VALVE, buffer=builder.buffer)
    offline = trial.evaluate(builder.trial(), VALVE)
    assert online.metrics == offline.metrics
    assert online.metrics == metrics.trial_metrics(STAMPS, Y, Y_D, VOLTS, VALVE)
    assert online.duplicate_samples == 1
    rejected = ReferenceSegment(0, STAMPS, np.full(4, np.nan), np.zeros(4), np.zeros(4),
                                np.zeros(4))
    builder.add_reference(rejected)
    assert builder.rejected_references == 1
    assert trial.reference_buffer([segment, rejected])[1] == 1
    assert Trial().state.stamp_ns.size == 0


def test_reference_buffer_equals_inserting_one_by_one():
    from pneumatic_common.reference_buffer import ReferenceBuffer
    rng = np.random.default_rng(7)
    segments = []
    for m in range(300):
        start = int(rng.integers(0, 2000)) * 1_000_000     # any order, overlapping
        n = int(rng.integers(0, 40))
        t = start + np.cumsum(rng.integers(1, 4, n)) * 1_000_000
        values = [rng.normal(size=n) for _ in range(4)]
        if m % 37 == 5 and n:
            values[2][n // 2] = np.nan                      # rejected by insert
        if m % 41 == 7 and n > 2:
            t[1] = t[0]                                     # not increasing: rejected
        segments.append(ReferenceSegment(m, t, *values))
    expected, rejected = ReferenceBuffer(), 0
    for s in segments:
        try:
            expected.insert(s.times_ns, s.y, s.dy, s.ddy, s.dddy)
        except ValueError:
            rejected += 1
    buffer, counted = trial.reference_buffer(segments)
    assert counted == rejected > 0
    probe = np.arange(0, 2200 * 1_000_000, 250_000)
    for got, want in zip(buffer.sample_many(probe), expected.sample_many(probe)):
        assert np.array_equal(got, want, equal_nan=True)
    assert len(buffer) == len(expected)
