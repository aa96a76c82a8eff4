"""A raw subscription that no executor serves: its messages wait until the node takes them.

For a recorder, which needs every message but not the moment it arrives. Messages wait in
the subscription's history (its QoS depth: interfaces.SAMPLE_HISTORY_DEPTH, 10 s at 1 kHz)
until :meth:`PolledSubscription.take` takes them all, in order, each with the time the
middleware received it. Taken this way a message costs ~17 us of CPU here, against ~41 us
through an EventsExecutor callback (3 topics at 1 kHz from another process;
docs/performance.md), and the process wakes once per take instead of once per message.

It is the node's own subscription (listed in the graph under the node, with the node's
remappings and namespace). rclpy has no public call for a subscription that its executor
does not see, so it is made through rclpy's implementation layer
(``rclpy.impl.implementation_singleton``, which rclpy's own EventsExecutor module uses),
the way :meth:`rclpy.node.Node.create_subscription` makes its handle.
"""
import time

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

    def take(self):
        """Every message waiting, oldest first: [(bytes, receive time in ns)].

        The receive time is the middleware's (system clock, as ``time.time_ns()``); an RMW
        that does not report one gets the time of the take.
        """
        taken = []
        with self._handle:
            while True:
                got = self._handle.take_message(self._msg_type, True)
                if got is None:
                    return taken
                data, info = got
                taken.append((data, info.get('received_timestamp') or time.time_ns()))

    def destroy(self):
        self._handle.destroy_when_not_in_use()
