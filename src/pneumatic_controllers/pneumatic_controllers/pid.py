"""PID position control, eq. (8) of Weist & Arteaga, with the options of control_toolbox's Pid.

    u = Kp e + Ki integral(e dt) + Kd de/dt,   e = y_d - y   (m)                    (8)

Output u in V (valve command). Gains: ``p`` in V/m, ``i`` in V/(m s), ``d`` in V s/m. The
paper's gains are in conductance units (u in m^3/(s Pa)); with ``gains_unit: conductance``
:meth:`PidGains.from_parameters` converts them with the plant's own mapping
(pneumatic_plant.model.conductance_to_voltage): Kp = 2.5e-6 -> 250 V/m for
C_max = 1e-7 m^3/(s Pa) at 10 V.

One update with period dt (s):

    e       = y_d - y, or 0 when |e| <= error_deadband
    P       = p e
    D       = d * (derivative of e), or d * (-(derivative of y)) when
              derivative_on_measurement; the derivative is the backward difference
              (x_k - x_{k-1}) / dt, filtered when derivative_filter_time_constant Tf > 0:
              D_k = (Tf D_{k-1} + d (x_k - x_{k-1})) / (Tf + dt)   (backward Euler of
              d s / (Tf s + 1)); 0 on the first sample
    I       = I_{k-1} + i e dt, clamped to [i_clamp_min, i_clamp_max] (V) unless both are 0
    u_unsat = P + I + D;  u = clamp(u_unsat, u_clamp_min, u_clamp_max)

Anti-windup (``antiwindup_strategy``):

* ``none`` - the integral runs freely (the paper).
* ``conditional_integration`` - when u is saturated and e drives u_unsat further into the
  limit (e u_unsat > 0), the integral keeps its previous value for this sample.
* ``back_calculation`` - the stored integral is corrected by dt / T_t (u - u_unsat); T_t is
  ``tracking_time_constant`` (s), or when 0 sqrt(Td Ti) = sqrt(d / i) (Ti = p / i if d = 0),
  control_toolbox's default.

The I term is stored in V (the integral of i e), so a runtime change of ``i`` causes no
jump of the output.
"""
import enum
import math
from dataclasses import dataclass, replace
from typing import NamedTuple

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError
from pneumatic_plant import model
from pneumatic_plant.model import AxisParameters

from .controller import (OUTPUT_LIMITS, Controller, FastKernel, check_finite,
                         check_output_limits, clamp, read_gains)


class AntiwindupStrategy(enum.Enum):
    NONE = 'none'
    BACK_CALCULATION = 'back_calculation'
    CONDITIONAL_INTEGRATION = 'conditional_integration'

    @classmethod
    def parse(cls, text):
        """The strategy named ``text``; ConfigError listing the valid names otherwise."""
        for strategy in cls:
            if strategy.value == text:
                return strategy
        valid = ', '.join(s.value for s in cls)
        raise ConfigError(f'parameter "antiwindup_strategy" = {text!r}: must be one of {valid}')


GAINS_UNITS = ('conductance', 'volt')
_GAIN = 'with gains_unit volt; with conductance: u in m^3/(s Pa) for the same error'

#: pid_node's parameters (config/nodes.yaml ``pid_node``), described once: the law's
#: schema (``from_parameters.SCHEMA``, :func:`pneumatic_controllers.laws.schema`). The
#: rules between them (the clamps' order, the valve range) are :meth:`PidGains.validate`'s,
#: which checks the gains after their conversion to volts.
SCHEMA = Schema(
    Param('gains_unit', 'string', 'unit of p, i, d: volt (V per m of error) or conductance '
          '(the paper\'s u, converted through valve.conductance_max)', one_of=GAINS_UNITS),
    Param('p', 'double', f'Kp, proportional gain: V/m {_GAIN}', gt_eq=0.0, finite=True),
    Param('i', 'double', f'Ki, integral gain: V/(m s) {_GAIN}', gt_eq=0.0, finite=True),
    Param('d', 'double', f'Kd, derivative gain: V s/m {_GAIN}', gt_eq=0.0, finite=True),
    Param('i_clamp_min', 'double', 'lower bound of the I term; both 0: no clamp; at most '
          'i_clamp_max', 'V', finite=True),
    Param('i_clamp_max', 'double', 'upper bound of the I term; both 0: no clamp', 'V',
          finite=True),
    Param('antiwindup_strategy', 'string', 'none: the integral runs freely (the paper); '
          'conditional_integration: held while saturated; back_calculation: corrected by '
          'dt / tracking_time_constant (u - u_unsat)',
          one_of=tuple(s.value for s in AntiwindupStrategy)),
    Param('tracking_time_constant', 'double', 'T_t of back_calculation; 0 = sqrt(Ti Td), '
          'or Ti when d = 0', 's', gt_eq=0.0, finite=True),
    Param('derivative_on_measurement', 'bool', 'true: D acts on -y only (no kick from the '
          'reference)'),
    Param('derivative_filter_time_constant', 'double', 'Tf of the first-order filter of the '
          'D term; 0 = unfiltered', 's', gt_eq=0.0, finite=True),
    Param('error_deadband', 'double', 'e = 0 when |e| is at most this', 'm', gt_eq=0.0,
          finite=True),
) + OUTPUT_LIMITS


