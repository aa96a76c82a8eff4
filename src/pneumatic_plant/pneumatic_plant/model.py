"""The servo-pneumatic axis of Weist & Arteaga, eqs. (2)-(7), as plain Python.

State ``x = (y, dy, p1, p2)`` (eq. 1): piston position in m, velocity in m/s, and the
absolute pressures of chambers 1 and 2 in Pa. Input: the valve voltage in V, mapped to
the paper's control signal ``u`` (an effective sonic conductance, m^3/(s Pa)) by
``u = C_max * V / voltage_max`` (:class:`Valve`, ``AxisParameters.valve``).

    dy/dt  = dy                                                              (2)
    d2y/dt2 = (A1 p1 - A2 p2 - (A1 - A2) p_atm - F_fric(dy) + F_stop(y, dy)) / M   (3)
    dp1/dt = gamma / (V10 + A1 y)       * (R T m1 - A1 dy p1)                (4)
    dp2/dt = gamma / (V20 + A2 (L - y)) * (R T m2 + A2 dy p2)                (5)
    m1, m2: ISO 6358 orifice flows through the valve, positive into the chamber (6), (7),
            less / plus the leak k (p1 - p2) from chamber 1 to chamber 2 (off: k = 0)

For u > 0 the valve connects chamber 1 to supply and chamber 2 to exhaust; for u < 0 the
other way round. F_stop is the end stops' contact force (positive towards +y). The rates in
:func:`pneumatic_plant.step_rates.step_rates` choose the integrator's sub-step (:mod:`pneumatic_plant.simulator`).
docs/model.md gives each interpretation of the printed equations.
"""
import math
from dataclasses import dataclass, fields
from functools import cached_property

from pneumatic_common.params import ConfigError, require

from .axis_schema import AXIS_SCHEMA

#: Field name -> ROS parameter name, for every physical parameter (config/axis.yaml).
PARAMETER_NAMES = {}

