"""Exact (input-output) linearization, eqs. (9)-(16) of Weist & Arteaga.

From the controller's own model (pneumatic_plant.model with its AxisParameters), the
position has relative degree 3 in the paper's u (m^3/(s Pa)):

    y''' = alpha(x) + beta(x) u                                                (11)

Differentiating eq. (3) with only the viscous friction B dy (the paper's F_FRVIS; its
F_FRNL is "not considered", so Coulomb/Stribeck friction is not compensated) and
substituting eqs. (4), (5):

    alpha = (1/M) [ -A1^2 gamma dy p1 / V1 - A2^2 gamma dy p2 / V2 - B ddy ]     (12)
    beta  = (1/M) [ A1 gamma R T rho0 psi1 / V1 + A2 gamma R T rho0 psi2 / V2 ]  (13)-(15)

with V1, V2 the chamber volumes (model.chamber_volumes: the paper's L01 + y and
L + L02 - y times the areas) and psi the upstream pressure times the flow function of the
branch the valve takes (psi1 = p_s phi(p1/p_s), psi2 = p2 phi(p_atm/p2) for u >= 0;
psi1 = p1 phi(p_atm/p1), psi2 = p_s phi(p2/p_s) for u < 0). beta is evaluated through
model.chamber_flows at a unit conductance of the branch's sign, so the controller and the
plant share one flow formula. The acceleration ddy is not measured: it comes from the
measured pressures through eq. (3) (model.acceleration).

The new input (eq. 16 with the jerk feed-forward the relative degree requires; the paper
prints the second derivative, see docs/controllers.md):

    v = y_d''' + k_a (y_d'' - ddy) + k_v (y_d' - dy) + k_y (y_d - y)           (16)

so that e = y_d - y obeys e''' + k_a e'' + k_v e' + k_y e = 0, with the gains the
coefficients of (s - s1)(s - s2)(s - s3) for the chosen poles (paper: -6, -100, -100 ->
k_a = 206 1/s, k_v = 11200 1/s^2, k_y = 60000 1/s^3).

The branch of beta follows the sign of v - alpha (the sign u will have). Where beta nears 0
(both chambers near the end of their branch's pressure range: the filling one near
supply, the exhausting one near atmosphere) it is floored at
``beta_min_fraction`` * beta_ref, beta_ref being beta at mid-stroke with both chambers at
(p_s + p_atm) / 2; then

    u = (v - alpha) / beta     (m^3/(s Pa))                                     (9)

is converted to volts with model.conductance_to_voltage, past the dead zone of the model
the law carries (valve_dynamics.dead_zone_inverse: V + sign(V) valve.dead_zone; nothing
with the default dead zone of 0) and clamped to [u_clamp_min, u_clamp_max].
"""
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError, require
from pneumatic_plant import model, valve_dynamics
from pneumatic_plant.model import AxisParameters

from .controller import (OUTPUT_LIMITS, Controller, FastKernel, check_finite,
                         check_output_limits, clamp)


def gains_from_poles(poles):
    """(k_a, k_v, k_y) of s^3 + k_a s^2 + k_v s + k_y = prod(s - pole), poles real < 0."""
    try:
        poles = [float(p) for p in poles]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'parameter "poles" = {poles!r}: must be 3 numbers') from exc
    if len(poles) != 3:
        raise ConfigError(f'parameter "poles" = {poles!r}: needs exactly 3 poles')
    if not all(math.isfinite(p) and p < 0.0 for p in poles):
        raise ConfigError(f'parameter "poles" = {poles!r}: every pole must be real and < 0')
    _, k_a, k_v, k_y = np.poly(poles)
    return float(k_a), float(k_v), float(k_y)


#: fl_node's parameters (config/nodes.yaml ``fl_node``) but ``poles`` (a list of three
#: doubles, which a schema row does not describe), described once: the law's schema
#: (``from_parameters.SCHEMA``). The rules between them (all three k_* or none, Hurwitz,
#: the output limits) are :class:`FeedbackLinearizationGains`'.
SCHEMA = Schema(
    Param('k_a', 'double', 'k_a of eq. (16); k_a, k_v, k_y all non-zero override the '
          'poles', '1/s', gt_eq=0.0, finite=True),
    Param('k_v', 'double', 'k_v of eq. (16); 0 = from the poles', '1/s^2', gt_eq=0.0,
          finite=True),
    Param('k_y', 'double', 'k_y of eq. (16), below k_a k_v; 0 = from the poles', '1/s^3',
          gt_eq=0.0, finite=True),
    Param('beta_min_fraction', 'double', 'beta is kept at least this fraction of beta at '
          'mid-stroke, mid-pressure', gt=0.0, lt=1.0),
) + OUTPUT_LIMITS


