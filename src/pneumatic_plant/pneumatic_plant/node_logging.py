"""Logging a line at a severity chosen at run time, for rclpy loggers."""


def log(logger, level: str, text: str) -> None:
    """``text`` at ``level`` ('error', 'warn' or anything else for info) on an rclpy logger.

    One call site per severity: rclpy refuses to log one call site at two severities.
    """
    if level == 'error':
        logger.error(text)
    elif level == 'warn':
        logger.warn(text)
    else:
        logger.info(text)
