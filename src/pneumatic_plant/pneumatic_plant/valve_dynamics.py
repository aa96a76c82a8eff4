"""The valve between a command and the paper's u, as a real valve behaves (docs/model.md,
"Effects of a real axis"): a transport delay of whole periods, the valve's range, a dead
zone, a first-order spool lag and a conductance that may differ per direction.

Per period k the plant applies, in this order::

    command -> delay_step (N periods) -> clamp to +-voltage_max -> dead zone
            -> spool lag -> u = model.valve_conductance -> RK4 period (simulator.advance)

The dead zone maps |V| <= dz to 0 and V to V - sign(V) dz outside it. The spool follows the
voltage through a first-order lag of time constant tau, updated once per period with the
exact discretisation of a step held over the period, s_k = s_{k-1} + (1 - exp(-T/tau))
(v_k - s_{k-1}), and s_k is held over period k (tau = 0: s_k = v_k exactly). Every effect
is off at its default (dz = 0, tau = 0, ratio 1, N = 0); then u = C_max V / voltage_max of
the clamped command, bit for bit as without this module.

The functions are jitable (plain floats, tuples, NamedTuples, numpy arrays;
:mod:`pneumatic_plant.compiled` compiles the same source).
"""
import math
from typing import NamedTuple

import numpy as np

from .model import AxisParameters, valve_conductance


class ValveConstants(NamedTuple):
    """The valve of one parameter set for one period (:func:`valve_constants`)."""

    voltage_max: float      # V, the command range is [-voltage_max, voltage_max]
    conductance_max: float  # C_max, m^3/(s Pa): u at +voltage_max
    negative_ratio: float   # |u| at -voltage_max, per C_max
    dead_zone: float        # V
    spool_gain: float       # 1 - exp(-T / tau); 1 when there is no lag
    delay: int              # periods between a command and its use


def valve_constants(params: AxisParameters, period: float) -> ValveConstants:
    """The :class:`ValveConstants` of ``params`` for periods of ``period`` s."""
    tau = params.spool_time_constant
    gain = 1.0 if tau <= 0.0 else 1.0 - math.exp(-period / tau)
    return ValveConstants(float(params.voltage_max), float(params.conductance_max),
                          float(params.negative_conductance_ratio), float(params.dead_zone),
                          gain, int(params.transport_delay_samples))


def dead_zone(kv: ValveConstants, voltage: float) -> float:
    """The voltage (V) past the dead zone: 0 for |V| <= dz, else V - sign(V) dz."""
    dz = kv.dead_zone
    if dz <= 0.0:
        return voltage
    if voltage > dz:
        return voltage - dz
    if voltage < -dz:
        return voltage + dz
    return 0.0


def dead_zone_inverse(dead_zone: float, voltage: float) -> float:
    """The command (V) whose output past a dead zone of ``dead_zone`` V is ``voltage``:
    V + sign(V) dz, and 0 for 0 (what a law that carries the dead zone commands)."""
    if dead_zone <= 0.0:
        return voltage
    if voltage > 0.0:
        return voltage + dead_zone
    if voltage < 0.0:
        return voltage - dead_zone
    return 0.0


def spool_step(kv: ValveConstants, spool: float, voltage: float) -> float:
    """The spool's effective voltage (V) for period k from the last one and the voltage
    v_k of this period: s_{k-1} + (1 - exp(-T/tau)) (v_k - s_{k-1}); v_k with no lag."""
    gain = kv.spool_gain
    if gain >= 1.0:
        return voltage
    return spool + gain * (voltage - spool)


def valve_step(kv: ValveConstants, spool: float, voltage: float) -> tuple:
    """``(u, spool)`` for one period: the voltage (V, already delayed) clamped to the
    valve's range, through the dead zone and the spool lag (``spool``: the spool's last
    effective voltage, V; 0 at rest), as the paper's u (m^3/(s Pa)) with the conductance of
    its direction (:func:`pneumatic_plant.model.valve_conductance`)."""
    limit = kv.voltage_max
    clamped = min(limit, max(-limit, voltage))
    spool = spool_step(kv, spool, dead_zone(kv, clamped))
    return (valve_conductance(limit, kv.conductance_max, kv.negative_ratio, spool), spool)


def delay_buffer(kv: ValveConstants, fill: float = 0.0) -> np.ndarray:
    """A delay line for :func:`delay_step`: ``kv.delay`` commands of ``fill`` V (the
    commands taken as given before the first sample)."""
    return np.full(kv.delay, fill, dtype=np.float64)


def delay_step(kv: ValveConstants, buffer, index: int, voltage: float) -> tuple:
    """``(delayed voltage, index)``: ``voltage`` (V) enters the delay line ``buffer`` (kv.delay
    entries, a float64 array or list, changed in place) at ``index``, and the command given
    kv.delay periods ago leaves it; ``voltage`` itself with no delay."""
    n = kv.delay
    if n <= 0:
        return voltage, index
    delayed = buffer[index]
    buffer[index] = voltage
    index += 1
    if index >= n:
        index = 0
    return delayed, index
