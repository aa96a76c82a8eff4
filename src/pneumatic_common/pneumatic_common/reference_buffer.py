"""Reference samples keyed by integer-nanosecond stamps, sampled at any stamp.

The reference arrives as messages of points (y, dy, ddy, dddy) on a time grid, published
ahead of the plant's samples. Controllers sample it at the exact stamp of the state sample
they answer, whatever order the messages arrive in; the evaluator does the same offline
with :meth:`ReferenceBuffer.sample_many`.

Between two stored points at t0 < t1 (h = t1 - t0, s = (t - t0) / h in [0, 1]):

* y, dy, ddy: the quintic Hermite polynomial matching y, dy and ddy at both ends,
  P(s) = a0 + a1 s + a2 s^2 + a3 s^3 + a4 s^4 + a5 s^5 with
  a0 = y0, a1 = h dy0, a2 = h^2 ddy0 / 2,
  D0 = y1 - a0 - a1 - a2, D1 = h dy1 - a1 - 2 a2, D2 = h^2 ddy1 - 2 a2,
  a3 = 10 D0 - 4 D1 + D2 / 2, a4 = -15 D0 + 7 D1 - D2, a5 = 6 D0 - 3 D1 + D2 / 2;
  y = P(s), dy = P'(s) / h, ddy = P''(s) / h^2.
* dddy (jerk): linear between the two points (the quintic's own third derivative would
  not match the stored jerks).

A stamp equal to a stored one returns that point bit-exactly. :meth:`sample` and
:meth:`sample_many` evaluate the same expressions in the same order, so they agree bit for
bit (IEEE 754 arithmetic is the same element-wise in numpy and in Python floats).
"""
import bisect
from collections.abc import Sequence

import numpy as np


