"""The paper's figures of one trial, and overlays of several (matplotlib, Agg backend).

Per trial (Figs. 3-7 for the PID, 8-12 for the exact linearization, 13-17 for the sliding
mode): desired and real trajectory with the error, both chamber pressures, the control
signal, I(e, u) over time, and the mass flows m1, m2 that the model (eq. 6, 7;
:func:`pneumatic_plant.model.chamber_flows`) gives for the recorded pressures and command.
A line of more than MAX_POINTS samples is drawn from every k-th sample.
"""
import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pneumatic_plant.model import chamber_flows  # noqa: E402

MAX_POINTS = 20000
DPI = 120


def _every(n):
    return slice(None, None, max(1, math.ceil(n / MAX_POINTS)))


def mass_flows(params, evaluation, step=None):
    """(t_s, m1, m2) in kg/s from the model at the (decimated) samples with a command."""
    every = step or _every(evaluation.t_s.size)
    t, u = evaluation.t_s[every], evaluation.conductance[every]
    p1, p2 = evaluation.pressure_1[every], evaluation.pressure_2[every]
    m1, m2 = np.full(t.size, np.nan), np.full(t.size, np.nan)
    for k in range(t.size):
        if math.isfinite(u[k]) and math.isfinite(p1[k]) and math.isfinite(p2[k]):
            m1[k], m2[k] = chamber_flows(params, float(u[k]), float(p1[k]), float(p2[k]))
    return t, m1, m2


def save_figure(fig, path):
    """Lay out ``fig``, write it to ``path`` at :data:`DPI` and close it; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def trial_figures(evaluation, params, directory, title, valve=None):
    """Write the five figures of one trial into ``directory``; returns their paths.

    :param params: AxisParameters, for the model's mass flows.
    :param valve: the Valve the trial was evaluated with (default: ``params.valve``).
    """
    valve = valve or params.valve
    directory.mkdir(parents=True, exist_ok=True)
    every = _every(evaluation.t_s.size)
    t = evaluation.t_s[every]
    paths = []

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    top.plot(t, evaluation.y_d[every], label='desired $y_d$')
    top.plot(t, evaluation.y[every], '--', label='real $y$')
    top.set_ylabel('position [m]')
    top.legend(loc='upper right')
    top.set_title(f'{title}: trajectory')
    bottom.plot(t, (evaluation.y_d - evaluation.y)[every] * 1e3, color='tab:red')
    bottom.set_ylabel('error $e_y = y_d - y$ [mm] (paper, eq. 8)')
    bottom.set_xlabel('t [s]')
    paths.append(save_figure(fig, directory / 'trajectory.png'))

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, evaluation.pressure_1[every] * 1e-5, label='$p_1$')
    ax.plot(t, evaluation.pressure_2[every] * 1e-5, label='$p_2$')
    ax.set_ylabel('absolute pressure [bar]')
    ax.set_xlabel('t [s]')
    ax.set_title(f'{title}: chamber pressures')
    ax.legend(loc='upper right')
    paths.append(save_figure(fig, directory / 'pressures.png'))

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, evaluation.conductance[every], lw=0.8)
    ax.set_ylabel('u [m$^3$/(s Pa)]')
    ax.set_xlabel('t [s]')
    volts = ax.secondary_yaxis('right', functions=(valve.voltage, valve.conductance))
    volts.set_ylabel('valve voltage [V]')
    ax.set_title(f'{title}: control signal')
    paths.append(save_figure(fig, directory / 'control.png'))

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, evaluation.running_index[every])
    ax.set_ylabel('I(e, u) over [0, t]')
    ax.set_xlabel('t [s]')
    ax.set_title(f'{title}: index I(e, u) = {evaluation.metrics.I_eu:.4e}')
    paths.append(save_figure(fig, directory / 'index.png'))

    tm, m1, m2 = mass_flows(params, evaluation, every)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(tm, m1 * 1e3, lw=0.8, label='$\\dot m_1$')
    ax.plot(tm, m2 * 1e3, lw=0.8, label='$\\dot m_2$')
    ax.set_ylabel('mass flow into the chamber [g/s]')
    ax.set_xlabel('t [s]')
    ax.set_title(f'{title}: mass flows (model, eqs. 6-7)')
    ax.legend(loc='upper right')
    paths.append(save_figure(fig, directory / 'mass_flows.png'))
    return paths


def overlay_figures(evaluations, directory):
    """Figures comparing several trials: {name: Evaluation} -> paths written."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    specs = (('overlay_error.png', 'error $e_y = y_d - y$ [mm]', lambda e: (e.y_d - e.y) * 1e3),
             ('overlay_index.png', 'I(e, u) over [0, t]', lambda e: e.running_index),
             ('overlay_control.png', 'u [m$^3$/(s Pa)]', lambda e: e.conductance))
    for name, label, signal in specs:
        fig, ax = plt.subplots(figsize=(8, 4))
        for title, evaluation in evaluations.items():
            every = _every(evaluation.t_s.size)
            ax.plot(evaluation.t_s[every], signal(evaluation)[every], lw=0.8, label=title)
        ax.set_ylabel(label)
        ax.set_xlabel('t [s]')
        ax.legend(loc='upper right')
        paths.append(save_figure(fig, directory / name))
    return paths
