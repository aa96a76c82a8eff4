"""ReferenceBuffer: exact stamps, quintic Hermite between them, scalar == vectorised."""
import math

import numpy as np
import pytest

from pneumatic_common.reference_buffer import ReferenceBuffer

MS = 1_000_000


def sine(t, amplitude=0.15, frequency=1.0, bias=0.25):
    """(y, dy, ddy, dddy) of the paper's reference at t (s): m, m/s, m/s^2, m/s^3."""
    w = 2.0 * math.pi * frequency
    s, c = math.sin(w * t), math.cos(w * t)
    return (bias + amplitude * s, amplitude * w * c, -amplitude * w * w * s,
            -amplitude * w * w * w * c)


def sine_points(start_ms, count, period_ms=1):
    stamps = [(start_ms + k * period_ms) * MS for k in range(count)]
    columns = list(zip(*(sine(s * 1e-9) for s in stamps)))
    return stamps, columns


def test_exact_stamp_returns_the_stored_point_bit_exactly():
    buffer = ReferenceBuffer()
    stamps, columns = sine_points(0, 50)
    buffer.insert(stamps, *columns)
    for k in (0, 17, 49):
        assert buffer.sample(stamps[k]) == tuple(c[k] for c in columns)


def test_outside_the_span_is_none_and_nan():
    buffer = ReferenceBuffer()
    assert buffer.sample(0) is None
    stamps, columns = sine_points(10, 5)
    buffer.insert(stamps, *columns)
    assert buffer.sample(10 * MS - 1) is None
    assert buffer.sample(14 * MS + 1) is None
    y, dy, ddy, dddy = buffer.sample_many([9 * MS, 15 * MS])
    assert np.isnan(y).all() and np.isnan(dddy).all()


def test_hermite_matches_a_quintic_polynomial_exactly():
    # A quintic through two points is reproduced exactly (to rounding) by quintic Hermite
    # interpolation: y(t) = 1 + 2t + 3t^2 + 4t^3 + 5t^4 + 6t^5 on [0, 0.01] s.
    c = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]

    def poly(t):
        y = sum(ck * t ** k for k, ck in enumerate(c))
        dy = sum(k * ck * t ** (k - 1) for k, ck in enumerate(c) if k >= 1)
        ddy = sum(k * (k - 1) * ck * t ** (k - 2) for k, ck in enumerate(c) if k >= 2)
        dddy = sum(k * (k - 1) * (k - 2) * ck * t ** (k - 3) for k, ck in enumerate(c) if k >= 3)
        return y, dy, ddy, dddy

    buffer = ReferenceBuffer()
    stamps = [0, 10 * MS]
    buffer.insert(stamps, *zip(*(poly(s * 1e-9) for s in stamps)))
    t = 3.7e-3
    y, dy, ddy, dddy = buffer.sample(3_700_000)
    ey, edy, eddy, _ = poly(t)
    assert y == pytest.approx(ey, rel=1e-13)
    assert dy == pytest.approx(edy, rel=1e-10)
    assert ddy == pytest.approx(eddy, rel=1e-7)
    # jerk is linear between the stored jerks: 24 at t=0, 24 + 120*0.01 + 360*1e-4 at 0.01 s
    j0, j1 = 24.0, 24.0 + 120.0 * 0.01 + 360.0 * 1e-4
    assert dddy == pytest.approx(j0 + 0.37 * (j1 - j0), rel=1e-12)


def test_interpolation_of_the_sine_is_accurate_between_grid_points():
    buffer = ReferenceBuffer()
    stamps, columns = sine_points(0, 1001)
    buffer.insert(stamps, *columns)
    for ns in (123_456_789, 500_500_000, 999_999_999):
        got = buffer.sample(ns)
        want = sine(ns * 1e-9)
        assert got[0] == pytest.approx(want[0], abs=1e-12)
        assert got[1] == pytest.approx(want[1], abs=1e-9)
        assert got[2] == pytest.approx(want[2], abs=1e-5)
        assert got[3] == pytest.approx(want[3], abs=1e-3)