class ReferenceBuffer:
    """Reference points (y m, dy m/s, ddy m/s^2, dddy m/s^3) keyed by stamps in ns.

    The covered span is [first stamp, last stored stamp]; outside it :meth:`sample`
    returns None. A newer :meth:`insert` replaces the stored points inside the span of
    the inserted points (a newer message describes the reference on its span).
    """

    def __init__(self) -> None:
        self._stamps = []
        self._values = ([], [], [], [])
        self._arrays = None  # numpy copies for sample_many, rebuilt after a change

    def __len__(self):
        return len(self._stamps)

    def stamps(self) -> list[int]:
        """The stored stamps (ns), increasing."""
        return list(self._stamps)

    def span(self) -> tuple[int, int] | None:
        """(first_ns, last_ns) of the covered span, or None when empty."""
        return (self._stamps[0], self._stamps[-1]) if self._stamps else None

    def covers(self, ns: int) -> bool:
        """True when ``ns`` lies in the covered span."""
        return bool(self._stamps) and self._stamps[0] <= ns <= self._stamps[-1]

    def insert(self, stamps_ns: Sequence[int], y: Sequence[float], dy: Sequence[float],
               ddy: Sequence[float], dddy: Sequence[float]) -> None:
        """Add points; stamps strictly increasing integers, values finite.

        :raises ValueError: on unequal lengths, unordered stamps or a non-finite value;
            the buffer is then unchanged.
        """
        # Checked with numpy (a message of 100 points arrives every 50 ms, between samples),
        # stored as Python numbers (sample() runs per sample on scalars).
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        columns = [np.asarray(column, dtype=float) for column in (y, dy, ddy, dddy)]
        if not stamps.size:
            return
        if stamps.ndim != 1 or any(column.shape != stamps.shape for column in columns):
            raise ValueError('reference points: stamps, y, dy, ddy and dddy differ in length')
        if np.any(stamps[1:] <= stamps[:-1]):
            raise ValueError('reference points: stamps are not strictly increasing')
        for name, column in zip(('position', 'velocity', 'acceleration', 'jerk'), columns):
            if not np.isfinite(column).all():
                raise ValueError(f'reference points: a {name} is not finite')
        stamps = stamps.tolist()
        columns = [column.tolist() for column in columns]
        lo = bisect.bisect_left(self._stamps, stamps[0])
        hi = bisect.bisect_right(self._stamps, stamps[-1])
        self._stamps[lo:hi] = stamps
        for stored, column in zip(self._values, columns):
            stored[lo:hi] = column
        self._arrays = None

    def prune(self, before_ns: int) -> None:
        """Drop points not needed to sample at stamps >= ``before_ns``.

        The last point before ``before_ns`` is kept, so sampling at or after it is
        unchanged.
        """
        keep_from = bisect.bisect_right(self._stamps, before_ns) - 1
        if keep_from > 0:
            del self._stamps[:keep_from]
            for stored in self._values:
                del stored[:keep_from]
            self._arrays = None

    def drop_from(self, ns: int) -> None:
        """Drop the points at stamps >= ``ns`` (a restarted plant's stamps start again)."""
        cut = bisect.bisect_left(self._stamps, ns)
        if cut < len(self._stamps):
            del self._stamps[cut:]
            for stored in self._values:
                del stored[cut:]
            self._arrays = None

    def sample(self, ns: int) -> tuple[float, float, float, float] | None:
        """(y, dy, ddy, dddy) at integer stamp ``ns``, or None outside the covered span."""
        stamps = self._stamps
        ns = int(ns)
        i = bisect.bisect_left(stamps, ns)
        if i == len(stamps):
            return None
        if stamps[i] == ns:
            return tuple(column[i] for column in self._values)
        if i == 0:
            return None
        y, dy, ddy, dddy = self._values
        return _interpolate(ns - stamps[i - 1], stamps[i] - stamps[i - 1],
                            y[i - 1], dy[i - 1], ddy[i - 1], dddy[i - 1],
                            y[i], dy[i], ddy[i], dddy[i])

    def sample_many(self, ns_array: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                         np.ndarray]:
        """Vectorised :meth:`sample`: four float arrays, NaN where a stamp is uncovered.

        :param ns_array: integer stamps in ns (any order).
        """
        ns = np.asarray(ns_array, dtype=np.int64)
        out = tuple(np.full(ns.shape, np.nan) for _ in range(4))
        if not self._stamps:
            return out
        if self._arrays is None:
            self._arrays = (np.asarray(self._stamps, dtype=np.int64),
                            tuple(np.asarray(column, dtype=float) for column in self._values))
        stamps, values = self._arrays
        i = np.searchsorted(stamps, ns, side='left')
        inside = i < len(stamps)
        exact = np.zeros(ns.shape, dtype=bool)
        exact[inside] = stamps[i[inside]] == ns[inside]
        between = inside & ~exact & (i > 0)
        for column, stored in zip(out, values):
            column[exact] = stored[i[exact]]
        if between.any():
            hi = i[between]
            lo = hi - 1
            result = _interpolate(ns[between] - stamps[lo], stamps[hi] - stamps[lo],
                                  *(stored[lo] for stored in values),
                                  *(stored[hi] for stored in values))
            for column, part in zip(out, result):
                column[between] = part
        return out


def _interpolate(offset_ns, h_ns, y0, dy0, ddy0, j0, y1, dy1, ddy1, j1):
    """Quintic Hermite (y, dy, ddy) and linear jerk at ``offset_ns`` into an interval of
    ``h_ns``; written once for Python floats and numpy arrays alike (same operations in
    the same order, hence the same bits)."""
    s = offset_ns / h_ns
    h = h_ns * 1e-9
    a1 = h * dy0
    a2 = 0.5 * (h * h) * ddy0
    d0 = y1 - y0 - a1 - a2
    d1 = h * dy1 - a1 - 2.0 * a2
    d2 = (h * h) * ddy1 - 2.0 * a2
    a3 = 10.0 * d0 - 4.0 * d1 + 0.5 * d2
    a4 = -15.0 * d0 + 7.0 * d1 - d2
    a5 = 6.0 * d0 - 3.0 * d1 + 0.5 * d2
    y = y0 + s * (a1 + s * (a2 + s * (a3 + s * (a4 + s * a5))))
    dp = a1 + s * (2.0 * a2 + s * (3.0 * a3 + s * (4.0 * a4 + s * (5.0 * a5))))
    ddp = 2.0 * a2 + s * (6.0 * a3 + s * (12.0 * a4 + s * (20.0 * a5)))
    return y, dp / h, ddp / (h * h), j0 + s * (j1 - j0)
