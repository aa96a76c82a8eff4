"""A study's summary: per law and law model, the distribution of each figure and the failure
rate, with confidence intervals (ROS-free).

For each (law, mode) over the trials 0 .. trials_per_law - 1:

* ``trials`` run, ``invalid_draws`` (drawn sets that are no valid plant: the same trials for
  every law, so they count for none), ``failures`` among the rest, by kind, and the
  ``failure_rate`` = failures / valid trials with its exact (Clopper-Pearson) two-sided 95 %
  interval and the one-sided 95 % upper bound (0 of 300: 1.22 % and 0.995 %: the law
  succeeds in at least 99 % of such plants with 95 % confidence);
* for each of :data:`FIGURES`, over the trials that did not fail: the median and the 95th
  percentile, each with a 95 % bootstrap interval (``scipy.stats.bootstrap``, percentile
  method, :data:`BOOTSTRAP_RESAMPLES` resamples, generator seeded with
  :data:`BOOTSTRAP_SEED`, so the summary of the same rows is the same every time), and the
  worst value with its trial index.
* ``paired``: for two laws in the same mode, the share of the trials both completed in
  which the first has the lower I(e,u) (the same plant for both: draws are paired);
  ``failed_for_every_law``: per mode, the trials no law completed.
"""
from __future__ import annotations

import numpy as np
from scipy import stats

from ..json_finite import finite

#: The row columns summarised (SI; the table shows mm and %).
FIGURES = ('I_eu', 'rms_error_m', 'max_abs_error_m', 'steady_max_abs_error_m',
           'saturation_share')
BOOTSTRAP_SEED = 20261215
BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE = 0.95


def clopper_pearson(failures: int, trials: int, confidence: float = CONFIDENCE) -> tuple:
    """The exact two-sided interval of a binomial rate, (low, high); (nan, nan) for 0 trials."""
    if trials == 0:
        return float('nan'), float('nan')
    ci = stats.binomtest(failures, trials).proportion_ci(confidence, method='exact')
    return float(ci.low), float(ci.high)


def upper_bound(failures: int, trials: int, confidence: float = CONFIDENCE) -> float:
    """The exact one-sided upper confidence bound of a binomial rate (Clopper-Pearson)."""
    if trials == 0:
        return float('nan')
    if failures >= trials:
        return 1.0
    return float(stats.beta.ppf(confidence, failures + 1, trials - failures))


def _p95(x, axis=-1):
    return np.percentile(x, 95, axis=axis)


def _median(x, axis=-1):
    return np.median(x, axis=axis)


def bootstrap_interval(values: np.ndarray, statistic, seed: int = BOOTSTRAP_SEED) -> tuple:
    """95 % percentile-bootstrap interval of ``statistic`` of ``values``; (nan, nan) for
    fewer than 2 values; (v, v) when all are equal."""
    values = np.asarray(values, dtype=float)
    if values.size < 2:
        return float('nan'), float('nan')
    if np.all(values == values[0]):
        return float(values[0]), float(values[0])
    result = stats.bootstrap((values,), statistic, n_resamples=BOOTSTRAP_RESAMPLES,
                             confidence_level=CONFIDENCE, method='percentile',
                             vectorized=True, rng=np.random.default_rng(seed))
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def figure_statistics(values: np.ndarray, trials: np.ndarray) -> dict:
    """median, p95 (each with its interval), worst and its trial, n of ``values`` (one per
    trial index in ``trials``)."""
    ok = np.isfinite(values)
    # in trial order: the rows come in completion order, and the bootstrap's resamples
    # depend on the order of the values
    order = np.argsort(trials[ok], kind='stable')
    values, trials = values[ok][order], trials[ok][order]
    if not values.size:
        return {'n': 0, 'median': None, 'median_ci95': [None, None], 'p95': None,
                'p95_ci95': [None, None], 'worst': None, 'worst_trial': None}
    worst = int(np.argmax(values))
    return {'n': int(values.size), 'median': float(np.median(values)),
            'median_ci95': list(bootstrap_interval(values, _median)),
            'p95': float(np.percentile(values, 95)),
            'p95_ci95': list(bootstrap_interval(values, _p95)),
            'worst': float(values[worst]), 'worst_trial': int(trials[worst])}


