"""The driver's parameters, described once (:data:`SCHEMA`) and validated (config/nodes.yaml
``driver_node``, config/axis.yaml).

:class:`DriverSettings` is built from the node's flat parameter values; a value that cannot
work raises :class:`pneumatic_common.params.ConfigError` naming the parameter
(docs/hardware.md, "Parameters").
"""
from dataclasses import dataclass

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError
from pneumatic_common.realtime import NODE_SCHEMA

from . import device_protocol as protocol
from .device_calibration import CALIBRATION_SCHEMA, SensorCalibration
from .axis_schema import AXIS_SCHEMA
from .model import AxisParameters


def _finite(name, description, unit, **bounds):
    return Param(name, 'double', description, unit, finite=True, **bounds)


#: driver_node's own parameters (config/nodes.yaml ``driver_node``), then every node's, the
#: sensor calibration ``calibration.*`` (:data:`CALIBRATION_SCHEMA`, validated by
#: :class:`SensorCalibration`) and the axis (:data:`pneumatic_plant.axis_schema.AXIS_SCHEMA`).
SCHEMA = Schema(
    Param('local_address', 'string', "this computer's address on the rig network (bound)",
          read_only=True),
    Param('local_port', 'int', 'UDP port the device sends its sensor frames to; 0 = any',
          bounds=(0, 65535), read_only=True),
    Param('device_address', 'string', 'address of the I/O board', read_only=True),
    Param('device_port', 'int', 'UDP port the I/O board listens on (and sends from)',
          bounds=(1, 65535), read_only=True),
    _finite('position_range_margin', 'how far beyond [0, model.stroke] a position reading '
            'is still valid', 'm', gt_eq=0.0),
    _finite('pressure_range_min', 'pressure readings below are faults; at most '
            'model.atmospheric_pressure', 'Pa (absolute)', gt_eq=0.0),
    _finite('pressure_range_max', 'pressure readings above are faults; at least '
            'model.supply_pressure', 'Pa (absolute)'),
    _finite('velocity_range_max', 'a measured |velocity| above this is a fault', 'm/s',
            gt=0.0),
    _finite('soft_limit_margin', 'distance from each end stop beyond which commands further '
            'into the stop become 0 V; below model.stroke / 2', 'm', gt_eq=0.0),
    _finite('valve_voltage_limit', 'largest |command| forwarded to the valve; 0 = '
            'valve.voltage_max', 'V', gt_eq=0.0),
    _finite('velocity_filter_cutoff', 'cutoff of the velocity estimate when the device '
            'sends none', 'Hz', gt=0.0),
    _finite('command_timeout', 'time without a command (or a command this late) -> 0 V',
            's', gt=0.0),
    _finite('stale_timeout', 'time without a valid sensor frame -> 0 V, output off, '
            'latched; at least command_timeout', 's', gt=0.0),
    _finite('safe_frame_period', 'time between 0 V frames while the sensor stream is stale',
            's', gt=0.0),
    _finite('diagnostics_period', 'time between /diagnostics messages', 's', gt=0.0),
    _finite('configure_timeout', 'time configure waits for the first valid sensor frame',
            's', gt=0.0),
    Param('autostart', 'bool', 'configure and activate at start (the simulated path; keep '
          'false on a rig)', read_only=True),
) + NODE_SCHEMA
DRIVER_PARAMETERS = tuple(n for n in SCHEMA.names() if n not in NODE_SCHEMA)
SCHEMA = SCHEMA + CALIBRATION_SCHEMA + AXIS_SCHEMA

@dataclass(frozen=True)
class DriverSettings:
    """The driver's parameters (config/nodes.yaml ``driver_node``, config/axis.yaml)."""

    axis: AxisParameters
    calibration: SensorCalibration
    local_address: str
    local_port: int
    device_address: str
    device_port: int
    position_range_margin: float   # m beyond [0, stroke] a position is still physical
    pressure_range_min: float      # Pa absolute
    pressure_range_max: float      # Pa absolute
    velocity_range_max: float      # m/s
    soft_limit_margin: float       # m from each end stop
    valve_voltage_limit: float     # V, 0 = valve.voltage_max
    velocity_filter_cutoff: float  # Hz
    command_timeout: float         # s
    stale_timeout: float           # s
    safe_frame_period: float       # s
    diagnostics_period: float      # s
    configure_timeout: float       # s configure waits for the first valid sensor frame
    autostart: bool                # configure and activate at start (the simulated path)

    @classmethod
    def from_parameters(cls, values):
        axis = AxisParameters.from_parameters(values)
        checked = SCHEMA.validate(values, DRIVER_PARAMETERS)
        settings = cls(axis=axis, calibration=SensorCalibration.from_parameters(values, axis),
                       **checked)
        settings.validate()
        return settings

    def validate(self):
        """The rules between parameters (each value alone is :data:`SCHEMA`'s)."""
        def bad(name, why):
            raise ConfigError(f'parameter "{name}" = {getattr(self, name)!r}: {why}')

        axis = self.axis
        if self.pressure_range_min > axis.atmospheric_pressure:
            bad('pressure_range_min', f'must be <= model.atmospheric_pressure '
                                      f'({axis.atmospheric_pressure:g} Pa), or normal '
                                      'readings are rejected')
        if self.pressure_range_max < axis.supply_pressure:
            bad('pressure_range_max', f'must be >= model.supply_pressure '
                                      f'({axis.supply_pressure:g} Pa), or normal readings '
                                      'are rejected')
        if not self.soft_limit_margin < axis.stroke / 2.0:
            bad('soft_limit_margin', f'must lie in [0, model.stroke / 2) = '
                                     f'[0, {axis.stroke / 2.0:g}) m')
        if not self.valve_voltage_limit <= axis.voltage_max:
            bad('valve_voltage_limit', f'must lie in [0, valve.voltage_max] = '
                                       f'[0, {axis.voltage_max:g}] V (0 = valve.voltage_max)')
        if self.voltage_limit > protocol.MILLIVOLT_FIELD_LIMIT:
            bad('valve_voltage_limit', f'the protocol carries at most '
                                       f'{protocol.MILLIVOLT_FIELD_LIMIT} V; set a limit')
        if self.stale_timeout < self.command_timeout:
            bad('stale_timeout', f'must be >= command_timeout ({self.command_timeout!r} s)')

    @property
    def voltage_limit(self):
        """Largest |voltage| forwarded to the valve, V."""
        return self.valve_voltage_limit or self.axis.voltage_max

    @property
    def soft_limits(self):
        """(lower, upper) positions in m beyond which commands into the stop are cut."""
        return self.soft_limit_margin, self.axis.stroke - self.soft_limit_margin

    @property
    def position_range(self):
        return -self.position_range_margin, self.axis.stroke + self.position_range_margin
