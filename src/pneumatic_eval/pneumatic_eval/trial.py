"""A recorded trial as arrays, and its evaluation: the glue shared by node and analyze.

The evaluator node fills a :class:`Trial` message by message while it records; the bag
reader fills one from a bag. :func:`evaluate` then does the same for both: sort the state
samples by stamp (a sample re-sent in lockstep counts once), take the desired position at
each stamp from the recorded reference through the controllers' own
:class:`pneumatic_controllers.trajectory.ReferenceBuffer`, match each sample's command by
stamp, and call :func:`pneumatic_eval.metrics.trial_metrics`. So the index the node reports
and the one ``analyze`` computes from the bag are the same function of the same numbers.
"""
from dataclasses import dataclass, field

import numpy as np

from . import metrics

_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0)


@dataclass
class StateSamples:
    """``state``: receive time and header stamp (ns), position [m], velocity [m/s],
    effort [N] (NaN where a message left the field empty)."""

    log_ns: np.ndarray = field(default_factory=lambda: _EMPTY_I)
    stamp_ns: np.ndarray = field(default_factory=lambda: _EMPTY_I)
    position: np.ndarray = field(default_factory=lambda: _EMPTY_F)
    velocity: np.ndarray = field(default_factory=lambda: _EMPTY_F)
    effort: np.ndarray = field(default_factory=lambda: _EMPTY_F)


@dataclass
class PressureSamples:
    """``chamber_i/pressure``: receive time, stamp (ns), absolute pressure [Pa]."""

    log_ns: np.ndarray = field(default_factory=lambda: _EMPTY_I)
    stamp_ns: np.ndarray = field(default_factory=lambda: _EMPTY_I)
    pressure: np.ndarray = field(default_factory=lambda: _EMPTY_F)


@dataclass
class CommandSamples:
    """``valve/command``: receive time, stamp of the answered sample (ns), voltage [V]."""

    log_ns: np.ndarray = field(default_factory=lambda: _EMPTY_I)
    stamp_ns: np.ndarray = field(default_factory=lambda: _EMPTY_I)
    voltage: np.ndarray = field(default_factory=lambda: _EMPTY_F)


@dataclass
class ReferenceSegment:
    """One ``reference`` message: its receive time (ns) and its points of joint piston:
    absolute times (ns), y [m], dy [m/s], ddy [m/s^2], dddy [m/s^3]."""

    log_ns: int
    times_ns: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    ddy: np.ndarray
    dddy: np.ndarray


@dataclass
class Trial:
    """Everything recorded on the contract topics, in receive order."""

    state: StateSamples = field(default_factory=StateSamples)
    pressure_1: PressureSamples = field(default_factory=PressureSamples)
    pressure_2: PressureSamples = field(default_factory=PressureSamples)
    command: CommandSamples = field(default_factory=CommandSamples)
    reference: list = field(default_factory=list)


@dataclass
class Evaluation:
    """A trial's metrics and the per-sample signals they come from (for the figures).

    All arrays are per state sample, sorted by stamp; ``t_s`` is seconds from the first.
    """

    metrics: metrics.TrialMetrics
    stamp_ns: np.ndarray
    t_s: np.ndarray
    y: np.ndarray
    y_d: np.ndarray
    voltage: np.ndarray
    conductance: np.ndarray
    pressure_1: np.ndarray
    pressure_2: np.ndarray
    running_t_s: np.ndarray
    running_index: np.ndarray
    duplicate_samples: int


def first_by_stamp(stamp_ns, *values):
    """Sort samples by stamp, keeping the first received of equal stamps.

    :returns: (sorted unique stamps, the values in that order, number of duplicates).
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    if stamp_ns.size == 0:
        return stamp_ns, [np.asarray(v) for v in values], 0
    order = np.argsort(stamp_ns, kind='stable')
    sorted_stamps = stamp_ns[order]
    keep = np.ones(sorted_stamps.size, dtype=bool)
    keep[1:] = sorted_stamps[1:] != sorted_stamps[:-1]
    chosen = order[keep]
    return (stamp_ns[chosen], [np.asarray(v)[chosen] for v in values],
            int(sorted_stamps.size - chosen.size))


def match_by_stamp(sample_stamps_ns, stamps_ns, values):
    """``values`` at exactly each of ``sample_stamps_ns``.

    Of several values with one stamp the first received wins (a re-sent sample may be
    answered twice; the plant acts on the first answer).

    :returns: (values per sample, NaN where no stamp matches; bool array, matched).
    """
    unique, (chosen,), _ = first_by_stamp(stamps_ns, values)
    out = np.full(len(sample_stamps_ns), np.nan)
    if unique.size == 0:
        return out, np.zeros(len(sample_stamps_ns), dtype=bool)
    index = np.minimum(np.searchsorted(unique, sample_stamps_ns), unique.size - 1)
    hit = unique[index] == sample_stamps_ns
    out[hit] = chosen[index[hit]].astype(float)
    return out, hit


def desired_position(reference, stamps_ns):
    """y_d (m) at each stamp from the recorded reference messages, NaN where uncovered.

    The messages go into a :class:`~pneumatic_controllers.trajectory.ReferenceBuffer` in
    the order they were received, as the controller's buffer got them.
    """
    from pneumatic_controllers.trajectory import ReferenceBuffer

    buffer = ReferenceBuffer()
    for segment in reference:
        buffer.insert(segment.times_ns, segment.y, segment.dy, segment.ddy, segment.dddy)
    y_d = buffer.sample_many(np.asarray(stamps_ns, dtype=np.int64))[0]
    return np.asarray(y_d, dtype=float)


def evaluate(trial, conductance_max, voltage_max, steady_state_after=metrics.STEADY_STATE_AFTER):
    """:class:`Evaluation` of ``trial`` (see the module docstring)."""
    state = trial.state
    stamps, (y,), duplicates = first_by_stamp(state.stamp_ns, state.position)
    y_d = desired_position(trial.reference, stamps) if stamps.size else np.zeros(0)
    voltage, matched = match_by_stamp(stamps, trial.command.stamp_ns, trial.command.voltage)
    result = metrics.trial_metrics(stamps, y, y_d, voltage, conductance_max, voltage_max,
                                   command_matched=matched,
                                   steady_state_after=steady_state_after)
    running_t, running = metrics.running_index(stamps, y, y_d, voltage, conductance_max,
                                               voltage_max)
    t_s = (stamps - stamps[0]) * 1e-9 if stamps.size else np.zeros(0)
    return Evaluation(
        metrics=result, stamp_ns=stamps, t_s=t_s, y=y, y_d=y_d, voltage=voltage,
        conductance=conductance_max * voltage / voltage_max,
        pressure_1=match_by_stamp(stamps, trial.pressure_1.stamp_ns, trial.pressure_1.pressure)[0],
        pressure_2=match_by_stamp(stamps, trial.pressure_2.stamp_ns, trial.pressure_2.pressure)[0],
        running_t_s=running_t, running_index=running, duplicate_samples=duplicates)
