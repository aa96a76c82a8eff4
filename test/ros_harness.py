"""Harness for tests that run ROS 2 nodes over real topics.

Every test gets a ROS domain of its own (an exclusive lock on a domain id, so parallel runs
on this machine never share one) and DDS discovery limited to localhost. Nodes run as
separate processes from their installed executables, found through the ament index like
``ros2 run``; the test talks to them from an rclpy context bound to the same domain.
"""
import os
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tools'))
from free_domain import acquire  # noqa: E402

from pneumatic_eval.bench.load import BusyLoad  # noqa: E402
from pneumatic_eval.processes import NodeProcess as _NodeProcess  # noqa: E402
from pneumatic_eval.processes import executable, ros_environment  # noqa: E402,F401

TEST_DOMAINS = (101, 200)


def acquire_domain():
    """(domain_id, lock handle) for a domain no other run on this machine holds."""
    return acquire(*TEST_DOMAINS)


def node_environment(domain):
    """The environment for a node process in ``domain``, DDS on localhost only."""
    return ros_environment(domain)


class NodeProcess(_NodeProcess):
    """An installed node started in ``domain``, its output in ``log_dir``."""

    def __init__(self, package, name, args, domain, log_dir):
        super().__init__([executable(package, name), *args], ros_environment(domain),
                         Path(log_dir) / f'{name}-{time.monotonic_ns()}.log')


def busy_processes():
    """One process spinning on each core (normal priority, dying with the test process):
    a machine as a user's laptop. Stop it with :func:`stop_busy`."""
    return BusyLoad(os.cpu_count() or 1).start()


def stop_busy(load):
    load.stop()


def spin_until(executor, predicate, timeout):
    """Spin ``executor`` until ``predicate()`` is true; False if ``timeout`` s pass first."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


class RosContext:
    """An rclpy context, node and executor in ``domain`` for the test process itself."""

    def __init__(self, domain, name='test_harness'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients = {}

    def spin_until(self, predicate, timeout):
        """Spin until ``predicate()`` is true; returns False if ``timeout`` s pass first."""
        return spin_until(self.executor, predicate, timeout)

    def client(self, service_type, name):
        """The one client of service ``name`` in this test, created on first use.

        rmw_fastrtps sends a response only to a client whose response reader the server
        has matched, and waits at most 100 ms for that match; after it the response is
        lost (the server prints "failed to send response (timeout)"). A client made after
        its server, on a busy machine, can be matched later than that, and so can every
        new client. So a test makes its clients before it starts their server, and calls
        a service through its one client every time.
        """
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(service_type, name)
        return client

    def call(self, service_type, name, request, timeout):
        """The response of service ``name`` to ``request``, through :meth:`client`; fails
        the test if the service does not appear, or answer, within ``timeout`` s each."""
        client = self.client(service_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f'no service {name}'
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f'{name}: no answer in {timeout:g} s'
        return future.result()

    def close(self):
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def reference_trajectory(profile, points: int, spacing_ns: int = 1_000_000):
    """A trajectory_msgs/JointTrajectory of ``profile`` (``evaluate(t) -> (y, dy, ddy,
    dddy)``) at t = k * spacing_ns, k < points, stamped 0: the contract's reference (effort
    = jerk), as a test standing in for reference_node publishes it."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from pneumatic_common import contract
    msg = JointTrajectory(joint_names=[contract.JOINT_NAME])
    for k in range(points):
        y, dy, ddy, dddy = profile.evaluate(k * spacing_ns / 1e9)
        msg.points.append(JointTrajectoryPoint(
            positions=[y], velocities=[dy], accelerations=[ddy], effort=[dddy],
            time_from_start=Duration(sec=0, nanosec=k * spacing_ns)))
    return msg
