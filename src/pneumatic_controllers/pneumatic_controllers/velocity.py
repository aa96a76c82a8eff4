"""Velocity from position alone, for rigs that measure no velocity.

A backward difference of the position over the actual stamp difference, low-pass filtered
to first order with cutoff f_c (``controller.velocity_filter_cutoff``, Hz):

    raw_k = (y_k - y_{k-1}) / dt_k
    v_k   = v_{k-1} + a_k (raw_k - v_{k-1}),   a_k = 1 - exp(-dt_k / tau),  tau = 1 / (2 pi f_c)

(the exact zero-order-hold discretisation of 1 / (tau s + 1), so a changing dt_k is
honoured). The first sample gives 0 m/s (the axis starts at rest). The filter lags by about
tau (3.2 ms at 50 Hz); exact linearization, with k_v = 11200 1/s^2, is the law most
sensitive to it.

``controller.velocity_source``: ``measured`` uses the velocity of the state message when it
has one and this estimate when it is empty; ``estimated`` always uses this estimate.
"""
import math

from pneumatic_plant.params import ConfigError
from pneumatic_plant.velocity import VelocityEstimator  # noqa: F401 (the filter is shared)

VELOCITY_SOURCES = ('measured', 'estimated')


def check_velocity_settings(source, cutoff_hz):
    """Raise ConfigError unless the source is known and the cutoff is a positive number."""
    if source not in VELOCITY_SOURCES:
        raise ConfigError(f'parameter "controller.velocity_source" = {source!r}: '
                          f'must be one of {", ".join(VELOCITY_SOURCES)}')
    if isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, (int, float)) \
            or not math.isfinite(cutoff_hz) or cutoff_hz <= 0.0:
        raise ConfigError(f'parameter "controller.velocity_filter_cutoff" = {cutoff_hz!r}: '
                          'must be a number > 0 (Hz)')