@dataclass(frozen=True)
class FeedbackLinearizationGains:
    """k_a (1/s), k_v (1/s^2), k_y (1/s^3) of eq. (16), the beta floor, output limits (V)."""

    k_a: float
    k_v: float
    k_y: float
    beta_min_fraction: float = 0.01
    u_clamp_min: float = -10.0
    u_clamp_max: float = 10.0

    @classmethod
    def from_parameters(cls, values, voltage_max=None):
        """Gains from ``poles``, or from ``k_a``, ``k_v``, ``k_y`` when all three are non-zero."""
        direct = [require(values, name) for name in ('k_a', 'k_v', 'k_y')]
        if all(direct):
            k_a, k_v, k_y = direct
        elif any(direct):
            raise ConfigError('parameters "k_a", "k_v", "k_y": set all three (non-zero) to '
                              f'override the poles, or none; got {direct}')
        else:
            if 'poles' not in values:
                raise ConfigError('parameter "poles" is not set')
            try:
                poles = list(values['poles'])
            except TypeError as exc:
                raise ConfigError(f'parameter "poles" = {values["poles"]!r}: must be a list') from exc
            k_a, k_v, k_y = gains_from_poles(poles)
        gains = cls(k_a, k_v, k_y, require(values, 'beta_min_fraction'),
                    require(values, 'u_clamp_min'), require(values, 'u_clamp_max'))
        gains.validate(voltage_max)
        return gains

    def validate(self, voltage_max=None):
        """Raise ConfigError unless the error dynamics are stable (Hurwitz) and the rest
        is in range."""
        check_finite(self)
        for name in ('k_a', 'k_v', 'k_y'):
            if getattr(self, name) <= 0.0:
                raise ConfigError(f'parameter "{name}" = {getattr(self, name)!r}: must be > 0')
        if not self.k_a * self.k_v > self.k_y:
            raise ConfigError(f'parameter "k_y" = {self.k_y!r}: must be below k_a * k_v = '
                              f'{self.k_a * self.k_v!r} for stable error dynamics (Hurwitz)')
        if not 0.0 < self.beta_min_fraction < 1.0:
            raise ConfigError(
                f'parameter "beta_min_fraction" = {self.beta_min_fraction!r}: must be in (0, 1)')
        check_output_limits(self.u_clamp_min, self.u_clamp_max, voltage_max)


def alpha(params, y, dy, p1, p2, ddy):
    """alpha(x) of eq. (12), m/s^3; ``ddy`` = the acceleration from eq. (3)."""
    v1, v2 = model.chamber_volumes(params, y)
    gamma, a1, a2 = params.adiabatic_index, params.piston_area_1, params.piston_area_2
    return (-a1 * a1 * gamma * dy * p1 / v1 - a2 * a2 * gamma * dy * p2 / v2
            - params.viscous_friction * ddy) / params.mass


def beta(params, y, p1, p2, branch):
    """beta(x) of eqs. (13)-(15), m/s^3 per m^3/(s Pa), for the valve branch
    ``branch`` = +1 (u >= 0: chamber 1 fills) or -1 (u < 0: chamber 2 fills)."""
    m1, m2 = model.chamber_flows(params, float(branch), p1, p2)
    v1, v2 = model.chamber_volumes(params, y)
    gain = params.adiabatic_index * params.gas_constant * params.temperature / params.mass
    return branch * gain * (params.piston_area_1 * m1 / v1 - params.piston_area_2 * m2 / v2)


def reference_beta(params):
    """beta at mid-stroke with both chambers at (p_s + p_atm) / 2, branch u >= 0."""
    p_mid = 0.5 * (params.supply_pressure + params.atmospheric_pressure)
    return beta(params, 0.5 * params.stroke, p_mid, p_mid, 1)


def third_order_model(params) -> tuple[float, float, float]:
    """(n0 m/(s^3 V), d1 1/s^2, d2 1/s) of the linear third-order model
    y''' = -d2 y'' - d1 y' + n0 u of eq. (22), from the axis ``params``: eqs. (11)-(15)
    linearised at rest at mid-stroke with both chambers at (p_s + p_atm) / 2, u the valve
    voltage (per volt past any dead zone): d1 and d2 from alpha, n0 from beta of branch
    u >= 0 times the conductance per volt. Sliding mode's ``nominal_model: axis``."""
    y0 = 0.5 * params.stroke
    p_mid = 0.5 * (params.supply_pressure + params.atmospheric_pressure)
    d1 = -alpha(params, y0, 1.0, p_mid, p_mid, 0.0)
    d2 = -alpha(params, y0, 0.0, p_mid, p_mid, 1.0)
    n0 = beta(params, y0, p_mid, p_mid, 1) * model.voltage_to_conductance(params, 1.0)
    return n0, d1, d2


