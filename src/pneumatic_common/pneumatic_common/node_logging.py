"""Logging for rclpy loggers: a line at a severity chosen at run time, and a throttle
decided before the logger is called."""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.impl.rcutils_logger import RcutilsLogger


def log(logger: RcutilsLogger, level: str, text: str) -> None:
    """``text`` at ``level`` ('error', 'warn' or anything else for info) on an rclpy logger.

    One call site per severity: rclpy refuses to log one call site at two severities.
    """
    if level == 'error':
        logger.error(text)
    elif level == 'warn':
        logger.warn(text)
    else:
        logger.info(text)


class LogThrottle:
    """At most one message per ``period`` s, decided before the logger is called.

    rclpy's ``throttle_duration_sec`` still costs most of a 1 kHz period per call when it
    suppresses the message (docs/performance.md); a 1 kHz path must not pay that. Use as
    ``if throttle.ready(): node.get_logger().warn(...)``.
    """

    def __init__(self, period: float = 5.0) -> None:
        self.period = period
        self._next = 0.0

    def ready(self) -> bool:
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period
        return True
