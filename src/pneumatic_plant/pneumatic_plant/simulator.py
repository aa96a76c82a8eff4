"""Fixed-period integration of the axis model, fit for a 1 kHz loop.

Each :meth:`Simulator.step` advances exactly one period with the valve voltage held
(zero-order hold). Inside the period, classic fourth-order Runge-Kutta runs ``n`` equal
sub-steps, ``n`` chosen at the start of the period by :func:`substeps` from the rates of
the dynamics the state can reach within the period (:func:`pneumatic_plant.model.step_rates`):
one sub-step while the valve is nearly closed or choked, more during fast pressure transients,
while a small chamber sits on the laminar branch of the flow function, or when the piston
meets an end stop. The choice depends only on the state and the voltage, so a run is
bit-for-bit repeatable. docs/model.md gives the reasons and the accuracy measured against a
stiff solver.

The right-hand side integrated here is a locals-only copy of
:func:`pneumatic_plant.model.derivatives` (and of :func:`substeps`) built once per parameter
set, several times faster than the readable reference; the tests check that both give the
same numbers to 1e-12.
"""
import math
from collections.abc import Sequence

from . import model

#: Default largest rate * sub-step for transient dynamics (:func:`substeps`).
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


class Simulator:
    """The axis integrated period by period.

    :param params: :class:`pneumatic_plant.model.AxisParameters`; assigning a new set to
        ``params`` later takes effect at the next step (the state is kept).
    :param period: sample period in s (1e-3 for 1 kHz).
    :param rate_step_limit: z of :func:`substeps`, which scales all its limits: about
        1 / z times the default sub-steps (z <= 2.5; smaller is more accurate).
    :param max_substeps: cap on sub-steps in one period.
    """

    def __init__(self, params: model.AxisParameters, period: float,
                 rate_step_limit: float = RATE_STEP_LIMIT,
                 max_substeps: int = MAX_SUBSTEPS) -> None:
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
    def params(self) -> model.AxisParameters:
        """The :class:`~pneumatic_plant.model.AxisParameters` being simulated."""
        return self._params

    @params.setter
    def params(self, params: model.AxisParameters) -> None:
        self._params = params
        self._advance, self._derivatives = _make_advance(
            params, self.period, self.rate_step_limit, self.max_substeps)

    def reset(self, state: Sequence[float] | None = None) -> None:
        """Back to the initial state of the parameters (or ``state``), at time 0."""
        self.state = (tuple(float(x) for x in state) if state is not None
                      else self._params.initial_state())
        self.steps = 0
        self.last_substeps = 0

    @property
    def time(self) -> float:
        """Simulated time in s: steps * period."""
        return self.steps * self.period

    def clamp_voltage(self, voltage: float) -> float:
        """The voltage limited to the valve's range [-voltage_max, voltage_max]."""
        limit = self._params.voltage_max
        return min(limit, max(-limit, voltage))

    def step(self, voltage: float) -> tuple[float, float, float, float]:
        """Advance one period with ``voltage`` (V, clamped to the valve's range) held.

        Returns the new state (y m, dy m/s, p1 Pa, p2 Pa).
        """
        voltage = float(voltage)  # a numpy scalar would slow every operation below
        if not math.isfinite(voltage):
            raise ValueError(f'valve voltage must be finite, got {voltage!r}')
        u = model.voltage_to_conductance(self._params, self.clamp_voltage(voltage))
        self.state, self.last_substeps = self._advance(self.state, u)
        self.steps += 1
        return self.state

    def derivatives(self, state: Sequence[float], u: float) -> tuple[float, float, float,
                                                                      float]:
        """dx/dt at ``state`` for the paper's u (m^3/(s Pa)) as this simulator computes it:
        the fast copy of :func:`pneumatic_plant.model.derivatives`."""
        return self._derivatives(state, u)

    def net_force(self) -> float:
        """Net pneumatic force (N) on the piston in the current state."""
        return model.pneumatic_force(self._params, self.state[2], self.state[3])