class FeedbackLinearizationKernelGains(NamedTuple):
    """What :func:`fl_kernel` reads: k_a, k_v, k_y, the beta floor itself (beta_min,
    m/s^3 per m^3/(s Pa): beta_min_fraction * :func:`reference_beta`), output limits (V)."""

    k_a: float
    k_v: float
    k_y: float
    beta_min: float
    u_clamp_min: float
    u_clamp_max: float


def kernel_gains(params, gains: FeedbackLinearizationGains) -> FeedbackLinearizationKernelGains:
    """The kernel form of validated ``gains`` for the law's model ``params``."""
    return FeedbackLinearizationKernelGains(
        gains.k_a, gains.k_v, gains.k_y, gains.beta_min_fraction * reference_beta(params),
        gains.u_clamp_min, gains.u_clamp_max)


def fl_kernel(params, gains, memory, sample, reference, dt):
    """One update of eqs. (9)-(16), a pure function numba compiles unchanged.

    :param params: the law's own model (AxisParameters, or its compiled NamedTuple).
    :param gains: :class:`FeedbackLinearizationKernelGains`; ``memory``: () (none).
    :returns: (u V, memory, terms in the order of :attr:`FeedbackLinearization.TERM_NAMES`
        followed by ``saturated``).
    """
    g = gains
    y, dy, p1, p2 = sample
    y_d, dy_d, ddy_d, dddy_d = reference
    ddy = model.acceleration(params, y, dy, p1, p2)
    a = alpha(params, y, dy, p1, p2, ddy)
    v = dddy_d + g.k_a * (ddy_d - ddy) + g.k_v * (dy_d - dy) + g.k_y * (y_d - y)
    b = beta(params, y, p1, p2, 1 if v - a >= 0.0 else -1)
    floored = b < g.beta_min
    if floored:
        b = g.beta_min
    u_conductance = (v - a) / b
    u_unsat = valve_dynamics.dead_zone_inverse(
        params.dead_zone, model.conductance_to_voltage(params, u_conductance))
    u = clamp(u_unsat, g.u_clamp_min, g.u_clamp_max)
    saturated = 1.0 if u != u_unsat else 0.0
    return u, memory, (y_d - y, ddy, a, b, v, u_conductance, u_unsat,
                       1.0 if floored else 0.0, saturated)


class FeedbackLinearization(Controller):
    """Eqs. (9)-(16) by :func:`fl_kernel`, with the controller's own model ``params``
    (AxisParameters)."""

    TERM_NAMES = ('error', 'ddy', 'alpha', 'beta', 'v', 'u_conductance', 'u_unsat',
                  'beta_floored')

    def __init__(self, params, gains):
        gains.validate()
        self.params = params
        self.gains = gains
        super().__init__()

    @property
    def beta_min(self) -> float:
        """The floor of beta (m/s^3 per m^3/(s Pa)): beta_min_fraction * reference_beta."""
        return self._kernel_gains().beta_min

    def reset(self):
        self._memory = ()

    def _build_kernel_gains(self):
        return kernel_gains(self.params, self.gains)

    def fast_kernel(self) -> FastKernel:
        """:func:`fl_kernel` with this law's model and gains (see
        :class:`~pneumatic_controllers.controller.FastKernel`)."""
        return FastKernel(fl_kernel, self.params, self._kernel_gains(), self._memory,
                          (fl_kernel, alpha, beta, clamp))

    def _update(self, sample, reference, dt):
        u, self._memory, terms = fl_kernel(self.params, self._kernel_gains(), self._memory,
                                           sample, reference, dt)
        return u, dict(zip(TERMS, terms))


TERMS = FeedbackLinearization.TERM_NAMES + ('saturated',)


def from_parameters(values):
    """A :class:`FeedbackLinearization` from a node's flat parameters: its gains (fl_node in
    config/nodes.yaml) and its own model (model.*, valve.*: config/axis.yaml by default)."""
    params = AxisParameters.from_parameters(values)
    return FeedbackLinearization(
        params, FeedbackLinearizationGains.from_parameters(values, params.voltage_max))


from_parameters.SCHEMA = SCHEMA