@dataclass(frozen=True)
class PidGains:
    """Gains and options of :class:`Pid`; gains in volts (see the module docstring)."""

    p: float                                  # V/m
    i: float                                  # V/(m s)
    d: float                                  # V s/m
    i_clamp_min: float = 0.0                  # V; both 0 = no integral clamp
    i_clamp_max: float = 0.0                  # V
    u_clamp_min: float = -10.0                # V
    u_clamp_max: float = 10.0                 # V
    antiwindup_strategy: str = 'none'
    tracking_time_constant: float = 0.0       # s; 0 = default (see module docstring)
    derivative_on_measurement: bool = False
    derivative_filter_time_constant: float = 0.0  # s; 0 = unfiltered
    error_deadband: float = 0.0               # m

    @classmethod
    def from_parameters(cls, values, axis):
        """Build from ROS parameters; ``gains_unit`` conductance converts p, i, d to volts
        with ``axis`` (AxisParameters: valve.conductance_max, valve.voltage_max)."""
        unit = values.get('gains_unit', 'volt')
        if unit not in GAINS_UNITS:
            raise ConfigError(
                f'parameter "gains_unit" = {unit!r}: must be one of {", ".join(GAINS_UNITS)}')
        gains = read_gains(cls, values)
        if unit == 'conductance':
            gains = replace(gains, **{k: model.conductance_to_voltage(axis, getattr(gains, k))
                                      for k in ('p', 'i', 'd')})
        gains.validate(voltage_max=axis.voltage_max)
        return gains

    def validate(self, voltage_max=None):
        """Raise ConfigError naming the first unusable value."""
        check_finite(self)
        AntiwindupStrategy.parse(self.antiwindup_strategy)
        for name in ('p', 'i', 'd', 'tracking_time_constant', 'derivative_filter_time_constant',
                     'error_deadband'):
            if getattr(self, name) < 0.0:
                raise ConfigError(f'parameter "{name}" = {getattr(self, name)!r}: must be >= 0')
        if self.i_clamp_min > self.i_clamp_max:
            raise ConfigError(f'parameter "i_clamp_min" = {self.i_clamp_min!r}: '
                              f'must not exceed i_clamp_max = {self.i_clamp_max!r}')
        check_output_limits(self.u_clamp_min, self.u_clamp_max, voltage_max)

    @property
    def strategy(self):
        return AntiwindupStrategy.parse(self.antiwindup_strategy)

    def tracking_time(self):
        """T_t of back-calculation (s): the parameter, or control_toolbox's default."""
        if self.tracking_time_constant > 0.0:
            return self.tracking_time_constant
        if self.i == 0.0:
            return math.inf
        return math.sqrt(self.d / self.i) if self.d > 0.0 else self.p / self.i


#: Integer codes of :class:`AntiwindupStrategy` in :class:`PidKernelGains`.
STRATEGY_CODES = {AntiwindupStrategy.NONE: 0, AntiwindupStrategy.BACK_CALCULATION: 1,
                  AntiwindupStrategy.CONDITIONAL_INTEGRATION: 2}


class PidKernelGains(NamedTuple):
    """:class:`PidGains` as :func:`pid_kernel` reads them: floats, the strategy as its
    :data:`STRATEGY_CODES` code, T_t of back-calculation resolved (s, inf when i = 0)."""

    p: float
    i: float
    d: float
    i_clamp_min: float
    i_clamp_max: float
    u_clamp_min: float
    u_clamp_max: float
    strategy: int
    tracking_time: float
    derivative_on_measurement: bool
    derivative_filter_time_constant: float
    error_deadband: float


