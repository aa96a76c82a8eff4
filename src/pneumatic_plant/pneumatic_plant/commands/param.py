"""``param_get NODE [NAME...]`` and ``param_set NODE NAME VALUE`` from a shell.

    ros2 run pneumatic_plant param_get smc_node lambda
    ros2 run pneumatic_plant param_set smc_node lambda 120

The standard parameter services (``NODE/get_parameters``, ``NODE/set_parameters``,
``NODE/list_parameters``), as ``ros2 param`` uses. VALUE is read as YAML, as ``ros2 param
set`` does (``true``, ``3``, ``2.5``, ``[1, 2]``, text). ``param_set`` prints
``NODE: NAME = VALUE (was OLD)`` and exits 0; a value the node refuses exits 1 with the
node's reason; ``param_get`` with no NAME lists every parameter.
"""
import sys

import yaml
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python

from .client import EXIT_USAGE, CommandError, main_of


def _get(session, node, names):
    """{name: python value or None (not set)} of ``names`` on ``node``."""
    response = session.call(GetParameters, f'{node}/get_parameters',
                            GetParameters.Request(names=list(names)))
    if len(response.values) != len(names):
        # rclpy answers no values at all when one name is not declared: ask one by one.
        if len(names) == 1:
            return {names[0]: None}
        return {k: v for name in names for k, v in _get(session, node, [name]).items()}
    return {name: (None if value.type == ParameterType.PARAMETER_NOT_SET
                   else parameter_value_to_python(value))
            for name, value in zip(names, response.values)}


def _get_arguments(p):
    p.add_argument('node', help='e.g. smc_node or /axis2/smc_node')
    p.add_argument('names', nargs='*', metavar='NAME', help='parameters (default: all)')


def _get_action(session, options):
    node = session.resolve(options.node)
    names = options.names
    if not names:
        names = sorted(session.call(ListParameters, f'{node}/list_parameters',
                                    ListParameters.Request()).result.names)
    values = _get(session, node, names)
    missing = [n for n, v in values.items() if v is None]
    if missing:
        raise CommandError(f'{node} has no parameter {", ".join(map(repr, missing))}')
    return '\n'.join(f'{node}: {name} = {value!r}' for name, value in values.items())


def parse_value(text: str):
    """The value of ``text`` as ``ros2 param set`` reads it (YAML); CommandError(2) for a
    value no parameter can hold (a mapping, a mixed list)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    if value is None:
        value = text
    if isinstance(value, list) and len({type(v) for v in value}) > 1:
        raise CommandError(f'{text!r}: a list parameter holds values of one type',
                           EXIT_USAGE)
    try:
        Parameter.Type.from_parameter_value(value)
    except TypeError:
        raise CommandError(f'{text!r} is not a parameter value (bool, int, float, '
                           'string or a list of one of them)', EXIT_USAGE) from None
    return value


def _set_arguments(p):
    p.add_argument('node', help='e.g. smc_node or /axis2/smc_node')
    p.add_argument('name', help='the parameter, e.g. lambda')
    p.add_argument('value', help='the new value (YAML: 120, 2.5, true, text)')


def _set_action(session, options):
    value = parse_value(options.value)
    node = session.resolve(options.node)
    old = _get(session, node, [options.name])[options.name]
    if old is None:
        raise CommandError(f'{node} has no parameter {options.name!r}')
    message = Parameter(options.name, value=value).to_parameter_msg()
    response = session.call(SetParameters, f'{node}/set_parameters',
                            SetParameters.Request(parameters=[message]))
    result = response.results[0]
    if not result.successful:
        raise CommandError(f'{node} refused {options.name} = {value!r}: {result.reason}')
    return f'{node}: {options.name} = {value!r} (was {old!r})'


def main_get(args=None) -> int:
    return main_of('param_get', 'Print parameters of a running node.', _get_arguments,
                   _get_action, args)


def main_set(args=None) -> int:
    return main_of('param_set', 'Set one parameter of a running node (the node validates '
                   'it).', _set_arguments, _set_action, args)


if __name__ == '__main__':
    sys.exit(main_set())
