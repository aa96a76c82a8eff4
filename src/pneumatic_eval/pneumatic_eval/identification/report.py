"""The fit report of ``identify``: text, JSON (through json_finite) and figures.

Figures (matplotlib, Agg, like :mod:`pneumatic_eval.plots`): ``free_run.png``, the measured
against the simulated y, p1, p2 over the held-out windows (identified model; the base
model thin), and ``residuals.png``, simulated minus measured over the same windows.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..json_finite import finite

#: Longest stretch of held-out data drawn (s), from its start.
FIGURE_SPAN = 10.0


def _number(value, digits=4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{value:.{digits}g}'


def estimates_table(result: dict) -> str:
    """The estimates, one line each: key, symbol, unit, base, stage 1, stage 2 +/- SE."""
    head = (f'{"parameter":34} {"symbol":8} {"unit":11} {"base":>11} {"stage 1":>11} '
            f'{"estimate":>11} {"std err":>9} {"rel":>7}')
    lines = [head, '-' * len(head)]
    for row in result['parameters']:
        rel = row['relative_se']
        lines.append(f'{row["key"]:34} {row["symbol"]:8} {row["unit"]:11} '
                     f'{_number(row["base"]):>11} {_number(row["stage_1"]):>11} '
                     f'{_number(row["estimate"], 5):>11} {_number(row["standard_error"], 2):>9} '
                     f'{(f"{rel:.1%}" if math.isfinite(rel) else "inf"):>7}')
    others = {k: v for k, v in result['fixed'].items() if k != 'valve.transport_delay_samples'}
    if others:
        lines.append('fixed: ' + ', '.join(f'{k} = {v:g}' for k, v in others.items()))
    delay = result['transport_delay_samples']
    how = 'fixed' if 'valve.transport_delay_samples' in result['fixed'] else 'chosen by the grid'
    lines.append(f'valve.transport_delay_samples = {delay} ({how})')
    return '\n'.join(lines)


def voltage_source_text(result: dict) -> str:
    """Where the valve voltage of the samples came from (:mod:`.data`'s rule)."""
    source = result.get('voltage_source')
    if not source or not source['applied_samples']:
        return 'valve voltage: the command answering each sample (no valve/applied used)'
    return (f'valve voltage: the applied one (valve/applied) for '
            f'{source["applied_share"]:.1%} of the samples, the answering command for the '
            f'other {source["command_samples"]}')


def text(result: dict) -> str:
    """The whole report as text."""
    s1, s2 = result['stage_1'], result['stage_2']
    lines = [f'identify: {", ".join(Path(s).name for s in result["sources"])}',
             f'samples: {result["samples"]["fit"]} fitted ({result["segments"]["fit"]} '
             f'segments), {result["samples"]["held_out"]} held out; period '
             f'{result["period_s"] * 1e3:g} ms', voltage_source_text(result), '',
             estimates_table(result), '',
             'standard errors: cluster-robust over the free-run windows (stage 2); stage 1 '
             'OLS / least-squares ones are optimistic',
             f'stage 1: motion residual RMS {_number(s1["motion_rms_N"])} N over '
             f'{s1["motion_samples"]} samples; pressure-rate residual RMS '
             f'{_number(s1["pressure_rms_Pa_per_s"])} Pa/s over {s1["pressure_samples"]}',
             f'stage 2: {s2["windows"]} windows of {result["horizon_s"]:g} s, '
             f'{s2["nfev"]} evaluations, {s2["message"]}; residuals position / '
             f'{s2["residual_scales"]["position_m"] * 1e3:g} mm, pressures / '
             f'{s2["residual_scales"]["pressure_Pa"] * 1e-5:g} bar; fit RMS '
             + _rms_text(s2['rms_fit'])]
    for name, check in result['held_out'].items():
        lines.append(f'held-out free run, {name} model ({check["windows"]} windows): RMS '
                     + _rms_text(check['rms']) + '; max |e| ' + _rms_text(check['max_abs']))
    if result['offset'] is not None:
        lines.append(f'position sensor offset: {result["offset"]:.6g} m')
    lines.append('')
    if result['warnings']:
        lines.append(f'WARNINGS ({len(result["warnings"])}):')
        lines.extend(f'  - {w}' for w in result['warnings'])
    else:
        lines.append('no warnings: every free parameter is determined by these data')
    t = result['runtime_s']
    lines.append(f'runtime: stage 1 {t["stage_1_s"]:.1f} s, stage 2 {t["stage_2_s"]:.1f} s, '
                 f'total {t["total_s"]:.1f} s')
    return '\n'.join(lines)


def _rms_text(rms: dict) -> str:
    return (f'y {rms["position_m"] * 1e3:.3g} mm, p1 {rms["pressure_1_Pa"] * 1e-5:.3g} bar, '
            f'p2 {rms["pressure_2_Pa"] * 1e-5:.3g} bar')


def as_json(result: dict) -> dict:
    """The JSON-able part of ``result`` (no arrays, no parameter object)."""
    out = {k: v for k, v in result.items() if k not in ('params', 'held_out')}
    out['held_out'] = {name: {k: check[k] for k in ('rms', 'max_abs', 'windows', 'samples')}
                       for name, check in result['held_out'].items()}
    return finite(out)


def write(result: dict, directory) -> list[Path]:
    """fit_report.txt, fit_report.json and the figures into ``directory``; the paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = [directory / 'fit_report.txt', directory / 'fit_report.json']
    paths[0].write_text(text(result) + '\n')
    paths[1].write_text(json.dumps(as_json(result), indent=2) + '\n')
    if result['held_out']:
        paths += figures(result['held_out'], directory)
    return paths


def figures(checks: dict, directory: Path) -> list[Path]:
    """free_run.png and residuals.png of the held-out free runs (module docstring)."""
    from ..plots import save_figure        # first: it sets matplotlib's Agg backend
    import matplotlib.pyplot as plt
    identified, base = checks['identified'], checks.get('base')
    t = identified['time']
    first = identified['bag'] == identified['bag'][0]
    span = first & (t <= t[first][0] + FIGURE_SPAN)
    labels = ('position y [mm]', 'p1 [bar]', 'p2 [bar]')
    factors = (1e3, 1e-5, 1e-5)
    breaks = np.flatnonzero(np.diff(identified['window'][span]) != 0) + 1

    def line(ax, values, **style):
        for piece_t, piece in zip(np.split(t[span], breaks), np.split(values, breaks)):
            ax.plot(piece_t, piece, **style)
            style.pop('label', None)

    paths = []
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 8))
    for k, ax in enumerate(axes):
        line(ax, identified['measured'][span, k] * factors[k], color='black', lw=1.0,
             label='measured')
        line(ax, identified['simulated'][span, k] * factors[k], color='tab:blue', lw=0.9,
             ls='--', label='identified model, free run')
        if base is not None:
            line(ax, base['simulated'][span, k] * factors[k], color='tab:gray', lw=0.6,
                 label='base model, free run')
        ax.set_ylabel(labels[k])
    axes[0].legend(loc='upper right', fontsize=8)
    axes[0].set_title('held-out data: measured vs free-run simulation (windows restart '
                      'from the measured state)')
    axes[-1].set_xlabel('t [s] in the bag')
    paths.append(save_figure(fig, directory / 'free_run.png'))

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 7))
    for k, ax in enumerate(axes):
        error = (identified['simulated'][span, k] - identified['measured'][span, k])
        line(ax, error * factors[k], color='tab:red', lw=0.7)
        ax.set_ylabel('sim - meas ' + labels[k])
    axes[0].set_title('held-out free-run residuals of the identified model')
    axes[-1].set_xlabel('t [s] in the bag')
    paths.append(save_figure(fig, directory / 'residuals.png'))
    return paths

