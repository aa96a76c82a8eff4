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
        p50, p99 = np.percentile(kept, [50, 99])
        return {'count': self.count, 'p50': float(p50), 'p99': float(p99), 'max': float(kept.max())}
