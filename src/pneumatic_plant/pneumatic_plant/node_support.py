"""What every pneumatic_axis node shares: parameters from config/, and its main().

A node declares each parameter that the config files give for its name, with the file's
value as the default, so ``ros2 run`` with no arguments follows config/ and
``--ros-args --params-file F`` or ``-p name:=value`` override single values. A
:class:`ParameterBinding` turns the flat values into the node's validated core object (for
example a controller's gains) and swaps it in whole when a runtime change validates; a
rejected change names the parameter and keeps the old value.
"""
import sys

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException

from .params import ConfigError, load_parameters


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


def run(node_class, args=None, executor_class=None):
    """``main()`` of every node: init, construct, spin until Ctrl-C, clean exit.

    A ConfigError at construction (a bad parameter) stops the process with exit code 2 and
    a one-line message naming the parameter.
    """
    rclpy.init(args=args)
    try:
        node = node_class()
    except ConfigError as exc:
        name = getattr(node_class, 'node_name', node_class.__name__)
        print(f'[FATAL] {name}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = (executor_class or rclpy.executors.SingleThreadedExecutor)()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown() if hasattr(node, 'shutdown') else None
        executor.shutdown(timeout_sec=0.0) if hasattr(executor, 'shutdown') else None
        node.destroy_node()
        rclpy.try_shutdown()
    return getattr(node, 'exit_code', 0)
