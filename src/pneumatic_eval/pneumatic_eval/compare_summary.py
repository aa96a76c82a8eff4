"""compare's summary: one run's entry of summary.json from the evaluator's report, and the
comparison table (the paper's figures beside ours). A figure that cannot be computed is
None in summary.json, with its reason under ``unavailable``, and ``n/a [k]`` in the table
with note k giving the reason. ROS-free.
"""
from pathlib import Path

from . import metrics
from .metrics import FIGURES, available, unavailable

__all__ = ('FIGURES', 'format_table', 'summary_entry', 'unavailable')


def summary_metrics() -> tuple:
    """The metrics of a run that summary.json holds (figures None where not computed)."""
    return tuple(m for m in metrics.METRICS if m.summary)


def table_metrics() -> tuple:
    """The metrics compare's table shows, in its order."""
    return tuple(m for m in metrics.METRICS if m.column is not None)


def summary_entry(report: dict, controller: str, mode: str) -> dict:
    """The summary.json object of one run, from the evaluator's report: its figures (None
    where not computed, the reason in ``unavailable``), the contract topics the evaluator
    found missing (``missing_topics``, roles), the messages the recorder lost
    (``lost_messages``, topic -> count), its ``warnings``, and ``incomplete``: the warning
    that the trial has no index, or one over a bag that lost messages (None otherwise)."""
    m = report['metrics']
    missing = list(report.get('missing_topics') or [])
    topics = report.get('topics') or {}
    entry = {metric.name: m.get(metric.name) if available(m.get(metric.name)) else None
             for metric in summary_metrics()}
    entry.update({
        'mode': mode,
        'bag': str(Path(controller) / 'bag'),
        'missing_topics': missing,
        'lost_messages': dict(report.get('lost_messages') or {}),
        'warnings': list(report.get('warnings') or []),
        'unavailable': unavailable(m, missing, topics),
    })
    if missing:
        names = ', '.join(topics.get(role, role) for role in missing)
        entry['incomplete'] = (f'the {controller} trial is incomplete: {names} missing; '
                               'its I(e,u) is not reported')
    elif entry['lost_messages']:
        lost = ', '.join(f'{topic} {n}' for topic, n in entry['lost_messages'].items())
        entry['incomplete'] = (f'the {controller} trial lost messages in the recording '
                               f'({lost}): its figures are over an incomplete bag')
    elif entry['I_eu'] is None:
        entry['incomplete'] = (f'the {controller} trial has no I(e,u): '
                               f'{entry["unavailable"]["I_eu"]}')
    else:
        entry['incomplete'] = None
    return entry


def format_table(summary: dict) -> str:
    """The comparison table as text: the paper's figures beside ours, a column per metric
    of :func:`table_metrics`. A figure that could not be computed is shown as ``n/a [k]``, note k
    below the table giving the reason; so is a law the paper has no figure for, when its
    paper entry gives the reason (:func:`pneumatic_eval.paper.reported`), else ``-``."""
    notes = {}

    def cell(entry, name, metric):
        value = entry.get(metric.name)
        if available(value):
            return metric.column.cell(value, metric.scale)
        reason = entry.get('unavailable', {}).get(metric.name, 'not computed')
        k = notes.setdefault((name, reason), len(notes) + 1)
        return metric.column.blank(f'n/a [{k}]')

    def paper_cell(theirs, name, metric):
        value = theirs.get(metric.paper)
        if available(value):
            return metric.paper_column.cell(value, metric.scale)
        reason = theirs.get('unavailable', {}).get(metric.paper)   # paper.reported
        if reason is None:
            return metric.paper_column.blank('-')
        k = notes.setdefault((name, reason), len(notes) + 1)
        return metric.paper_column.blank(f'n/a [{k}]')

    columns = table_metrics()
    header = f'{"controller":<11}'
    for metric in columns:
        if metric.paper is not None:
            header += metric.paper_column.blank(metric.paper_column.header)
        header += metric.column.blank(metric.column.header)
    lines = [header]
    for name, ours in summary['controllers'].items():
        theirs = summary.get('paper', {}).get(name) or {}
        row = f'{name:<11}'
        for metric in columns:
            if metric.paper is not None:
                row += paper_cell(theirs, name, metric)
            row += cell(ours, name, metric)
        lines.append(row)
    ranked = [c for c, entry in summary['controllers'].items() if available(entry['I_eu'])]
    ranked.sort(key=lambda c: summary['controllers'][c]['I_eu'])
    unranked = [c for c in summary['controllers'] if c not in ranked]
    lines.append('* max |e| after the first reference period; ranking by I(e,u): '
                 + (' < '.join(ranked) or 'none') + ' (paper: smc < fl < pid)'
                 + (f'; not ranked: {", ".join(unranked)}' if unranked else ''))
    for (name, reason), k in notes.items():
        lines.append(f'[{k}] {name}: n/a: {reason}')
    return '\n'.join(lines)
