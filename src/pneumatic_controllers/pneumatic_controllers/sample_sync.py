"""Joining the parts of a sample by stamp, for the controller nodes (ROS-free).

A sample is three messages with one stamp (``state``, ``chamber_1/pressure``,
``chamber_2/pressure``) that may arrive in any order, interleaved with other samples'.
:class:`SampleSync` keeps the parts by stamp and hands out a sample only when all three
parts of that one stamp are in and the reference covers it, so a control law never sees a
mix of two samples. It also remembers the commands already computed, so a sample the plant
re-sends (lockstep) is answered with the same command without running the law again.

Rules, in stamp order:

* a sample is handed out once: complete, covered by the reference, newer than the last
  one answered;
* handing out sample s drops every older sample still waiting (incomplete or uncovered):
  the controller has moved on (``superseded``);
* incomplete samples expire oldest first: the oldest waiting sample is dropped when its
  first part came more than ``sync_timeout`` s (wall clock) ago, it is incomplete, and a
  newer sample has begun to arrive (``sync_timeouts``), then the next oldest, and so on,
  up to the first that is within its time or complete (an incomplete sample behind that
  one waits until an answer supersedes it). In realtime the plant has moved on; in
  lockstep no newer sample comes before this one is answered, so a slow part only delays
  the answer (the plant re-sends the sample);
* a part of an answered sample is a repeat: for its state part the cached command is
  returned to be published again (``repeats``);
* a part older than the last answered sample and not in the cache is ``late``, dropped;
* a stamp more than ``restart_gap`` s before the last answered one means the plant started
  again from an earlier time: everything is forgotten (``restarts``) and the caller resets
  its law.

Cost: every call is O(1) per part in the steady state (one sample waiting at a time), and
stays proportional to the samples concerned when the controller falls behind, so falling
behind does not make each part dearer: no call scans every waiting sample.
"""
import bisect
from collections import OrderedDict
from dataclasses import dataclass

from pneumatic_common.contract import SAMPLE_ROLES

#: The parts of a sample, by their contract roles: 'state', 'pressure_1', 'pressure_2'.
PARTS = SAMPLE_ROLES


@dataclass
class SyncCounters:
    parts_received: int = 0
    repeats: int = 0          # state parts of samples already answered (command re-sent)
    late: int = 0             # parts older than the last answered sample
    sync_timeouts: int = 0    # incomplete samples dropped after sync_timeout
    superseded: int = 0       # older samples dropped when a newer one was answered
    overflow: int = 0         # waiting samples dropped because too many were waiting
    restarts: int = 0         # the stamps jumped back by more than restart_gap


class SampleSync:
    """Parts by stamp (integer ns); see the module docstring.

    :param sync_timeout: s of wall clock an incomplete sample may wait for its other parts.
    :param restart_gap: s; a stamp this far before the last answered one is a restart.
    :param cache_size: answered commands remembered for repeats.
    :param max_waiting: samples waiting at most (the oldest is dropped beyond).
    """

    def __init__(self, sync_timeout, restart_gap, cache_size=64, max_waiting=100):
        self.sync_timeout = float(sync_timeout)
        self.restart_gap_ns = int(restart_gap * 1e9)
        self.cache_size = cache_size
        self.max_waiting = max_waiting
        self.counters = SyncCounters()
        self.clear()

    def clear(self):
        """Forget waiting parts, answered commands and the last answered stamp."""
        self._waiting = {}          # stamp -> {part: value}
        self._first_seen = {}       # stamp -> wall time s of its first part
        self._stamps = []           # sorted stamps of _waiting
        self._complete = set()      # stamps of _waiting with every part in
        self._answered = OrderedDict()
        self.last_answered = None

    def offer(self, stamp_ns, part, value, now):
        """Store one part received at wall time ``now`` (s).

        Returns ('repeat', voltage) for the state part of an answered sample,
        ('restart', None) when the stamps jumped back (the sync was cleared and the part
        stored), else (None, None).
        """
        self.counters.parts_received += 1
        if stamp_ns in self._answered:
            if part == 'state':
                self.counters.repeats += 1
                return 'repeat', self._answered[stamp_ns]
            return None, None
        event = None
        if self.last_answered is not None and stamp_ns <= self.last_answered:
            if self.last_answered - stamp_ns > self.restart_gap_ns:
                self.counters.restarts += 1
                self.clear()
                event = 'restart'
            else:
                self.counters.late += 1
                return None, None
        parts = self._waiting.get(stamp_ns)
        if parts is None:
            parts = self._waiting[stamp_ns] = {}
            self._first_seen[stamp_ns] = now
            if not self._stamps or stamp_ns > self._stamps[-1]:
                self._stamps.append(stamp_ns)
            else:
                bisect.insort(self._stamps, stamp_ns)
            if len(self._stamps) > self.max_waiting:
                self.counters.overflow += 1
                self._drop_oldest(1)
        parts[part] = value
        if len(parts) == len(PARTS):
            self._complete.add(stamp_ns)
        return event, None

    def expire(self, now):
        """Drop incomplete samples that waited more than ``sync_timeout`` s while a newer
        one is waiting, oldest first; returns how many."""
        stamps, count = self._stamps, 0
        while count < len(stamps) - 1:
            stamp = stamps[count]
            if now - self._first_seen[stamp] <= self.sync_timeout:
                break
            if stamp in self._complete:   # complete, waiting for the reference: kept
                break
            count += 1
        if count:
            self._drop_oldest(count)
            self.counters.sync_timeouts += count
        return count

    def take_ready(self, covered):
        """[(stamp, {part: value})] to answer now, oldest first; ``covered(stamp)`` tells
        whether the reference covers a stamp. Older waiting samples are dropped."""
        if not self._complete:
            return []
        ready = sorted(s for s in self._complete if covered(s))
        if not ready:
            return []
        taken = [(s, self._waiting[s]) for s in ready]
        older = bisect.bisect_right(self._stamps, ready[-1])
        self.counters.superseded += older - len(ready)
        self._drop_oldest(older)
        return taken

    def answered(self, stamp_ns, voltage):
        """Record the command computed for ``stamp_ns``."""
        self._answered[stamp_ns] = voltage
        while len(self._answered) > self.cache_size:
            self._answered.popitem(last=False)
        if self.last_answered is None or stamp_ns > self.last_answered:
            self.last_answered = stamp_ns

    def is_complete(self, stamp_ns):
        """True when every part of the waiting sample ``stamp_ns`` is in."""
        return stamp_ns in self._complete

    def has_complete(self):
        """True when a sample with every part in is waiting (for the reference)."""
        return bool(self._complete)

    def waiting(self):
        """Stamps waiting, oldest first."""
        return list(self._stamps)

    def oldest_waiting(self):
        """The oldest stamp waiting, or None."""
        return self._stamps[0] if self._stamps else None

    def newest_waiting(self):
        """The newest stamp waiting, or None."""
        return self._stamps[-1] if self._stamps else None

    def _drop_oldest(self, count):
        for stamp in self._stamps[:count]:
            del self._waiting[stamp]
            del self._first_seen[stamp]
            self._complete.discard(stamp)
        del self._stamps[:count]
