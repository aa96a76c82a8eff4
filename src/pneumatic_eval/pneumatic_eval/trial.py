"""A recorded trial as arrays, and its evaluation: the glue shared by node and analyze.

The evaluator node fills a :class:`Trial` while it records (:class:`TrialBuilder`); the
bag reader fills one from a bag. :func:`evaluate` then does the same for both: sort the
state samples by stamp (a sample re-sent in lockstep counts once), take the desired
position at each stamp from the recorded reference through the controllers' own
:class:`pneumatic_common.reference_buffer.ReferenceBuffer`, match each sample's command by
stamp, and call :func:`pneumatic_eval.metrics.trial_metrics`. So the index the node reports
and the one ``analyze`` computes from the bag are the same function of the same numbers.
"""
from dataclasses import dataclass, field

import numpy as np

from pneumatic_common import contract
from pneumatic_common.realtime import LATE_COMMAND_SHARE_LIMIT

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
    voltage: np.ndarray           # NaN where no command answered the sample
    conductance: np.ndarray       # the paper's u, m^3/(s Pa)
    pressure_1: np.ndarray
    pressure_2: np.ndarray
    running_index: np.ndarray     # I(e, u) over [0, t_s]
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


def _valid_segment(segment):
    """What ReferenceBuffer.insert accepts: equal lengths, increasing stamps, finite values."""
    t = np.asarray(segment.times_ns)
    columns = (segment.y, segment.dy, segment.ddy, segment.dddy)
    return (all(len(c) == t.size for c in columns) and bool(np.all(np.diff(t) > 0))
            and all(bool(np.all(np.isfinite(c))) for c in columns))


def reference_buffer(reference):
    """A ReferenceBuffer holding the recorded reference messages as if inserted one by one
    in the order they were received (as the controller's buffer got them).

    ReferenceBuffer.insert replaces the stored points inside the inserted span, so a
    message's point survives exactly when no later message's span [first, last] covers
    its stamp. The surviving points are found here in one pass from the last message
    back, and inserted at once: the same buffer, without a Python loop over every point
    of every message (tested against inserting one by one).

    :returns: (buffer, number of messages it rejected: unordered stamps, NaN/inf values).
    """
    from pneumatic_common.reference_buffer import ReferenceBuffer

    kept, rejected = [], 0
    starts, ends = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)  # later spans
    for segment in reversed(reference):
        if len(segment.times_ns) == 0:
            continue
        if not _valid_segment(segment):
            rejected += 1
            continue
        t = np.asarray(segment.times_ns, dtype=np.int64)
        # Covered by a later span: the last span starting at or before t ends at or after t.
        k = np.searchsorted(starts, t, side='right') - 1
        covered = (k >= 0) & (ends[np.maximum(k, 0)] >= t) if starts.size else (t < t)
        if not covered.all():
            keep = ~covered
            kept.append((t[keep],) + tuple(np.asarray(c, dtype=float)[keep] for c in (
                segment.y, segment.dy, segment.ddy, segment.dddy)))
        starts, ends = _merge_span(starts, ends, int(t[0]), int(t[-1]))
    buffer = ReferenceBuffer()
    if kept:
        columns = [np.concatenate(parts) for parts in zip(*kept)]
        order = np.argsort(columns[0], kind='stable')
        buffer.insert(*(c[order] for c in columns))
    return buffer, rejected


def _merge_span(starts, ends, a, b):
    """Add [a, b] to the sorted disjoint spans (starts, ends), merging overlaps."""
    lo = np.searchsorted(ends, a, side='left')      # first span ending at or after a
    hi = np.searchsorted(starts, b, side='right')   # spans starting after b stay
    if lo < hi:
        a, b = min(a, int(starts[lo])), max(b, int(ends[hi - 1]))
    return (np.concatenate((starts[:lo], [a], starts[hi:])),
            np.concatenate((ends[:lo], [b], ends[hi:])))


