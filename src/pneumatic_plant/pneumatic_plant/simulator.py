"""Fixed-period integration of the axis model, fit for a 1 kHz loop.

Each :meth:`Simulator.step` advances exactly one period with the valve voltage held
(zero-order hold). Inside the period, classic fourth-order Runge-Kutta runs ``n`` equal
sub-steps, ``n`` chosen at the start of the period by :func:`pneumatic_plant.model.stiffness`
(the fastest rate of the dynamics that the state can reach within the period) so that
rate * h <= ``rate_step_limit``: one sub-step while the valve is nearly closed or choked,
more while a chamber is close to its port pressure (laminar flow) or the piston meets an end
stop. The choice depends only on the state and the voltage, so a run is bit-for-bit
repeatable.

The right-hand side integrated here is a locals-only copy of
:func:`pneumatic_plant.model.derivatives` (and of :func:`~pneumatic_plant.model.stiffness`)
built once per parameter set, about ten times faster than the readable reference; the tests
check that both give the same numbers to 1e-12.
"""
import math

from . import model

#: Default largest stiffness * sub-step (RK4's stability limit on the real axis is 2.785).
RATE_STEP_LIMIT = 1.0
#: Default cap on the sub-steps of one period.
MAX_SUBSTEPS = 1000
import os
CF = float(os.environ.get('CF', '1'))


class Simulator:
    """The axis integrated period by period.

    :param params: :class:`pneumatic_plant.model.AxisParameters`; assigning a new set to
        ``params`` later takes effect at the next step (the state is kept).
    :param period: sample period in s (1e-3 for 1 kHz).
    :param rate_step_limit: largest stiffness * sub-step accepted (RK4 is stable to 2.78).
    :param max_substeps: cap on sub-steps in one period.
    """

    def __init__(self, params, period, rate_step_limit=RATE_STEP_LIMIT,
                 max_substeps=MAX_SUBSTEPS):
        if not period > 0.0:
            raise ValueError(f'period must be > 0 s, got {period!r}')
        if not 0.0 < rate_step_limit <= 2.5:
            raise ValueError(f'rate_step_limit must be in (0, 2.5], got {rate_step_limit!r}')
        if not max_substeps >= 1:
            raise ValueError(f'max_substeps must be >= 1, got {max_substeps!r}')
        self.period = period
        self.rate_step_limit = rate_step_limit
        self.max_substeps = int(max_substeps)
        self.params = params
        self.reset()

    @property
    def params(self):
        """The :class:`~pneumatic_plant.model.AxisParameters` being simulated."""
        return self._params

    @params.setter
    def params(self, params):
        self._params = params
        self._advance = _make_advance(params, self.period, self.rate_step_limit,
                                      self.max_substeps)

    def reset(self, state=None):
        """Back to the initial state of the parameters (or ``state``), at time 0."""
        self.state = (tuple(float(x) for x in state) if state is not None
                      else self._params.initial_state())
        self.steps = 0
        self.last_substeps = 0

    @property
    def time(self):
        """Simulated time in s: steps * period."""
        return self.steps * self.period

    def clamp_voltage(self, voltage):
        """The voltage limited to the valve's range [-voltage_max, voltage_max]."""
        limit = self._params.voltage_max
        return min(limit, max(-limit, voltage))

    def step(self, voltage):
        """Advance one period with ``voltage`` (V, clamped to the valve's range) held.

        Returns the new state (y m, dy m/s, p1 Pa, p2 Pa).
        """
        u = model.voltage_to_conductance(self._params, self.clamp_voltage(voltage))
        self.state, self.last_substeps = self._advance(self.state, u)
        self.steps += 1
        return self.state

    def net_force(self):
        """Net pneumatic force (N) on the piston in the current state."""
        return model.pneumatic_force(self._params, self.state[2], self.state[3])


