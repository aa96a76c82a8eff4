"""Velocity from position alone, for rigs that measure no velocity.

A backward difference of the position over the actual stamp difference, low-pass filtered
to first order with cutoff f_c (``controller.velocity_filter_cutoff``, Hz):

    raw_k = (y_k - y_{k-1}) / dt_k
    v_k   = v_{k-1} + a_k (raw_k - v_{k-1}),   a_k = 1 - exp(-dt_k / tau),  tau = 1 / (2 pi f_c)

(the exact zero-order-hold discretisation of 1 / (tau s + 1), so a changing dt_k is
honoured). The first sample gives 0 m/s (the axis starts at rest). The filter lags by about
tau (3.2 ms at 50 Hz); exact linearization, with k_v = 11200 1/s^2, is the law most
sensitive to it. The controllers and the hardware driver (for devices that send no
velocity) both use it.

``controller.velocity_source``: ``measured`` uses the velocity of the state message when it
has one and this estimate when it is empty; ``estimated`` always uses this estimate.
"""
import math

from .params import ConfigError

VELOCITY_SOURCES = ('measured', 'estimated')


class VelocityEstimator:
    """First-order low-pass filtered backward difference (see the module docstring)."""

    def __init__(self, cutoff_hz: float,
                 parameter: str = 'controller.velocity_filter_cutoff') -> None:
        self.parameter = parameter  # the parameter named when a cutoff is refused
        self.set_cutoff(cutoff_hz)
        self.reset()

    def set_cutoff(self, cutoff_hz: float) -> None:
        """Change the cutoff (Hz), keeping the current estimate."""
        if isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, (int, float)) \
                or not math.isfinite(cutoff_hz) or cutoff_hz <= 0.0:
            raise ConfigError(f'parameter "{self.parameter}" = {cutoff_hz!r}: '
                              'must be a number > 0 (Hz)')
        self.tau = 1.0 / (2.0 * math.pi * float(cutoff_hz))

    def reset(self) -> None:
        self._previous = None
        self._time = None
        self.velocity = 0.0

    def update(self, y: float, dt: float) -> float:
        """The estimate (m/s) after position ``y`` (m), ``dt`` (s) after the previous one.

        A non-finite ``y`` or a ``dt`` <= 0 leaves the estimate unchanged.
        """
        if not math.isfinite(y) or not math.isfinite(dt):
            return self.velocity
        if self._previous is None:
            self._previous = y
            return self.velocity
        if dt <= 0.0:
            return self.velocity
        raw = (y - self._previous) / dt
        self.velocity += (1.0 - math.exp(-dt / self.tau)) * (raw - self.velocity)
        self._previous = y
        return self.velocity

    def update_at(self, y: float, time_s: float) -> float:
        """As :meth:`update`, given the sample's time (s) instead of the step."""
        dt = time_s - self._time if self._previous is not None else 0.0
        self._time = time_s
        return self.update(y, dt)
