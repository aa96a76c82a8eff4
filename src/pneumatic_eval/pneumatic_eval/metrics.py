"""The paper's performance index I(e, u) and the tracking metrics of one trial.

    I(e, u) = sqrt( (1/T) * integral_0^T (e^2 + u^2) dt )          (Weist & Arteaga, sec. I)

with e = y_d - y the tracking error in m (the paper's sign) and u the paper's control
signal, the valve's sonic conductance in m^3/(s Pa), u = C_max * V / voltage_max
(:class:`pneumatic_plant.model.Valve`; C_max = valve.conductance_max, config/axis.yaml,
or the bag's own metadata offline).

Quadrature: the trapezoidal rule on the samples' own stamps. Each interval between two
consecutive samples (sorted by stamp) contributes dt * (f_k + f_k+1) / 2 when both ends
are valid, and T is the sum of those intervals' lengths, so a gap (a sample with NaN/inf
position, no command or no reference) drops its two neighbouring intervals from the
integral and from T instead of bridging them. With every sample valid, T = t_N - t_0.
The RMS values use the same rule, so I^2 = rms_error^2 + rms(u)^2 on a fully valid trial.

The node (online) and ``analyze`` (offline) both call :func:`trial_metrics`. Every metric
is one entry of :data:`METRICS` (name, label, unit, format, the function computing it, what
it needs): the evaluator's report.json and /diagnostics, analyze's table and JSON, and
compare's table and summary.json all iterate over it (docs/evaluation.md).
"""
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: s after the first sample from which the error counts as steady state (one period of
#: the paper's 1 Hz sine).
STEADY_STATE_AFTER = 1.0


class TrialSamples:
    """What a metric is computed from: one trial's samples on their own time base.

    ``t_s`` s from the first sample; ``y``, ``y_d`` and ``e = y_d - y`` in m; ``voltage`` in
    V and ``u`` (the valve's conductance) in m^3/(s Pa), NaN where no command answered;
    ``matched``: a command answered the sample; ``e_valid``, ``u_valid``, ``both``: finite
    masks; ``steady_state_after`` s.
    """

    def __init__(self, t_s, y, y_d, e, u, voltage, matched, steady_state_after):
        self.t_s, self.y, self.y_d, self.e, self.u = t_s, y, y_d, e, u
        self.voltage, self.matched = voltage, matched
        self.steady_state_after = steady_state_after
        self.e_valid = np.isfinite(e)
        self.u_valid = np.isfinite(u)
        self.both = self.e_valid & self.u_valid

    @cached_property
    def index(self) -> tuple:
        """(T in s, I(e, u)): the trapezoid rule over the intervals with e and u valid."""
        if self.t_s.size < 2:
            return 0.0, float('nan')
        both = self.both
        e, u = self.e, self.u
        terms, w = _trapezoid_terms(self.t_s, np.where(both, e * e + u * u, 0.0), both)
        duration = float(w.sum())
        return duration, float(np.sqrt(terms.sum() / duration)) if duration > 0 else float('nan')

    @property
    def steady(self):
        """Mask of the samples with a valid error from ``steady_state_after`` s on."""
        return self.e_valid & (self.t_s >= self.steady_state_after)


@dataclass(frozen=True)
class Column:
    """A column of compare's table: its header and the value's width and format spec
    (``unit`` written after the value, included in the header's width)."""

    header: str
    width: int
    format: str
    unit: str = ''

    def cell(self, value: float, scale: float = 1.0) -> str:
        return f'{value * scale:>{self.width}{self.format}}{self.unit}'

    def blank(self, text: str) -> str:
        return f'{text:>{self.width + len(self.unit)}}'


@dataclass(frozen=True)
class Metric:
    """One metric of a trial: every table, report and summary is made from :data:`METRICS`.

    ``name``: the key in report.json's ``metrics``, analyze's JSON, summary.json and the
    evaluator's /diagnostics (SI value; the unit is the name's suffix). ``label``, ``unit``,
    ``scale`` and ``format``: how analyze shows it (``value * scale`` in ``unit``, format
    spec ``format``). ``compute``: the value from :class:`TrialSamples` (NaN when it has no
    data). ``needs``: what it cannot be computed without, which gives the reason when it is
    n/a (:func:`unavailable`): 'index' (errors and commands), 'error', 'steady' (errors
    after steady_state_after), 'voltage', or '' (always computed: counts). ``summary``:
    summary.json holds it; ``column``: compare's table shows it there (``paper``: beside
    the paper's figure of that key, :mod:`pneumatic_eval.paper`, shown in ``paper_column``).
    """

    name: str
    label: str
    unit: str
    scale: float
    format: str
    compute: Callable[[TrialSamples], float]
    needs: str = ''
    summary: bool = False
    column: Column | None = None
    paper: str | None = None
    paper_column: Column | None = None

    def show(self, value) -> str | None:
        """The value as analyze shows it; None when it is not available (None or NaN)."""
        if not available(value):
            return None
        return f'{value * self.scale:{self.format}}'

    @property
    def row_label(self) -> str:
        return f'{self.label} [{self.unit}]' if self.unit else self.label


def _count(mask) -> int:
    return int(mask.sum())


#: Every metric, in the order tables show them. A new metric is one entry here.
METRICS = (
    Metric('I_eu', 'I(e,u)', '', 1.0, '.6g', lambda s: s.index[1], needs='index',
           summary=True, column=Column('I(e,u) ours', 13, '.4e'), paper='I_eu',
           paper_column=Column('I(e,u) paper', 14, '.4e')),
    Metric('max_abs_error_m', 'max |e|', 'mm', 1e3, '.4f',
           lambda s: _max_abs(s.e, s.e_valid), needs='error', summary=True),
    Metric('steady_max_abs_error_m', 'steady max |e|', 'mm', 1e3, '.4f',
           lambda s: _max_abs(s.e, s.steady), needs='steady', summary=True,
           column=Column('max|e| ours*', 11, '.3f', ' mm'), paper='max_error_m',
           paper_column=Column('max|e| paper', 11, '.2f', ' mm')),
    Metric('rms_error_m', 'RMS error', 'mm', 1e3, '.4f',
           lambda s: _rms(s.t_s, s.e, s.e_valid), needs='error', summary=True,
           column=Column('RMS e ours', 9, '.3f', ' mm')),
    Metric('rms_voltage_v', 'RMS voltage', 'V', 1.0, '.4f',
           lambda s: _rms(s.t_s, s.voltage, s.u_valid), needs='voltage', summary=True,
           column=Column('RMS V', 8, '.2f')),
    Metric('max_abs_voltage_v', 'max |V|', 'V', 1.0, '.4f',
           lambda s: _max_abs(s.voltage, s.u_valid), needs='voltage', summary=True),
    Metric('samples', 'samples', '', 1, 'd', lambda s: int(s.t_s.size), summary=True),
    Metric('used_samples', 'samples in I(e,u)', '', 1, 'd', lambda s: _count(s.both)),
    Metric('duration_s', 'duration', 's', 1.0, '.3f', lambda s: s.index[0], summary=True),
    Metric('unmatched_command', 'unmatched commands', '', 1, 'd',
           lambda s: _count(~s.matched), summary=True),
    Metric('uncovered_reference', 'uncovered reference', '', 1, 'd',
           lambda s: _count(~np.isfinite(s.y_d))),
    Metric('non_finite_position', 'NaN/inf positions', '', 1, 'd',
           lambda s: _count(~np.isfinite(s.y))),
    Metric('non_finite_voltage', 'NaN/inf voltages', '', 1, 'd',
           lambda s: _count(s.matched & ~np.isfinite(s.voltage))),
    Metric('steady_state_after_s', 'steady state from', 's', 1.0, '.3g',
           lambda s: float(s.steady_state_after)),
)
BY_NAME = {m.name: m for m in METRICS}
#: The figures: the metrics that can be n/a (summary.json holds None and a reason).
FIGURES = tuple(m.name for m in METRICS if m.needs)


class TrialMetrics:
    """The metrics of one trial: ``m.<name>`` for each of :data:`METRICS`; NaN where a
    metric has no valid data."""

    __slots__ = ('_values',)

    def __init__(self, values: dict):
        object.__setattr__(self, '_values', {m.name: values[m.name] for m in METRICS})

    def __getattr__(self, name):
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name, value):
        raise AttributeError('TrialMetrics is read-only')

    def __eq__(self, other):
        return isinstance(other, TrialMetrics) and self._values == other._values

    def __repr__(self):
        return 'TrialMetrics(' + ', '.join(f'{k}={v!r}' for k, v in self._values.items()) + ')'

    def as_dict(self) -> dict:
        """{name: value} in :data:`METRICS` order (report.json's ``metrics``)."""
        return dict(self._values)


