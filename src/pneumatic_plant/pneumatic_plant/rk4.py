"""The plant's integration kernel: one period of classic RK4 of the axis model with the
valve held, on constants computed once per parameter set (:func:`plant_constants`).

:func:`rhs` is a locals-only copy of :func:`pneumatic_plant.model.derivatives` and
:func:`advance` applies the sub-step rule of :func:`pneumatic_plant.simulator.substeps` term
by term, so that the readable model stays the reference (the tests compare them). The
functions are jitable (floats, tuples, the constants; :mod:`pneumatic_plant.compiled`
compiles the same source), and several times faster than the readable model in Python.
:class:`pneumatic_plant.simulator.Simulator` runs them period by period.
"""
import math
from math import ceil, exp, sqrt, tanh
from typing import NamedTuple

from . import model

#: Default largest rate * sub-step for transient dynamics
#: (:func:`pneumatic_plant.simulator.substeps`).
RATE_STEP_LIMIT = 1.0
#: Default cap on the sub-steps of one period.
MAX_SUBSTEPS = 1000
#: rate * sub-step allowed for chambers settled on the laminar branch, per unit of
#: ``rate_step_limit``, never above 2.5 (RK4 is stable up to 2.785 on the real axis).
SETTLED_STEP_FACTOR = 2.5
#: Largest contact frequency * sub-step near an end stop, per unit of ``rate_step_limit``.
CONTACT_STEP_FACTOR = 1.0 / 3.0
#: Largest pressure change in one sub-step, as a fraction of the supply pressure, for a
#: chamber that may cross the critical ratio b (where phi'' jumps), per unit of
#: ``rate_step_limit``.
CHOKE_STEP_FRACTION = 0.04
#: Pa: bound on the estimated RK4 error of a chamber pressure over one period,
#: n (lambda h)^4 h |dp/dt| / 120, at ``rate_step_limit`` = 1.
PRESSURE_ERROR = 1.0


class PlantConstants(NamedTuple):
    """Every constant of :func:`advance` and :func:`derivatives`, computed once per parameter
    set by :func:`plant_constants` (SI units; ``inv_*`` are reciprocals, ``per_*`` the
    limits of :func:`~pneumatic_plant.simulator.substeps` as sub-step counts per unit rate
    or pressure speed)."""

    a1: float               # A1, m^2
    a2: float               # A2, m^2
    inv_mass: float         # 1/M, 1/kg
    f_atm: float            # (A1 - A2) p_atm, N
    viscous: float          # B, N s/m
    coulomb: float          # N
    stribeck: float         # N
    inv_v_stribeck: float   # s/m
    inv_v_smooth: float     # s/m
    nonlinear_friction: bool
    gamma: float
    v10: float              # m^3
    v20: float              # m^3
    v1_floor: float         # m^3: smallest chamber volumes (model.chamber_volumes)
    v2_floor: float
    stroke: float           # L, m
    rt: float               # R T, J/kg
    rho0: float             # kg/m^3
    p_s: float              # Pa
    p_atm: float            # Pa
    b: float
    r_lam: float
    inv_1mb: float          # 1 / (1 - b)
    inv_b: float            # 1 / b
    phi_lam: float          # phi at the laminar ratio
    inv_1mr: float          # 1 / (1 - laminar ratio)
    slope_lam: float        # |phi'| on the laminar branch
    k_stop: float           # N/m
    c_stop: float           # N s/m
    inv_depth: float        # 1/m
    leak: float             # k, kg/(s Pa)
    period: float           # s
    per_transient: float
    per_settled: float
    per_contact: float
    per_error: float
    per_choke: float
    max_substeps: int


