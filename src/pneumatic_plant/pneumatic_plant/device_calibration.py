"""Raw sensor counts <-> physical units, as the driver reads them and the emulator makes them.

Each sensor is linear: ``value = offset + scale * counts``. The parameters (same names in
the ``driver_node`` and ``device_emulator`` sections of config/nodes.yaml):

    calibration.position_scale     m per count          calibration.position_offset    m
    calibration.pressure_1_scale   Pa per count         calibration.pressure_1_offset  Pa abs
    calibration.pressure_2_scale   Pa per count         calibration.pressure_2_offset  Pa abs

Velocity, when the device measures one, is in position counts per second: it uses the
position scale and no offset. A gauge-pressure sensor has offset = the atmospheric pressure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError, require

if TYPE_CHECKING:
    from .model import AxisParameters

I32_MIN, I32_MAX = -(1 << 31), (1 << 31) - 1


def calibration_schema(prefix: str = 'calibration.') -> Schema:
    """The six calibration parameters, described (description, unit, finite). A scale must
    also be non-zero, which a range cannot say: :meth:`LinearSensor.validate` checks it,
    and :meth:`SensorCalibration.from_parameters` that the axis's range fits the i32 field."""
    params = []
    for field, unit, what in (('position', 'm', 'position'),
                              ('pressure_1', 'Pa', 'chamber 1 pressure (absolute)'),
                              ('pressure_2', 'Pa', 'chamber 2 pressure (absolute)')):
        params += [Param(f'{prefix}{field}_scale', 'double', f'{what} per sensor count '
                         '(value = offset + scale * counts); non-zero', f'{unit}/count',
                         finite=True),
                   Param(f'{prefix}{field}_offset', 'double', f'{what} at 0 counts', unit,
                         finite=True)]
    return Schema(*params)


#: The sensor calibration of driver_node (and of the emulated sensors of device_emulator).
CALIBRATION_SCHEMA = calibration_schema()


@dataclass(frozen=True)
class LinearSensor:
    """``value = offset + scale * counts``; ``name`` is the parameter prefix for messages."""

    name: str
    scale: float
    offset: float

    def validate(self) -> None:
        if not math.isfinite(self.scale) or self.scale == 0.0:
            raise ConfigError(f'parameter "{self.name}_scale" = {self.scale!r}: must be finite '
                              'and non-zero')
        if not math.isfinite(self.offset):
            raise ConfigError(f'parameter "{self.name}_offset" = {self.offset!r}: must be finite')

    def to_physical(self, counts: int) -> float:
        return self.offset + self.scale * counts

    def to_counts(self, value: float) -> int:
        """Nearest count for ``value``, saturated to the i32 field (as an ADC saturates)."""
        counts = round((value - self.offset) / self.scale)
        return min(I32_MAX, max(I32_MIN, counts))

    def require_representable(self, low: float, high: float, what: str) -> None:
        """ConfigError unless ``[low, high]`` (physical units) maps inside the i32 field."""
        for value in (low, high):
            counts = (value - self.offset) / self.scale
            if not I32_MIN <= counts <= I32_MAX:
                raise ConfigError(
                    f'parameters "{self.name}_scale", "{self.name}_offset" = {self.scale!r}, '
                    f'{self.offset!r}: {what} {value!r} maps to {counts:.4g} counts, outside '
                    'the protocol\'s i32 field')


@dataclass(frozen=True)
class SensorCalibration:
    """Position and both chamber pressure sensors."""

    position: LinearSensor
    pressure_1: LinearSensor
    pressure_2: LinearSensor

    @classmethod
    def from_parameters(cls, values: dict[str, Any], axis: AxisParameters,
                        prefix: str = 'calibration.') -> SensorCalibration:
        """Build from {name: value} and check it against the axis (AxisParameters): the
        stroke and the pressures from atmospheric to supply must be representable."""
        sensors = {}
        for field in ('position', 'pressure_1', 'pressure_2'):
            name = prefix + field
            sensors[field] = LinearSensor(name, require(values, name + '_scale'),
                                          require(values, name + '_offset'))
            sensors[field].validate()
        calibration = cls(**sensors)
        calibration.position.require_representable(0.0, axis.stroke, 'position')
        for sensor in (calibration.pressure_1, calibration.pressure_2):
            sensor.require_representable(axis.atmospheric_pressure, axis.supply_pressure,
                                         'pressure')
        return calibration

    def velocity_to_physical(self, counts_per_second: int) -> float:
        return self.position.scale * counts_per_second

    def velocity_to_counts(self, velocity: float) -> int:
        counts = round(velocity / self.position.scale)
        return min(I32_MAX, max(I32_MIN, counts))
