"""Reference profiles with analytic position, velocity, acceleration and jerk.

Each profile's :meth:`evaluate` takes the profile time t in s (0 = start of the trial)
and returns (y m, dy m/s, ddy m/s^2, dddy m/s^3). The paper's reference (section III) is
``Sine(0.15, 1.0, 0.25)``: y_d = bias + amplitude sin(2 pi f t), so y_d(0) = 0.25 m with
y_d'(0) = 0.94 m/s while the piston starts at rest.

Parameters (reference_node in config/nodes.yaml): ``profile`` = sine | hold | steps;
``sine_amplitude``, ``sine_frequency``, ``sine_bias``; ``hold_position``;
``step_positions``, ``step_dwell``, ``step_blend``; each but the list ``step_positions``
described once in :data:`SCHEMA`, which also checks each value alone.
"""
import math

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError


#: The profile parameters but ``step_positions`` (a list of numbers, which a schema row
#: does not describe: :meth:`Steps.from_parameters` checks it), in the order checked.
SCHEMA = Schema(
    Param('profile', 'string', 'the reference profile', one_of=('hold', 'sine', 'steps')),
    Param('sine_amplitude', 'double', 'sine: amplitude', 'm', gt_eq=0.0, finite=True),
    Param('sine_frequency', 'double', 'sine: frequency', 'Hz', gt=0.0, finite=True),
    Param('sine_bias', 'double', 'sine: centre position', 'm', finite=True),
    Param('hold_position', 'double', 'hold: the position held', 'm', finite=True),
    Param('step_dwell', 'double', 'steps: time at each target, the blend included', 's',
          gt=0.0, finite=True),
    Param('step_blend', 'double', 'steps: time of the septic blend between targets; at most '
          'step_dwell', 's', gt=0.0, finite=True),
)


def _checked(values, name):
    """``values[name]`` checked by its :data:`SCHEMA` row (an integer taken as a float)."""
    return SCHEMA.validate(values, [name])[name]


class Sine:
    """y_d = bias + amplitude sin(2 pi frequency t)  (m; amplitude m, frequency Hz)."""

    def __init__(self, amplitude, frequency, bias):
        self.amplitude, self.frequency, self.bias = float(amplitude), float(frequency), float(bias)

    @classmethod
    def from_parameters(cls, values):
        return cls(*(_checked(values, name)
                     for name in ('sine_amplitude', 'sine_frequency', 'sine_bias')))

    def evaluate(self, t):
        w = 2.0 * math.pi * self.frequency
        s, c = math.sin(w * t), math.cos(w * t)
        a = self.amplitude
        return (self.bias + a * s, a * w * c, -a * w * w * s, -a * w * w * w * c)

    def bounds(self):
        """(lowest, highest) position the profile reaches, m."""
        return self.bias - self.amplitude, self.bias + self.amplitude


class Hold:
    """y_d = position (m), all derivatives zero."""

    def __init__(self, position):
        self.position = float(position)

    @classmethod
    def from_parameters(cls, values):
        return cls(_checked(values, 'hold_position'))

    def evaluate(self, t):
        return (self.position, 0.0, 0.0, 0.0)

    def bounds(self):
        return self.position, self.position


class Steps:
    """Targets in turn, each for ``dwell`` s, joined by septic blends of ``blend`` s.

    Target k (k >= 1) is entered over t in [k dwell, k dwell + blend] by
    y = p_{k-1} + (p_k - p_{k-1}) g(tau), tau = (t - k dwell) / blend, with the septic
    g(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7, whose velocity, acceleration and
    jerk vanish at both ends. Before t = dwell the profile holds positions[0]; after the
    last blend it holds the last target.
    """

    def __init__(self, positions, dwell, blend):
        self.positions = [float(p) for p in positions]
        self.dwell, self.blend = float(dwell), float(blend)

    @classmethod
    def from_parameters(cls, values):
        if 'step_positions' not in values:
            raise ConfigError('parameter "step_positions" is not set')
        raw = values['step_positions']
        try:
            positions = [float(p) for p in raw]
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f'parameter "step_positions" = {raw!r}: must be a list of numbers') from exc
        if not positions or not all(math.isfinite(p) for p in positions):
            raise ConfigError(
                f'parameter "step_positions" = {raw!r}: must be a non-empty list of finite numbers')
        dwell = _checked(values, 'step_dwell')
        blend = _checked(values, 'step_blend')
        if not blend <= dwell:
            raise ConfigError(f'parameter "step_blend" = {blend!r}: must be in (0, step_dwell]')
        return cls(positions, dwell, blend)

    def evaluate(self, t):
        k = math.floor(t / self.dwell) if t > 0.0 else 0
        if k <= 0:
            return (self.positions[0], 0.0, 0.0, 0.0)
        if k >= len(self.positions):
            return (self.positions[-1], 0.0, 0.0, 0.0)
        tau = (t - k * self.dwell) / self.blend
        if tau >= 1.0:
            return (self.positions[k], 0.0, 0.0, 0.0)
        start, delta, T = self.positions[k - 1], self.positions[k] - self.positions[k - 1], self.blend
        t2 = tau * tau
        t3 = t2 * tau
        g = t3 * tau * (35.0 + tau * (-84.0 + tau * (70.0 - 20.0 * tau)))
        dg = t3 * (140.0 + tau * (-420.0 + tau * (420.0 - 140.0 * tau)))
        ddg = t2 * (420.0 + tau * (-1680.0 + tau * (2100.0 - 840.0 * tau)))
        dddg = tau * (840.0 + tau * (-5040.0 + tau * (8400.0 - 4200.0 * tau)))
        return (start + delta * g, delta * dg / T, delta * ddg / (T * T),
                delta * dddg / (T * T * T))

    def bounds(self):
        return min(self.positions), max(self.positions)


PROFILES = {'sine': Sine, 'hold': Hold, 'steps': Steps}


def from_parameters(values):
    """The profile named by parameter ``profile``, built from its parameters."""
    name = values.get('profile')
    if name not in PROFILES:
        raise ConfigError(
            f'parameter "profile" = {name!r}: must be one of {", ".join(sorted(PROFILES))}')
    return PROFILES[name].from_parameters(values)
