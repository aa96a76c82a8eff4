"""What every pneumatic_axis node shares: parameters from config/, and its main().

A node declares each parameter that the config files give for its name, with the file's
value as the default, so ``ros2 run`` with no arguments follows config/ and
``--ros-args --params-file F`` or ``-p name:=value`` override single values. A
:class:`ParameterBinding` turns the flat values into the node's validated core object (for
example a controller's gains) and swaps it in whole when a runtime change validates; a
rejected change names the parameter and keeps the old value.
"""
import os
import sys

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from . import stop_signals
from .dds_profile import use_project_dds_profile
from .params import ConfigError, load_parameters, read_file


def declare_config(node, extra=None, read_only=()):
    """Declare the node's parameters from config/ (plus ``extra`` defaults); return values.

    Types are dynamic so ``-p rate_hz:=500`` (an integer) is accepted for a float; the
    node's ``build`` function checks types and ranges and names what is wrong. Names in
    ``read_only`` can be set at start but not changed while the node runs.
    """
    defaults = dict(extra or {})
    # The config section is the node's canonical name (its class's ``node_name``), so a
    # node renamed with ``-r __node:=...`` still finds its settings.
    defaults.update(load_parameters(getattr(node, 'node_name', node.get_name())))
    values = {}
    for name, default in sorted(defaults.items()):
        if not node.has_parameter(name):
            descriptor = ParameterDescriptor(dynamic_typing=True, read_only=name in read_only)
            node.declare_parameter(name, default, descriptor)
        values[name] = node.get_parameter(name).value
    return values


class ParameterBinding:
    """The node's parameters, validated into one object by ``build(values) -> object``.

    :param node: the rclpy node.
    :param build: builds the core object from {name: value}; raises ConfigError naming the
        parameter when a value is unusable.
    :param on_change: called with the new object after a runtime change was accepted.
    :param extra: defaults for parameters not in config/ (for example per-node options).
    :param read_only: names that cannot change while the node runs.
    :raises ConfigError: at construction, when the initial values do not validate.
    """

    def __init__(self, node, build, on_change=None, extra=None, read_only=()):
        self._build = build
        self._on_change = on_change
        self.values = declare_config(node, extra, read_only)
        self.value = build(self.values)
        node.add_on_set_parameters_callback(self._on_set_parameters)

    def _on_set_parameters(self, parameters):
        candidate = dict(self.values)
        candidate.update({p.name: p.value for p in parameters})
        try:
            value = self._build(candidate)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.values, self.value = candidate, value
        if self._on_change is not None:
            self._on_change(value)
        return SetParametersResult(successful=True)


class LogThrottle:
    """At most one message per ``period`` s, decided before the logger is called.

    rclpy's ``throttle_duration_sec`` still costs ~0.7 ms per call when it suppresses the
    message (measured here); a 1 kHz path must not pay that. Use as
    ``if throttle.ready(): node.get_logger().warn(...)``.
    """

    def __init__(self, period=5.0):
        self.period = period
        self._next = 0.0

    def ready(self):
        import time
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period
        return True


EXECUTORS = ('events', 'single_threaded')


def make_executor(name):
    """The executor named by the ``executor`` parameter: ``events`` (rclpy's
    EventsExecutor, lower latency) or ``single_threaded``."""
    if name == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    if name == 'single_threaded':
        return rclpy.executors.SingleThreadedExecutor()
    raise ConfigError(f'parameter "executor" = {name!r}: must be one of ' + ', '.join(EXECUTORS))


def freeze_garbage():
    """Collect once, then move every object that exists into the permanent generation.

    What exists once a node is built lives as long as the node (rclpy's and numpy's
    objects, the node's own): left in the collector's generations, each full pass scans
    them all, ~1 ms in plant_node and several ms in a node that has imported more, a
    stall at the sample rate. Called by :func:`run` before the node spins.
    """
    import gc
    gc.collect()
    gc.freeze()


def running(context):
    """True while the node should go on: its context is up and no stop was requested
    (SIGINT, SIGTERM: :mod:`pneumatic_plant.stop_signals`). A node's own loop tests this
    between two steps."""
    request = stop_signals.stop_request()
    return context.ok() and not (request is not None and request.requested)


def spin(executor, context):
    """Serve callbacks until the context shuts down or a stop is requested.

    A loop of ``spin_once`` rather than ``executor.spin()``: with rclpy 7.1.6's
    EventsExecutor, ``spin()`` was seen never to fire timers on this machine, while
    ``spin_once`` does; for the SingleThreadedExecutor the loop is what ``spin()`` does.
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


def ros_arguments(argv):
    """The tokens inside ``argv``'s ``--ros-args`` sections (a section ends at ``--`` or
    at the next ``--ros-args``), in order."""
    tokens, inside = [], False
    for token in argv:
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside:
            tokens.append(token)
    return tokens


def params_files(argv):
    """The ``--params-file`` paths of ``argv``'s ROS arguments, in order."""
    tokens = ros_arguments(argv)
    return [tokens[i + 1] for i, token in enumerate(tokens[:-1]) if token == '--params-file']


def check_params_files(argv):
    """Each ``--params-file`` of ``argv`` must be a parameter file rcl can parse
    (:func:`pneumatic_plant.params.read_file`); else ConfigError naming the file and the
    problem. Called before rclpy.init, whose own failure is a traceback without the cause."""
    for path in params_files(argv):
        read_file(path)


def unused_overrides(node):
    """Names of the parameters given to ``node`` (``-p``, ``--params-file``) that it has
    not declared: nothing reads them (a misspelt name, another node's parameter)."""
    overrides = getattr(node, '_parameter_overrides', {})   # rclpy keeps no public view
    return sorted(name for name in overrides if not node.has_parameter(name))


def _init(name, args):
    """rclpy.init without rclpy's signal handlers, with the project's Fast DDS profile
    (:mod:`pneumatic_plant.dds_profile`); a message and exit code 2 on bad ROS arguments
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


def run(node_class, args=None, executor_class=None):
    """``main()`` of every node: init, construct, spin until stopped, clean exit.

    SIGINT and SIGTERM only request the stop (:mod:`pneumatic_plant.stop_signals`): the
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
