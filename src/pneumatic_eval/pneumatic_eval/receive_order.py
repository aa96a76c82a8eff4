"""The evaluator's takes, ROS-free: messages taken from several polled subscriptions are
handed on in the order the middleware received them, across topics, and the recorder's lag
and losses are counted.

A take hands on the messages received up to RECEIVE_ORDER_WINDOW_NS before it and holds the
newer ones for the next take (:attr:`ReceiveOrder.held`): a message taken later can have been
received earlier than one already taken from another subscription.
"""
import bisect
import time
from operator import itemgetter
from typing import Callable

#: ns: a take hands on the messages received up to this long before it and holds the
#: newer ones for the next take, so that the bag is in receive order across topics. (The
#: middleware stamps a message some time before it can be taken; the window is over ten
#: times the longest such delay seen under load, docs/performance.md.)
RECEIVE_ORDER_WINDOW_NS = 5_000_000
#: The role whose losses and lag are not counted (several writers: its sequence numbers have gaps).
UNCOUNTED_ROLE = 'diagnostics'


class ReceiveOrder:
    """The messages taken and not yet handed on, and the longest lag of a take."""

    def __init__(self):
        self.held: list = []          # (receive time ns, role, bytes) for the next take
        self.max_lag_ns: int = 0      # ns, the longest lag of a take (PolledSubscription.lag_ns)

    def take(self, subscriptions: dict, write: Callable[[str, bytes, int], None],
             final: bool = False) -> None:
        """Take the messages waiting in ``subscriptions`` ({role: PolledSubscription}) and call
        ``write(role, data, received_ns)`` for each, in the order they were received: all of
        them if ``final``, else those received RECEIVE_ORDER_WINDOW_NS before now or earlier.

        Taken messages stay in :attr:`held` until written (an exception or a signal in
        between loses none of them)."""
        held = self.held
        for role, sub in subscriptions.items():
            if sub.take(held, role) and role != UNCOUNTED_ROLE and sub.lag_ns > self.max_lag_ns:
                self.max_lag_ns = sub.lag_ns
        held.sort(key=itemgetter(0))
        ready = len(held)
        if not final:
            cutoff = time.time_ns() - RECEIVE_ORDER_WINDOW_NS
            ready = bisect.bisect_right(held, cutoff, key=itemgetter(0))
        written = 0
        try:
            for received_ns, role, data in held[:ready]:
                write(role, data, received_ns)
                written += 1
        finally:
            del held[:written]


def lost_messages(subscriptions: dict, topics: dict) -> dict:
    """{topic: messages published and never received} for the subscriptions ({role:
    PolledSubscription}) that lost any (publication sequence gaps; /diagnostics, with several
    writers, left out). ``topics``: {role: resolved topic name}."""
    return {topics[role]: sub.gaps.lost for role, sub in subscriptions.items()
            if role != UNCOUNTED_ROLE and sub.gaps.lost}
