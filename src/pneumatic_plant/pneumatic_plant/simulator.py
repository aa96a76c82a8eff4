"""Fixed-period integration of the axis model, fit for a 1 kHz loop.

Each :meth:`Simulator.step` advances exactly one period with the valve voltage held
(zero-order hold). Inside the period, classic fourth-order Runge-Kutta runs ``n`` equal
sub-steps, ``n`` chosen at the start of the period by :func:`substeps` from the rates of
the dynamics the state can reach within the period (:func:`pneumatic_plant.step_rates.step_rates`):
one sub-step while the valve is nearly closed or choked, more during fast pressure transients,
while a small chamber sits on the laminar branch of the flow function, or when the piston
meets an end stop. The choice depends only on the state and the voltage, so a run is
bit-for-bit repeatable. docs/model.md gives the reasons and the accuracy measured against a
stiff solver.

The voltage reaches the integrator through the valve of :mod:`pneumatic_plant.valve_dynamics`
(delay line, clamp, dead zone, spool lag, conductance per direction); every one of these
effects is off by default.

The right-hand side integrated (:mod:`pneumatic_plant.rk4`: :func:`rhs`, :func:`advance`,
imported here) is a locals-only copy of :func:`pneumatic_plant.model.derivatives` (and of
:func:`substeps`) on the constants of :func:`plant_constants`, computed once per parameter
set: several times faster than the readable reference in Python, and jitable
(:mod:`pneumatic_plant.compiled`). The tests check that both give the same numbers to 1e-12.
"""
import math
from collections.abc import Sequence

from . import model, valve_dynamics
from .step_rates import step_rates
from .rk4 import (CHOKE_STEP_FRACTION, CONTACT_STEP_FACTOR, MAX_SUBSTEPS, PRESSURE_ERROR,
                  RATE_STEP_LIMIT, SETTLED_STEP_FACTOR, PlantConstants, advance, chamber_rate,
                  derivatives, plant_constants, rhs)

#: The kernel (:mod:`pneumatic_plant.rk4`) is part of this module's API too.
__all__ = ['Simulator', 'substeps', 'PlantConstants', 'plant_constants', 'advance',
           'derivatives', 'rhs', 'chamber_rate', 'RATE_STEP_LIMIT', 'MAX_SUBSTEPS',
           'SETTLED_STEP_FACTOR', 'CONTACT_STEP_FACTOR', 'CHOKE_STEP_FRACTION',
           'PRESSURE_ERROR']


class Simulator:
    """The axis integrated period by period.

    :param params: :class:`pneumatic_plant.model.AxisParameters`; assigning a new set to
        ``params`` later takes effect at the next step (the state is kept).
    :param period: sample period in s (1e-3 for 1 kHz).
    :param rate_step_limit: z of :func:`substeps`, which scales all its limits: about
        1 / z times the default sub-steps (z <= 2.5; smaller is more accurate).
    :param max_substeps: cap on sub-steps in one period.

    ``state`` (y m, dy m/s, p1 Pa, p2 Pa), ``steps``, ``last_substeps`` (of the last
    period), ``spool`` (V: the spool's effective voltage over the last period) and
    ``constants`` (the :class:`~pneumatic_plant.rk4.PlantConstants` of the parameters).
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
        # CPython unpacks an exact tuple faster than a NamedTuple: the same fields in order.
        self.constants = plant_constants(params, self.period, self.rate_step_limit,
                                         self.max_substeps)
        self._constants = tuple(self.constants)
        self._valve = valve_dynamics.valve_constants(params, self.period)
        if len(getattr(self, '_delay', ())) != self._valve.delay:
            # a new delay: the line holds the last command given
            self._delay = [getattr(self, '_command', 0.0)] * self._valve.delay
            self._delay_index = 0

    def reset(self, state: Sequence[float] | None = None) -> None:
        """Back to the initial state of the parameters (or ``state``), at time 0: the
        valve at rest (spool at 0 V, the delay line full of 0 V commands)."""
        self.state = (tuple(float(x) for x in state) if state is not None
                      else self._params.initial_state())
        self.steps = 0
        self.last_substeps = 0
        self.spool = 0.0
        self._command = 0.0
        self._delay = [0.0] * self._valve.delay
        self._delay_index = 0

    @property
    def time(self) -> float:
        """Simulated time in s: steps * period."""
        return self.steps * self.period

    def clamp_voltage(self, voltage: float) -> float:
        """The voltage limited to the valve's range [-voltage_max, voltage_max]."""
        limit = self._params.voltage_max
        return min(limit, max(-limit, voltage))

    def step(self, voltage: float) -> tuple[float, float, float, float]:
        """Advance one period with the command ``voltage`` (V) through the valve: delay
        line, clamp to the valve's range, dead zone, spool lag (:attr:`spool`), conductance
        (:func:`pneumatic_plant.valve_dynamics.valve_step`), held over the period.

        Returns the new state (y m, dy m/s, p1 Pa, p2 Pa).
        """
        voltage = float(voltage)  # a numpy scalar would slow every operation below
        if not math.isfinite(voltage):
            raise ValueError(f'valve voltage must be finite, got {voltage!r}')
        kv = self._valve
        self._command = voltage
        if kv.delay:
            voltage, self._delay_index = valve_dynamics.delay_step(kv, self._delay,
                                                                   self._delay_index, voltage)
        u, self.spool = valve_dynamics.valve_step(kv, self.spool, voltage)
        self.state, self.last_substeps = advance(self._constants, self.state, u)
        self.steps += 1
        return self.state

    def derivatives(self, state: Sequence[float], u: float) -> tuple[float, float, float,
                                                                      float]:
        """dx/dt at ``state`` for the paper's u (m^3/(s Pa)) as this simulator computes it:
        the fast copy of :func:`pneumatic_plant.model.derivatives`."""
        return derivatives(self.constants, state, u)

    def net_force(self) -> float:
        """Net pneumatic force (N) on the piston in the current state."""
        return model.pneumatic_force(self._params, self.state[2], self.state[3])


def substeps(params: model.AxisParameters, state: Sequence[float], u: float, period: float,
             rate_step_limit: float = RATE_STEP_LIMIT, max_substeps: int = MAX_SUBSTEPS) -> int:
    """The number n of RK4 sub-steps (h = period / n) for the next period: the readable
    form of the rule that :class:`Simulator` applies (its fast copy must agree with this).

    With z = ``rate_step_limit`` and the rates of :func:`pneumatic_plant.step_rates.step_rates`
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
    rates = step_rates(params, state, u, period)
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
