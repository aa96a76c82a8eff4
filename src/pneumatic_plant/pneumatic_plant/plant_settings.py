"""plant_node's parameters, validated (config/nodes.yaml ``plant_node``, config/axis.yaml).

:class:`PlantSettings` is built from the node's flat parameter values; a value that cannot
work raises :class:`pneumatic_plant.params.ConfigError` naming the parameter.
"""
from dataclasses import dataclass

from .model import AxisParameters
from .params import ConfigError, check_durations, require
from .realtime import realtime_settings

CLOCK_MODES = ('realtime', 'lockstep')
REALTIME_LOOPS = ('deadline', 'timer')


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
    realtime_priority: int
    lock_memory: bool
    cpu_affinity: int

    @classmethod
    def from_parameters(cls, values):
        priority, lock_memory, cpu_affinity = realtime_settings(values)
        settings = cls(
            axis=AxisParameters.from_parameters(values),
            rate_hz=require(values, 'rate_hz'),
            clock_mode=require(values, 'clock_mode', str),
            command_timeout=require(values, 'command_timeout'),
            duration=require(values, 'duration'),
            diagnostics_period=require(values, 'diagnostics_period'),
            lockstep_timeout=require(values, 'lockstep_timeout'),
            lockstep_resend_period=require(values, 'lockstep_resend_period'),
            lockstep_subscribers=require(values, 'lockstep_subscribers', int),
            realtime_loop=require(values, 'realtime_loop', str),
            deadline_spin_margin=require(values, 'deadline_spin_margin'),
            deadline_busy_wait=require(values, 'deadline_busy_wait'),
            realtime_priority=priority, lock_memory=lock_memory, cpu_affinity=cpu_affinity)
        settings.validate()
        return settings

    def validate(self):
        if not 0.0 < self.rate_hz <= 10000.0:
            raise ConfigError(f'parameter "rate_hz" = {self.rate_hz!r}: must be in (0, 10000] Hz')
        if self.clock_mode not in CLOCK_MODES:
            raise ConfigError(f'parameter "clock_mode" = {self.clock_mode!r}: must be one of '
                              + ', '.join(CLOCK_MODES))
        check_durations(self, ('command_timeout', 'diagnostics_period', 'lockstep_timeout',
                               'lockstep_resend_period'))
        if not self.duration >= 0.0:
            raise ConfigError(f'parameter "duration" = {self.duration!r}: must be >= 0 s')
        if self.lockstep_subscribers < 0:
            raise ConfigError('parameter "lockstep_subscribers" must be >= 0')
        if self.realtime_loop not in REALTIME_LOOPS:
            raise ConfigError(f'parameter "realtime_loop" = {self.realtime_loop!r}: must be one '
                              'of ' + ', '.join(REALTIME_LOOPS))
        if not 0.0 <= self.deadline_spin_margin < 1.0 / self.rate_hz:
            raise ConfigError('parameter "deadline_spin_margin" must be in [0, one period)')
        if not 0.0 <= self.deadline_busy_wait <= self.deadline_spin_margin:
            raise ConfigError(f'parameter "deadline_busy_wait" = {self.deadline_busy_wait!r}: '
                              'must be in [0, deadline_spin_margin]')

    @property
    def period_ns(self):
        return round(1e9 / self.rate_hz)
