"""Harness for tests that run ROS 2 nodes over real topics.

Every test gets a ROS domain of its own (an exclusive lock on a domain id, so parallel runs
on this machine never share one) and DDS discovery limited to localhost. Nodes run as
separate processes from their installed executables, found through the ament index like
``ros2 run``; the test talks to them from an rclpy context bound to the same domain.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tools'))
from free_domain import acquire  # noqa: E402

TEST_DOMAINS = (101, 200)


def acquire_domain():
    """(domain_id, lock handle) for a domain no other run on this machine holds."""
    return acquire(*TEST_DOMAINS)


def node_environment(domain):
    """The environment for a node process in ``domain``, DDS on localhost only."""
    env = os.environ.copy()
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
    return env


def executable(package, name):
    """Path of ``<prefix>/lib/<package>/<name>`` found through AMENT_PREFIX_PATH."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        marker = Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', package)
        path = Path(prefix, 'lib', package, name)
        if marker.is_file() and path.is_file():
            return str(path)
    raise FileNotFoundError(f'{package}/{name} is not installed (run make setup)')


class NodeProcess:
    """One node process; its output goes to ``log_path``."""

    def __init__(self, package, name, args, domain, log_dir):
        self.name = name
        self.log_path = Path(log_dir) / f'{name}-{time.monotonic_ns()}.log'
        self._log = open(self.log_path, 'w')
        self.process = subprocess.Popen(
            [executable(package, name), *args], env=node_environment(domain),
            stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def wait(self, timeout):
        """Exit code, waiting up to ``timeout`` s (raises subprocess.TimeoutExpired)."""
        return self.process.wait(timeout)

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        """Send ``sig`` and wait; kill after ``timeout`` s. Returns the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        return self.process.returncode

    def output(self):
        self._log.flush()
        return self.log_path.read_text()


class RosContext:
    """An rclpy context, node and executor in ``domain`` for the test process itself."""

    def __init__(self, domain, name='test_harness'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout):
        """Spin until ``predicate()`` is true; returns False if ``timeout`` s pass first."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def close(self):
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
