"""Reading the workspace's ROS 2 parameter files without ROS.

Nodes and offline tools read the same files (config/axis.yaml for the physics,
config/nodes.yaml for each node's settings). A parameter file maps node names to
``ros__parameters``; ``/**`` applies to every node. Nested mappings flatten to dotted
names, as ROS 2 does: ``model: {mass: 5.8}`` is the parameter ``model.mass``.
"""
import os
import re
from pathlib import Path

import yaml

CONFIG_FILES = ('axis.yaml', 'nodes.yaml')
CONFIG_DIR_ENV = 'PNEUMATIC_AXIS_CONFIG_DIR'


class ConfigError(ValueError):
    """A parameter file or a parameter value is unusable; the message names it."""


def config_dir() -> Path:
    """Directory holding axis.yaml and nodes.yaml.

    In order: ``$PNEUMATIC_AXIS_CONFIG_DIR``; share/pneumatic_common/config of the installed
    pneumatic_common, found through the ament index; config/ beside src/ in a source
    checkout (offline tools run from a checkout without an installed workspace).

    :raises ConfigError: naming the three places when none holds the files.
    """
    env = os.environ.get(CONFIG_DIR_ENV)
    if env:
        return Path(env)
    installed, why = _installed_config_dir()
    if installed is not None:
        return installed
    source = Path(__file__).resolve().parents[3] / 'config'
    if (source / CONFIG_FILES[0]).is_file():
        return source
    raise ConfigError(f'cannot find the config directory: {CONFIG_DIR_ENV} is not set, '
                      f'{why}, and the source checkout has no {source / CONFIG_FILES[0]}')


def _installed_config_dir():
    """(share/pneumatic_common/config of the installed package, None), or (None, why not)."""
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
    except ImportError:
        return None, 'ament_index_python is not importable'
    try:
        share = Path(get_package_share_directory('pneumatic_common')) / 'config'
    except (PackageNotFoundError, LookupError, ValueError, OSError) as exc:
        return None, f'pneumatic_common is not in the ament index ({exc})'
    if not (share / CONFIG_FILES[0]).is_file():
        return None, f'the installed {share} has no {CONFIG_FILES[0]}'
    return share, None


def default_files():
    """The parameter files every node and tool reads by default."""
    directory = config_dir()
    return [directory / name for name in CONFIG_FILES]


class _Loader(yaml.SafeLoader):
    """YAML as rcl reads parameter files: ``1.0e5`` and ``1e-6`` are floats (YAML 1.2),
    not the strings PyYAML's YAML 1.1 rules make of an exponent without a sign."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9_]+|[0-9][0-9_]*)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def _flatten(mapping, prefix=''):
    flat = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def _yaml_problem(exc):
    """A YAML error in one line: what and where."""
    mark = getattr(exc, 'problem_mark', None)
    what = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
    return what + (f' (line {mark.line + 1}, column {mark.column + 1})' if mark else '')


def _check_lists(path, node, parameters):
    """rcl takes a list only when all its items are of one type."""
    for name, value in parameters.items():
        if isinstance(value, list):
            kinds = {type(item).__name__ for item in value}
            if len(kinds) > 1:
                raise ConfigError(f'parameter file {path}: node "{node}": parameter "{name}" '
                                  f'mixes types in one list ({", ".join(sorted(kinds))})')


def _is_namespace(body):
    """True if ``body`` maps names to nodes (or to namespaces of nodes) only."""
    return isinstance(body, dict) and bool(body) and all(
        isinstance(v, dict) and ('ros__parameters' in v or _is_namespace(v))
        for v in body.values())


def _nodes(path, mapping, prefix):
    """{node name: {dotted name: value}} from ``mapping``, whose keys are node names or
    namespaces holding them (``/ns: {node: {ros__parameters: ...}}``), as rcl reads it."""
    nodes = {}
    for key, body in mapping.items():
        name = f'{prefix}/{str(key).strip("/")}' if prefix else str(key)
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            if not _is_namespace(body):
                raise ConfigError(f'parameter file {path}: node "{name}" has no '
                                  'ros__parameters')
            nodes.update(_nodes(path, body, name if name.startswith('/') else '/' + name))
            continue
        others = sorted(str(k) for k in body if k != 'ros__parameters')
        if others:
            raise ConfigError(f'parameter file {path}: node "{name}": only ros__parameters '
                              f'may be given, not {", ".join(others)}')
        parameters = body['ros__parameters']
        if not isinstance(parameters, dict):
            raise ConfigError(f'parameter file {path}: node "{name}": ros__parameters must be '
                              'a mapping of parameter names')
        flat = _flatten(parameters)
        _check_lists(path, name, flat)
        nodes[name] = flat
    return nodes


def read_file(path):
    """Parse one ROS 2 parameter file into {node_name: {dotted_name: value}}.

    Accepts what rcl's parser accepts (nodes nested under namespaces are keyed
    ``/ns/node``; an empty file holds no node); anything else raises ConfigError naming
    the file and the problem in one line.
    """
    path = Path(path)
    try:
        document = yaml.load(path.read_text(), Loader=_Loader)
    except OSError as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc.strerror}') from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f'parameter file {path} is not text: {exc.reason}') from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f'parameter file {path} is not valid YAML: '
                          f'{_yaml_problem(exc)}') from exc
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise ConfigError(f'parameter file {path}: expected a mapping of node names')
    return _nodes(path, document, '')


def load_parameters(node_name, files=None):
    """All parameters that apply to ``node_name``, later files and exact names winning.

    ``/**`` sections apply to every node; ``node_name`` and ``/node_name`` to that node.
    """
    values = {}
    for path in files if files is not None else default_files():
        nodes = read_file(path)
        for key in ('/**', node_name, '/' + node_name):
            values.update(nodes.get(key, {}))
    return values


#: How a wrong kind is named in a message.
_KIND_NAMES = {float: 'a float', int: 'an integer', str: 'a string', bool: 'a bool'}


def require(values, name, kind=float):
    """``values[name]`` as ``kind``; a missing value or one of another kind names itself.

    No conversion that changes a value: an integer is taken for a float (2 -> 2.0), but
    1.5 is not an integer and 5 is not a string. A bool may also be given as the text
    'true' or 'false'.
    """
    if name not in values:
        raise ConfigError(f'parameter "{name}" is not set')
    value = values[name]
    if kind is bool:
        # Not bool(value): bool('false') is True. A command line may give the text.
        if isinstance(value, str) and value.lower() in ('true', 'false'):
            return value.lower() == 'true'
        if isinstance(value, bool):
            return value
    elif kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif kind is str:
        if isinstance(value, str):
            return value
    else:
        try:
            return kind(value)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f'parameter "{name}" = {value!r} is not a '
                              f'{kind.__name__}') from exc
    raise ConfigError(f'parameter "{name}" = {value!r} is not {_KIND_NAMES[kind]}')