def plant_constants(params: model.AxisParameters, period: float,
                    rate_step_limit: float = RATE_STEP_LIMIT,
                    max_substeps: int = MAX_SUBSTEPS) -> PlantConstants:
    """The :class:`PlantConstants` of ``params`` for periods of ``period`` s (the arguments
    of :class:`~pneumatic_plant.simulator.Simulator`, not checked here)."""
    b = params.critical_pressure_ratio
    r_lam = params.laminar_pressure_ratio
    inv_1mb = 1.0 / (1.0 - b)
    s_lam = (r_lam - b) * inv_1mb
    t = period
    return PlantConstants(
        a1=params.piston_area_1,
        a2=params.piston_area_2,
        inv_mass=1.0 / params.mass,
        f_atm=(params.piston_area_1 - params.piston_area_2) * params.atmospheric_pressure,
        viscous=params.viscous_friction,
        coulomb=params.coulomb_friction,
        stribeck=params.stribeck_friction,
        inv_v_stribeck=1.0 / params.stribeck_velocity,
        inv_v_smooth=1.0 / params.friction_smoothing_velocity,
        nonlinear_friction=bool(params.coulomb_friction or params.stribeck_friction),
        gamma=params.adiabatic_index,
        v10=params.dead_volume_1,
        v20=params.dead_volume_2,
        v1_floor=0.01 * params.dead_volume_1,
        v2_floor=0.01 * params.dead_volume_2,
        stroke=params.stroke,
        rt=params.gas_constant * params.temperature,
        rho0=params.air_density,
        p_s=params.supply_pressure,
        p_atm=params.atmospheric_pressure,
        b=b,
        r_lam=r_lam,
        inv_1mb=inv_1mb,
        inv_b=1.0 / b,
        phi_lam=math.sqrt(1.0 - s_lam * s_lam),
        inv_1mr=1.0 / (1.0 - r_lam),
        slope_lam=model.flow_function_slope(1.0, b, r_lam),
        k_stop=params.end_stop_stiffness,
        c_stop=params.end_stop_damping,
        inv_depth=1.0 / params.end_stop_damping_depth,
        leak=float(params.leakage_conductance),
        period=t,
        per_transient=t / rate_step_limit,
        per_settled=t / min(2.5, SETTLED_STEP_FACTOR * rate_step_limit),
        per_contact=t / (CONTACT_STEP_FACTOR * rate_step_limit),
        per_error=t / rate_step_limit * (t / (120.0 * PRESSURE_ERROR)) ** 0.25,
        per_choke=t / (CHOKE_STEP_FRACTION * rate_step_limit * params.supply_pressure),
        max_substeps=int(max_substeps))


# The kernels below are jitable (numba.extending.register_jitable, pneumatic_plant.compiled):
# floats, tuples and the constants only. Each unpacks the constants into locals first.
# rhs repeats model.derivatives and advance repeats substeps() term by term (same
# equations, same branches) without attribute look-ups or calls in between. rhs takes the
# valve as the flow coefficient g = |u| rho0 and the port pressure each chamber is connected
# to (p_s when filled, p_atm when exhausted); the flow into a chamber is then g * q with
# q = p_port phi(p / p_port) from the port, or -p phi(p_port / p) back.

