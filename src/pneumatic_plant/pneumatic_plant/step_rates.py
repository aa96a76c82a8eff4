"""Upper estimates of the rates of the axis's dynamics (eqs. 3-5), which bound the
integrator's sub-step (:func:`pneumatic_plant.simulator.substeps`): the readable form of the
rule that the RK4 kernel (:mod:`pneumatic_plant.rk4`) applies."""
import math
from typing import NamedTuple

from .model import chamber_volumes, derivatives, flow_function_slope


class StepRates(NamedTuple):
    """Rates of the dynamics that bound the integrator's sub-step; see :func:`step_rates`."""

    transient: float        # 1/s: chambers off the laminar branch, and the mechanics
    settled: float          # 1/s: chambers settled on the laminar branch; end-stop damping
    contact: float          # 1/s: end-stop contact frequency, 0 when no stop is in reach
    chambers: tuple         # ((rate 1/s, |dp/dt| Pa/s, crosses b), ...) for chambers 1, 2


def step_rates(params, state, u, horizon=0.0):
    """Upper estimates of the rates of the dynamics over the next ``horizon`` s.

    Per chamber i, the sensitivity of dp_i/dt to p_i through the valve flow and the
    piston motion, ``gamma / V_i * (R T |u| rho0 (1 + |phi'(r_i)|) + 2 R T k + A_i |dy|)``
    (k the leakage conductance, which couples both chambers), taken at
    the worst point the state can reach within ``horizon``: the pressure moved towards its
    port pressure (p_s or p_atm) by |dp_i/dt| * horizon (phi' grows towards r = 1 and is
    largest on the laminar branch), the volume shrunk and the speed raised by what the
    current velocity and acceleration allow. The rate counts as ``settled`` when the
    chamber stays on the laminar branch (r > laminar ratio) over the whole horizon (moved
    by dp_i/dt * horizon if that leads away from the port): its pressure is then within
    (1 - r_lam) of the port pressure and only stability matters. Otherwise it counts as
    ``transient``, together with the mechanical rate B / M +
    sqrt(gamma (A1^2 p1 / V1 + A2^2 p2 / V2) / M) (viscous friction and pneumatic spring).
    ``chambers`` also gives each chamber's |dp_i/dt| and whether its pressure can cross the
    critical ratio b within the horizon. If an end stop can be reached within ``horizon``:
    ``contact`` = sqrt(K / M) with the contact stiffness K = k + c |dy| /
    end_stop_damping_depth (spring plus damping ramp), and c / M joins ``settled``. With
    ``horizon`` = 0 the rates are those at the state itself.
    """
    y, velocity, p1, p2 = state
    _, accel, dp1, dp2 = derivatives(params, state, u)
    reach = abs(velocity) * horizon + 0.5 * abs(accel) * horizon * horizon
    speed = abs(velocity) + abs(accel) * horizon
    if u >= 0.0:
        port1, port2 = params.supply_pressure, params.atmospheric_pressure
    else:
        port1, port2 = params.atmospheric_pressure, params.supply_pressure
    v1, v2 = chamber_volumes(params, y)
    b, r_lam = params.critical_pressure_ratio, params.laminar_pressure_ratio
    flow = abs(u) * params.air_density * params.gas_constant * params.temperature
    leak = 2.0 * params.leakage_conductance * params.gas_constant * params.temperature
    gamma = params.adiabatic_index
    spring = gamma * (params.piston_area_1 ** 2 * p1 / v1 + params.piston_area_2 ** 2 * p2 / v2)
    transient = (params.viscous_friction / params.mass
                 + math.sqrt(max(spring, 0.0) / params.mass))
    settled = 0.0
    chambers = []
    for p, dp, port, area, volume, dead in ((p1, dp1, port1, params.piston_area_1, v1,
                                             params.dead_volume_1),
                                            (p2, dp2, port2, params.piston_area_2, v2,
                                             params.dead_volume_2)):
        travel = abs(dp) * horizon
        slope = flow_function_slope(_ratio(_towards(p, port, travel), port), b, r_lam)
        smallest = max(volume - area * reach, 0.01 * dead)
        rate = gamma / smallest * (flow * (1.0 + slope) + leak + area * speed)
        crosses = (p - travel <= b * port <= p + travel
                   or p - travel <= port / b <= p + travel)
        chambers.append((rate, abs(dp), crosses))
        away = dp < 0.0 if p <= port else dp > 0.0     # moving away from the port
        farthest = p + dp * horizon if away else p
        if _ratio(farthest, port) > r_lam:
            settled = max(settled, rate)
        else:
            transient = max(transient, rate)
    contact = 0.0
    if y - reach < 0.0 or y + reach > params.stroke:
        contact = math.sqrt((params.end_stop_stiffness + params.end_stop_damping * speed
                             / params.end_stop_damping_depth) / params.mass)
        settled = max(settled, params.end_stop_damping / params.mass)
    return StepRates(transient, settled, contact, tuple(chambers))


def stiffness(params, state, u, horizon=0.0):
    """Upper estimate (1/s) of the fastest rate of the dynamics over the next ``horizon`` s:
    the largest of :func:`step_rates`."""
    rates = step_rates(params, state, u, horizon)
    return max(rates.transient, rates.settled, rates.contact)


def _towards(p, target, distance):
    """``p`` moved by ``distance`` (>= 0) towards ``target``, not beyond it."""
    if abs(target - p) <= distance:
        return target
    return p + distance if target > p else p - distance


def _ratio(a, b):
    """min(a, b) / max(a, b): the pressure ratio of a connection, whichever way it flows."""
    lo, hi = (a, b) if a <= b else (b, a)
    return lo / hi if hi > 0.0 else 1.0