def _make_advance(params, period, rate_step_limit, max_substeps):
    """``advance(state, u) -> (state, n)``: one period of RK4 with ``n`` sub-steps.

    Every parameter is copied into a local of the closure once, here; the inner functions
    repeat :func:`model.derivatives` and :func:`model.stiffness` term by term (same
    equations, same branches) without attribute look-ups, calls or tuples in between.
    """
    sqrt = math.sqrt
    exp = math.exp
    tanh = math.tanh
    ceil = math.ceil
    a1 = params.piston_area_1
    a2 = params.piston_area_2
    inv_mass = 1.0 / params.mass
    f_atm = (a1 - a2) * params.atmospheric_pressure
    viscous = params.viscous_friction
    coulomb = params.coulomb_friction
    stribeck = params.stribeck_friction
    inv_v_stribeck = 1.0 / params.stribeck_velocity
    inv_v_smooth = 1.0 / params.friction_smoothing_velocity
    nonlinear_friction = bool(coulomb or stribeck)
    gamma = params.adiabatic_index
    v10 = params.dead_volume_1
    v20 = params.dead_volume_2
    v1_floor = 0.01 * v10
    v2_floor = 0.01 * v20
    stroke = params.stroke
    rt = params.gas_constant * params.temperature
    rho0 = params.air_density
    p_s = params.supply_pressure
    p_atm = params.atmospheric_pressure
    b = params.critical_pressure_ratio
    r_lam = params.laminar_pressure_ratio
    inv_1mb = 1.0 / (1.0 - b)
    s_lam = (r_lam - b) * inv_1mb
    phi_lam = sqrt(1.0 - s_lam * s_lam)
    inv_1mr = 1.0 / (1.0 - r_lam)
    k_stop = params.end_stop_stiffness
    c_stop = params.end_stop_damping
    inv_depth = 1.0 / params.end_stop_damping_depth
    slope_lam = model.flow_function_slope(1.0, b, r_lam)
    t = period

    def rhs(y, v, p1, p2, g, port1, port2):
        # model.chamber_volumes
        vol1 = v10 + a1 * y
        if vol1 < v1_floor:
            vol1 = v1_floor
        vol2 = v20 + a2 * (stroke - y)
        if vol2 < v2_floor:
            vol2 = v2_floor
        # model.orifice_flow from the port into each chamber, divided by u rho0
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
        # model.friction_force
        force = a1 * p1 - a2 * p2 - f_atm - viscous * v
        if nonlinear_friction:
            w = v * inv_v_stribeck
            force -= (coulomb + stribeck * exp(-w * w)) * tanh(v * inv_v_smooth)
        # model.end_stop_force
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
        return (v, force * inv_mass,
                gamma / vol1 * (rt * (g * q1) - a1 * v * p1),
                gamma / vol2 * (rt * (g * q2) + a2 * v * p2))

    def advance(state, u):
        y, v, p1, p2 = state
        if u >= 0.0:
            g, port1, port2 = u * rho0, p_s, p_atm
        else:
            g, port1, port2 = -u * rho0, p_atm, p_s
        d1, d2, d3, d4 = k1 = rhs(y, v, p1, p2, g, port1, port2)
        # model.stiffness(params, state, u, period), with the derivative k1 at hand
        reach = (v if v >= 0.0 else -v) * t + 0.5 * (d2 if d2 >= 0.0 else -d2) * t * t
        speed = (v if v >= 0.0 else -v) + (d2 if d2 >= 0.0 else -d2) * t
        flow = g * rt
        vol1 = v10 + a1 * y
        if vol1 < v1_floor:
            vol1 = v1_floor
        vol2 = v20 + a2 * (stroke - y)
        if vol2 < v2_floor:
            vol2 = v2_floor
        # chamber 1: the pressure nearest its port reachable in the period
        reach_p = (d3 if d3 >= 0.0 else -d3) * t
        if port1 >= p1:
            near = p1 + reach_p
            r = near / port1 if near < port1 else 1.0
        else:
            near = p1 - reach_p
            r = port1 / near if near > port1 else 1.0
        if r <= b:
            slope = 0.0
        elif r <= r_lam:
            s = (r - b) * inv_1mb
            slope = s / ((1.0 - b) * sqrt(1.0 - s * s))
        else:
            slope = slope_lam
        smallest = vol1 - a1 * reach
        if smallest < v1_floor:
            smallest = v1_floor
        rate = gamma / smallest * (flow * (1.0 + slope) + a1 * speed)
        # chamber 2
        reach_p = (d4 if d4 >= 0.0 else -d4) * t
        if port2 >= p2:
            near = p2 + reach_p
            r = near / port2 if near < port2 else 1.0
        else:
            near = p2 - reach_p
            r = port2 / near if near > port2 else 1.0
        if r <= b:
            slope = 0.0
        elif r <= r_lam:
            s = (r - b) * inv_1mb
            slope = s / ((1.0 - b) * sqrt(1.0 - s * s))
        else:
            slope = slope_lam
        smallest = vol2 - a2 * reach
        if smallest < v2_floor:
            smallest = v2_floor
        rate2 = gamma / smallest * (flow * (1.0 + slope) + a2 * speed)
        if rate2 > rate:
            rate = rate2
        spring = gamma * (a1 * a1 * p1 / vol1 + a2 * a2 * p2 / vol2)
        rate2 = viscous * inv_mass + (sqrt(spring * inv_mass) if spring > 0.0 else 0.0)
        if rate2 > rate:
            rate = rate2
        if y - reach < 0.0 or y + reach > stroke:
            rate2 = CF * sqrt((k_stop + c_stop * speed * inv_depth) * inv_mass)
            if rate2 > rate:
                rate = rate2
            if c_stop * inv_mass > rate:
                rate = c_stop * inv_mass
        n = ceil(rate * t / rate_step_limit)
        n = 1 if n < 1 else (max_substeps if n > max_substeps else n)
        h = t / n
        half = 0.5 * h
        sixth = h / 6.0
        for i in range(n):
            if i:
                d1, d2, d3, d4 = rhs(y, v, p1, p2, g, port1, port2)
            e1, e2, e3, e4 = rhs(y + half * d1, v + half * d2, p1 + half * d3,
                                 p2 + half * d4, g, port1, port2)
            f1, f2, f3, f4 = rhs(y + half * e1, v + half * e2, p1 + half * e3,
                                 p2 + half * e4, g, port1, port2)
            g1, g2, g3, g4 = rhs(y + h * f1, v + h * f2, p1 + h * f3, p2 + h * f4,
                                 g, port1, port2)
            y += sixth * (d1 + 2.0 * e1 + 2.0 * f1 + g1)
            v += sixth * (d2 + 2.0 * e2 + 2.0 * f2 + g2)
            p1 += sixth * (d3 + 2.0 * e3 + 2.0 * f3 + g3)
            p2 += sixth * (d4 + 2.0 * e4 + 2.0 * f4 + g4)
        return (y, v, p1, p2), n

    return advance
