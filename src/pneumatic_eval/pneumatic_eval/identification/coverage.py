"""What an excitation visits: the ranges of motion, valve opening, flow regime and pressure
that a grey-box identification needs (docs/identification.md). ROS-free.

Per sample k (the closed-loop convention: the measured y, dy, p1, p2 at t_k and the command
V_k answering it):

* the valve is open towards chamber 1 (chamber 1 to supply, 2 to exhaust) when
  V_k > valve.dead_zone, towards chamber 2 when V_k < -valve.dead_zone, else closed;
* an open chamber's flow is choked when the pressure ratio across its orifice (downstream
  / upstream: p_i / p_s filling, p_atm / p_i exhausting) is at most
  model.critical_pressure_ratio b, else subsonic (:func:`pneumatic_plant.model.flow_function`'s
  two regimes, eq. (6)-(7));
* pressures as a fraction of [p_atm, p_s]: 0 at p_atm, 1 at p_s.

The command's direction stands for the spool's (the spool lag moves the switch by a few
ms). The acceleration is the Savitzky-Golay derivative of the velocity.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from pneumatic_plant.model import AxisParameters

#: m/s: |dy| below this (but the piston moving) counts as a low velocity, where Coulomb
#: friction stands out from viscous friction (B |dy| < F_c there for F_c ~ 10 N, B ~ 250).
LOW_VELOCITY = 0.02
#: s: the window of the Savitzky-Golay (order 2) derivative giving the acceleration.
ACCELERATION_WINDOW = 0.021
#: The regimes each chamber's share is given for, in order.
REGIMES = ('filling_choked', 'filling_subsonic', 'exhausting_choked', 'exhausting_subsonic')


def _share(mask) -> float:
    return float(np.count_nonzero(mask)) / max(1, mask.size)


def coverage(params: AxisParameters, position, velocity, pressure_1, pressure_2, voltage,
             period: float = 1e-3) -> dict:
    """The ranges the samples cover (see the module docstring); every value a float.

    :param params: the axis the samples come from (stroke, p_atm, p_s, b, dead zone):
        nominal values serve for a rig whose own are unknown.
    :param position: m; ``velocity`` m/s; ``pressure_1``, ``pressure_2`` Pa absolute;
        ``voltage`` V, the command answering each sample; equal-length arrays.
    :param period: s between samples (the acceleration's time step).
    :returns: {name: value}: ``position_min``/``_max`` m, ``stroke_margin`` m (the least
        distance to an end stop), ``velocity_min``/``_max`` m/s, ``low_velocity_share``
        (0 < |dy| < :data:`LOW_VELOCITY`), ``acceleration_min``/``_max`` m/s^2,
        ``valve_open_positive_share`` / ``_negative_share`` / ``valve_closed_share``
        (|V| <= dead zone), ``small_voltage_share`` (|V| <= 2 dead zone, or 1 V without
        one), per chamber i ``chamber_i_<regime>`` shares of all samples (:data:`REGIMES`),
        ``chamber_i_pressure_min``/``_max`` fractions of [p_atm, p_s].
    """
    y, dy, p1, p2, v = (np.asarray(a, dtype=float) for a in
                        (position, velocity, pressure_1, pressure_2, voltage))
    if not (y.size == dy.size == p1.size == p2.size == v.size) or y.size == 0:
        raise ValueError('coverage: position, velocity, pressures and voltage must be '
                         'non-empty arrays of one length')
    p_atm, p_s, b = (params.atmospheric_pressure, params.supply_pressure,
                     params.critical_pressure_ratio)
    dz = params.dead_zone
    window = max(5, int(round(ACCELERATION_WINDOW / period)) | 1)
    accel = (savgol_filter(dy, window, 2, deriv=1, delta=period) if dy.size >= window
             else np.gradient(dy, period) if dy.size > 1 else np.zeros(1))
    positive, negative = v > dz, v < -dz
    result = dict(
        position_min=float(y.min()), position_max=float(y.max()),
        stroke_margin=float(min(y.min(), params.stroke - y.max())),
        velocity_min=float(dy.min()), velocity_max=float(dy.max()),
        low_velocity_share=_share((np.abs(dy) > 0.0) & (np.abs(dy) < LOW_VELOCITY)),
        acceleration_min=float(accel.min()), acceleration_max=float(accel.max()),
        valve_open_positive_share=_share(positive),
        valve_open_negative_share=_share(negative),
        valve_closed_share=_share(~positive & ~negative),
        small_voltage_share=_share(np.abs(v) <= (2.0 * dz if dz > 0.0 else 1.0)))
    # chamber 1 fills for V > dz, chamber 2 for V < -dz; the other one exhausts
    for i, p, filling, exhausting in ((1, p1, positive, negative), (2, p2, negative, positive)):
        fill_choked = (p / p_s) <= b
        exhaust_choked = (p_atm / np.maximum(p, p_atm)) <= b
        for regime, mask in zip(REGIMES, (filling & fill_choked, filling & ~fill_choked,
                                          exhausting & exhaust_choked,
                                          exhausting & ~exhaust_choked)):
            result[f'chamber_{i}_{regime}'] = _share(mask)
        result[f'chamber_{i}_pressure_min'] = float((p.min() - p_atm) / (p_s - p_atm))
        result[f'chamber_{i}_pressure_max'] = float((p.max() - p_atm) / (p_s - p_atm))
    return result


def coverage_text(values: dict) -> str:
    """:func:`coverage`'s result as a few lines of text."""
    c = values
    lines = [
        f'position     {c["position_min"]:.3f} .. {c["position_max"]:.3f} m '
        f'(least margin to an end stop {1e3 * c["stroke_margin"]:.0f} mm)',
        f'velocity     {c["velocity_min"]:+.3f} .. {c["velocity_max"]:+.3f} m/s '
        f'(low, 0 < |dy| < {LOW_VELOCITY:g} m/s: {100 * c["low_velocity_share"]:.1f} %)',
        f'acceleration {c["acceleration_min"]:+.1f} .. {c["acceleration_max"]:+.1f} m/s^2',
        f'valve        open + {100 * c["valve_open_positive_share"]:.1f} %, '
        f'open - {100 * c["valve_open_negative_share"]:.1f} %, closed '
        f'{100 * c["valve_closed_share"]:.1f} %, small |V| '
        f'{100 * c["small_voltage_share"]:.1f} %',
    ]
    for i in (1, 2):
        shares = ', '.join(f'{regime.replace("_", " ")} {100 * c[f"chamber_{i}_{regime}"]:.1f} %'
                           for regime in REGIMES)
        lines.append(f'chamber {i}    {shares}; pressure {c[f"chamber_{i}_pressure_min"]:.2f} '
                     f'.. {c[f"chamber_{i}_pressure_max"]:.2f} of [p_atm, p_s]')
    return '\n'.join(lines)
