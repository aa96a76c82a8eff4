"""Counting the messages a subscription never received, from the publishers' sequence numbers.

Every DDS writer numbers its samples 1, 2, 3, ... and the middleware hands each taken message
over with that ``publication_sequence_number``. A reliable reader that fell further behind
than the writer's history (contract.SAMPLE_HISTORY_DEPTH) is told by the writer that the
oldest samples are gone and skips them; a reader whose own history overflowed drops them:
either way the numbers the recorder sees jump. :class:`SequenceGaps` counts those jumps, so a
recorder knows exactly how many messages of a topic were published and never reached it.

The message information carries no writer identity, so the count is exact while the topic
has one writer at a time (the contract's case: one plant, one controller). A number that
does not exceed the last one is a new writer (a restarted plant starts again at 1); a take
during which more than one writer is matched is not counted (their numbers interleave) and
is itself counted in ``uncounted`` and ends the chain: the next countable number starts a
new one (it may be either writer's), so an overlap never counts a gap it cannot see.
"""

#: rmw's RMW_MESSAGE_INFO_SEQUENCE_NUMBER_UNSUPPORTED: an RMW that does not number samples.
UNSUPPORTED = 2 ** 64 - 1


class SequenceGaps:
    """Messages lost on one topic: ``lost``, ``writers`` seen one after the other, and
    ``uncounted`` messages taken while several writers were matched."""

    def __init__(self) -> None:
        self.lost = 0
        self.writers = 0
        self.uncounted = 0
        self._last = None

    def observe(self, sequence: int | None, countable: bool = True) -> int:
        """Account one received message's publication sequence number; returns the messages
        found lost just before it. ``countable`` False (several writers matched) or
        ``sequence`` None (an RMW that does not number its samples): nothing is counted."""
        if sequence is None or sequence == UNSUPPORTED or not countable:
            self.uncounted += 1
            self._last = None
            return 0
        last, self._last = self._last, sequence
        if last is None or sequence <= last:
            self.writers += 1
            return 0
        gap = sequence - last - 1
        self.lost += gap
        return gap
