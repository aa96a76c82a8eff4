"""The control laws by name: the entry-point group ``pneumatic_controllers.laws`` (ROS-free).

Every installed distribution may register laws in the group :data:`GROUP`; the entry
point's name is the law's name (``controller_node``'s ``law`` parameter, compare's
``--controllers``, bench's ``--controller``), its object a factory
``factory(values) -> Controller`` that takes a node's flat parameter values (the law's
section of config/nodes.yaml, ``/**`` and config/axis.yaml) and returns a law with the
``update(sample, reference, dt)`` contract of :mod:`pneumatic_controllers.controller`.
pneumatic_controllers registers the paper's three (setup.py)::

    pid = pneumatic_controllers.pid:from_parameters
    fl = pneumatic_controllers.feedback_linearization:from_parameters
    smc = pneumatic_controllers.sliding_mode:from_parameters

A law's parameters are the section :func:`section` (``<name>_node``) of the parameter
files, and its node runs as :func:`node_name` (the same name), so ``pid_node`` and
``controller_node -p law:=pid`` read the same section and publish the same topics.

A factory may describe the law's parameters (its section's names): an attribute
``SCHEMA``, a :class:`pneumatic_common.parameter_schema.Schema` (:func:`schema`). The node
then declares them with its descriptors (description, unit, range) and checks each value
at start; a factory without one gets them declared without a descriptor. The paper's
three carry one (``from_parameters.SCHEMA = SCHEMA``).

A law may also offer a fast kernel (:meth:`pneumatic_controllers.controller.Controller.fast_kernel`,
a :class:`~pneumatic_controllers.controller.FastKernel`): pneumatic_eval.fast_loop then runs
it compiled; :func:`fast_kernel` asks a law for it. The paper's three offer one.

The group is read once per process (installing a law needs a new process to see it).
"""
import functools
from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points

from pneumatic_common.parameter_schema import Schema
from pneumatic_common.params import ConfigError

from .controller import FastKernel

#: The entry-point group laws register in.
GROUP = 'pneumatic_controllers.laws'


class UnknownLaw(ConfigError):
    """No installed distribution registers a law of that name; the message names the
    installed ones."""


@functools.cache
def _registered() -> dict[str, tuple[EntryPoint, ...]]:
    """name -> the entry points of that name (more than one: a conflict), sorted by name."""
    found: dict[str, list[EntryPoint]] = {}
    for point in entry_points(group=GROUP):
        same = found.setdefault(point.name, [])
        if all(point.value != other.value for other in same):
            same.append(point)
    return {name: tuple(points) for name, points in sorted(found.items())}


def names() -> tuple[str, ...]:
    """The names of the installed laws, sorted."""
    return tuple(_registered())


def section(name: str) -> str:
    """The parameter-file section holding law ``name``'s parameters: ``<name>_node``."""
    return f'{name}_node'


def node_name(name: str) -> str:
    """The node name law ``name`` runs under (compare, bench): ``<name>_node``."""
    return section(name)


def node_arguments(name: str) -> list[str]:
    """ROS arguments (after ``--ros-args``) that make ``controller_node`` run law ``name``
    under :func:`node_name`, as compare and bench start it."""
    return ['-p', f'law:={name}', '-r', f'__node:={node_name(name)}']


def _distribution(point: EntryPoint) -> str:
    dist = getattr(point, 'dist', None)
    return f'{dist.name} {dist.version}' if dist is not None else 'an unknown distribution'


def describe_installed() -> str:
    """``fl, pid, smc``: the installed laws (``none`` when none is)."""
    return ', '.join(names()) or 'none'


def load(name: str, parameter: str | None = None) -> Callable:
    """The factory of law ``name``.

    :param parameter: the parameter that named the law, for the message (``law``).
    :raises UnknownLaw: no law of that name is installed; the message names the
        installed laws.
    :raises ConfigError: two distributions register the name, or its object cannot be
        imported.
    """
    what = f'parameter "{parameter}" = {name!r}' if parameter else f'law {name!r}'
    points = _registered().get(name)
    if not points:
        raise UnknownLaw(f'{what}: no such law; installed laws: {describe_installed()} '
                         f'(entry-point group {GROUP})')
    if len(points) > 1:
        raise ConfigError(f'{what}: registered more than once in {GROUP}: ' + '; '.join(
            f'{p.value} ({_distribution(p)})' for p in points))
    try:
        factory = points[0].load()
    except Exception as exc:        # a plug-in's import error, whatever it is
        raise ConfigError(f'{what}: its entry point {points[0].value} '
                          f'({_distribution(points[0])}) cannot be loaded: '
                          f'{type(exc).__name__}: {exc}') from exc
    if not callable(factory):
        raise ConfigError(f'{what}: its entry point {points[0].value} is not callable')
    return factory


def schema(factory: Callable) -> Schema | None:
    """The schema of a law's own parameters that ``factory`` carries (its attribute
    ``SCHEMA``), or None.

    :raises ConfigError: ``SCHEMA`` is there but not a Schema.
    """
    described = getattr(factory, 'SCHEMA', None)
    if described is not None and not isinstance(described, Schema):
        raise ConfigError(f'law factory {getattr(factory, "__qualname__", factory)!r}: its '
                          f'SCHEMA is a {type(described).__name__}, not a '
                          'pneumatic_common.parameter_schema.Schema')
    return described


def build(name: str, values: dict):
    """Law ``name`` built from flat parameter ``values`` (:func:`load`, then the factory)."""
    return load(name)(values)


def fast_kernel(law) -> FastKernel | None:
    """``law``'s :class:`FastKernel` (its ``fast_kernel()``), or None when it has none
    (no such method, or it returns None: the law runs in the Python loop only).

    :raises ConfigError: ``fast_kernel()`` returns something else than a FastKernel with a
        callable ``update``.
    """
    method = getattr(law, 'fast_kernel', None)
    kernel = method() if callable(method) else None
    if kernel is None:
        return None
    if not isinstance(kernel, FastKernel) or not callable(kernel.update):
        raise ConfigError(f'law {type(law).__name__}: fast_kernel() returned '
                          f'{type(kernel).__name__}, not a pneumatic_controllers.controller.'
                          'FastKernel with a callable update')
    return kernel
