"""compare's summary: one run's entry of summary.json from the evaluator's report, and the
comparison table (the paper's figures beside ours). A figure that cannot be computed is
None in summary.json, with its reason under ``unavailable``, and ``n/a [k]`` in the table
with note k giving the reason. ROS-free.
"""
import math
from collections.abc import Sequence
from pathlib import Path


#: The figures of a run that summary.json holds (None where not computed).
FIGURES = ('I_eu', 'rms_error_m', 'max_abs_error_m', 'steady_max_abs_error_m',
           'rms_voltage_v', 'max_abs_voltage_v')


def _available(value):
    return isinstance(value, (int, float)) and math.isfinite(value)


def unavailable(metrics: dict, missing_topics: Sequence[str] = (),
                topics: dict | None = None) -> dict:
    """Why each figure of ``metrics`` (a report's, JSON: None where not computed) is missing.

    :param missing_topics: roles of the contract topics the evaluator found missing.
    :param topics: role -> topic name (the report's ``topics``), to name them.
    :returns: {figure: reason} for the figures of :data:`FIGURES` that are None or NaN.
    """
    topics = topics or {}
    samples = metrics.get('samples') or 0

    def first(*reasons):
        return next((r for r in reasons if r), None)

    def absent(*roles):
        names = [topics.get(r, r) for r in roles if r in missing_topics]
        return f'{", ".join(names)} missing (the evaluator\'s warnings say why)' if names else None

    def every(count, text):
        return text if samples > 0 and (metrics.get(count) or 0) >= samples else None

    few = f'{samples} state sample(s): too few for a figure' if samples < 2 else None
    error = first(absent('state', 'reference'), few,
                  every('uncovered_reference', 'no sample lies within the reference'),
                  every('non_finite_position', 'no finite position'),
                  'no sample has a finite error')
    voltage = first(absent('command'), few,
                    every('unmatched_command', 'no command answered any sample'),
                    'no finite command voltage')
    steady_from = metrics.get('steady_state_after_s')
    steady_from = 1.0 if steady_from is None else steady_from
    reasons = {
        'I_eu': first(absent(*missing_topics), few,
                      None if _available(metrics.get('rms_error_m')) else error,
                      None if _available(metrics.get('rms_voltage_v')) else voltage,
                      'no interval between two samples with both an error and a command'),
        'rms_error_m': error, 'max_abs_error_m': error,
        'steady_max_abs_error_m': first(
            None if _available(metrics.get('max_abs_error_m')) else error,
            f'no error sample from {steady_from:g} s on, where the steady state starts '
            '(the trial is shorter)'),
        'rms_voltage_v': voltage, 'max_abs_voltage_v': voltage,
    }
    return {key: reasons[key] for key in FIGURES if not _available(metrics.get(key))}


def summary_entry(report: dict, controller: str, mode: str) -> dict:
    """The summary.json object of one run, from the evaluator's report: its figures (None
    where not computed, the reason in ``unavailable``), the contract topics the evaluator
    found missing (``missing_topics``, roles), the messages the recorder lost
    (``lost_messages``, topic -> count), its ``warnings``, and ``incomplete``: the warning
    that the trial has no index, or one over a bag that lost messages (None otherwise)."""
    m = report['metrics']
    missing = list(report.get('missing_topics') or [])
    topics = report.get('topics') or {}
    entry = {key: m.get(key) if _available(m.get(key)) else None for key in FIGURES}
    entry.update({
        'samples': m['samples'], 'duration_s': m['duration_s'],
        'unmatched_command': m.get('unmatched_command'), 'mode': mode,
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
    """The comparison table as text: the paper's figures beside ours. A figure that could
    not be computed is shown as ``n/a [k]``, note k below the table giving the reason."""
    notes = {}

    def cell(entry, name, key, scale, fmt, width, unit=''):
        value = entry.get(key)
        if _available(value):
            return f'{value * scale:>{width}{fmt}}{unit}'
        reason = entry.get('unavailable', {}).get(key, 'not computed')
        k = notes.setdefault((name, reason), len(notes) + 1)
        return f'{f"n/a [{k}]":>{width + len(unit)}}'

    lines = [f'{"controller":<11}{"I(e,u) paper":>14}{"I(e,u) ours":>13}'
             f'{"max|e| paper":>14}{"max|e| ours*":>14}{"RMS e ours":>12}{"RMS V":>8}']
    for name, ours in summary['controllers'].items():
        theirs = summary['paper'][name]
        lines.append(f'{name:<11}{theirs["I_eu"]:>14.4e}'
                     + cell(ours, name, 'I_eu', 1.0, '.4e', 13)
                     + f'{theirs["max_error_m"] * 1e3:>11.2f} mm'
                     + cell(ours, name, 'steady_max_abs_error_m', 1e3, '.3f', 11, ' mm')
                     + cell(ours, name, 'rms_error_m', 1e3, '.3f', 9, ' mm')
                     + cell(ours, name, 'rms_voltage_v', 1.0, '.2f', 8))
    ranked = [c for c, entry in summary['controllers'].items() if _available(entry['I_eu'])]
    ranked.sort(key=lambda c: summary['controllers'][c]['I_eu'])
    unranked = [c for c in summary['controllers'] if c not in ranked]
    lines.append('* max |e| after the first reference period; ranking by I(e,u): '
                 + (' < '.join(ranked) or 'none') + ' (paper: smc < fl < pid)'
                 + (f'; not ranked: {", ".join(unranked)}' if unranked else ''))
    for (name, reason), k in notes.items():
        lines.append(f'[{k}] {name}: n/a: {reason}')
    return '\n'.join(lines)
