"""Starting and stopping node processes without a launch system (ROS-free).

launch and launch_ros are not available as wheels, so ``compare``, ``bench`` and the tests
start the installed executables themselves: found through the ament index like
``ros2 run`` (``<prefix>/lib/<package>/<executable>``), each with its own log file, and
stopped together, SIGINT first and SIGKILL after a grace period, whatever happens. A node
process gets SIGTERM when the process that started it dies, however it dies (kill -9
included: Linux's parent-death signal), so no node outlives ``compare`` or ``bench``: its
environment names the starter (``PNEUMATIC_PARENT_PID``) and the node arms the signal
itself (:func:`pneumatic_common.stop_signals.arm_parent_death`, from ``take_over``), so
no code runs in the child between fork and exec. The signal comes when the *thread* that
started the node ends: start nodes from a thread that outlives them (the main thread).
"""
import os
import signal
import subprocess
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

from pneumatic_common.stop_signals import PARENT_PID_VARIABLE


def executable(package: str, name: str) -> str:
    """Path of ``<prefix>/lib/<package>/<name>`` for the first prefix on AMENT_PREFIX_PATH
    that has ``package`` in its ament index."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        marker = Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', package)
        if prefix and marker.is_file():
            path = Path(prefix, 'lib', package, name)
            if path.is_file() and os.access(path, os.X_OK):
                return str(path)
            raise FileNotFoundError(f'package {package} has no executable {name}')
    raise FileNotFoundError(f'package {package} is not installed (run make setup)')


def ros_environment(domain: int | None = None,
                    base: Mapping[str, str] | None = None) -> dict[str, str]:
    """A copy of the environment with DDS discovery on localhost and, if given, the domain."""
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    return env


class NodeProcess:
    """One node process, its stdout and stderr in ``log_path``.

    :param command: argv (use :func:`executable` for the first element).
    :param env: environment (see :func:`ros_environment`; None: this process's), with
        :data:`PARENT_PID_VARIABLE` added: the node stops when this process dies.
    :param log_path: file for the process's output.
    """

    def __init__(self, command: list[str], env: dict[str, str] | None,
                 log_path: str | os.PathLike) -> None:
        self.command = list(command)
        self.name = Path(self.command[0]).name
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ if env is None else env)
        env[PARENT_PID_VARIABLE] = str(os.getpid())
        self._log = open(self.log_path, 'w')
        self.process = subprocess.Popen(self.command, env=env, stdout=self._log,
                                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                        start_new_session=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    def poll(self) -> int | None:
        return self.process.poll()

    def wait(self, timeout: float) -> int:
        """Exit code, waiting up to ``timeout`` s (raises subprocess.TimeoutExpired)."""
        return self.process.wait(timeout)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig`` and wait; SIGKILL after ``timeout`` s. Returns the exit code."""
        if self.process.poll() is None:
            try:
                self.process.send_signal(sig)
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if not self._log.closed:
            self._log.close()
        return self.process.returncode

    def output(self) -> str:
        """Everything the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')


class ProcessGroup:
    """Node processes that are stopped together: use as a context manager.

    Leaving the ``with`` block, normally or by an exception (Ctrl-C included), stops every
    process still running, last started first.
    """

    def __init__(self, env: dict[str, str] | None, log_dir: str | os.PathLike) -> None:
        self.env = env
        self.log_dir = Path(log_dir)
        self.processes = []

    def start(self, package: str, name: str, *args: str,
              log_name: str | None = None) -> NodeProcess:
        """Start ``package``'s executable ``name`` with ``args``; returns the NodeProcess."""
        log = self.log_dir / f'{log_name or name}.log'
        process = NodeProcess([executable(package, name), *args], self.env, log)
        self.processes.append(process)
        return process

    def stop_all(self, timeout: float = 10.0) -> None:
        for process in reversed(self.processes):
            process.stop(timeout=timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()
        return False


def wait_any(processes: Iterable[NodeProcess], timeout: float,
             poll_period: float = 0.05) -> NodeProcess | None:
    """Wait until one of ``processes`` exits; returns it, or None after ``timeout`` s.

    (A child's exit is not an event Python can select on portably; polling its status is the
    way ``subprocess`` itself waits.)
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for process in processes:
            if process.poll() is not None:
                return process
        time.sleep(poll_period)
    return None