@dataclass(frozen=True)
class AxisParameters:
    """Physical parameters of the axis, SI units; see config/axis.yaml for each."""

    piston_area_1: float            # A1, m^2
    piston_area_2: float            # A2, m^2
    mass: float                     # M, kg
    atmospheric_pressure: float     # p_atm, Pa
    viscous_friction: float         # B, N s/m
    coulomb_friction: float         # N
    stribeck_friction: float        # N (peak above Coulomb)
    stribeck_velocity: float        # m/s
    friction_smoothing_velocity: float  # m/s
    adiabatic_index: float          # gamma
    dead_volume_1: float            # V10, m^3
    dead_volume_2: float            # V20, m^3
    stroke: float                   # L, m
    gas_constant: float             # R, J/(kg K)
    temperature: float              # T, K
    air_density: float              # rho0, kg/m^3
    supply_pressure: float          # p_s, Pa
    critical_pressure_ratio: float  # b
    laminar_pressure_ratio: float
    end_stop_stiffness: float       # N/m
    end_stop_damping: float         # N s/m
    end_stop_damping_depth: float   # m
    initial_position: float         # m
    initial_velocity: float         # m/s
    initial_pressure_1: float       # Pa
    initial_pressure_2: float       # Pa
    voltage_max: float              # V
    conductance_max: float          # C_max, m^3/(s Pa)
    # The effects of a real axis (docs/model.md), each off at its default.
    dead_zone: float = 0.0                  # V, valve dead zone
    spool_time_constant: float = 0.0        # s, first-order spool lag
    negative_conductance_ratio: float = 1.0  # C_max for u < 0, per C_max for u > 0
    transport_delay_samples: int = 0        # periods between a sample and its command
    leakage_conductance: float = 0.0        # k, kg/(s Pa): leak k (p1 - p2) from 1 to 2
    position_noise: float = 0.0             # m, std dev of the measured position
    pressure_noise: float = 0.0             # Pa, std dev of each measured pressure
    position_resolution: float = 0.0        # m, quantisation step of the position
    pressure_resolution: float = 0.0        # Pa, quantisation step of each pressure

    @classmethod
    def from_parameters(cls, values):
        """Build from a flat {ros_parameter_name: value} mapping and validate."""
        kwargs = {f.name: require(values, PARAMETER_NAMES[f.name], f.type)
                  for f in fields(cls)}
        params = cls(**kwargs)
        params.validate()
        return params

    def validate(self):
        """Raise ConfigError naming the first parameter outside its physical range: every
        value finite, then each value's own range (:data:`AXIS_SCHEMA`), then the rules
        between values."""
        def bad(field, why):
            value = getattr(self, field)
            raise ConfigError(f'parameter "{PARAMETER_NAMES[field]}" = {value!r}: {why}')

        for f in fields(self):
            if not math.isfinite(getattr(self, f.name)):
                bad(f.name, 'must be finite')
        for f in fields(self):
            AXIS_SCHEMA[PARAMETER_NAMES[f.name]].check(getattr(self, f.name))
        if not self.critical_pressure_ratio < self.laminar_pressure_ratio < 1.0:
            bad('laminar_pressure_ratio', 'must be in (critical_pressure_ratio, 1)')
        if self.supply_pressure <= self.atmospheric_pressure:
            bad('supply_pressure', 'must exceed model.atmospheric_pressure')
        if self.piston_area_2 > self.piston_area_1:
            bad('piston_area_2', 'must not exceed model.piston_area_1 (the rod side)')
        if not self.dead_zone < self.voltage_max:
            bad('dead_zone', 'must be below valve.voltage_max')
        if not 0.0 <= self.initial_position <= self.stroke:
            bad('initial_position', 'must lie in [0, model.stroke]')
        for name in ('initial_pressure_1', 'initial_pressure_2'):
            if not self.atmospheric_pressure <= getattr(self, name) <= self.supply_pressure:
                bad(name, 'must lie in [atmospheric_pressure, supply_pressure]')

    def initial_state(self):
        """(y, dy, p1, p2) at the start of a trial."""
        return (self.initial_position, self.initial_velocity,
                self.initial_pressure_1, self.initial_pressure_2)

    @cached_property
    def valve(self) -> 'Valve':
        """The :class:`Valve` of these parameters (valve.voltage_max, valve.conductance_max,
        valve.negative_conductance_ratio)."""
        return Valve(self.voltage_max, self.conductance_max, self.negative_conductance_ratio)


_SECTIONS = {'valve': ('voltage_max', 'conductance_max', 'dead_zone', 'spool_time_constant',
                       'negative_conductance_ratio', 'transport_delay_samples'),
             'sensor': ('position_noise', 'pressure_noise', 'position_resolution',
                        'pressure_resolution')}
for _name in (f.name for f in fields(AxisParameters)):
    PARAMETER_NAMES[_name] = next((section for section, names in _SECTIONS.items()
                                   if _name in names), 'model') + '.' + _name
del _name


@dataclass(frozen=True)
class Valve:
    """The proportional valve's map between its voltage and the paper's control signal u.

    u = C_max * V / voltage_max: an effective sonic conductance in m^3/(s Pa), signed
    (u > 0 connects chamber 1 to supply); for V < 0 times ``negative_conductance_ratio``
    (a valve whose two directions differ). Every voltage <-> u conversion of the suite goes
    through one of these, built from the parameter set (:attr:`AxisParameters.valve`, or
    a bag's own metadata offline). Works on floats and numpy arrays alike; no clamping.
    """

    voltage_max: float          # V: the valve's range is [-voltage_max, voltage_max]
    conductance_max: float      # C_max, m^3/(s Pa): u at +voltage_max
    negative_conductance_ratio: float = 1.0   # |u| at -voltage_max, per C_max

    def conductance(self, voltage):
        """u (m^3/(s Pa)) for a valve voltage (V): :func:`valve_conductance`."""
        return valve_conductance(self.voltage_max, self.conductance_max,
                                 self.negative_conductance_ratio, voltage)

    def voltage(self, conductance):
        """The valve voltage (V) giving u = ``conductance`` (m^3/(s Pa)):
        :func:`valve_voltage`, the inverse of :meth:`conductance`."""
        return valve_voltage(self.voltage_max, self.conductance_max,
                             self.negative_conductance_ratio, conductance)


