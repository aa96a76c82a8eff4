"""Statistics of a periodic loop's timing (ROS-free): periods, lateness, percentiles."""
import numpy as np


class PeriodStats:
    """Keeps the last ``capacity`` values (for example loop periods in s) in a ring buffer.

    ``summary()`` gives count, p50, p99 and max of the values kept.
    """

    def __init__(self, capacity=10000):
        self._values = np.zeros(capacity)
        self._next = 0
        self._filled = 0
        self.count = 0

    def add(self, value):
        self._values[self._next] = value
        self._next = (self._next + 1) % len(self._values)
        self._filled = min(self._filled + 1, len(self._values))
        self.count += 1

    def summary(self):
        """{'count', 'p50', 'p99', 'max'} over the kept values (NaN when empty)."""
        if not self._filled:
            return {'count': 0, 'p50': float('nan'), 'p99': float('nan'), 'max': float('nan')}
        kept = self._values[:self._filled]
        p50, p99 = _percentiles(kept, (0.50, 0.99))
        return {'count': self.count, 'p50': float(p50), 'p99': float(p99), 'max': float(kept.max())}


def _percentiles(values, quantiles):
    """np.percentile's default (linear interpolation) of ``values`` at ``quantiles`` (0..1),
    from one np.partition: ~5x cheaper than np.percentile on 10000 values (0.1 ms instead
    of 0.5 ms on this machine), which matters in a 1 ms loop."""
    n = len(values)
    positions = [q * (n - 1) for q in quantiles]
    ranks = sorted({int(np.floor(p)) for p in positions} | {int(np.ceil(p)) for p in positions})
    ordered = np.partition(values, ranks)
    result = []
    for position in positions:
        lo, hi = int(np.floor(position)), int(np.ceil(position))
        result.append(ordered[lo] + (position - lo) * (ordered[hi] - ordered[lo]))
    return result
