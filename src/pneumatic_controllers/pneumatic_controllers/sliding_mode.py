"""Sliding mode control, eqs. (17)-(22) of Weist & Arteaga (the design of their ref. [2]).

Sliding surface (eq. 17 as intended: the printed one repeats y_d for each derivative and
names x2 where y is meant; x1 = y, x2 = dy):

    S = (ddy - y_d'') + 2 lambda (dy - y_d') + lambda^2 (y - y_d)      (m/s^2)     (17)

written, as the paper writes it, in y - y_d: with the tracking error e = y_d - y used
everywhere else, S = -(e'' + 2 lambda e' + lambda^2 e).

Control (V):

    u   = u_eq + u_s                                                               (18)
    u_s = -k_s sat(S / phi),  sat(z) = z for |z| <= 1, sign(z) otherwise           (19), (20)
    u_eq = (1/n0) [ y_d''' + d2 ddy + d1 dy - 2 lambda (ddy - y_d'')
                    - lambda^2 (dy - y_d') ]                                        (21)

u_eq makes dS/dt = 0 for the nominal third-order plant

    y''' = -d2 y'' - d1 y' + n0 u                                                  (22)

(the paper prints y_2 for the position). n0 (m/(s^3 V)), d1 (1/s^2), d2 (1/s) are by default
(``nominal_model: gains``) the parameters of that name, the paper's numbers from its ref. [2],
whose u is taken to be the valve voltage; with ``nominal_model: axis`` they follow from the
law's own axis model (:func:`.feedback_linearization.third_order_model`: eqs. (11)-(15)
linearised at mid-stroke), so that a model identified from a rig (docs/identification.md)
reaches u_eq too; the paper's printed saturation
"-1e-7 to 3.5e7" is read as a typo, and u is clamped to [u_clamp_min, u_clamp_max] (V).
The acceleration ddy is not measured: it comes from the measured pressures through eq. (3)
(model.acceleration) with the controller's own model parameters.
"""
from dataclasses import dataclass
from typing import NamedTuple

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError
from pneumatic_plant import model
from pneumatic_plant.model import AxisParameters

from .controller import (OUTPUT_LIMITS, Controller, FastKernel, check_finite,
                         check_output_limits, clamp, read_gains)
from .feedback_linearization import third_order_model

#: Field -> ROS parameter name where they differ (``lambda`` is a Python keyword).
PARAMETER_RENAMES = {'lambda_': 'lambda'}

#: Where eq. (22)'s n0, d1, d2 come from: the parameters of that name, or the axis model.
NOMINAL_MODELS = ('gains', 'axis')

#: smc_node's parameters (config/nodes.yaml ``smc_node``), described once: the law's
#: schema (``from_parameters.SCHEMA``); the output limits' rules are
#: :meth:`SlidingModeGains.validate`'s.
SCHEMA = Schema(
    Param('lambda', 'double', 'lambda, slope of the sliding surface S (eq. 17)', '1/s',
          gt=0.0, finite=True),
    Param('k_s', 'double', 'k_s, switching gain (eq. 19)', 'V', gt_eq=0.0, finite=True),
    Param('phi', 'double', 'phi, boundary layer width of S (eq. 20)', 'm/s^2', gt=0.0,
          finite=True),
    Param('n0', 'double', 'n0, input gain of the nominal model (eq. 22)', 'm/(s^3 V)', gt=0.0,
          finite=True),
    Param('d1', 'double', 'd1, velocity coefficient of the nominal model (eq. 22)', '1/s^2',
          finite=True),
    Param('d2', 'double', 'd2, acceleration coefficient of the nominal model (eq. 22)', '1/s',
          finite=True),
    Param('nominal_model', 'string', 'where n0, d1, d2 come from: gains (the parameters '
          'n0, d1, d2) or axis (the law\'s axis model linearised at mid-stroke)',
          one_of=NOMINAL_MODELS),
) + OUTPUT_LIMITS


@dataclass(frozen=True)
class SlidingModeGains:
    """lambda (1/s), k_s (V), phi (m/s^2), nominal model n0, d1, d2, output limits (V), and
    ``nominal_model``: 'gains' (n0, d1, d2 as given) or 'axis' (from the law's axis model)."""

    lambda_: float
    k_s: float
    phi: float
    n0: float
    d1: float
    d2: float
    u_clamp_min: float = -10.0
    u_clamp_max: float = 10.0
    nominal_model: str = 'gains'

    @classmethod
    def from_parameters(cls, values, voltage_max=None):
        gains = read_gains(cls, values, PARAMETER_RENAMES)
        gains.validate(voltage_max)
        return gains

    def validate(self, voltage_max=None):
        """Raise ConfigError naming the first unusable value."""
        check_finite(self, PARAMETER_RENAMES)
        for field, name in (('lambda_', 'lambda'), ('phi', 'phi'), ('n0', 'n0')):
            if getattr(self, field) <= 0.0:
                raise ConfigError(f'parameter "{name}" = {getattr(self, field)!r}: must be > 0')
        if self.k_s < 0.0:
            raise ConfigError(f'parameter "k_s" = {self.k_s!r}: must be >= 0')
        if self.nominal_model not in NOMINAL_MODELS:
            raise ConfigError(f'parameter "nominal_model" = {self.nominal_model!r}: must be '
                              f'one of {", ".join(NOMINAL_MODELS)}')
        check_output_limits(self.u_clamp_min, self.u_clamp_max, voltage_max)


