"""The paper's performance index I(e, u) and the tracking metrics of one trial.

    I(e, u) = sqrt( (1/T) * integral_0^T (e^2 + u^2) dt )          (Weist & Arteaga, sec. I)

with e = y - y_d the tracking error in m and u the paper's control signal, the valve's
sonic conductance in m^3/(s Pa), u = C_max * V / voltage_max (the model's
voltage_to_conductance; C_max = valve.conductance_max, config/axis.yaml).

Quadrature: the trapezoidal rule on the samples' own stamps. Each interval between two
consecutive samples (sorted by stamp) contributes dt * (f_k + f_k+1) / 2 when both ends
are valid, and T is the sum of those intervals' lengths, so a gap (a sample with NaN/inf
position, no command or no reference) drops its two neighbouring intervals from the
integral and from T instead of bridging them. With every sample valid, T = t_N - t_0.
The RMS values use the same rule, so I^2 = rms_error^2 + rms(u)^2 on a fully valid trial.

The node (online) and ``analyze`` (offline) both call :func:`trial_metrics`.
"""
from dataclasses import asdict, dataclass

import numpy as np

#: s after the first sample from which the error counts as steady state (one period of
#: the paper's 1 Hz sine).
STEADY_STATE_AFTER = 1.0


@dataclass(frozen=True)
class TrialMetrics:
    """Metrics of one trial; NaN where a metric has no valid data."""

    I_eu: float                    # I(e, u), e in m, u in m^3/(s Pa)
    rms_error_m: float
    max_abs_error_m: float
    steady_max_abs_error_m: float  # max |e| from steady_state_after on
    rms_voltage_v: float
    max_abs_voltage_v: float
    samples: int                   # state samples given
    used_samples: int              # samples with e and u valid (entering I)
    duration_s: float              # T: the time covered by I's intervals
    unmatched_command: int         # samples no command answered
    uncovered_reference: int       # samples with no desired position
    non_finite_position: int       # samples whose position is NaN/inf
    non_finite_voltage: int        # answered samples whose voltage is NaN/inf
    steady_state_after_s: float

    def as_dict(self):
        return asdict(self)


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


def _prepare(stamps_ns, y, y_d, voltage, conductance_max, voltage_max):
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    if stamps_ns.size > 1 and np.any(np.diff(stamps_ns) <= 0):
        raise ValueError('stamps must be strictly increasing (sort and de-duplicate first)')
    if not voltage_max > 0:
        raise ValueError(f'voltage_max must be > 0 V, got {voltage_max!r}')
    t_s = (stamps_ns - stamps_ns[0]) * 1e-9 if stamps_ns.size else np.zeros(0)
    y, y_d, voltage = (np.asarray(a, dtype=float) for a in (y, y_d, voltage))
    if not y.shape == y_d.shape == voltage.shape == stamps_ns.shape:
        raise ValueError('stamps, y, y_d and voltage must have the same length')
    with np.errstate(invalid='ignore'):
        e = y - y_d
        u = conductance_max * voltage / voltage_max
    return t_s, e, u, voltage


def trial_metrics(stamps_ns, y, y_d, voltage, conductance_max, voltage_max,
                  command_matched=None, steady_state_after=STEADY_STATE_AFTER):
    """Metrics of one trial from its samples.

    :param stamps_ns: state stamps (ns), strictly increasing.
    :param y: measured position per sample [m].
    :param y_d: desired position per sample [m]; NaN where the reference does not cover it.
    :param voltage: command voltage answering each sample [V]; NaN where none did.
    :param conductance_max: C_max [m^3/(s Pa)], u at +voltage_max.
    :param voltage_max: [V].
    :param command_matched: bool per sample, a command answered it; default: voltage is
        finite (then a NaN voltage counts as unmatched).
    :param steady_state_after: s from the first sample after which max |e| is "steady".
    :returns: :class:`TrialMetrics`.
    """
    t_s, e, u, voltage = _prepare(stamps_ns, y, y_d, voltage, conductance_max, voltage_max)
    y, y_d = np.asarray(y, dtype=float), np.asarray(y_d, dtype=float)
    matched = (np.isfinite(voltage) if command_matched is None
               else np.asarray(command_matched, dtype=bool))
    e_valid = np.isfinite(e)
    u_valid = np.isfinite(u)
    both = e_valid & u_valid
    if t_s.size >= 2:
        terms, w = _trapezoid_terms(t_s, np.where(both, e * e + u * u, 0.0), both)
        duration = float(w.sum())
        index = float(np.sqrt(terms.sum() / duration)) if duration > 0 else float('nan')
    else:
        duration, index = 0.0, float('nan')
    steady = e_valid & (t_s >= steady_state_after)
    return TrialMetrics(
        I_eu=index,
        rms_error_m=_rms(t_s, e, e_valid),
        max_abs_error_m=_max_abs(e, e_valid),
        steady_max_abs_error_m=_max_abs(e, steady),
        rms_voltage_v=_rms(t_s, voltage, u_valid),
        max_abs_voltage_v=_max_abs(voltage, u_valid),
        samples=int(t_s.size),
        used_samples=int(both.sum()),
        duration_s=duration,
        unmatched_command=int((~matched).sum()),
        uncovered_reference=int((~np.isfinite(y_d)).sum()),
        non_finite_position=int((~np.isfinite(y)).sum()),
        non_finite_voltage=int((matched & ~np.isfinite(voltage)).sum()),
        steady_state_after_s=float(steady_state_after),
    )


def running_index(stamps_ns, y, y_d, voltage, conductance_max, voltage_max):
    """I(e, u) over [0, t] as a function of t (the paper's Figs. 6, 11 and 16).

    :returns: (t_s from the first sample, I at each sample; NaN until an interval counts).
        The last value equals :func:`trial_metrics`' I_eu (to rounding).
    """
    t_s, e, u, _ = _prepare(stamps_ns, y, y_d, voltage, conductance_max, voltage_max)
    if t_s.size < 2:
        return t_s, np.full(t_s.size, np.nan)
    both = np.isfinite(e) & np.isfinite(u)
    terms, w = _trapezoid_terms(t_s, np.where(both, e * e + u * u, 0.0), both)
    integral = np.concatenate(([0.0], np.cumsum(terms)))
    covered = np.concatenate(([0.0], np.cumsum(w)))
    with np.errstate(invalid='ignore', divide='ignore'):
        running = np.where(covered > 0, np.sqrt(integral / covered), np.nan)
    return t_s, running
