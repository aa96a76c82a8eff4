"""Fixtures for the ROS integration tests (see ros_harness.py)."""
import pytest

from ros_harness import NodeProcess, RosContext, acquire_domain


@pytest.fixture
def ros_domain():
    """A ROS domain id held by this test alone."""
    domain, lock = acquire_domain()
    yield domain
    lock.close()


@pytest.fixture
def ros(ros_domain):
    """An rclpy context + node + executor for the test process, in the test's domain."""
    context = RosContext(ros_domain)
    yield context
    context.close()


@pytest.fixture
def launch(ros_domain, tmp_path):
    """launch(package, executable, *args) -> NodeProcess; all are stopped at teardown."""
    started = []

    def start(package, name, *args):
        process = NodeProcess(package, name, list(args), ros_domain, tmp_path)
        started.append(process)
        return process

    yield start
    for process in reversed(started):
        process.stop()
