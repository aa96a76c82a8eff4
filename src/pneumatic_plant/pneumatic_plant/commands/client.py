"""What every shell command shares: a short-lived rclpy node, one service call with a
deadline, one line of result and an exit code.

Arguments after ``--ros-args`` go to rclpy (``-r __ns:=/axis2`` puts the command in the
namespace of a second axis); ``-n/--namespace`` does the same without ROS syntax. Service
and node names given relative (``estop``, ``driver_node``) resolve in that namespace.
"""
import argparse
import os
import sys
import time
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.utilities import remove_ros_args

from pneumatic_common.dds_profile import use_project_dds_profile

EXIT_OK = 0           # done
EXIT_REFUSED = 1      # the node answered and refused (or failed)
EXIT_USAGE = 2        # bad command line
EXIT_UNREACHABLE = 3  # no such service, or no answer, within the timeout

DEFAULT_TIMEOUT = 10.0   # s: discovery of a new participant on a busy machine takes seconds


class CommandError(Exception):
    """A failure to report as one line; ``code`` is the exit code."""

    def __init__(self, message: str, code: int = EXIT_REFUSED):
        super().__init__(message)
        self.code = code


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    """An ArgumentParser with the options every command has (--namespace, --timeout)."""
    p = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog='ROS arguments go after --ros-args (e.g. --ros-args -r __ns:=/axis2). Exit '
               'codes: 0 done, 1 refused by the node, 2 bad usage, 3 no answer in time.')
    p.add_argument('-n', '--namespace', default=None,
                   help='namespace of the axis (e.g. /axis2); default: the ROS namespace')
    p.add_argument('-t', '--timeout', type=float, default=DEFAULT_TIMEOUT, metavar='S',
                   help=f'seconds to wait for the service and its answer '
                        f'(default {DEFAULT_TIMEOUT:g})')
    return p


class Session:
    """An rclpy context and node for one command; use as a context manager."""

    def __init__(self, prog: str, ros_args: Sequence[str], namespace: Optional[str],
                 timeout: float):
        self.prog = prog
        self.deadline = time.monotonic() + timeout
        self.timeout = timeout
        self.context = rclpy.Context()
        use_project_dds_profile()
        rclpy.init(args=list(ros_args), context=self.context)
        kwargs = {'namespace': namespace} if namespace else {}
        self.node = rclpy.create_node(f'{prog}_{os.getpid()}', context=self.context,
                                      start_parameter_services=False, **kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        return False

    def resolve(self, name: str) -> str:
        """The fully qualified name of service ``name`` in this command's namespace."""
        return self.node.resolve_service_name(name)

    def remaining(self) -> float:
        return max(0.0, self.deadline - time.monotonic())

    def call(self, srv_type, name: str, request):
        """Call service ``name`` once; CommandError(EXIT_UNREACHABLE) if it does not exist
        or does not answer before the deadline."""
        resolved = self.resolve(name)
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=self.remaining()):
                raise CommandError(
                    f'no service {resolved} within {self.timeout:g} s: is the node running, '
                    f'in ROS_DOMAIN_ID {os.environ.get("ROS_DOMAIN_ID", "0")} and this '
                    'namespace (--namespace, or --ros-args -r __ns:=...)?', EXIT_UNREACHABLE)
            future = client.call_async(request)
            self.spin_until(future.done)
            if not future.done():
                raise CommandError(f'{resolved} did not answer within {self.timeout:g} s',
                                   EXIT_UNREACHABLE)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def spin_until(self, predicate: Callable[[], bool], timeout: Optional[float] = None):
        """Serve callbacks until ``predicate()``, ``timeout`` s pass or the deadline."""
        end = self.deadline if timeout is None else min(self.deadline,
                                                        time.monotonic() + timeout)
        while not predicate() and time.monotonic() < end and self.context.ok():
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))


def main_of(prog: str, description: str, add_arguments: Callable, action: Callable,
            args: Optional[Sequence[str]] = None) -> int:
    """Parse, run ``action(session, options) -> line``, print the line; the exit code.

    ``add_arguments(parser)`` adds the command's own arguments. ``action`` raises
    :class:`CommandError` for a one-line failure.
    """
    argv = list(sys.argv[1:] if args is None else args)
    p = parser(prog, description)
    add_arguments(p)
    try:
        own = remove_ros_args(['_'] + argv)[1:]
    except _rclpy.UnknownROSArgsError as exc:
        p.error(f'unknown ROS arguments {exc} (options of {prog} go before --ros-args)')
    except _rclpy.RCLInvalidROSArgsError as exc:
        p.error(f'bad ROS arguments: {str(exc).split(", at ")[0]}')
    options = p.parse_args(own)   # exits 2 on bad usage
    if options.timeout <= 0.0:
        p.error('--timeout must be > 0')
    try:
        with Session(prog, ['_'] + argv, options.namespace, options.timeout) as session:
            line = action(session, options)
    except _rclpy.RCLError as exc:    # ROS arguments rcl cannot parse
        print(f'{prog}: bad ROS arguments: {str(exc).splitlines()[0]}', file=sys.stderr)
        return EXIT_USAGE
    except CommandError as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        print(f'{prog}: interrupted', file=sys.stderr)
        return 130
    except rclpy.exceptions.InvalidNamespaceException as exc:
        print(f'{prog}: bad namespace: {exc}', file=sys.stderr)
        return EXIT_USAGE
    print(f'{prog}: {line}', flush=True)
    return EXIT_OK