def evaluate(trial, valve, steady_state_after=metrics.STEADY_STATE_AFTER, buffer=None):
    """:class:`Evaluation` of ``trial`` (see the module docstring).

    :param valve: the :class:`pneumatic_plant.model.Valve` mapping the voltage to u.

    :param buffer: the ReferenceBuffer to sample y_d from; default: one built from
        ``trial.reference`` by :func:`reference_buffer` (the node passes the buffer it
        filled message by message, which is the same).
    """
    if buffer is None:
        buffer, _ = reference_buffer(trial.reference)
    state = trial.state
    stamps, (y,), duplicates = first_by_stamp(state.stamp_ns, state.position)
    y_d = np.asarray(buffer.sample_many(stamps)[0], dtype=float)
    voltage, matched = match_by_stamp(stamps, trial.command.stamp_ns, trial.command.voltage)
    result = metrics.trial_metrics(stamps, y, y_d, voltage, valve, command_matched=matched,
                                   steady_state_after=steady_state_after)
    running_t, running = metrics.running_index(stamps, y, y_d, voltage, valve)
    p1 = match_by_stamp(stamps, trial.pressure_1.stamp_ns, trial.pressure_1.pressure)[0]
    p2 = match_by_stamp(stamps, trial.pressure_2.stamp_ns, trial.pressure_2.pressure)[0]
    return Evaluation(
        metrics=result, stamp_ns=stamps, t_s=running_t, y=y, y_d=y_d, voltage=voltage,
        conductance=valve.conductance(voltage), pressure_1=p1, pressure_2=p2,
        running_index=running, duplicate_samples=duplicates)


#: The contract topics a trial needs, by role (the evaluator's and bag reader's names).
CONTRACT_ROLES = contract.TRIAL_ROLES     # state, pressure_1, pressure_2, command, reference
#: A stream that matches fewer than this share of the state samples (pressures and command:
#: a message with the sample's stamp; reference: a desired position at the stamp) is
#: *missing*: no index is reported over the trial.
MISSING_SHARE = 0.1
#: A stream below this share (but not missing) is named in the warnings.
INCOMPLETE_SHARE = 0.9


@dataclass(frozen=True)
class Completeness:
    """Which contract topics a trial lacks.

    ``missing``: roles (CONTRACT_ROLES order) that are absent or match fewer than
    MISSING_SHARE of the state samples (``state`` itself: fewer than 2 samples);
    ``warnings``: one line per missing or incomplete (below INCOMPLETE_SHARE) role;
    ``shares``: role -> share of the state samples it matches (state: 1.0 or 0.0).
    """

    missing: list
    warnings: list
    shares: dict


def completeness(trial, evaluation, topics=None):
    """:class:`Completeness` of ``trial`` as ``evaluation`` (:func:`evaluate`) saw it.

    :param topics: role -> topic name, for the warnings' text (default: the role).
    """
    topics = topics or {}

    def name(role):
        return topics.get(role, role)

    samples = evaluation.stamp_ns.size
    missing, warnings, shares = [], [], {}
    if samples < 2:
        shares['state'] = 0.0
        missing.append('state')
        warnings.append(f'{name("state")}: {samples} samples recorded: no trial to evaluate')
    else:
        shares['state'] = 1.0
    sources = {'pressure_1': trial.pressure_1.stamp_ns, 'pressure_2': trial.pressure_2.stamp_ns,
               'command': trial.command.stamp_ns}
    for role in CONTRACT_ROLES[1:]:
        if role == 'reference':
            hits = int(np.isfinite(evaluation.y_d).sum())
            what = 'covered by the reference'
        else:
            hits = int(np.isin(evaluation.stamp_ns, sources[role]).sum())
            what = 'with a message of their stamp'
        share = hits / samples if samples else 0.0
        shares[role] = share
        if samples < 2:
            continue
        if share < MISSING_SHARE:
            missing.append(role)
            warnings.append(f'{name(role)} missing: {hits} of {samples} samples {what} '
                            f'(fewer than {MISSING_SHARE:.0%}): no index reported')
        elif share < INCOMPLETE_SHARE:
            warnings.append(f'{name(role)} incomplete: {hits} of {samples} samples {what}')
    return Completeness(missing, warnings, shares)


