"""Fixed-period integration of the axis model, fit for a 1 kHz loop.

Each :meth:`Simulator.step` advances exactly one period with the valve voltage held
(zero-order hold). Inside the period, classic fourth-order Runge-Kutta runs ``n`` equal
sub-steps, with ``n`` chosen at the start of the period from the local stiffness of the
model (:func:`pneumatic_plant.model.stiffness`) so that rate * h <= ``rate_step_limit``:
one sub-step when the valve is choked or nearly closed, more in laminar flow or at an end
stop. The choice depends only on the state, so a run is bit-for-bit repeatable.
"""
import math

from . import model


class Simulator:
    """The axis integrated period by period.

    :param params: :class:`pneumatic_plant.model.AxisParameters`.
    :param period: sample period in s (1e-3 for 1 kHz).
    :param rate_step_limit: largest stiffness * sub-step accepted (RK4 is stable to 2.78).
    :param max_substeps: cap on sub-steps in one period.
    """

    def __init__(self, params, period, rate_step_limit=1.0, max_substeps=400):
        if not period > 0.0:
            raise ValueError(f'period must be > 0 s, got {period!r}')
        self.params = params
        self.period = period
        self.rate_step_limit = rate_step_limit
        self.max_substeps = max_substeps
        self.reset()

    def reset(self, state=None):
        """Back to the initial state of the parameters (or ``state``), at time 0."""
        self.state = tuple(state) if state is not None else self.params.initial_state()
        self.steps = 0
        self.last_substeps = 0

    @property
    def time(self):
        """Simulated time in s: steps * period."""
        return self.steps * self.period

    def clamp_voltage(self, voltage):
        """The voltage limited to the valve's range [-voltage_max, voltage_max]."""
        limit = self.params.voltage_max
        return min(limit, max(-limit, voltage))

    def step(self, voltage):
        """Advance one period with ``voltage`` (V, clamped to the valve's range) held.

        Returns the new state (y m, dy m/s, p1 Pa, p2 Pa).
        """
        params = self.params
        u = model.voltage_to_conductance(params, self.clamp_voltage(voltage))
        x = self.state
        n = math.ceil(self.period * model.stiffness(params, x, u) / self.rate_step_limit)
        n = min(max(n, 1), self.max_substeps)
        h = self.period / n
        f = model.derivatives
        for _ in range(n):
            k1 = f(params, x, u)
            k2 = f(params, _axpy(x, 0.5 * h, k1), u)
            k3 = f(params, _axpy(x, 0.5 * h, k2), u)
            k4 = f(params, _axpy(x, h, k3), u)
            x = tuple(xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                      for xi, a, b, c, d in zip(x, k1, k2, k3, k4))
        self.state = x
        self.steps += 1
        self.last_substeps = n
        return x

    def net_force(self):
        """Net pneumatic force (N) on the piston in the current state."""
        return model.pneumatic_force(self.params, self.state[2], self.state[3])


def _axpy(x, a, k):
    return (x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3])
