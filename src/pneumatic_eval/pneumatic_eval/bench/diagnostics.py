"""bench's ear: an rclpy node in the bench's process that keeps every /diagnostics status.

The bench listens to nothing else (a few messages per second), so what it measures is
what the nodes report about themselves (plant_node's histograms and counters, the
controller's and the evaluator's counters).
"""
import math
import threading
import time


class DiagnosticsWatcher:
    """An rclpy node in this process that keeps every status on /diagnostics with its
    receive time (monotonic s), spun in a background thread; waits are on a Condition."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from pneumatic_common import contract
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bench_watcher', context=self.context)
        self.condition = threading.Condition()
        self.history = []                 # (received s, node prefix, {key: value})
        self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                      self._on_diagnostics, 100)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - the context shuts down under us at close
                if self.context.ok():
                    raise

    def _on_diagnostics(self, msg):
        now = time.monotonic()
        with self.condition:
            for status in msg.status:
                node = status.name.split(':')[0]
                self.history.append((now, node, {kv.key: kv.value for kv in status.values}))
            self.condition.notify_all()

    def clear(self):
        with self.condition:
            self.history.clear()

    def latest(self, node, before=math.inf):
        """(time, values) of ``node``'s latest status received before ``before``."""
        with self.condition:
            for t, name, values in reversed(self.history):
                if name == node and t <= before:
                    return t, values
        return None

    def wait_for(self, predicate, timeout, check=None):
        """Wait until ``predicate(history)`` returns a value (not None); returns it.
        ``check()`` runs between waits (for example to notice a node that died)."""
        deadline = time.monotonic() + timeout
        with self.condition:
            while True:
                result = predicate(self.history)
                if result is not None:
                    return result
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self.condition.wait(min(remaining, 0.5))
                if check is not None:
                    self.condition.release()
                    try:
                        check()
                    finally:
                        self.condition.acquire()

    def close(self):
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def first_after(history, node, after, condition=lambda values: True):
    """(time, values) of ``node``'s first status in ``history`` received at or after
    ``after`` (monotonic s) for which ``condition(values)`` holds; None if there is none."""
    for t, name, values in history:
        if name == node and t >= after and condition(values):
            return t, values
    return None
