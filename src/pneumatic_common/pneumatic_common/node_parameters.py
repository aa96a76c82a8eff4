"""A node's parameters: declared from config/, validated into one object, and the
``--params-file`` arguments checked before rclpy starts.

A node declares each parameter that the config files give for its name, with the file's
value as the default, so ``ros2 run`` with no arguments follows config/ and
``--ros-args --params-file F`` or ``-p name:=value`` override single values. A
:class:`ParameterBinding` turns the flat values into the node's validated core object (for
example a controller's gains) and swaps it in whole when a runtime change validates; a
rejected change names the parameter and keeps the old value.
"""
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from .params import ConfigError, load_parameters, read_file


def declare_config(node, extra=None, read_only=(), schema=None):
    """Declare the node's parameters from config/ (plus ``extra`` defaults); return values.

    Types are dynamic so ``-p rate_hz:=500`` (an integer) is accepted for a float; the
    node's ``build`` function checks types and ranges and names what is wrong. Names in
    ``read_only`` can be set at start but not changed while the node runs. A parameter of
    ``schema`` (:class:`pneumatic_common.parameter_schema.Schema`) is declared with its
    descriptor (description, unit, range, read-only) and its value checked first (so a
    value outside the range is named by the schema's message, not refused by rclpy), and
    its ``default`` is declared when config/ sets none.
    """
    defaults = {} if schema is None else schema.defaults()
    defaults.update(extra or {})
    # The config section is the node's canonical name (its class's ``node_name``), so a
    # node renamed with ``-r __node:=...`` still finds its settings.
    defaults.update(load_parameters(getattr(node, 'node_name', node.get_name())))
    overrides = getattr(node, '_parameter_overrides', {})   # rclpy keeps no public view
    values = {}
    for name, default in sorted(defaults.items()):
        if not node.has_parameter(name):
            if schema is not None and name in schema:
                given = overrides[name].value if name in overrides else default
                schema[name].check(given)
                descriptor = schema[name].descriptor(read_only=name in read_only)
            else:
                descriptor = ParameterDescriptor(dynamic_typing=True,
                                                 read_only=name in read_only)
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
    :param schema: the node's :class:`~pneumatic_common.parameter_schema.Schema`: the
        descriptors its parameters are declared with (see :func:`declare_config`).
    :raises ConfigError: at construction, when the initial values do not validate.
    """

    def __init__(self, node, build, on_change=None, extra=None, read_only=(), schema=None):
        self._build = build
        self._on_change = on_change
        self.values = declare_config(node, extra, read_only, schema)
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


def configured_value(node_name, name, argv):
    """Parameter ``name`` of node ``node_name`` as the node will see it, read before rclpy
    starts (for what must be decided before rclpy.init, such as the middleware's
    publication mode), or None when nothing sets it.

    config/ gives the default; the ROS arguments of ``argv`` override it as rcl and rclpy
    apply them: each override goes to a section, the one for every node (``-p
    name:=value``, a file's ``/**``) or the node's own (its section of a ``--params-file``,
    ``-p node_name:name:=value``); within a section the later value wins, and the sections
    apply in the order of their first appearance on the command line. A file that does
    not parse is skipped here: the node names it when it starts.
    """
    import yaml

    from .params import _Loader
    try:
        value = load_parameters(node_name).get(name)
    except ConfigError:
        value = None
    sections = {}                  # '/**' or 'own' -> {name: value}, in first appearance

    def section(key):
        key = key if key == '/**' else '/' + key.strip('/')
        if key == '/**' or key == '/' + node_name:
            return sections.setdefault(key, {})
        return {}                  # another node's

    tokens = ros_arguments(argv)
    for token, argument in zip(tokens, tokens[1:]):
        if token in ('-p', '--param'):
            key, assigned, text = argument.partition(':=')
            if not assigned:
                continue
            node, _, parameter = key.rpartition(':')
            try:
                given = yaml.load(text, Loader=_Loader)
            except yaml.YAMLError:
                given = text
            section(node or '/**')[parameter] = given
        elif token == '--params-file':
            try:
                nodes = read_file(argument)
            except ConfigError:
                continue
            for key, parameters in nodes.items():
                section(key).update(parameters)
    for parameters in sections.values():
        value = parameters.get(name, value)
    return value


def check_params_files(argv):
    """Each ``--params-file`` of ``argv`` must be a parameter file rcl can parse
    (:func:`pneumatic_common.params.read_file`); else ConfigError naming the file and the
    problem. Called before rclpy.init, whose own failure is a traceback without the cause."""
    for path in params_files(argv):
        read_file(path)


def unused_overrides(node):
    """Names of the parameters given to ``node`` (``-p``, ``--params-file``) that it has
    not declared: nothing reads them (a misspelt name, another node's parameter)."""
    overrides = getattr(node, '_parameter_overrides', {})   # rclpy keeps no public view
    return sorted(name for name in overrides if not node.has_parameter(name))