def rhs(k: PlantConstants, y: float, v: float, p1: float, p2: float, g: float,
        port1: float, port2: float) -> tuple:
    """dx/dt (m/s, m/s^2, Pa/s, Pa/s) of :func:`pneumatic_plant.model.derivatives` for the
    valve as (g, port1, port2) (see above)."""
    (a1, a2, inv_mass, f_atm, viscous, coulomb, stribeck, inv_v_stribeck, inv_v_smooth,
     nonlinear_friction, gamma, v10, v20, v1_floor, v2_floor, stroke, rt, _, _, _, b, r_lam,
     inv_1mb, _, phi_lam, inv_1mr, _, k_stop, c_stop, inv_depth, leak,
     _, _, _, _, _, _, _) = k
    # model.chamber_volumes
    vol1 = v10 + a1 * y
    if vol1 < v1_floor:
        vol1 = v1_floor
    vol2 = v20 + a2 * (stroke - y)
    if vol2 < v2_floor:
        vol2 = v2_floor
    # model.orifice_flow from each port into its chamber, divided by g
    if port1 >= p1:
        r = p1 / port1
        if r <= b:
            q1 = port1
        elif r <= r_lam:
            s = (r - b) * inv_1mb
            q1 = port1 * sqrt(1.0 - s * s)
        else:
            q1 = port1 * (phi_lam * (1.0 - r) * inv_1mr)
    else:
        r = port1 / p1
        if r <= b:
            q1 = -p1
        elif r <= r_lam:
            s = (r - b) * inv_1mb
            q1 = -p1 * sqrt(1.0 - s * s)
        else:
            q1 = -p1 * (phi_lam * (1.0 - r) * inv_1mr)
    if port2 >= p2:
        r = p2 / port2
        if r <= b:
            q2 = port2
        elif r <= r_lam:
            s = (r - b) * inv_1mb
            q2 = port2 * sqrt(1.0 - s * s)
        else:
            q2 = port2 * (phi_lam * (1.0 - r) * inv_1mr)
    else:
        r = port2 / p2
        if r <= b:
            q2 = -p2
        elif r <= r_lam:
            s = (r - b) * inv_1mb
            q2 = -p2 * sqrt(1.0 - s * s)
        else:
            q2 = -p2 * (phi_lam * (1.0 - r) * inv_1mr)
    # model.pneumatic_force - model.friction_force
    force = a1 * p1 - a2 * p2 - f_atm - viscous * v
    if nonlinear_friction:
        w = v * inv_v_stribeck
        force -= (coulomb + stribeck * exp(-w * w)) * tanh(v * inv_v_smooth)
    # + model.end_stop_force
    if y < 0.0:
        ramp = -y * inv_depth
        stop = -k_stop * y - c_stop * (ramp if ramp < 1.0 else 1.0) * v
        if stop > 0.0:
            force += stop
    elif y > stroke:
        ramp = (y - stroke) * inv_depth
        stop = k_stop * (y - stroke) + c_stop * (ramp if ramp < 1.0 else 1.0) * v
        if stop > 0.0:
            force -= stop
    if leak:
        # model.leakage_flow, out of chamber 1 into chamber 2
        m_leak = leak * (p1 - p2)
        return (v, force * inv_mass,
                gamma / vol1 * (rt * (g * q1 - m_leak) - a1 * v * p1),
                gamma / vol2 * (rt * (g * q2 + m_leak) + a2 * v * p2))
    return (v, force * inv_mass,
            gamma / vol1 * (rt * (g * q1) - a1 * v * p1),
            gamma / vol2 * (rt * (g * q2) + a2 * v * p2))


def chamber_rate(k: PlantConstants, p: float, dp: float, port: float, area: float,
                 volume: float, floor: float, flow: float, reach: float,
                 speed: float) -> tuple:
    """(rate 1/s, settled, n) of one chamber: its rate in step_rates.step_rates, whether it
    stays on the laminar branch, and the sub-steps its pressure-error and choke-crossing
    limits of :func:`~pneumatic_plant.simulator.substeps` ask for."""
    (_, _, _, _, _, _, _, _, _, _, gamma, _, _, _, _, _, rt, _, _, _, b, r_lam, inv_1mb,
     inv_b, _, _, slope_lam, _, _, _, leak, t, _, _, _, per_error, per_choke, _) = k
    if port >= p:
        far = p + dp * t if dp < 0.0 else p
        settled = far / port > r_lam
    else:
        far = p + dp * t if dp > 0.0 else p
        settled = port / far > r_lam
    if dp < 0.0:
        dp = -dp
    travel = dp * t
    if port >= p:
        near = p + travel
        r = near / port if near < port else 1.0
        low, high = p - travel, near
    else:
        near = p - travel
        r = port / near if near > port else 1.0
        low, high = near, p + travel
    if r <= b:
        slope = 0.0
    elif r <= r_lam:
        s = (r - b) * inv_1mb
        slope = s / ((1.0 - b) * sqrt(1.0 - s * s))
    else:
        slope = slope_lam
    smallest = volume - area * reach
    if smallest < floor:
        smallest = floor
    rate = gamma / smallest * (flow * (1.0 + slope) + 2.0 * leak * rt + area * speed)
    # sub-steps for the error bound, and for crossing b if that is in reach
    n = ceil(rate * per_error * sqrt(sqrt(dp)))
    if low <= b * port <= high or low <= port * inv_b <= high:
        m = ceil(dp * per_choke)
        if m > n:
            n = m
    return rate, settled, n


