"""plant_node's parameters, described once (:data:`SCHEMA`) and validated
(config/nodes.yaml ``plant_node``, config/axis.yaml).

:class:`PlantSettings` is built from the node's flat parameter values; a value that cannot
work raises :class:`pneumatic_common.params.ConfigError` naming the parameter.
"""
from dataclasses import dataclass

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError
from pneumatic_common.realtime import NODE_SCHEMA, realtime_settings

from .axis_schema import AXIS_SCHEMA
from .model import AxisParameters
from .sensor_model import SEED_RANGE

CLOCK_MODES = ('realtime', 'lockstep')
REALTIME_LOOPS = ('deadline', 'timer')

#: plant_node's own parameters (config/nodes.yaml ``plant_node``), then every node's, then
#: the axis (config/axis.yaml, :data:`pneumatic_plant.axis_schema.AXIS_SCHEMA`).
SCHEMA = Schema(
    Param('rate_hz', 'double', 'sample rate', 'Hz', gt=0.0, lt_eq=10000.0, read_only=True),
    Param('clock_mode', 'string', 'realtime: a wall-clock loop; lockstep: simulated time '
          'that advances when the command answering each sample arrives',
          one_of=CLOCK_MODES, read_only=True),
    Param('command_timeout', 'double', 'a command older than this sets the valve to 0 V; '
          'realtime: a command arriving this long after its sample is dropped', 's', gt=0.0,
          finite=True),
    Param('duration', 'double', '(simulated) time to run; 0 = until stopped', 's', gt_eq=0.0),
    Param('diagnostics_period', 'double', 'wall-clock time between /diagnostics messages',
          's', gt=0.0, finite=True),
    Param('lockstep_timeout', 'double', 'lockstep: wall-clock time to wait for the command '
          'answering a sample before stopping with an error', 's', gt=0.0, finite=True),
    Param('lockstep_resend_period', 'double', 'lockstep: wall-clock time between re-sends '
          'of an unanswered sample', 's', gt=0.0, finite=True),
    Param('lockstep_subscribers', 'int', 'lockstep: start when this many nodes subscribe '
          'to each sample topic (and, if > 0, a node publishes valve/command)', gt_eq=0),
    Param('realtime_loop', 'string', 'deadline: sleep to absolute deadlines and spin '
          'briefly before each; timer: an rclpy timer', one_of=REALTIME_LOOPS, read_only=True),
    Param('deadline_spin_margin', 'double', 'time before each deadline when the loop stops '
          'serving callbacks; below one period', 's', gt_eq=0.0, read_only=True),
    Param('deadline_busy_wait', 'double', 'part of deadline_spin_margin that is polled '
          '(before it the loop sleeps); at most deadline_spin_margin', 's', gt_eq=0.0,
          read_only=True),
    Param('publish_applied', 'bool', 'also publish valve/applied with each sample: the '
          'voltage the valve held over the period that ended at it (docs/interfaces.md)',
          read_only=True),
    Param('noise_seed', 'int', 'seed of the sensor noise (sensor.position_noise, '
          'sensor.pressure_noise of the axis); the same seed gives the same noise',
          bounds=SEED_RANGE, read_only=True),
) + NODE_SCHEMA
OWN_PARAMETERS = SCHEMA.names()
SCHEMA = SCHEMA + AXIS_SCHEMA


@dataclass(frozen=True)
class PlantSettings:
    """The plant node's parameters (config/nodes.yaml ``plant_node``, config/axis.yaml)."""

    axis: AxisParameters
    rate_hz: float
    clock_mode: str
    command_timeout: float
    duration: float
    diagnostics_period: float
    lockstep_timeout: float
    lockstep_resend_period: float
    lockstep_subscribers: int
    realtime_loop: str
    deadline_spin_margin: float
    deadline_busy_wait: float
    publish_applied: bool
    noise_seed: int
    realtime_priority: int
    lock_memory: bool
    cpu_affinity: int

    @classmethod
    def from_parameters(cls, values):
        checked = SCHEMA.validate(values, OWN_PARAMETERS)
        priority, lock_memory, cpu_affinity = realtime_settings(values)
        del checked['executor']            # node_runtime's
        checked.update(realtime_priority=priority, lock_memory=lock_memory,
                       cpu_affinity=cpu_affinity)
        settings = cls(axis=AxisParameters.from_parameters(values), **checked)
        if not settings.deadline_spin_margin < 1.0 / settings.rate_hz:
            raise ConfigError(f'parameter "deadline_spin_margin" = '
                              f'{settings.deadline_spin_margin!r}: must be below one period '
                              f'({1.0 / settings.rate_hz:g} s)')
        if not settings.deadline_busy_wait <= settings.deadline_spin_margin:
            raise ConfigError(f'parameter "deadline_busy_wait" = {settings.deadline_busy_wait!r}: '
                              'must be in [0, deadline_spin_margin]')
        return settings

    @property
    def period_ns(self):
        return round(1e9 / self.rate_hz)
