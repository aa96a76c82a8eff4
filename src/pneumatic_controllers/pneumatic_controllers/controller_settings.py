"""A controller node's parameters (ROS-free): the law picked by name, the defaults of its
parameters, and the ``controller.*`` settings every law runs with.

The law's parameters are its section ``<law>_node`` (:func:`pneumatic_controllers.laws.section`)
of config/nodes.yaml; a law installed without a section there takes it from the
``--params-file`` files on the node's command line instead, so that its parameters are
declared (ROS declares a parameter only with a default: a ``--params-file`` alone would
leave them undeclared). A law with a section in config/ is declared from config/ alone, so
a misspelt name in a ``--params-file`` is still named in a warning.
"""
from dataclasses import dataclass
from pathlib import Path

from pneumatic_common.node_parameters import params_files
from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError, default_files, load_parameters, read_file
from pneumatic_common.realtime import NODE_SCHEMA
from pneumatic_common.velocity import VELOCITY_SOURCES
from pneumatic_plant.axis_schema import AXIS_SCHEMA

from . import laws
from .controller import Controller, preview_grid
from .dither import OFF as DITHER_OFF, SCHEMA as DITHER_SCHEMA, Dither

#: The ``law`` parameter's description (``ros2 param describe``).
LAW_DESCRIPTION = f'the control law: a name of the entry-point group {laws.GROUP} (read-only)'


def check_law(value) -> str:
    """The ``law`` parameter's value, a non-empty string; else ConfigError naming the
    installed laws."""
    if not isinstance(value, str) or not value:
        raise ConfigError(f'parameter "law" = {value!r}: must name a law; installed laws: '
                          f'{laws.describe_installed()}')
    return value


def law_defaults(law: str, argv: list[str]) -> dict:
    """{name: value} of law ``law``'s section (and ``/**``) in config/, or, when config/
    has no such section, in config/ and the ``--params-file`` files of ``argv``."""
    section, files = laws.section(law), default_files()
    if not any(key in read_file(path) for path in files for key in (section, '/' + section)):
        files += [Path(f) for f in params_files(argv)]
    return load_parameters(section, files)


#: The ``controller.*`` settings every law runs with (config/nodes.yaml ``/**``), in the
#: order of :class:`ControllerSettings`' fields; then the dither's
#: (:data:`pneumatic_controllers.dither.SCHEMA`), every node's parameters and the axis
#: (:data:`pneumatic_plant.axis_schema.AXIS_SCHEMA`, config/axis.yaml). The law's own parameters
#: are the law's to describe (:func:`node_schema`) and to validate (its factory raises
#: ConfigError).
SCHEMA = Schema(
    Param('controller.velocity_source', 'string', 'measured: the state message\'s velocity '
          'when it has one; estimated: always the filtered difference of the position',
          one_of=VELOCITY_SOURCES),
    Param('controller.velocity_filter_cutoff', 'double', 'cutoff of the estimated velocity '
          '(first-order filtered difference)', 'Hz', gt=0.0, finite=True),
    Param('controller.stale_timeout', 'double', 'wall-clock time without a state sample '
          'after which 0 V is published once (realtime only); a gap this long between '
          'sample stamps resets the law\'s memory', 's', gt=0.0, finite=True),
    Param('controller.sync_timeout', 'double', 'wall-clock time after which a sample whose '
          'parts are not all in is skipped once a newer one arrives (realtime)', 's',
          gt=0.0, finite=True),
    Param('controller.diagnostics_decimation', 'int', 'internal terms (~/terms) are '
          'published every N-th sample', gt_eq=1),
    Param('controller.lockstep_command_subscribers', 'int', 'lockstep: no sample is '
          'answered before the command publisher has matched this many subscriptions (the '
          'plant and the recorder: 2), so that every one of them receives every command',
          gt_eq=0, read_only=True),
) + DITHER_SCHEMA + NODE_SCHEMA
CONTROLLER_PARAMETERS = SCHEMA.names()[:6]
SCHEMA = SCHEMA + AXIS_SCHEMA


def node_schema(factory) -> Schema:
    """What a controller node declares its parameters with: :data:`SCHEMA`, plus the law's
    own schema when its factory carries one (:func:`pneumatic_controllers.laws.schema`).

    :raises ConfigError: the law's schema describes a name :data:`SCHEMA` describes.
    """
    own = laws.schema(factory)
    if own is None:
        return SCHEMA
    shared = [name for name in own.names() if name in SCHEMA]
    if shared:
        raise ConfigError(f'the law\'s SCHEMA describes {", ".join(shared)}, which every '
                          'controller node describes already (controller.*, the axis, '
                          'every node\'s)')
    return SCHEMA + own


@dataclass(frozen=True)
class ControllerSettings:
    """A controller node's parameters: its law plus the ``controller.*`` settings."""

    law: object
    velocity_source: str
    velocity_filter_cutoff: float
    stale_timeout: float
    sync_timeout: float
    diagnostics_decimation: int
    lockstep_command_subscribers: int
    preview: tuple | None = None      # the law's (points, spacing_ns), controller.preview_grid
    dither: Dither = DITHER_OFF       # added to the law's command (controller.dither_*)

    @classmethod
    def from_parameters(cls, values: dict, build_law) -> 'ControllerSettings':
        """From flat parameter values; ``build_law(values)`` is the law's factory.

        :raises ConfigError: naming the parameter (or the law's preview) that is unusable,
            or when the factory's result is not a :class:`Controller`.
        """
        checked = SCHEMA.validate(values, CONTROLLER_PARAMETERS)
        law = build_law(values)
        if not isinstance(law, Controller):     # the NaN guard and the preview live there
            raise ConfigError(f'the law factory returned a {type(law).__name__}, not a '
                              'pneumatic_controllers.controller.Controller')
        return cls(law, *(checked[name] for name in CONTROLLER_PARAMETERS),
                   preview=preview_grid(law), dither=Dither.from_parameters(values))
