"""The evaluator's parameters (config/nodes.yaml ``evaluator_node``, config/axis.yaml),
described once (:data:`SCHEMA`) and validated, and its default output directory. ROS-free."""
import datetime
from dataclasses import dataclass
from pathlib import Path

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError
from pneumatic_common.realtime import NODE_SCHEMA
from pneumatic_plant.axis_schema import AXIS_SCHEMA
from pneumatic_plant.model import AxisParameters

from .mcap_recorder import COMPRESSIONS

#: s: the longest take_period accepted (a tenth of what the histories hold at 1 kHz).
MAX_TAKE_PERIOD = 1.0

#: evaluator_node's own parameters (config/nodes.yaml ``evaluator_node``), then every node's,
#: then the axis (:data:`pneumatic_plant.axis_schema.AXIS_SCHEMA`; the node keeps valve.* read-only).
SCHEMA = Schema(
    Param('output', 'string', 'bag directory; "" = runs/<date>_<time> under the current '
          'directory', read_only=True),
    Param('duration', 'double', 'sample time (state stamps) to record; 0 = until stopped',
          's', gt_eq=0.0, read_only=True),
    Param('compression', 'string', 'MCAP chunk compression', one_of=COMPRESSIONS,
          read_only=True),
    Param('chunk_size', 'int', 'uncompressed messages per MCAP chunk', 'bytes', gt=0,
          read_only=True),
    Param('take_period', 'double', 'wall-clock time between takes of the messages waiting '
          'in the recorded topics\' histories; below end_timeout', 's', gt=0.0,
          lt_eq=MAX_TAKE_PERIOD, read_only=True),
    Param('metrics_period', 'double', 'wall-clock time between published metrics, at least',
          's', gt=0.0, finite=True),
    Param('metrics_cpu_share', 'double', 'largest share of a core that evaluating the trial '
          'so far may take', gt=0.0, lt_eq=1.0),
    Param('steady_state_after', 'double', 'time from the first sample after which max |e| '
          'counts as steady state (recorded in the bag)', 's', gt_eq=0.0, read_only=True),
    Param('start_timeout', 'double', 'realtime: wall-clock time to wait, from the start, for '
          'a message of every other trial stream before subscribing to state anyway', 's',
          gt=0.0, finite=True, read_only=True),
    Param('end_timeout', 'double', 'wall-clock time to wait, once duration is reached, for '
          'the other streams to catch up', 's', gt=0.0, finite=True),
) + NODE_SCHEMA
EVALUATOR_PARAMETERS = tuple(n for n in SCHEMA.names() if n not in NODE_SCHEMA)
SCHEMA = SCHEMA + AXIS_SCHEMA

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
    start_timeout: float
    end_timeout: float

    @classmethod
    def from_parameters(cls, values):
        checked = SCHEMA.validate(values, EVALUATOR_PARAMETERS)
        settings = cls(axis=AxisParameters.from_parameters(values), **checked)
        if settings.take_period >= settings.end_timeout:
            raise ConfigError(f'parameter "take_period" = {settings.take_period!r}: must be '
                              f'below end_timeout ({settings.end_timeout!r} s)')
        return settings


def default_output():
    """runs/<date>_<time> under the current directory (a suffix if it exists)."""
    base = Path('runs') / datetime.datetime.now().strftime('%Y-%m-%d_%H-%M-%S')
    path, n = base, 1
    while path.exists():
        path, n = base.with_name(f'{base.name}_{n}'), n + 1
    return path
