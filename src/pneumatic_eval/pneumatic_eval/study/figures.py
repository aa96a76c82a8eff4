"""A study's figures (matplotlib, Agg; ROS-free), in DIR/figures/:

* ``distributions.png``: per law and law model, the empirical distribution (ECDF) of
  I(e,u) and of the steady max |e| over the trials that did not fail;
* ``parameters.png``: the steady max |e| of every trial against each drawn parameter (one
  panel per parameter that takes more than one value; failed trials as crosses at the top),
  and against the trial's ``force_ratio`` (:func:`.trial.force_ratio`);
* ``worst_<law>_<mode>.png``: the trajectory of the trial with the largest I(e,u) among
  those that did not fail, re-run with the trajectory kept (the same task, so the same
  draw and noise: the re-run's I(e,u) is checked against the row's);
* ``failed_<law>_<mode>.png``: likewise for the first failed trial (by index) whose
  failure is the law's (not an invalid draw), when there is one.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .summary import columns
from .trial import DRAW_PREFIX, simulate


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _label(group) -> str:
    return f'{group["law"]} ({group["mode"]})'


def distributions(path: Path, table, summary) -> None:
    plt = _plt()
    c = columns(table)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for g in summary['groups']:
        mask = (c['law'] == g['law']) & (c['mode'] == g['mode']) & ~c['failed'].astype(bool)
        for ax, name, scale in ((axes[0], 'I_eu', 1.0), (axes[1], 'steady_max_abs_error_m',
                                                          1e3)):
            values = np.sort(c[name][mask].astype(float) * scale)
            values = values[np.isfinite(values) & (values > 0)]
            if values.size:
                ax.step(values, np.arange(1, values.size + 1) / values.size, where='post',
                        label=f'{_label(g)}, n = {values.size}')
    from matplotlib.ticker import NullFormatter
    for ax, title in ((axes[0], 'I(e,u)'), (axes[1], 'steady max |e| [mm]')):
        ax.set_xscale('log')
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(title)
        ax.set_ylabel('share of trials')
        ax.grid(True, which='both', alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle('Distribution over the drawn plants (trials that did not fail)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parameters(path: Path, table, summary) -> bool:
    """False (no file) when no drawn parameter takes more than one value."""
    plt = _plt()
    c = columns(table)
    names = [n for n in table.column_names if (n.startswith(DRAW_PREFIX) or n == 'force_ratio')
             and len(set(c[n].tolist())) > 1]
    if not names:
        return False
    cols = min(3, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False)
    error = c['steady_max_abs_error_m'].astype(float) * 1e3
    failed = c['failed'].astype(bool)
    finite = error[np.isfinite(error) & ~failed]
    top = float(finite.max()) * 1.5 if finite.size else 1.0
    for ax, name in zip(axes.flat, names):
        x = c[name].astype(float)
        for g in summary['groups']:
            mask = (c['law'] == g['law']) & (c['mode'] == g['mode'])
            points = ax.scatter(x[mask & ~failed], error[mask & ~failed], s=5, alpha=0.5,
                                label=_label(g))
            if np.any(mask & failed):
                ax.scatter(x[mask & failed], np.full(int(np.sum(mask & failed)), top),
                           marker='x', s=18, color=points.get_facecolor()[0])
        ax.set_yscale('log')
        ax.set_xlabel(name[len(DRAW_PREFIX):] if name.startswith(DRAW_PREFIX)
                      else 'force ratio: needed / available (computed)')
        ax.set_ylabel('steady max |e| [mm]')
        ax.grid(True, which='both', alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, markerscale=2)
    fig.suptitle('Steady max |e| against each drawn parameter (x: failed trials)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def trajectory(path: Path, task, title: str) -> tuple:
    """Re-run ``task`` with its trajectory kept and plot it; returns (row, result)."""
    plt = _plt()
    row, result = simulate(task, keep=True)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    if result is not None:
        axes[0].plot(result.t, result.y_d, label='y_d', lw=1)
        axes[0].plot(result.t, result.y, label='y', lw=1)
        axes[1].plot(result.t, np.asarray(result.error) * 1e3, lw=1)
        axes[2].plot(result.t, result.voltage, lw=0.8)
    axes[0].set_ylabel('position [m]')
    axes[0].legend(fontsize=8)
    axes[1].set_ylabel('e = y_d - y [mm]')
    axes[2].set_ylabel('command [V]')
    axes[2].set_xlabel('t [s]')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    import textwrap
    drawn = textwrap.fill(', '.join(f'{k} = {v:.4g}' for k, v in task.draw), 150)
    fig.suptitle(f'{title}\n{drawn}', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return row, result


def write_all(directory: Path, table, summary, tasks: dict) -> list[str]:
    """Every figure of the module docstring into ``directory``; returns notes (a re-run
    that does not reproduce its row, a trial whose task is not in this spec)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    notes = []
    distributions(directory / 'distributions.png', table, summary)
    parameters(directory / 'parameters.png', table, summary)
    for g in summary['groups']:
        picks = []
        worst = g['figures']['I_eu']['worst_trial']
        if worst is not None:
            picks.append(('worst', worst, f'worst I(e,u) = {g["figures"]["I_eu"]["worst"]:.4e}'))
        if g['first_failures']:
            first = g['first_failures'][0]
            picks.append(('failed', first['trial'], f'failed: {first["reason"]}'))
        for kind, index, what in picks:
            task = tasks.get((g['law'], g['mode'], index))
            if task is None:
                notes.append(f'{kind} trial {index} of {_label(g)} is not in this spec: '
                             'no trajectory')
                continue
            row, _ = trajectory(directory / f'{kind}_{g["law"]}_{g["mode"]}.png', task,
                                f'{_label(g)}, trial {index}: {what}')
            if kind == 'worst' and not _same(row['I_eu'], g['figures']['I_eu']['worst']):
                notes.append(f'the re-run of {_label(g)} trial {index} gave I(e,u) = '
                             f'{row["I_eu"]!r}, its row {g["figures"]["I_eu"]["worst"]!r}')
    return notes


def _same(a, b) -> bool:
    return a is not None and b is not None and math.isclose(a, b, rel_tol=1e-9)