def late_commands(trial: Trial, topic: str = contract.COMMAND_TOPIC) -> tuple:
    """A realtime trial's timing as the recording shows it: ``(share, p99_ns, warning)``,
    the share of commands received more than one sample period (the smallest state stamp
    step, which skipped periods do not widen) after the stamp of the sample they answer,
    the p99 of that delay (ns; it includes the recorder's own receive delay), and a
    warning line when the share exceeds realtime.LATE_COMMAND_SHARE_LIMIT (else None).
    Only meaningful where the receive times and the stamps are on one clock: realtime,
    not lockstep."""
    command, stamps = trial.command, np.unique(trial.state.stamp_ns)
    if command.stamp_ns.size == 0 or stamps.size < 2:
        return 0.0, 0, None
    period = int(np.min(np.diff(stamps)))
    delay = command.log_ns - command.stamp_ns
    share = float(np.mean(delay > period))
    p99 = int(np.percentile(delay, 99))
    warning = None
    if share > LATE_COMMAND_SHARE_LIMIT:
        warning = (f'{topic}: {share:.1%} of the commands came more than one sample period '
                   f'({period * 1e-6:g} ms) after their sample (p99 {p99 * 1e-6:.3g} ms): the '
                   'loop is too slow for this machine or too busy, and the tracking figures '
                   'are those of a late loop (docs/performance.md)')
    return share, p99, warning


class _Column:
    """A growing column of numbers, appended in blocks, read as one numpy array."""

    def __init__(self, dtype):
        self.dtype, self.parts, self.size = dtype, [], 0

    def extend(self, values):
        values = np.asarray(values, dtype=self.dtype)
        self.parts.append(values)
        self.size += values.size

    def array(self):
        if len(self.parts) != 1:
            self.parts = [np.concatenate(self.parts) if self.parts
                          else np.zeros(0, dtype=self.dtype)]
        return self.parts[0]


class TrialBuilder:
    """A :class:`Trial` filled block by block as messages arrive (the evaluator node's copy).

    Reference messages also go into :attr:`buffer` in the order they arrive, so evaluating
    needs no rebuild; a message the buffer rejects is counted in
    :attr:`rejected_references`.
    """

    def __init__(self):
        from pneumatic_common.reference_buffer import ReferenceBuffer
        self.buffer = ReferenceBuffer()
        self.rejected_references = 0
        self._reference = []
        self._columns = {name: (_Column(np.int64), _Column(np.int64), _Column(float))
                         for name in ('state', 'pressure_1', 'pressure_2', 'command')}

    def add(self, stream, log_ns, stamp_ns, values):
        """Samples of ``stream`` ('state': position, 'pressure_1'/'pressure_2': pressure,
        'command': voltage): arrays (or single numbers) of receive time, stamp, value."""
        for column, data in zip(self._columns[stream], (log_ns, stamp_ns, values)):
            column.extend(np.atleast_1d(data))

    def add_reference(self, segment):
        self._reference.append(segment)
        try:
            self.buffer.insert(segment.times_ns, segment.y, segment.dy, segment.ddy,
                               segment.dddy)
        except ValueError:
            self.rejected_references += 1

    def count(self, stream):
        return self._columns[stream][0].size

    def trial(self):
        arrays = {name: tuple(c.array() for c in cols) for name, cols in self._columns.items()}
        state = arrays['state']
        nan = np.full(state[0].size, np.nan)
        return Trial(state=StateSamples(*state, nan, nan),
                     pressure_1=PressureSamples(*arrays['pressure_1']),
                     pressure_2=PressureSamples(*arrays['pressure_2']),
                     command=CommandSamples(*arrays['command']),
                     reference=list(self._reference))