def valve_conductance(voltage_max, conductance_max, negative_ratio, voltage):
    """u (m^3/(s Pa)) for a valve voltage (V): C_max * V / voltage_max, times
    ``negative_ratio`` where V < 0. Floats or numpy arrays; the maths of :class:`Valve`."""
    u = conductance_max * voltage / voltage_max
    if negative_ratio == 1.0:
        return u
    return u * (1.0 + (negative_ratio - 1.0) * (voltage < 0.0))


def valve_voltage(voltage_max, conductance_max, negative_ratio, conductance):
    """The valve voltage (V) giving u = ``conductance`` (m^3/(s Pa)): u * voltage_max /
    C_max, divided by ``negative_ratio`` where u < 0 (the inverse of
    :func:`valve_conductance`)."""
    voltage = conductance * voltage_max / conductance_max
    if negative_ratio == 1.0:
        return voltage
    return voltage / (1.0 + (negative_ratio - 1.0) * (conductance < 0.0))


def voltage_to_conductance(params, voltage):
    """The paper's u (m^3/(s Pa)) for a valve voltage (V): what ``params.valve.conductance``
    gives, from the fields (so that compiled code can call it too)."""
    return valve_conductance(params.voltage_max, params.conductance_max,
                             params.negative_conductance_ratio, voltage)


def conductance_to_voltage(params, conductance):
    """Inverse of :func:`voltage_to_conductance` (no clamping): ``params.valve.voltage``."""
    return valve_voltage(params.voltage_max, params.conductance_max,
                         params.negative_conductance_ratio, conductance)


def flow_function(ratio, b, laminar_ratio):
    """ISO 6358 flow function phi(r) of the pressure ratio r = p_down / p_up in [0, 1].

    1 (choked) for r <= b; sqrt(1 - ((r - b) / (1 - b))^2) (subsonic) up to
    ``laminar_ratio``; then linear to 0 at r = 1 (laminar), continuous with the subsonic
    branch, so that the flow has no infinite slope at r = 1.
    """
    if ratio <= b:
        return 1.0
    if ratio <= laminar_ratio:
        s = (ratio - b) / (1.0 - b)
        return math.sqrt(1.0 - s * s)
    s = (laminar_ratio - b) / (1.0 - b)
    return math.sqrt(1.0 - s * s) * (1.0 - ratio) / (1.0 - laminar_ratio)


def orifice_flow(params, conductance, p_from, p_to):
    """Mass flow (kg/s) from ``p_from`` to ``p_to`` (Pa) through a sonic conductance (>= 0).

    m = C rho0 p_up phi(p_down / p_up), negative when p_to > p_from (the flow reverses).
    """
    b, r_lam = params.critical_pressure_ratio, params.laminar_pressure_ratio
    rho0 = params.air_density
    if p_from >= p_to:
        if p_from <= 0.0:
            return 0.0
        return conductance * rho0 * p_from * flow_function(p_to / p_from, b, r_lam)
    return -conductance * rho0 * p_to * flow_function(p_from / p_to, b, r_lam)


def chamber_flows(params, u, p1, p2):
    """(m1, m2): mass flows into chambers 1 and 2 (kg/s) for the paper's u (m^3/(s Pa)),
    the leak between them included (:func:`leakage_flow`)."""
    if u >= 0.0:
        m1 = orifice_flow(params, u, params.supply_pressure, p1)
        m2 = -orifice_flow(params, u, p2, params.atmospheric_pressure)
    else:
        m1 = -orifice_flow(params, -u, p1, params.atmospheric_pressure)
        m2 = orifice_flow(params, -u, params.supply_pressure, p2)
    if params.leakage_conductance:
        leak = leakage_flow(params, p1, p2)
        m1 -= leak
        m2 += leak
    return m1, m2


