"""Statistics of a periodic loop's timing (ROS-free): periods, lateness, percentiles, and
whole-run histograms of durations."""
import numpy as np


class PeriodStats:
    """Keeps the last ``capacity`` values (for example loop periods in s) in a ring buffer.

    ``summary()`` gives count, p50, p99 and max of the values kept.
    """

    def __init__(self, capacity: int = 10000) -> None:
        self._values = np.zeros(capacity)
        self._next = 0
        self._filled = 0
        self.count = 0

    def add(self, value: float) -> None:
        self._values[self._next] = value
        self._next = (self._next + 1) % len(self._values)
        self._filled = min(self._filled + 1, len(self._values))
        self.count += 1

    def summary(self) -> dict[str, float]:
        """{'count', 'p50', 'p99', 'max'} over the kept values (NaN when empty)."""
        if not self._filled:
            return {'count': 0, 'p50': float('nan'), 'p99': float('nan'), 'max': float('nan')}
        kept = self._values[:self._filled]
        p50, p99 = _percentiles(kept, (0.50, 0.99))
        return {'count': self.count, 'p50': float(p50), 'p99': float(p99), 'max': float(kept.max())}


def _percentiles(values, quantiles):
    """np.percentile's default (linear interpolation) of ``values`` at ``quantiles`` (0..1),
    from one np.partition, several times cheaper than np.percentile (docs/performance.md),
    which matters in a 1 ms loop."""
    n = len(values)
    positions = [q * (n - 1) for q in quantiles]
    ranks = sorted({int(np.floor(p)) for p in positions} | {int(np.ceil(p)) for p in positions})
    ordered = np.partition(values, ranks)
    result = []
    for position in positions:
        lo, hi = int(np.floor(position)), int(np.ceil(position))
        result.append(ordered[lo] + (position - lo) * (ordered[hi] - ordered[lo]))
    return result


class MicrosecondHistogram:
    """Counts of durations over the whole run, in bins of whole microseconds (ROS-free,
    O(1) per value).

    A bin is 1 us wide below 100 us, 10 us below 1 ms, 100 us below 10 ms and 1 ms above
    (:func:`bin_width`), keyed by its lower edge in us, so a few hundred bins cover any
    run and a long stall still gets its own. :meth:`text` is the form published on
    /diagnostics, ``"us:count us:count ..."`` in increasing us, which ``bench`` parses and
    subtracts between two snapshots to get the percentiles of any window.
    """

    def __init__(self) -> None:
        self.counts = {}
        self.total = 0

    def add_ns(self, duration_ns: int) -> None:
        us = duration_ns // 1000
        key = us if us < 100 else us - us % bin_width(us)
        counts = self.counts
        counts[key] = counts.get(key, 0) + 1
        self.total += 1

    def text(self) -> str:
        return ' '.join(f'{k}:{n}' for k, n in sorted(self.counts.items()))


def bin_width(us: int) -> int:
    """Width in us of :class:`MicrosecondHistogram`'s bin holding ``us``."""
    return 1 if us < 100 else 10 if us < 1000 else 100 if us < 10000 else 1000
