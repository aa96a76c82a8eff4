"""Lockstep: no command before every expected subscriber can receive it.

A reliable volatile publisher sends only to the subscriptions it has itself matched, and a
subscriber may see the publisher before the publisher sees it: a command sent in between
never reaches that subscriber (a recorder), and in lockstep nothing sends it again
(docs/interfaces.md). ``controller.lockstep_command_subscribers`` is how many must be
matched (compare: 2, the plant and the recorder); 0 = no wait.
"""
from collections.abc import Callable


class CommandReaders:
    """Open once ``matched()`` (the publisher's matched subscriptions) reaches ``needed``,
    then for good; ``waits`` counts the times a complete sample was held back."""

    def __init__(self, needed: int, matched: Callable[[], int]) -> None:
        self.needed, self._matched = needed, matched
        self.open = needed == 0
        self.waits = 0

    def ready(self, sample_waiting: bool) -> bool:
        """True when commands may go out; ``sample_waiting``: a complete sample waits."""
        if not self.open and self._matched() >= self.needed:
            self.open = True
        elif not self.open and sample_waiting:
            self.waits += 1
        return self.open