def leakage_flow(params, p1, p2):
    """Mass flow (kg/s) leaking past the piston from chamber 1 to chamber 2:
    k (p1 - p2) with k = ``leakage_conductance`` (kg/(s Pa)); negative from 2 to 1."""
    return params.leakage_conductance * (p1 - p2)


def pneumatic_force(params, p1, p2):
    """Net pneumatic force on the piston (N): A1 p1 - A2 p2 - (A1 - A2) p_atm (eq. 3)."""
    return (params.piston_area_1 * p1 - params.piston_area_2 * p2
            - (params.piston_area_1 - params.piston_area_2) * params.atmospheric_pressure)


def friction_force(params, velocity):
    """Friction (N) opposing motion: viscous B*dy (the paper's F_FRVIS) plus optional
    Coulomb and Stribeck terms, (Fc + Fs exp(-(dy/vs)^2)) tanh(dy/v_eps)."""
    force = params.viscous_friction * velocity
    if params.coulomb_friction or params.stribeck_friction:
        static = params.coulomb_friction + params.stribeck_friction * math.exp(
            -(velocity / params.stribeck_velocity) ** 2)
        force += static * math.tanh(velocity / params.friction_smoothing_velocity)
    return force


def end_stop_force(params, y, velocity):
    """Contact force (N) of the end stops at y = 0 and y = L, zero inside the stroke.

    A stiff spring with damping that ramps in over ``end_stop_damping_depth`` (so the
    force is continuous at first contact); it only pushes, never pulls.
    """
    if y < 0.0:
        depth, rate = -y, -velocity
        sign = 1.0
    elif y > params.stroke:
        depth, rate = y - params.stroke, velocity
        sign = -1.0
    else:
        return 0.0
    ramp = min(1.0, depth / params.end_stop_damping_depth)
    return sign * max(0.0, params.end_stop_stiffness * depth
                      + params.end_stop_damping * ramp * rate)


def chamber_volumes(params, y):
    """(V1, V2) in m^3 at position y (m); kept positive if a stop is penetrated deeply."""
    v1 = params.dead_volume_1 + params.piston_area_1 * y
    v2 = params.dead_volume_2 + params.piston_area_2 * (params.stroke - y)
    return max(v1, 0.01 * params.dead_volume_1), max(v2, 0.01 * params.dead_volume_2)


def acceleration(params, y, velocity, p1, p2):
    """Piston acceleration (m/s^2) from eq. (3), end stops included."""
    return (pneumatic_force(params, p1, p2) - friction_force(params, velocity)
            + end_stop_force(params, y, velocity)) / params.mass


def derivatives(params, state, u):
    """dx/dt of eqs. (2)-(5) at ``state = (y, dy, p1, p2)`` for the paper's u."""
    y, velocity, p1, p2 = state
    m1, m2 = chamber_flows(params, u, p1, p2)
    v1, v2 = chamber_volumes(params, y)
    gamma, rt = params.adiabatic_index, params.gas_constant * params.temperature
    return (velocity,
            acceleration(params, y, velocity, p1, p2),
            gamma / v1 * (rt * m1 - params.piston_area_1 * velocity * p1),
            gamma / v2 * (rt * m2 + params.piston_area_2 * velocity * p2))


def flow_function_slope(ratio, b, laminar_ratio):
    """|d phi / d r| of :func:`flow_function` (0 when choked)."""
    if ratio <= b:
        return 0.0
    s_lam = (laminar_ratio - b) / (1.0 - b)
    if ratio <= laminar_ratio:
        s = (ratio - b) / (1.0 - b)
        return s / ((1.0 - b) * math.sqrt(1.0 - s * s))
    return math.sqrt(1.0 - s_lam * s_lam) / (1.0 - laminar_ratio)
