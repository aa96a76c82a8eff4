"""A voltage dither added to any law's command: a pseudo-random +/-amplitude sequence
switching every ``hold`` s, for identification (fast voltage changes excite the spool lag,
small ones around 0 V the dead zone; docs/controllers.md "Dither").

The value is a pure function of the sample stamp (integer ns): interval j = floor(stamp /
hold_ns) gets the sign of one bit of splitmix64(seed, j), so a sample sent again gets the
same value, a lockstep run over ROS gives the offline loop's commands bit for bit
(:func:`pneumatic_eval.closed_loop.run` with ``dither=``), and no state is kept.

Parameters (config/nodes.yaml ``/**``, the controller.* group): ``controller.dither_amplitude``
(V; 0 = off, the default), ``controller.dither_hold`` (s), ``controller.dither_seed``. The
command with the dither is limited to [-valve.voltage_max, valve.voltage_max]; off, the
command is returned as it is (the same float object).
"""
from dataclasses import dataclass

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import require

#: The dither's parameters, in the order of :class:`Dither`'s first three fields.
SCHEMA = Schema(
    Param('controller.dither_amplitude', 'double', 'identification dither added to the '
          'law\'s command: +/- this, pseudo-random; 0 = off', 'V', gt_eq=0.0, finite=True),
    Param('controller.dither_hold', 'double', 'time the dither holds each value', 's',
          gt=0.0, finite=True),
    Param('controller.dither_seed', 'int', 'seed of the dither sequence',
          bounds=(0, 2 ** 63 - 1)),
)

_MASK = (1 << 64) - 1


def _splitmix64(x: int) -> int:
    """The splitmix64 finaliser (Steele, Lea, Flood 2014) of a 64-bit integer."""
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


@dataclass(frozen=True)
class Dither:
    """+/- ``amplitude`` V, a new pseudo-random sign every ``hold`` s of stamp time,
    sequence ``seed``; commands with it limited to +/- ``voltage_max`` V."""

    amplitude: float
    hold: float
    seed: int = 0
    voltage_max: float = 10.0

    @classmethod
    def from_parameters(cls, values: dict) -> 'Dither':
        """From the controller.dither_* parameters and valve.voltage_max.

        :raises ConfigError: naming the parameter that is unusable."""
        checked = SCHEMA.validate(values)
        return cls(*checked.values(), voltage_max=require(values, 'valve.voltage_max'))

    @property
    def hold_ns(self) -> int:
        return max(1, round(self.hold * 1e9))

    def voltage(self, stamp_ns: int) -> float:
        """The dither (V) at sample stamp ``stamp_ns`` (ns): +/-amplitude, 0 when off."""
        if not self.amplitude:
            return 0.0
        interval = int(stamp_ns) // self.hold_ns
        bits = _splitmix64((_splitmix64(self.seed & _MASK) + interval) & _MASK)
        return self.amplitude if bits >> 63 else -self.amplitude

    def add(self, command: float, stamp_ns: int, invalid: bool = False) -> float:
        """The command (V) answering the sample at ``stamp_ns`` with the dither added and
        limited to +/- voltage_max; ``command`` itself when off or ``invalid`` (a law's
        0 V for a non-finite input stays 0 V)."""
        if not self.amplitude or invalid:
            return command
        limit = self.voltage_max
        return min(limit, max(-limit, command + self.voltage(stamp_ns)))


#: The dither of a default configuration: off.
OFF = Dither(0.0, 0.02)
