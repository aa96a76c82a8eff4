"""A node's main(): rclpy started with the project's DDS profile, the node built, spun until
a stop is requested, and shut down in order (:func:`run`); the executor and the spin loop.
"""
import os
import sys
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from . import stop_signals
from .dds_profile import use_project_dds_profile
from .node_parameters import check_params_files, unused_overrides
from .params import ConfigError
from .realtime import EXECUTORS


def make_executor(name: str) -> rclpy.executors.Executor:
    """The executor named by the ``executor`` parameter: ``events`` (rclpy's
    EventsExecutor, lower latency) or ``single_threaded``."""
    if name == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    if name == 'single_threaded':
        return rclpy.executors.SingleThreadedExecutor()
    raise ConfigError(f'parameter "executor" = {name!r}: must be one of ' + ', '.join(EXECUTORS))


def freeze_garbage() -> None:
    """Collect once, then move every object that exists into the permanent generation.

    What exists once a node is built lives as long as the node (rclpy's and numpy's
    objects, the node's own): left in the collector's generations, each full pass scans
    them all, a stall of a period or more at the sample rate (docs/performance.md).
    Called by :func:`run` before the node spins.
    """
    import gc
    gc.collect()
    gc.freeze()


def running(context: Context) -> bool:
    """True while the node should go on: its context is up and no stop was requested
    (SIGINT, SIGTERM: :mod:`pneumatic_common.stop_signals`). A node's own loop tests this
    between two steps."""
    request = stop_signals.stop_request()
    return context.ok() and not (request is not None and request.requested)


def spin(executor: rclpy.executors.Executor, context: Context) -> None:
    """Serve callbacks until the context shuts down or a stop is requested.

    A loop of ``spin_once`` rather than ``executor.spin()``: rclpy 7.1.6's EventsExecutor
    fires timers in ``spin_once`` but not in ``spin()`` (docs/performance.md); for the
    SingleThreadedExecutor the loop is what ``spin()`` does.
    """
    while running(context):
        try:
            executor.spin_once(timeout_sec=0.5)
        except (RuntimeError, ExternalShutdownException):
            if context.ok():
                raise
            break  # the context shut down while the executor was waiting


#: Environment variable: when set, the node's spin runs under cProfile, timed by the CPU
#: time of its thread (not wall time: waiting is not counted), and the profile is written
#: at exit to this file if it ends in .prof, else to <this directory>/<node name>.prof
#: (``python -m pstats FILE``; ``bench --profile`` sets it).
PROFILE_VARIABLE = 'PNEUMATIC_PROFILE'


def _profile_path(node):
    from pathlib import Path
    path = Path(os.environ[PROFILE_VARIABLE])
    if path.suffix == '.prof':
        return path
    path.mkdir(parents=True, exist_ok=True)
    return path / f'{node.get_name()}.prof'


def _start_profiler():
    if not os.environ.get(PROFILE_VARIABLE):
        return None
    import cProfile
    import time
    profiler = cProfile.Profile(time.thread_time)
    profiler.enable()
    return profiler


def _init(name, args):
    """rclpy.init without rclpy's signal handlers, with the project's Fast DDS profile
    (:mod:`pneumatic_common.dds_profile`); a message and exit code 2 on bad ROS arguments
    (None when it worked)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    use_project_dds_profile()
    try:
        check_params_files(sys.argv if args is None else args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except ConfigError as exc:
        print(f'[FATAL] {name}: {exc}', file=sys.stderr)
        return 2
    except _rclpy.RCLError as exc:        # an argument rcl cannot parse (-p x, ...)
        print(f'[FATAL] {name}: bad ROS arguments: {str(exc).splitlines()[0]}',
              file=sys.stderr)
        return 2
    return None


def _waker(node, executor):
    """A callable that ends ``executor``'s current wait, for another thread to call."""
    if isinstance(executor, rclpy.executors.Executor):
        # Its wake() only has the wait set rebuilt; a guard condition with a callback is
        # work, and spin_once returns after it.
        return node.create_guard_condition(lambda: None).trigger
    return executor.wake          # the EventsExecutor takes no guard conditions


def run(node_class: type[Node], args: list[str] | None = None,
        executor_class: Callable[[], rclpy.executors.Executor] | None = None) -> int:
    """``main()`` of every node: init, construct, spin until stopped, clean exit.

    SIGINT and SIGTERM only request the stop (:mod:`pneumatic_common.stop_signals`): the
    node is built whole even when one comes meanwhile, the spin ends between two
    callbacks, and then, in this order and with the context still valid, the node's
    ``shutdown()`` (once), the executor's shutdown, ``destroy_node`` and the context's
    shutdown; the exit code is the node's ``exit_code`` (0 unless it failed).

    A bad ``--params-file`` or ROS argument, or a ConfigError at construction (a bad
    parameter), stops the process with exit code 2 and a one-line message naming the
    file or parameter. A parameter given that the node does not have is named in a
    warning. The executor is the node's ``executor`` parameter when it has one; a node
    with a ``spin(executor)`` method runs its own loop, testing :func:`running`.
    """
    stop = stop_signals.take_over()
    name = getattr(node_class, 'node_name', node_class.__name__)
    code = _init(name, args)
    if code is not None:
        return code
    try:
        node = node_class()
    except ConfigError as exc:
        print(f'[FATAL] {name}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except ExternalShutdownException:
        rclpy.try_shutdown()
        return 0
    except Exception:
        # The node's own code shut the context down while it was being built.
        if rclpy.ok():
            raise
        return 0
    for unused in unused_overrides(node):
        node.get_logger().warn(f'parameter "{unused}" was given but {node.get_name()} has '
                               'no such parameter: ignored')
    try:
        if executor_class is not None:
            executor = executor_class()
        elif node.has_parameter('executor'):
            executor = make_executor(node.get_parameter('executor').value)
        else:
            executor = rclpy.executors.SingleThreadedExecutor()
    except ConfigError as exc:
        print(f'[FATAL] {name}: {exc}', file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    executor.add_node(node)
    wake = _waker(node, executor)
    stop.add_waker(wake)
    freeze_garbage()
    profiler = _start_profiler()
    try:
        if stop.requested:
            pass                  # the signal came while the node was being built
        elif hasattr(node, 'spin'):
            node.spin(executor)
        else:
            spin(executor, node.context)
    except ExternalShutdownException:
        pass                      # the node's own code shut the context down
    finally:
        stop.remove_waker(wake)
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(_profile_path(node))
        node.shutdown() if hasattr(node, 'shutdown') else None
        executor.shutdown(timeout_sec=0.0) if hasattr(executor, 'shutdown') else None
        node.destroy_node()
        rclpy.try_shutdown()
    return getattr(node, 'exit_code', 0)
