"""Reference profiles with analytic position, velocity, acceleration and jerk.

Each profile's :meth:`evaluate` takes the profile time t in s (0 = start of the trial)
and returns (y m, dy m/s, ddy m/s^2, dddy m/s^3). The paper's reference (section III) is
``Sine(0.15, 1.0, 0.25)``: y_d = bias + amplitude sin(2 pi f t), so y_d(0) = 0.25 m with
y_d'(0) = 0.94 m/s while the piston starts at rest.

Parameters (reference_node in config/nodes.yaml): ``profile`` = sine | hold | steps |
multisine; ``sine_amplitude``, ``sine_frequency``, ``sine_bias``; ``hold_position``;
``step_positions``, ``step_dwell``, ``step_blend``; ``multisine_frequencies``,
``multisine_amplitude``, ``multisine_bias``; each but the lists ``step_positions`` and
``multisine_frequencies`` described once in :data:`SCHEMA`, which also checks each value
alone.
"""
import math

import numpy as np

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError


#: The profile parameters but the lists ``step_positions`` and ``multisine_frequencies``
#: (which a schema row does not describe: :func:`_number_list` checks them), in the order
#: checked.
SCHEMA = Schema(
    Param('profile', 'string', 'the reference profile',
          one_of=('hold', 'multisine', 'sine', 'steps')),
    Param('sine_amplitude', 'double', 'sine: amplitude', 'm', gt_eq=0.0, finite=True),
    Param('sine_frequency', 'double', 'sine: frequency', 'Hz', gt=0.0, finite=True),
    Param('sine_bias', 'double', 'sine: centre position', 'm', finite=True),
    Param('hold_position', 'double', 'hold: the position held', 'm', finite=True),
    Param('step_dwell', 'double', 'steps: time at each target, the blend included', 's',
          gt=0.0, finite=True),
    Param('step_blend', 'double', 'steps: time of the septic blend between targets; at most '
          'step_dwell', 's', gt=0.0, finite=True),
    Param('multisine_amplitude', 'double', 'multisine: the peak of the sum (the profile '
          'stays in multisine_bias +/- this)', 'm', gt=0.0, finite=True),
    Param('multisine_bias', 'double', 'multisine: centre position', 'm', finite=True),
)


def _checked(values, name):
    """``values[name]`` checked by its :data:`SCHEMA` row (an integer taken as a float)."""
    return SCHEMA.validate(values, [name])[name]


def _number_list(values, name):
    """``values[name]`` as a non-empty list of finite floats; else ConfigError naming it."""
    if name not in values:
        raise ConfigError(f'parameter "{name}" is not set')
    raw = values[name]
    try:
        numbers = [float(v) for v in raw]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'parameter "{name}" = {raw!r}: must be a list of numbers') from exc
    if not numbers or not all(math.isfinite(v) for v in numbers):
        raise ConfigError(
            f'parameter "{name}" = {raw!r}: must be a non-empty list of finite numbers')
    return numbers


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
        positions = _number_list(values, 'step_positions')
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