def columns(table) -> dict:
    return {name: np.asarray(table.column(name).to_pylist(), dtype=object)
            for name in table.column_names}


def group(table, law: str, mode: str, trials_per_law: int) -> dict:
    """The summary entry of (law, mode) from the rows ``table`` (pyarrow Table)."""
    c = columns(table)
    mask = (c['law'] == law) & (c['mode'] == mode) & (c['trial'].astype(int) < trials_per_law)
    trial = c['trial'][mask].astype(int)
    failed = c['failed'][mask].astype(bool)
    kind = c['failure'][mask]
    invalid = kind == 'invalid_parameters'
    valid = int((~invalid).sum())
    failures = int((failed & ~invalid).sum())
    kinds, counts = np.unique(kind[failed & ~invalid].astype(str), return_counts=True)
    reasons = c['reason'][mask]
    entry = {
        'law': law, 'mode': mode, 'trials': int(mask.sum()),
        'missing': int(trials_per_law - mask.sum()),
        'invalid_draws': int(invalid.sum()), 'valid_trials': valid,
        'failures': failures, 'failures_by_kind': dict(zip(kinds.tolist(),
                                                           map(int, counts))),
        'failure_rate': failures / valid if valid else float('nan'),
        'failure_rate_ci95': list(clopper_pearson(failures, valid)),
        'failure_rate_upper95': upper_bound(failures, valid),
        'first_failures': [{'trial': int(t), 'failure': str(k), 'reason': str(r)}
                           for t, k, r in sorted(zip(trial[failed & ~invalid],
                                                     kind[failed & ~invalid],
                                                     reasons[failed & ~invalid]))[:5]],
        'figures': {},
    }
    ok = ~failed
    for name in FIGURES:
        values = c[name][mask].astype(float)
        entry['figures'][name] = figure_statistics(values[ok], trial[ok])
    return entry


def paired(table, groups: list, trials_per_law: int) -> list:
    """For each two laws of one mode: the share of common completed trials in which the
    first has the lower I(e,u)."""
    c = columns(table)
    by = {}
    for law, mode in groups:
        mask = ((c['law'] == law) & (c['mode'] == mode) & ~c['failed'].astype(bool)
                & (c['trial'].astype(int) < trials_per_law))
        by[(law, mode)] = dict(zip(c['trial'][mask].astype(int), c['I_eu'][mask].astype(float)))
    out = []
    for i, (a, mode) in enumerate(groups):
        for b, other_mode in groups[i + 1:]:
            if other_mode != mode:
                continue
            common = sorted(set(by[(a, mode)]) & set(by[(b, mode)]))
            lower = sum(by[(a, mode)][t] < by[(b, mode)][t] for t in common)
            out.append({'mode': mode, 'first': a, 'second': b, 'trials': len(common),
                        'first_lower_I_eu_share': lower / len(common) if common else None})
    return out


def failed_for_every_law(table, groups: list, trials_per_law: int) -> dict:
    """{mode: the trials (valid draws) that failed for every law of that mode}, for modes
    with two laws or more: plants no law could control (often: the drawn axis cannot
    produce the force or flow the reference needs)."""
    c = columns(table)
    out = {}
    for mode in dict.fromkeys(m for _, m in groups):
        names = [law for law, m in groups if m == mode]
        if len(names) < 2:
            continue
        common = None
        for law in names:
            mask = ((c['law'] == law) & (c['mode'] == mode) & c['failed'].astype(bool)
                    & (c['failure'] != 'invalid_parameters')
                    & (c['trial'].astype(int) < trials_per_law))
            trials = set(c['trial'][mask].astype(int).tolist())
            common = trials if common is None else common & trials
        out[mode] = sorted(common)
    return out


