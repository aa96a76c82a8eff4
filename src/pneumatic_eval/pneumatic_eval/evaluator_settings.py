"""The evaluator's parameters (config/nodes.yaml ``evaluator_node``, config/axis.yaml),
validated, and its default output directory. ROS-free."""
import datetime
from dataclasses import dataclass
from pathlib import Path

from pneumatic_plant.model import AxisParameters
from pneumatic_plant.params import ConfigError, check_durations, require

from .mcap_recorder import COMPRESSIONS

#: s: the longest take_period accepted (a tenth of what the histories hold at 1 kHz).
MAX_TAKE_PERIOD = 1.0

@dataclass(frozen=True)
class EvaluatorSettings:
    """The evaluator's parameters (config/nodes.yaml ``evaluator_node``, config/axis.yaml)."""

    axis: AxisParameters
    output: str
    duration: float
    compression: str
    chunk_size: int
    take_period: float
    metrics_period: float
    metrics_cpu_share: float
    steady_state_after: float
    end_timeout: float

    @classmethod
    def from_parameters(cls, values):
        settings = cls(axis=AxisParameters.from_parameters(values),
                       output=require(values, 'output', str),
                       duration=require(values, 'duration'),
                       compression=require(values, 'compression', str),
                       chunk_size=require(values, 'chunk_size', int),
                       take_period=require(values, 'take_period'),
                       metrics_period=require(values, 'metrics_period'),
                       metrics_cpu_share=require(values, 'metrics_cpu_share'),
                       steady_state_after=require(values, 'steady_state_after'),
                       end_timeout=require(values, 'end_timeout'))
        settings.validate()
        return settings

    def validate(self):
        if self.compression not in COMPRESSIONS:
            raise ConfigError(f'parameter "compression" = {self.compression!r}: must be one of '
                              + ', '.join(COMPRESSIONS))
        if self.chunk_size <= 0:
            raise ConfigError(f'parameter "chunk_size" = {self.chunk_size!r}: must be > 0 bytes')
        if not self.duration >= 0.0:
            raise ConfigError(f'parameter "duration" = {self.duration!r}: must be >= 0 s')
        check_durations(self, ('take_period', 'metrics_period', 'end_timeout'))
        if self.take_period > MAX_TAKE_PERIOD or self.take_period >= self.end_timeout:
            raise ConfigError(f'parameter "take_period" = {self.take_period!r}: must be at most '
                              f'{MAX_TAKE_PERIOD:g} s (the histories hold 10 s at 1 kHz) and '
                              f'below end_timeout ({self.end_timeout!r} s)')
        if not 0.0 < self.metrics_cpu_share <= 1.0:
            raise ConfigError(f'parameter "metrics_cpu_share" = {self.metrics_cpu_share!r}: '
                              'must be in (0, 1]')
        if not self.steady_state_after >= 0.0:
            raise ConfigError(f'parameter "steady_state_after" = {self.steady_state_after!r}: '
                              'must be >= 0 s')


def default_output():
    """runs/<date>_<time> under the current directory (a suffix if it exists)."""
    base = Path('runs') / datetime.datetime.now().strftime('%Y-%m-%d_%H-%M-%S')
    path, n = base, 1
    while path.exists():
        path, n = base.with_name(f'{base.name}_{n}'), n + 1
    return path
