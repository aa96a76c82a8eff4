"""Message definitions and type hashes of ROS 2 types, read from the installed .msg files.

An MCAP bag of the ``ros2`` profile carries, for each type, its ``ros2msg`` schema: the
type's .msg text followed by the text of every type it uses, each one after a line of 80
``=`` and a line ``MSG: pkg/Type``, depth first with each dependency once, as rosbag2's
message definition cache writes it (rosbag2_storage_mcap/src/message_definition_cache.cpp).
The files live in ``<prefix>/share/<pkg>/msg/`` of the package, found through the ament
index; Jazzy installs beside each ``<Type>.msg`` a ``<Type>.json`` whose ``type_hashes``
hold the RIHS01 hash a recorder stores as ``topic_type_hash``.
"""
import json
import re
from functools import lru_cache
from pathlib import Path

SEPARATOR = '=' * 80

#: Field types of .msg text: the first word of a line, array brackets stripped.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))


class DefinitionNotFound(LookupError):
    """A type's .msg file is not installed (or its name is not pkg/msg/Type)."""


def _split(type_name):
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise DefinitionNotFound(f'"{type_name}" is not a message type name (pkg/msg/Type)')
    return match.group(1), match.group(2) or 'msg', match.group(3)


def _share_file(type_name, suffix):
    package, kind, name = _split(type_name)
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
    except ImportError as exc:
        raise DefinitionNotFound('ament_index_python is not available') from exc
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise DefinitionNotFound(f'package "{package}" of {type_name} is not installed '
                                 '(is the ROS environment sourced?)') from None
    path = share / kind / f'{name}{suffix}'
    if not path.is_file():
        raise DefinitionNotFound(f'{path} does not exist')
    return path


@lru_cache(maxsize=None)
def msg_text(type_name):
    """The installed .msg text of ``type_name`` ('pkg/msg/Type' or 'pkg/Type')."""
    return _share_file(type_name, '.msg').read_text()


def dependencies(text, package):
    """Sorted names ('pkg/Type') of the non-primitive field types in .msg ``text``."""
    found = set()
    for field_type in _FIELD_TYPE.findall(text):
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


@lru_cache(maxsize=None)
def message_definition(type_name):
    """The ``ros2msg`` schema text of ``type_name`` with all its dependencies.

    :raises DefinitionNotFound: when a .msg file of the type or a dependency is missing.
    """
    seen = set()

    def append(name, depth):
        if depth > 50:
            raise DefinitionNotFound(f'recursion too deep resolving {type_name}')
        text = msg_text(name)
        result = text
        for dep in dependencies(text, _split(name)[0]):
            if dep not in seen:
                seen.add(dep)
                result += f'\n{SEPARATOR}\nMSG: {dep}\n' + append(dep, depth + 1)
        return result

    return append(type_name, 0)


@lru_cache(maxsize=None)
def type_hash(type_name):
    """The RIHS01 type hash of ``type_name`` from its installed .json, or '' if unknown."""
    package, kind, name = _split(type_name)
    full = f'{package}/{kind}/{name}'
    try:
        description = json.loads(_share_file(type_name, '.json').read_text())
    except (DefinitionNotFound, ValueError):
        return ''
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full:
            return entry.get('hash_string', '')
    return ''