def advance(k: PlantConstants, state: tuple, u: float) -> tuple:
    """One period of RK4 from ``state`` (y m, dy m/s, p1 Pa, p2 Pa) with the paper's u
    (m^3/(s Pa)) held: ``(new state, n)``, n = :func:`~pneumatic_plant.simulator.substeps`
    sub-steps."""
    (a1, a2, inv_mass, _, viscous, _, _, _, _, _, gamma, v10, v20, v1_floor, v2_floor,
     stroke, rt, rho0, p_s, p_atm, _, _, _, _, _, _, _, k_stop, c_stop, inv_depth, _,
     t, per_transient, per_settled, per_contact, _, _, max_substeps) = k
    y, v, p1, p2 = state
    if u >= 0.0:
        g, port1, port2 = u * rho0, p_s, p_atm
    else:
        g, port1, port2 = -u * rho0, p_atm, p_s
    d1, d2, d3, d4 = rhs(k, y, v, p1, p2, g, port1, port2)
    # substeps(): step_rates.step_rates over the period, with the derivative at hand
    speed = v if v >= 0.0 else -v
    accel = d2 if d2 >= 0.0 else -d2
    reach = speed * t + 0.5 * accel * t * t
    speed += accel * t
    vol1 = v10 + a1 * y
    if vol1 < v1_floor:
        vol1 = v1_floor
    vol2 = v20 + a2 * (stroke - y)
    if vol2 < v2_floor:
        vol2 = v2_floor
    spring = gamma * (a1 * a1 * p1 / vol1 + a2 * a2 * p2 / vol2)
    transient = viscous * inv_mass + (sqrt(spring * inv_mass) if spring > 0.0 else 0.0)
    settled = 0.0
    flow = g * rt
    rate, on_laminar, n_pressure = chamber_rate(k, p1, d3, port1, a1, vol1, v1_floor, flow,
                                                reach, speed)
    if on_laminar:
        settled = rate
    elif rate > transient:
        transient = rate
    rate, on_laminar, m = chamber_rate(k, p2, d4, port2, a2, vol2, v2_floor, flow,
                                       reach, speed)
    if on_laminar:
        if rate > settled:
            settled = rate
    elif rate > transient:
        transient = rate
    if m > n_pressure:
        n_pressure = m
    n = ceil(transient * per_transient)
    if n_pressure > n:
        n = n_pressure
    if y - reach < 0.0 or y + reach > stroke:
        m = ceil(sqrt((k_stop + c_stop * speed * inv_depth) * inv_mass)
                      * per_contact)
        if m > n:
            n = m
        if c_stop * inv_mass > settled:
            settled = c_stop * inv_mass
    m = ceil(settled * per_settled)
    if m > n:
        n = m
    if n < 1:
        n = 1
    elif n > max_substeps:
        n = max_substeps
    # classic RK4, n sub-steps of h
    h = t / n
    half = 0.5 * h
    sixth = h / 6.0
    for i in range(n):
        if i:
            d1, d2, d3, d4 = rhs(k, y, v, p1, p2, g, port1, port2)
        e1, e2, e3, e4 = rhs(k, y + half * d1, v + half * d2, p1 + half * d3,
                             p2 + half * d4, g, port1, port2)
        f1, f2, f3, f4 = rhs(k, y + half * e1, v + half * e2, p1 + half * e3,
                             p2 + half * e4, g, port1, port2)
        g1, g2, g3, g4 = rhs(k, y + h * f1, v + h * f2, p1 + h * f3, p2 + h * f4,
                             g, port1, port2)
        y += sixth * (d1 + 2.0 * e1 + 2.0 * f1 + g1)
        v += sixth * (d2 + 2.0 * e2 + 2.0 * f2 + g2)
        p1 += sixth * (d3 + 2.0 * e3 + 2.0 * f3 + g3)
        p2 += sixth * (d4 + 2.0 * e4 + 2.0 * f4 + g4)
    return (y, v, p1, p2), n


def derivatives(k: PlantConstants, state: tuple, u: float) -> tuple:
    """dx/dt at ``state`` for the paper's u (m^3/(s Pa)): the fast copy of
    :func:`pneumatic_plant.model.derivatives`."""
    y, v, p1, p2 = state
    if u >= 0.0:
        return rhs(k, y, v, p1, p2, u * k.rho0, k.p_s, k.p_atm)
    return rhs(k, y, v, p1, p2, -u * k.rho0, k.p_atm, k.p_s)