def available(value) -> bool:
    """A figure is available when it is a finite number (not None, NaN or inf)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and bool(
        np.isfinite(value))


def unavailable(values: dict, missing_topics: Sequence[str] = (),
                topics: dict | None = None) -> dict:
    """Why each figure of ``values`` ({name: value}, None or NaN where not computed) is n/a.

    :param missing_topics: roles of the contract topics found missing
        (:func:`pneumatic_eval.trial.completeness`).
    :param topics: role -> topic name, to name them.
    :returns: {name: reason} for the metrics of :data:`FIGURES` that are not available.
    """
    topics = topics or {}
    samples = values.get('samples') or 0

    def first(*reasons):
        return next((r for r in reasons if r), None)

    def absent(*roles):
        names = [topics.get(r, r) for r in roles if r in missing_topics]
        return f'{", ".join(names)} missing (the evaluator\'s warnings say why)' if names else None

    def every(count, text):
        return text if samples > 0 and (values.get(count) or 0) >= samples else None

    few = f'{samples} state sample(s): too few for a figure' if samples < 2 else None
    error = first(absent('state', 'reference'), few,
                  every('uncovered_reference', 'no sample lies within the reference'),
                  every('non_finite_position', 'no finite position'),
                  'no sample has a finite error')
    voltage = first(absent('command'), few,
                    every('unmatched_command', 'no command answered any sample'),
                    'no finite command voltage')
    steady_from = values.get('steady_state_after_s')
    steady_from = STEADY_STATE_AFTER if steady_from is None else steady_from
    reasons = {
        'index': first(absent(*missing_topics), few,
                       None if available(values.get('rms_error_m')) else error,
                       None if available(values.get('rms_voltage_v')) else voltage,
                       'no interval between two samples with both an error and a command'),
        'error': error, 'voltage': voltage,
        'steady': first(None if available(values.get('max_abs_error_m')) else error,
                        f'no error sample from {steady_from:g} s on, where the steady state '
                        'starts (the trial is shorter)'),
    }
    return {m.name: reasons[m.needs] for m in METRICS
            if m.needs and not available(values.get(m.name))}


def _intervals(t_s, valid):
    """Lengths (s) of the intervals [t_k, t_k+1] whose both ends are valid (else 0)."""
    dt = np.diff(t_s)
    return np.where(valid[:-1] & valid[1:], dt, 0.0)


def _trapezoid_terms(t_s, f, valid):
    """Per-interval trapezoid contributions and lengths for integrand ``f``."""
    w = _intervals(t_s, valid)
    f = np.where(valid, f, 0.0)
    return w * 0.5 * (f[:-1] + f[1:]), w


def _rms(t_s, values, valid):
    if t_s.size < 2:
        return float('nan')
    terms, w = _trapezoid_terms(t_s, np.square(np.where(valid, values, 0.0)), valid)
    total = w.sum()
    return float(np.sqrt(terms.sum() / total)) if total > 0 else float('nan')


def _max_abs(values, valid):
    return float(np.max(np.abs(values[valid]))) if np.any(valid) else float('nan')


def _prepare(stamps_ns, y, y_d, voltage, valve):
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    if stamps_ns.size > 1 and np.any(np.diff(stamps_ns) <= 0):
        raise ValueError('stamps must be strictly increasing (sort and de-duplicate first)')
    if not valve.voltage_max > 0:
        raise ValueError(f'voltage_max must be > 0 V, got {valve.voltage_max!r}')
    t_s = (stamps_ns - stamps_ns[0]) * 1e-9 if stamps_ns.size else np.zeros(0)
    y, y_d, voltage = (np.asarray(a, dtype=float) for a in (y, y_d, voltage))
    if not y.shape == y_d.shape == voltage.shape == stamps_ns.shape:
        raise ValueError('stamps, y, y_d and voltage must have the same length')
    with np.errstate(invalid='ignore'):
        e = y_d - y
        u = valve.conductance(voltage)
    return t_s, e, u, voltage


def trial_metrics(stamps_ns, y, y_d, voltage, valve, command_matched=None,
                  steady_state_after=STEADY_STATE_AFTER) -> TrialMetrics:
    """Metrics of one trial from its samples: each of :data:`METRICS`.

    :param stamps_ns: state stamps (ns), strictly increasing.
    :param y: measured position per sample [m].
    :param y_d: desired position per sample [m]; NaN where the reference does not cover it.
    :param voltage: command voltage answering each sample [V]; NaN where none did.
    :param valve: the :class:`pneumatic_plant.model.Valve` that maps the voltage to u.
    :param command_matched: bool per sample, a command answered it; default: voltage is
        finite (then a NaN voltage counts as unmatched).
    :param steady_state_after: s from the first sample after which max |e| is "steady".
    :returns: :class:`TrialMetrics`.
    """
    t_s, e, u, voltage = _prepare(stamps_ns, y, y_d, voltage, valve)
    y, y_d = np.asarray(y, dtype=float), np.asarray(y_d, dtype=float)
    matched = (np.isfinite(voltage) if command_matched is None
               else np.asarray(command_matched, dtype=bool))
    samples = TrialSamples(t_s, y, y_d, e, u, voltage, matched, steady_state_after)
    return TrialMetrics({m.name: m.compute(samples) for m in METRICS})


def running_index(stamps_ns, y, y_d, voltage, valve):
    """I(e, u) over [0, t] as a function of t (the paper's Figs. 6, 11 and 16).

    :param valve: the :class:`pneumatic_plant.model.Valve` that maps the voltage to u.
    :returns: (t_s from the first sample, I at each sample; NaN until an interval counts).
        The last value equals :func:`trial_metrics`' I_eu (to rounding).
    """
    t_s, e, u, _ = _prepare(stamps_ns, y, y_d, voltage, valve)
    if t_s.size < 2:
        return t_s, np.full(t_s.size, np.nan)
    both = np.isfinite(e) & np.isfinite(u)
    terms, w = _trapezoid_terms(t_s, np.where(both, e * e + u * u, 0.0), both)
    integral = np.concatenate(([0.0], np.cumsum(terms)))
    covered = np.concatenate(([0.0], np.cumsum(w)))
    with np.errstate(invalid='ignore', divide='ignore'):
        running = np.where(covered > 0, np.sqrt(integral / covered), np.nan)
    return t_s, running