class Multisine:
    """A sum of sines with Schroeder phases, spanning bias +/- amplitude exactly:

        y_d = bias + amplitude * (2 s(t) - s_max - s_min) / (s_max - s_min),
        s(t) = sum_k sin(2 pi f_k t + phi_k),  phi_k = -(2 pi / N) sum_{l < k} (h_k - h_l)

    (k = 1 .. N), h_k = f_k / gcd(f) the harmonic numbers: Schroeder's phases (1970) for N
    tones of equal power, a low crest factor (-pi k (k - 1) / N for consecutive harmonics).
    Frequencies (Hz) are multiples of 1 mHz (:data:`FREQUENCY_GRID`), so s is periodic with
    period 1 / gcd(f) and its extremes s_min, s_max are found over one period: on a grid of
    :data:`PEAK_GRID_POINTS` points per period of the highest frequency, each local
    extreme refined by Newton's method on ds/dt. The profile reaches both ends of
    :meth:`bounds` and stays in it.
    """

    #: Hz: every frequency is a multiple of this.
    FREQUENCY_GRID = 1e-3
    #: Grid points per period of the highest frequency in the search for the extremes.
    PEAK_GRID_POINTS = 64

    def __init__(self, frequencies, amplitude, bias):
        steps = [round(float(f) / self.FREQUENCY_GRID) for f in frequencies]
        self.frequencies = tuple(m * self.FREQUENCY_GRID for m in steps)
        self.amplitude, self.bias = float(amplitude), float(bias)
        gcd, n = math.gcd(*steps), len(steps)
        harmonics = [m // gcd for m in steps]
        self.phases = tuple(-2.0 * math.pi / n * sum(h - g for g in harmonics[:k])
                            for k, h in enumerate(harmonics))
        self.extremes = self._extremes(1.0 / (gcd * self.FREQUENCY_GRID))
        low, high = self.extremes
        self._scale = 2.0 * self.amplitude / (high - low)
        self._offset = self.bias - self._scale * 0.5 * (high + low)

    @classmethod
    def from_parameters(cls, values):
        name = 'multisine_frequencies'
        frequencies = _number_list(values, name)
        for f in frequencies:
            steps = f / cls.FREQUENCY_GRID
            if not f > 0.0 or abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
                raise ConfigError(f'parameter "{name}" = {values[name]!r}: each must be a '
                                  f'positive multiple of {cls.FREQUENCY_GRID:g} Hz')
        if len(set(round(f / cls.FREQUENCY_GRID) for f in frequencies)) < len(frequencies):
            raise ConfigError(f'parameter "{name}" = {values[name]!r}: a frequency is '
                              'given twice')
        return cls(frequencies, _checked(values, 'multisine_amplitude'),
                   _checked(values, 'multisine_bias'))

    def _sum(self, t, order):
        """d^order s / dt^order at t (s; a float or a numpy array)."""
        sin, cos = (np.sin, np.cos) if isinstance(t, np.ndarray) else (math.sin, math.cos)
        wave = (sin, cos)[order % 2]          # d^n/dt^n sin = sin, cos, -sin, -cos
        sign = -1.0 if order >= 2 else 1.0
        total = 0.0
        for f, phi in zip(self.frequencies, self.phases):
            w = 2.0 * math.pi * f
            total = total + sign * w ** order * wave(w * t + phi)
        return total

    def _extremes(self, period):
        """(min s, max s) over one ``period`` (s): grid, then Newton on ds/dt."""
        points = int(math.ceil(period * max(self.frequencies) * self.PEAK_GRID_POINTS))
        t = np.arange(points) * (period / points)
        s = self._sum(t, 0)
        result = []
        for sign in (-1.0, 1.0):
            v = sign * s
            best = float(np.max(v))
            peaks = np.flatnonzero((v >= np.roll(v, 1)) & (v >= np.roll(v, -1)))
            for start in t[peaks[v[peaks] >= best - 0.1 * abs(best)]]:
                time = float(start)
                for _ in range(50):
                    step = self._sum(time, 1) / self._sum(time, 2)
                    time -= step
                    if abs(step) < 1e-15 * period:
                        break
                best = max(best, sign * self._sum(time, 0))
            result.append(sign * best)
        return tuple(result)

    def evaluate(self, t):
        k = self._scale
        return (self._offset + k * self._sum(t, 0), k * self._sum(t, 1), k * self._sum(t, 2),
                k * self._sum(t, 3))

    def bounds(self):
        return self.bias - self.amplitude, self.bias + self.amplitude


PROFILES = {'sine': Sine, 'hold': Hold, 'steps': Steps, 'multisine': Multisine}


def from_parameters(values):
    """The profile named by parameter ``profile``, built from its parameters."""
    name = values.get('profile')
    if name not in PROFILES:
        raise ConfigError(
            f'parameter "profile" = {name!r}: must be one of {", ".join(sorted(PROFILES))}')
    return PROFILES[name].from_parameters(values)