def test_sample_many_gives_the_same_bits_as_sample():
    buffer = ReferenceBuffer()
    stamps, columns = sine_points(0, 400, period_ms=3)
    buffer.insert(stamps, *columns)
    rng = np.random.default_rng(1)
    queries = np.concatenate([rng.integers(-5 * MS, 1205 * MS, 2000), np.asarray(stamps[::7])])
    arrays = buffer.sample_many(queries)
    for k, ns in enumerate(queries.tolist()):
        scalar = buffer.sample(ns)
        if scalar is None:
            assert all(math.isnan(a[k]) for a in arrays)
        else:
            assert tuple(float(a[k]) for a in arrays) == scalar


def test_newer_insert_replaces_its_span_in_any_arrival_order():
    later_stamps, later = sine_points(100, 200)
    early_stamps, early = sine_points(0, 200)
    in_order, reversed_order = ReferenceBuffer(), ReferenceBuffer()
    in_order.insert(early_stamps, *early)
    in_order.insert(later_stamps, *later)
    reversed_order.insert(later_stamps, *later)
    reversed_order.insert(early_stamps, *early)
    assert len(in_order) == len(reversed_order) == 300
    assert in_order.span() == reversed_order.span() == (0, 299 * MS)
    # Points common to both messages carry the same values, so both orders sample alike.
    for ns in (50 * MS, 150 * MS + 250_000, 250 * MS):
        assert in_order.sample(ns) == reversed_order.sample(ns)
    # A message inside the span replaces what it covers.
    in_order.insert([150 * MS, 151 * MS], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert in_order.sample(150 * MS + 500_000)[0] == 1.0
    assert len(in_order) == 300


def test_prune_keeps_what_later_samples_need():
    buffer = ReferenceBuffer()
    stamps, columns = sine_points(0, 100)
    buffer.insert(stamps, *columns)
    before = buffer.sample(40 * MS + 300_000)
    buffer.prune(40 * MS + 300_000)
    assert buffer.span()[0] == 40 * MS
    assert buffer.sample(40 * MS + 300_000) == before
    assert buffer.sample(39 * MS) is None


def test_drop_from_removes_a_previous_runs_points_only():
    buffer = ReferenceBuffer()
    old_stamps, old_columns = sine_points(5000, 150)     # the old run near t = 5 s,
    buffer.insert(old_stamps, *old_columns)
    buffer.prune(5100 * MS)                              # pruned as the controller does
    new_stamps, new_columns = sine_points(0, 100)        # the restarted run from t = 0
    buffer.insert(new_stamps, *new_columns)
    assert buffer.covers(3000 * MS)                      # the gap looks covered...
    buffer.drop_from(5100 * MS - 50 * MS)                # last answered - restart gap
    assert buffer.span() == (0, 99 * MS)                 # ...until the old points go
    assert not buffer.covers(3000 * MS)
    assert buffer.sample(50 * MS) == tuple(c[50] for c in new_columns)
    buffer.drop_from(200 * MS)                           # nothing at or after: unchanged
    assert buffer.span() == (0, 99 * MS)


@pytest.mark.parametrize('bad, message', [
    (([0, 0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 'increasing'),
    (([0, 1], [0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 'length'),
    (([0, 1], [0.0, float('nan')], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 'position'),
    (([0, 1], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [float('inf'), 0.0]), 'jerk'),
])
def test_bad_points_are_rejected_and_lose_nothing(bad, message):
    buffer = ReferenceBuffer()
    stamps, columns = sine_points(0, 3)
    buffer.insert(stamps, *columns)
    with pytest.raises(ValueError, match=message):
        buffer.insert(*bad)
    assert len(buffer) == 3 and buffer.sample(MS) == tuple(c[1] for c in columns)