def kernel_gains(gains: PidGains) -> PidKernelGains:
    """The kernel form of validated ``gains``."""
    return PidKernelGains(
        gains.p, gains.i, gains.d, gains.i_clamp_min, gains.i_clamp_max, gains.u_clamp_min,
        gains.u_clamp_max, STRATEGY_CODES[gains.strategy], gains.tracking_time(),
        bool(gains.derivative_on_measurement), gains.derivative_filter_time_constant,
        gains.error_deadband)


#: The kernel's memory before the first sample: (integral V, has a previous derivative
#: input 0/1, that input m, filtered D term V).
INITIAL_MEMORY = (0.0, 0.0, 0.0, 0.0)


def pid_kernel(params, gains, memory, sample, reference, dt):
    """One update of eq. (8) (module docstring), a pure function numba compiles unchanged.

    :param params: unused (the PID has no model); any value.
    :param gains: :class:`PidKernelGains`.
    :param memory: (integral V, has_previous 0/1, previous derivative input m, D term V).
    :returns: (u V, new memory, terms) with terms in the order of :attr:`Pid.TERM_NAMES`
        followed by ``saturated``.
    """
    g = gains
    y = sample[0]
    error = reference[0] - y
    if abs(error) <= g.error_deadband:
        error = 0.0
    integral, has_previous, previous, d_term = memory

    signal = -y if g.derivative_on_measurement else error
    if has_previous != 0.0 and dt > 0.0:
        tf = g.derivative_filter_time_constant
        d_term = (tf * d_term + g.d * (signal - previous)) / (tf + dt)
    elif has_previous == 0.0:
        d_term = 0.0

    p_term = g.p * error
    candidate = integral + g.i * error * dt
    if g.i_clamp_min != 0.0 or g.i_clamp_max != 0.0:
        candidate = clamp(candidate, g.i_clamp_min, g.i_clamp_max)
    u_unsat = p_term + candidate + d_term
    u = clamp(u_unsat, g.u_clamp_min, g.u_clamp_max)

    if g.strategy == 2:                     # conditional_integration
        if u != u_unsat and error * u_unsat > 0.0:
            candidate = integral
            u_unsat = p_term + candidate + d_term
            u = clamp(u_unsat, g.u_clamp_min, g.u_clamp_max)
    i_term = candidate
    if g.strategy == 1:                     # back_calculation
        candidate += dt / g.tracking_time * (u - u_unsat)

    saturated = 1.0 if u != u_unsat else 0.0
    return u, (candidate, 1.0, signal, d_term), (error, p_term, i_term, d_term, u_unsat,
                                                 saturated)


class Pid(Controller):
    """Eq. (8) with the options of :class:`PidGains`, computed by :func:`pid_kernel`.
    Memory: :data:`INITIAL_MEMORY`'s layout."""

    TERM_NAMES = ('error', 'p_term', 'i_term', 'd_term', 'u_unsat')

    def __init__(self, gains):
        gains.validate()
        self.gains = gains
        super().__init__()

    def set_gains(self, gains):
        """Swap in validated gains, keeping the integral and derivative memory."""
        gains.validate()
        self.gains = gains

    def reset(self):
        self._memory = INITIAL_MEMORY

    def _build_kernel_gains(self):
        return kernel_gains(self.gains)

    def fast_kernel(self) -> FastKernel:
        """:func:`pid_kernel` with the current gains and memory (see
        :class:`~pneumatic_controllers.controller.FastKernel`)."""
        return FastKernel(pid_kernel, None, self._kernel_gains(), self._memory,
                          (pid_kernel, clamp))

    def _update(self, sample, reference, dt):
        u, self._memory, terms = pid_kernel(None, self._kernel_gains(), self._memory, sample,
                                            reference, dt)
        return u, dict(zip(TERMS, terms))


TERMS = Pid.TERM_NAMES + ('saturated',)


def from_parameters(values):
    """A :class:`Pid` from a node's flat parameters (pid_node in config/nodes.yaml plus
    the valve.* of config/axis.yaml)."""
    return Pid(PidGains.from_parameters(values, AxisParameters.from_parameters(values)))


from_parameters.SCHEMA = SCHEMA
