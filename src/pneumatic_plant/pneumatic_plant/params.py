"""Reading the workspace's ROS 2 parameter files without ROS.

Nodes and offline tools read the same files (config/axis.yaml for the physics,
config/nodes.yaml for each node's settings). A parameter file maps node names to
``ros__parameters``; ``/**`` applies to every node. Nested mappings flatten to dotted
names, as ROS 2 does: ``model: {mass: 5.8}`` is the parameter ``model.mass``.
"""
import math
import os
from pathlib import Path

import yaml

CONFIG_FILES = ('axis.yaml', 'nodes.yaml')
CONFIG_DIR_ENV = 'PNEUMATIC_AXIS_CONFIG_DIR'


class ConfigError(ValueError):
    """A parameter file or a parameter value is unusable; the message names it."""


def config_dir():
    """Directory holding axis.yaml and nodes.yaml.

    In order: $PNEUMATIC_AXIS_CONFIG_DIR; the workspace's config/ when running from a
    source checkout; the copy installed in share/pneumatic_plant/config.
    """
    env = os.environ.get(CONFIG_DIR_ENV)
    if env:
        return Path(env)
    source = Path(__file__).resolve().parents[3] / 'config'
    if (source / CONFIG_FILES[0]).is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('pneumatic_plant')) / 'config'
    except (ImportError, LookupError) as exc:
        raise ConfigError(
            f'cannot find the config directory: set {CONFIG_DIR_ENV} or install pneumatic_plant'
        ) from exc


def default_files():
    """The parameter files every node and tool reads by default."""
    directory = config_dir()
    return [directory / name for name in CONFIG_FILES]


def _flatten(mapping, prefix=''):
    flat = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def read_file(path):
    """Parse one ROS 2 parameter file into {node_name: {dotted_name: value}}."""
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f'parameter file {path} is not valid YAML: {exc}') from exc
    if not isinstance(document, dict):
        raise ConfigError(f'parameter file {path}: expected a mapping of node names')
    nodes = {}
    for node, body in document.items():
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ConfigError(f'parameter file {path}: node "{node}" has no ros__parameters')
        nodes[str(node)] = _flatten(body['ros__parameters'] or {})
    return nodes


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


def check_durations(owner, names, prefix=''):
    """Each ``getattr(owner, name)`` must be a finite time > 0 s; else ConfigError naming
    parameter ``prefix + name``."""
    for name in names:
        value = getattr(owner, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f'parameter "{prefix}{name}" = {value!r}: must be > 0 s')


def require(values, name, kind=float):
    """``values[name]`` converted to ``kind``; a missing or ill-typed value names itself."""
    if name not in values:
        raise ConfigError(f'parameter "{name}" is not set')
    value = values[name]
    if kind is bool:
        # Not bool(value): bool('false') is True. A command line may give the text.
        if isinstance(value, str) and value.lower() in ('true', 'false'):
            return value.lower() == 'true'
        if not isinstance(value, bool):
            raise ConfigError(f'parameter "{name}" = {value!r} is not a bool')
        return value
    try:
        if kind is float and isinstance(value, bool):
            raise TypeError
        return kind(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'parameter "{name}" = {value!r} is not a {kind.__name__}') from exc