def substeps(params: model.AxisParameters, state: Sequence[float], u: float, period: float,
             rate_step_limit: float = RATE_STEP_LIMIT, max_substeps: int = MAX_SUBSTEPS) -> int:
    """The number n of RK4 sub-steps (h = period / n) for the next period: the readable
    form of the rule that :class:`Simulator` applies (its fast copy must agree with this).

    With z = ``rate_step_limit`` and the rates of :func:`pneumatic_plant.model.step_rates`
    over the period, h is the largest that satisfies all of

    - transient rate * h <= z (accuracy of pressure transients and of the mechanics);
    - settled rate * h <= min(2.5, SETTLED_STEP_FACTOR * z) (stability only: a chamber on
      the laminar branch is within 0.1 % of its port pressure, a small-amplitude mode);
    - contact frequency * h <= CONTACT_STEP_FACTOR * z (an impact resolved in time);
    - per chamber that may cross the critical ratio b within the period (phi'' jumps
      there, which costs RK4 its order): |dp_i/dt| * h <= CHOKE_STEP_FRACTION * z * p_s;
    - per chamber, RK4's local error for a mode of rate lambda_i relaxing at |dp_i/dt|,
      summed over the period, n (lambda_i h)^4 h |dp_i/dt| / 120 <= PRESSURE_ERROR, i.e.
      lambda_i h <= z (120 PRESSURE_ERROR / (period |dp_i/dt|))^(1/4): a fast pressure
      transient (a valve step, a chamber closing in on its port pressure where the flow
      function is strongly curved) gets steps short against its own time scale;

    at least 1, at most ``max_substeps``.
    """
    rates = model.step_rates(params, state, u, period)
    z = rate_step_limit
    n = max(1,
            math.ceil(period * rates.transient / z),
            math.ceil(period * rates.settled / min(2.5, SETTLED_STEP_FACTOR * z)),
            math.ceil(period * rates.contact / (CONTACT_STEP_FACTOR * z)),
            *(math.ceil(period * rate / z
                        * (period * speed / (120.0 * PRESSURE_ERROR)) ** 0.25)
              for rate, speed, _ in rates.chambers),
            *(math.ceil(period * speed / (CHOKE_STEP_FRACTION * z * params.supply_pressure))
              for _, speed, crosses in rates.chambers if crosses))
    return min(n, max_substeps)


def _make_advance(params, period, rate_step_limit, max_substeps):
    """``(advance, derivatives)``: ``advance(state, u) -> (state, n)`` is one period of RK4
    with n = :func:`substeps`; ``derivatives(state, u)`` is dx/dt.

    Every parameter is copied into a local of the closure once, here; ``rhs`` repeats
    :func:`model.derivatives` and the rule repeats :func:`substeps` term by term (same
    equations, same branches) without attribute look-ups, calls or tuples in between.
    ``rhs`` takes the valve as the flow coefficient g = |u| rho0 and the port pressure each
    chamber is connected to (p_s when filled, p_atm when exhausted); the flow into a chamber
    is then g * q with q = p_port phi(p / p_port) from the port, or -p phi(p_port / p) back.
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
    inv_b = 1.0 / b
    s_lam = (r_lam - b) * inv_1mb
    phi_lam = sqrt(1.0 - s_lam * s_lam)
    inv_1mr = 1.0 / (1.0 - r_lam)
    slope_lam = model.flow_function_slope(1.0, b, r_lam)
    k_stop = params.end_stop_stiffness
    c_stop = params.end_stop_damping
    inv_depth = 1.0 / params.end_stop_damping_depth
    t = period
    # the limits of substeps(), as sub-step counts per unit rate or pressure speed
    per_transient = t / rate_step_limit
    per_settled = t / min(2.5, SETTLED_STEP_FACTOR * rate_step_limit)
    per_contact = t / (CONTACT_STEP_FACTOR * rate_step_limit)
    per_error = t / rate_step_limit * (t / (120.0 * PRESSURE_ERROR)) ** 0.25
    per_choke = t / (CHOKE_STEP_FRACTION * rate_step_limit * p_s)

    def rhs(y, v, p1, p2, g, port1, port2):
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
        return (v, force * inv_mass,
                gamma / vol1 * (rt * (g * q1) - a1 * v * p1),
                gamma / vol2 * (rt * (g * q2) + a2 * v * p2))

    def chamber_rate(p, dp, port, area, volume, floor, flow, reach, speed):
        """(rate, settled, n) of one chamber: model.step_rates, and the sub-steps its
        pressure-error and choke-crossing limits ask for."""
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
        rate = gamma / smallest * (flow * (1.0 + slope) + area * speed)
        # sub-steps for the error bound, and for crossing b if that is in reach
        n = ceil(rate * per_error * sqrt(sqrt(dp)))
        if low <= b * port <= high or low <= port * inv_b <= high:
            m = ceil(dp * per_choke)
            if m > n:
                n = m
        return rate, settled, n

    def advance(state, u):
        y, v, p1, p2 = state
        if u >= 0.0:
            g, port1, port2 = u * rho0, p_s, p_atm
        else:
            g, port1, port2 = -u * rho0, p_atm, p_s
        d1, d2, d3, d4 = rhs(y, v, p1, p2, g, port1, port2)
        # substeps(): model.step_rates over the period, with the derivative at hand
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
        rate, on_laminar, n_pressure = chamber_rate(p1, d3, port1, a1, vol1, v1_floor, flow,
                                                    reach, speed)
        if on_laminar:
            settled = rate
        elif rate > transient:
            transient = rate
        rate, on_laminar, m = chamber_rate(p2, d4, port2, a2, vol2, v2_floor, flow,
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
            m = ceil(sqrt((k_stop + c_stop * speed * inv_depth) * inv_mass) * per_contact)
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

    def derivatives(state, u):
        y, v, p1, p2 = state
        if u >= 0.0:
            return rhs(y, v, p1, p2, u * rho0, p_s, p_atm)
        return rhs(y, v, p1, p2, -u * rho0, p_atm, p_s)

    return advance, derivatives
