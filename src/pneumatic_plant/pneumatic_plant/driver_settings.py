"""The driver's parameters, validated (config/nodes.yaml ``driver_node``, config/axis.yaml).

:class:`DriverSettings` is built from the node's flat parameter values; a value that cannot
work raises :class:`pneumatic_plant.params.ConfigError` naming the parameter
(docs/hardware.md, "Parameters").
"""
import math
from dataclasses import dataclass

from . import device_protocol as protocol
from .device_calibration import SensorCalibration
from .model import AxisParameters
from .params import ConfigError, require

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
        settings = cls(
            axis=axis,
            calibration=SensorCalibration.from_parameters(values, axis),
            local_address=require(values, 'local_address', str),
            local_port=require(values, 'local_port', int),
            device_address=require(values, 'device_address', str),
            device_port=require(values, 'device_port', int),
            autostart=require(values, 'autostart', bool),
            **{name: require(values, name) for name in (
                'position_range_margin', 'pressure_range_min', 'pressure_range_max',
                'velocity_range_max', 'soft_limit_margin', 'valve_voltage_limit',
                'velocity_filter_cutoff', 'command_timeout', 'stale_timeout',
                'safe_frame_period', 'diagnostics_period', 'configure_timeout')})
        settings.validate()
        return settings

    def validate(self):
        def bad(name, why):
            raise ConfigError(f'parameter "{name}" = {getattr(self, name)!r}: {why}')

        for name in ('position_range_margin', 'pressure_range_min', 'pressure_range_max',
                     'velocity_range_max', 'soft_limit_margin', 'valve_voltage_limit',
                     'velocity_filter_cutoff', 'command_timeout', 'stale_timeout',
                     'safe_frame_period', 'diagnostics_period', 'configure_timeout'):
            if not math.isfinite(getattr(self, name)):
                bad(name, 'must be finite')
        for name in ('velocity_range_max', 'velocity_filter_cutoff', 'command_timeout',
                     'stale_timeout', 'safe_frame_period', 'diagnostics_period',
                     'configure_timeout'):
            if getattr(self, name) <= 0.0:
                bad(name, 'must be > 0')
        axis = self.axis
        if self.position_range_margin < 0.0:
            bad('position_range_margin', 'must be >= 0 m')
        if self.pressure_range_min < 0.0:
            bad('pressure_range_min', 'must be >= 0 Pa (pressures are absolute)')
        if self.pressure_range_min > axis.atmospheric_pressure:
            bad('pressure_range_min', f'must be <= model.atmospheric_pressure '
                                      f'({axis.atmospheric_pressure:g} Pa), or normal '
                                      'readings are rejected')
        if self.pressure_range_max < axis.supply_pressure:
            bad('pressure_range_max', f'must be >= model.supply_pressure '
                                      f'({axis.supply_pressure:g} Pa), or normal readings '
                                      'are rejected')
        if not 0.0 <= self.soft_limit_margin < axis.stroke / 2.0:
            bad('soft_limit_margin', f'must lie in [0, model.stroke / 2) = '
                                     f'[0, {axis.stroke / 2.0:g}) m')
        if not 0.0 <= self.valve_voltage_limit <= axis.voltage_max:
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
