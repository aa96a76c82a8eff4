"""What the sensors report of the state (docs/model.md, "Effects of a real axis"):
Gaussian noise and quantisation of the position and of both pressures.

A measured value is round((x + sigma n) / q) * q: the true value plus the noise's standard
deviation sigma times a standard-normal draw n that the caller supplies (so that the
caller owns the random stream and its seed), then rounded to the sensor's resolution q
(round half to even; q = 0: not quantised). The velocity passes through unchanged: it is an
estimate the rig computes, not a sensor of its own. With the defaults (sigma = q = 0) the
state is returned as it is. The functions but :func:`normal_draws` and :class:`Sensors`
(the nodes' Python side) are jitable (:mod:`pneumatic_plant.compiled`).
"""
from collections.abc import Callable, Hashable
from typing import NamedTuple

import numpy as np

from .model import AxisParameters


#: Seeds of the noise: those of numpy's RandomState.
SEED_RANGE = (0, 2 ** 32 - 1)


class SensorConstants(NamedTuple):
    """Noise and resolution of the sensors (:func:`sensor_constants`)."""

    position_noise: float       # m, standard deviation
    pressure_noise: float       # Pa, standard deviation of each pressure
    position_resolution: float  # m, quantisation step; 0 = off
    pressure_resolution: float  # Pa, quantisation step; 0 = off


def sensor_constants(params: AxisParameters) -> SensorConstants:
    """The :class:`SensorConstants` of ``params`` (sensor.*)."""
    return SensorConstants(float(params.position_noise), float(params.pressure_noise),
                           float(params.position_resolution), float(params.pressure_resolution))


def is_exact(ks: SensorConstants) -> bool:
    """True if the sensors report the state exactly (no noise, no quantisation)."""
    return not (ks.position_noise or ks.pressure_noise or ks.position_resolution
                or ks.pressure_resolution)


def quantise(value: float, resolution: float) -> float:
    """``value`` rounded to a multiple of ``resolution`` (> 0); unchanged for 0."""
    if resolution <= 0.0:
        return value
    return round(value / resolution) * resolution


def measure(ks: SensorConstants, state: tuple, n_y: float, n_p1: float,
            n_p2: float) -> tuple:
    """The measured ``(y m, dy m/s, p1 Pa, p2 Pa)`` of the true ``state``; ``n_y``, ``n_p1``,
    ``n_p2`` are standard-normal draws (0.0 when the noise is off)."""
    y, v, p1, p2 = state
    if ks.position_noise:
        y = y + ks.position_noise * n_y
    if ks.pressure_noise:
        p1 = p1 + ks.pressure_noise * n_p1
        p2 = p2 + ks.pressure_noise * n_p2
    return (quantise(y, ks.position_resolution), v,
            quantise(p1, ks.pressure_resolution), quantise(p2, ks.pressure_resolution))


def normal_draws(ks: SensorConstants, normal: Callable[[], float]) -> tuple:
    """Standard-normal draws ``(n_y, n_p1, n_p2)`` for :func:`measure`, taken from
    ``normal()`` in that order; none for a noise that is off (0.0 in its place), so that
    a seed gives the same noise whatever else is switched on."""
    n_y = normal() if ks.position_noise else 0.0
    if ks.pressure_noise:
        return n_y, normal(), normal()
    return n_y, 0.0, 0.0


class Sensors:
    """The sensors of a node that publishes samples: :func:`measure` with seeded noise,
    drawn once per sample, so that a sample sent again carries the same reading.

    :param params: AxisParameters (its ``sensor.*``); :attr:`params` may be reassigned.
    :param seed: seed of the noise, in :data:`SEED_RANGE`: the draws are
        ``numpy.random.RandomState(seed).standard_normal()`` in the order of
        :func:`normal_draws`, the stream of the offline loops (closed_loop, fast_loop), so
        that a lockstep run gives their samples.
    """

    def __init__(self, params: AxisParameters, seed: int) -> None:
        self._random = np.random.RandomState(seed)
        self.params = params

    @property
    def params(self) -> AxisParameters:
        return self._params

    @params.setter
    def params(self, params: AxisParameters) -> None:
        self._params = params
        self.constants = sensor_constants(params)
        self._exact = is_exact(self.constants)
        self._last = None

    def read(self, sample: Hashable, state: tuple) -> tuple:
        """The measured ``(y, dy, p1, p2)`` of the true ``state`` for ``sample`` (e.g. its
        stamp): the same as last time for the same sample, else a new draw. The state
        itself when the sensors are exact."""
        if self._exact:
            return state
        if self._last is None or self._last[0] != sample:
            ks = self.constants
            self._last = (sample, measure(ks, state, *normal_draws(ks, self.normal)))
        return self._last[1]

    def normal(self) -> float:
        """The next standard-normal draw of the seeded stream."""
        return float(self._random.standard_normal())

    def forget(self) -> None:
        """The next :meth:`read` draws anew (the state was reset)."""
        self._last = None