def summarize(table, groups: list, trials_per_law: int) -> dict:
    """summary.json's ``groups``, ``paired`` and ``failed_for_every_law`` (see the
    module docstring)."""
    return finite({'groups': [group(table, law, mode, trials_per_law) for law, mode in groups],
                   'paired': paired(table, groups, trials_per_law),
                   'failed_for_every_law': failed_for_every_law(table, groups, trials_per_law),
                   'bootstrap': {'method': 'percentile', 'resamples': BOOTSTRAP_RESAMPLES,
                                 'seed': BOOTSTRAP_SEED, 'confidence': CONFIDENCE}})


def _value(v, scale=1.0, fmt='.3f'):
    return 'n/a' if v is None else f'{v * scale:{fmt}}'


def _with_ci(stat, key, scale, fmt):
    low, high = stat[f'{key}_ci95']
    return (f'{_value(stat[key], scale, fmt)} [{_value(low, scale, fmt)}, '
            f'{_value(high, scale, fmt)}]')


def format_table(summary: dict) -> str:
    """The summary as the table the CLI prints (errors in mm, shares in %)."""
    lines = [f'{"law":<6}{"mode":<9}{"trials":>7}{"failed":>7}  {"failure rate [95% CI]":<22}'
             f'{"I(e,u) median [95% CI]":<36}{"I(e,u) p95 [95% CI]":<36}{"I(e,u) worst":>12}']
    for g in summary['groups']:
        low, high = g['failure_rate_ci95']
        rate = (f'{_value(g["failure_rate"], 100, ".1f")}% [{_value(low, 100, ".1f")}, '
                f'{_value(high, 100, ".1f")}]')
        f = g['figures']['I_eu']
        lines.append(f'{g["law"]:<6}{g["mode"]:<9}{g["trials"]:>7}{g["failures"]:>7}  '
                     f'{rate:<22}{_with_ci(f, "median", 1, ".4e"):<36}'
                     f'{_with_ci(f, "p95", 1, ".4e"):<36}{_value(f["worst"], 1, ".4e"):>12}')
    lines.append('')
    lines.append(f'{"law":<6}{"mode":<9}{"steady max|e| mm: median [95% CI]":<36}'
                 f'{"p95 [95% CI]":<30}{"worst":>9}{"RMS e mm median":>17}{"sat. median":>13}')
    for g in summary['groups']:
        s, r = g['figures']['steady_max_abs_error_m'], g['figures']['rms_error_m']
        sat = g['figures']['saturation_share']
        lines.append(f'{g["law"]:<6}{g["mode"]:<9}{_with_ci(s, "median", 1e3, ".3f"):<36}'
                     f'{_with_ci(s, "p95", 1e3, ".3f"):<30}{_value(s["worst"], 1e3):>9}'
                     f'{_value(r["median"], 1e3):>17}{_value(sat["median"], 100, ".1f"):>12}%')
    notes = [f'{g["law"]} {g["mode"]}: {g["invalid_draws"]} invalid draw(s) not counted'
             for g in summary['groups'] if g['invalid_draws']]
    notes += [f'{g["law"]} {g["mode"]}: {g["missing"]} trial(s) missing'
              for g in summary['groups'] if g['missing']]
    for mode, trials in summary['failed_for_every_law'].items():
        if trials:
            notes.append(f'{mode}: {len(trials)} trial(s) failed for every law (the same '
                         f'plants; summary.json lists them): {", ".join(map(str, trials[:10]))}'
                         + (', ...' if len(trials) > 10 else ''))
    for p in summary['paired']:
        if p['first_lower_I_eu_share'] is not None:
            notes.append(f'{p["mode"]}: {p["first"]} has the lower I(e,u) than {p["second"]} '
                         f'in {p["first_lower_I_eu_share"] * 100:.1f} % of {p["trials"]} '
                         'paired trials')
    return '\n'.join(lines + notes)