def sat(z):
    """Eq. (20): z inside [-1, 1], its sign outside."""
    return -1.0 if z < -1.0 else 1.0 if z > 1.0 else z


class SlidingModeKernelGains(NamedTuple):
    """:class:`SlidingModeGains` as :func:`smc_kernel` reads them (``lam`` = lambda)."""

    lam: float
    k_s: float
    phi: float
    n0: float
    d1: float
    d2: float
    u_clamp_min: float
    u_clamp_max: float


def kernel_gains(gains: SlidingModeGains, params=None) -> SlidingModeKernelGains:
    """The kernel form of validated ``gains``; with ``nominal_model`` 'axis', n0, d1, d2 of
    the axis model ``params`` (:func:`.feedback_linearization.third_order_model`)."""
    n0, d1, d2 = (third_order_model(params) if gains.nominal_model == 'axis'
                  else (gains.n0, gains.d1, gains.d2))
    return SlidingModeKernelGains(gains.lambda_, gains.k_s, gains.phi, n0, d1, d2,
                                  gains.u_clamp_min, gains.u_clamp_max)


def smc_kernel(params, gains, memory, sample, reference, dt):
    """One update of eqs. (17)-(22), a pure function numba compiles unchanged.

    :param params: the law's own model (AxisParameters, or its compiled NamedTuple) for
        ddy from eq. (3).
    :param gains: :class:`SlidingModeKernelGains`; ``memory``: () (the law has none).
    :returns: (u V, memory, terms in the order of :attr:`SlidingMode.TERM_NAMES` followed
        by ``saturated``).
    """
    g = gains
    y, dy, p1, p2 = sample
    y_d, dy_d, ddy_d, dddy_d = reference
    lam = g.lam
    ddy = model.acceleration(params, y, dy, p1, p2)
    s = (ddy - ddy_d) + 2.0 * lam * (dy - dy_d) + lam * lam * (y - y_d)
    u_s = -g.k_s * sat(s / g.phi)
    u_eq = (dddy_d + g.d2 * ddy + g.d1 * dy - 2.0 * lam * (ddy - ddy_d)
            - lam * lam * (dy - dy_d)) / g.n0
    u_unsat = u_eq + u_s
    u = clamp(u_unsat, g.u_clamp_min, g.u_clamp_max)
    in_layer = 1.0 if abs(s) <= g.phi else 0.0
    saturated = 1.0 if u != u_unsat else 0.0
    return u, memory, (y_d - y, ddy, s, u_eq, u_s, u_unsat, in_layer, saturated)


class SlidingMode(Controller):
    """Eqs. (17)-(22) by :func:`smc_kernel`; ``params`` (AxisParameters) serves ddy from
    eq. (3) and, with ``nominal_model: axis``, n0, d1, d2."""

    TERM_NAMES = ('error', 'ddy', 'S', 'u_eq', 'u_s', 'u_unsat', 'in_boundary_layer')

    def __init__(self, params, gains):
        gains.validate()
        self.params = params
        self.gains = gains
        super().__init__()

    def reset(self):
        self._memory = ()

    def _build_kernel_gains(self):
        return kernel_gains(self.gains, self.params)

    def fast_kernel(self) -> FastKernel:
        """:func:`smc_kernel` with this law's model and gains (see
        :class:`~pneumatic_controllers.controller.FastKernel`)."""
        return FastKernel(smc_kernel, self.params, self._kernel_gains(), self._memory,
                          (smc_kernel, sat, clamp))

    def _update(self, sample, reference, dt):
        u, self._memory, terms = smc_kernel(self.params, self._kernel_gains(), self._memory,
                                            sample, reference, dt)
        return u, dict(zip(TERMS, terms))


TERMS = SlidingMode.TERM_NAMES + ('saturated',)


def from_parameters(values):
    """A :class:`SlidingMode` from a node's flat parameters: its gains (smc_node in
    config/nodes.yaml) and its own model for eq. (3) (config/axis.yaml by default)."""
    params = AxisParameters.from_parameters(values)
    return SlidingMode(params, SlidingModeGains.from_parameters(values, params.voltage_max))


from_parameters.SCHEMA = SCHEMA
