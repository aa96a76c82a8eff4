"""What the evaluator reports, ROS-free: the /diagnostics status of the trial so far and
``report.json`` at its end, from the evaluation, the recorder's counts and the losses.

:class:`pneumatic_eval.evaluator_node.EvaluatorNode` gathers the inputs (its recorder, its
subscriptions' sequence gaps and lag, the trial's completeness) and publishes or writes
what these functions return.
"""
import json
from pathlib import Path

from pneumatic_common import contract, diagnostics

from . import metrics
from .json_finite import finite

REPORT_NAME = 'report.json'
#: s: a recorder whose newest taken message is older than this is falling behind (WARN): half
#: of contract.SAMPLE_HISTORY_DEPTH samples (10 s at 1 kHz), beyond which they are lost.
LAG_WARN_S = 5.0


def loss_warnings(lost: dict, max_lag_ns: int, late: str = '') -> list:
    """One line per recorded stream that lost messages, ``late`` (the realtime loop's late
    answers, trial.late_commands) when given, and one if the recorder fell behind by more
    than LAG_WARN_S.

    :param lost: {topic: messages published and never received}.
    :param max_lag_ns: ns, the longest lag of a take (PolledSubscription.lag_ns).
    """
    lines = [f'{topic}: {n} messages published and never recorded (the recorder fell '
             f'further behind than the publishers\' history of '
             f'{contract.SAMPLE_HISTORY_DEPTH} messages)'
             for topic, n in lost.items()]
    if late:
        lines.append(late)
    lag = max_lag_ns * 1e-9
    if lag > LAG_WARN_S:
        lines.append(f'the recorder fell {lag:.2f} s behind the publishers (at '
                     f'{contract.SAMPLE_HISTORY_DEPTH} samples behind it loses them): '
                     'it is short of CPU; see docs/performance.md')
    return lines


def metric_values(m: metrics.TrialMetrics, missing, topics: dict) -> dict:
    """{name: value} of every metric (metrics.METRICS) for /diagnostics: a figure that
    is not available reads ``n/a: <reason>``; I_eu is n/a while a topic is missing.

    :param missing: the roles the trial lacks (trial.completeness).
    :param topics: {role: resolved topic name}.
    """
    values = m.as_dict()
    if missing:
        values['I_eu'] = None
    reasons = metrics.unavailable(values, missing, topics)
    return {name: f'n/a: {reasons[name]}' if name in reasons else value
            for name, value in values.items()}


def waiting_status(waiting: list, recorder) -> tuple:
    """(level, message, values) of the /diagnostics status before the trial starts: WARN,
    the topics the state subscription waits for (``waiting_for``) and the messages
    recorded so far."""
    values = {f'recorded {t}': n for t, n in sorted(recorder.counts().items())}
    values['waiting_for'] = ', '.join(waiting)
    return diagnostics.WARN, 'trial not started: waiting for ' + ', '.join(waiting), values


def status(m: metrics.TrialMetrics, complete, *, recorder, topics: dict, lost: dict,
           max_lag_ns: int, undecodable: int, warnings: list, final: bool = False) -> tuple:
    """(level, message, values) of the /diagnostics status of the trial so far: every metric
    (:func:`metric_values`); ERROR, with the reason, while a contract topic is missing
    (trial.completeness), and I(e,u) then not given.

    :param complete: trial.completeness of the evaluation, or None.
    :param recorder: the :class:`pneumatic_eval.mcap_recorder.BagRecorder` (its counts).
    :param warnings: the loss warnings (:func:`loss_warnings`).
    """
    missing = complete.missing if complete is not None else []
    values = metric_values(m, missing, topics)
    values.update({'recorded_messages': recorder.message_count,
                   'undecodable_messages': undecodable,
                   'bag': str(recorder.directory)})
    values.update({f'recorded {t}': n for t, n in sorted(recorder.counts().items())})
    values['missing_topics'] = ', '.join(missing)
    values['lost_messages'] = sum(lost.values())
    values['recorder_lag_s'] = max_lag_ns * 1e-9
    warnings = (list(complete.warnings) if complete is not None else []) + list(warnings)
    if warnings:
        values['warnings'] = '; '.join(warnings)
    problems = m.non_finite_position or m.non_finite_voltage or undecodable
    if missing:
        level = diagnostics.ERROR
        message = 'missing ' + ', '.join(topics[role] for role in missing) + ': no index'
    elif lost:
        level = diagnostics.ERROR
        message = 'messages lost: ' + ', '.join(f'{t} {n}' for t, n in lost.items())
    elif max_lag_ns * 1e-9 > LAG_WARN_S:
        level, message = diagnostics.WARN, 'the recorder is falling behind'
    elif problems:
        level, message = diagnostics.WARN, 'NaN/inf or undecodable samples'
    else:
        level, message = diagnostics.OK, 'finished' if final else 'recording'
    return level, message, values


def report(evaluation, complete, *, recorder, end_reason: str, warnings: list, lost: dict,
           max_lag_ns: int, undecodable: int, rejected_references: int, axis,
           topics: dict) -> dict:
    """The final report: metrics, counts and settings (written as report.json).

    A trial missing a contract topic gets ``I_eu`` null: no index over it.

    :param warnings: the loss warnings with timing (:func:`loss_warnings`).
    :param axis: the AxisParameters the trial was evaluated with (C_max, voltage_max).
    """
    values = evaluation.metrics.as_dict()
    if complete.missing:
        values['I_eu'] = None
    return {
        'bag': str(recorder.directory),
        'end_reason': end_reason,
        'missing_topics': complete.missing,
        'warnings': complete.warnings + list(warnings),
        'lost_messages': lost,
        'recorder_lag_s': max_lag_ns * 1e-9,
        'metrics': values,
        'recorded_messages': recorder.counts(),
        'duplicate_samples': evaluation.duplicate_samples,
        'undecodable_messages': undecodable,
        'rejected_references': rejected_references,
        'conductance_max': axis.conductance_max,
        'voltage_max': axis.voltage_max,
        'topics': topics,
    }


def write_report(directory: Path, content: dict) -> Path:
    """Write ``content`` as ``directory``/report.json (NaN/inf as null), replacing it whole.

    :raises OSError: it cannot be written.
    """
    path = Path(directory) / REPORT_NAME
    text = json.dumps(finite(content), indent=2) + '\n'
    path.with_suffix('.tmp').write_text(text)
    path.with_suffix('.tmp').replace(path)
    return path


def summary(recorder, m: metrics.TrialMetrics, complete) -> str:
    """The one line the node logs at its end: messages, bag, I(e,u), RMS and max |e|."""
    index = 'not reported' if complete.missing else f'{m.I_eu:.6g}'
    return (f'{recorder.message_count} messages in {recorder.directory}; '
            f'I(e,u) = {index}, RMS error {m.rms_error_m * 1e3:.4g} mm, '
            f'max |e| {m.max_abs_error_m * 1e3:.4g} mm over {m.samples} samples')
