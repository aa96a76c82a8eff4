"""A raw subscription that no executor serves: its messages wait until the node takes them.

For a recorder, which needs every message but not the moment it arrives. Messages wait in
the subscription's history (its QoS depth: interfaces.SAMPLE_HISTORY_DEPTH, 10 s at 1 kHz)
until :meth:`PolledSubscription.take` takes them all, in order, each with the time the
middleware received it. Taken this way a message costs ~17 us of CPU here, against ~41 us
through an EventsExecutor callback (3 topics at 1 kHz from another process;
docs/performance.md), and the process wakes once per take instead of once per message.

It is the node's own subscription (listed in the graph under the node, with the node's
remappings and namespace), with rclpy's default QoS event handlers (a publisher that
offers an incompatible QoS, or another type, is warned about as for any subscription). rclpy has no public call for a subscription that its executor
does not see, so it is made through rclpy's implementation layer
(``rclpy.impl.implementation_singleton``, which rclpy's own EventsExecutor module uses),
the way :meth:`rclpy.node.Node.create_subscription` makes its handle.
"""
import time

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.type_support import check_is_valid_msg_type


class PolledSubscription:
    """Subscription of ``node`` to ``topic`` (``msg_type``, ``qos``: an rclpy QoSProfile),
    taken as serialized bytes."""

    def __init__(self, node, msg_type, topic, qos):
        check_is_valid_msg_type(msg_type)      # loads the type support
        with node.handle:
            self._handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                               qos.get_c_qos_profile())
        self._msg_type = msg_type
        self.topic_name = self._handle.get_topic_name()
        self._node = node
        self._event_handlers = SubscriptionEventCallbacks().create_event_handlers(
            node.default_callback_group, self._handle, self.topic_name)
        for handler in self._event_handlers:
            node.add_waitable(handler)

    def take(self, into, tag=None):
        """Append every message waiting to the list ``into``, oldest first, as
        (receive time in ns, ``tag``, bytes); returns how many.

        Each goes into ``into`` the moment it is taken, so nothing taken is lost if the
        caller is interrupted. The receive time is the middleware's (system clock, as
        ``time.time_ns()``); an RMW that does not report one gets the time of the take.
        """
        count = 0
        with self._handle:
            while True:
                got = self._handle.take_message(self._msg_type, True)
                if got is None:
                    return count
                into.append((got[1].get('received_timestamp') or time.time_ns(), tag, got[0]))
                count += 1

    def publisher_count(self) -> int:
        """Publishers matched to this subscription (the reader's side of discovery)."""
        with self._handle:
            return self._handle.get_publisher_count()

    def destroy(self):
        for handler in self._event_handlers:
            self._node.remove_waitable(handler)
            handler.destroy()
        self._handle.destroy_when_not_in_use()
