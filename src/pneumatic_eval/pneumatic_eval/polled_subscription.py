"""A raw subscription that no executor serves: its messages wait until the node takes them.

For a recorder, which needs every message but not the moment it arrives. Messages wait in
the subscription's history (its QoS depth: contract.SAMPLE_HISTORY_DEPTH, 10 s at 1 kHz)
until :meth:`PolledSubscription.take` takes them all, in order, each with the time the
middleware received it. Taken this way a message costs less than half the CPU of an
EventsExecutor callback (docs/performance.md), and the process wakes once per take instead
of once per message.

It is the node's own subscription (listed in the graph under the node, with the node's
remappings and namespace), with rclpy's default QoS event handlers (a publisher that
offers an incompatible QoS, or another type, is warned about as for any subscription). rclpy has no public call for a subscription that its executor
does not see, so it is made through rclpy's implementation layer
(``rclpy.impl.implementation_singleton``, which rclpy's own EventsExecutor module uses),
the way :meth:`rclpy.node.Node.create_subscription` makes its handle.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.type_support import check_is_valid_msg_type

from .message_loss import SequenceGaps

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.qos import QoSProfile


class PolledSubscription:
    """Subscription of ``node`` to ``topic`` (``msg_type``, ``qos``: an rclpy QoSProfile),
    taken as serialized bytes."""

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        check_is_valid_msg_type(msg_type)      # loads the type support
        with node.handle:
            self._handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                               qos.get_c_qos_profile())
        self._msg_type = msg_type
        #: Messages published and never received (:mod:`pneumatic_eval.message_loss`).
        self.gaps = SequenceGaps()
        #: ns from the newest taken message's source timestamp to its take (the last take
        #: that found messages, the first one excepted: what waited for the node to start).
        self.lag_ns = 0
        self._started = False
        self._publishers = None        # publisher count at the last take
        self.topic_name = self._handle.get_topic_name()
        self._node = node
        self._event_handlers = SubscriptionEventCallbacks().create_event_handlers(
            node.default_callback_group, self._handle, self.topic_name)
        for handler in self._event_handlers:
            node.add_waitable(handler)

    def take(self, into: list[tuple[int, Any, bytes]], tag: Any = None) -> int:
        """Append every message waiting to the list ``into``, oldest first, as
        (receive time in ns, ``tag``, bytes); returns how many.

        Each goes into ``into`` the moment it is taken, so nothing taken is lost if the
        caller is interrupted. The receive time is the middleware's (system clock, as
        ``time.time_ns()``); an RMW that does not report one gets the time of the take.
        Gaps in the publishers' sequence numbers are counted in :attr:`gaps` (while one
        publisher is matched: :mod:`pneumatic_eval.message_loss`), and
        :attr:`lag_ns` is how old the newest message was when taken (not counted on the
        first take: the messages that came while the node started wait for it).
        """
        count = 0
        observe = self.gaps.observe
        source_ns = None
        with self._handle:
            publishers = self._handle.get_publisher_count()
            # One writer, and the same count as at the last take: numbers of one chain.
            countable = publishers <= 1 and publishers == self._publishers
            self._publishers = publishers
            while True:
                got = self._handle.take_message(self._msg_type, True)
                if got is None:
                    break
                info = got[1]
                into.append((info.get('received_timestamp') or time.time_ns(), tag, got[0]))
                observe(info.get('publication_sequence_number'), countable)
                source_ns = info.get('source_timestamp')
                count += 1
        if source_ns:
            if self._started:
                self.lag_ns = time.time_ns() - source_ns
            self._started = True
        return count

    def publisher_count(self) -> int:
        """Publishers matched to this subscription (the reader's side of discovery)."""
        with self._handle:
            return self._handle.get_publisher_count()

    def destroy(self) -> None:
        for handler in self._event_handlers:
            self._node.remove_waitable(handler)
            handler.destroy()
        self._handle.destroy_when_not_in_use()
