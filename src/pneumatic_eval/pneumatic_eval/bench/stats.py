"""bench's pure parts: statistics, histogram windows, CPU and message accounting.

No ROS, no processes: everything here is a function of numbers (test/test_bench.py).
"""
import math
import os
from pathlib import Path

import numpy as np

from pneumatic_common import contract

#: The topics of a sample's parts and of the command (contract.STREAMS).
SAMPLE_TOPICS = tuple(contract.BY_ROLE[role].topic for role in contract.SAMPLE_ROLES)
COMMAND_TOPIC = contract.COMMAND_TOPIC

#: The realtime fields given as ours / baseline (lower is better for all).
REALTIME_RATIO_FIELDS = ('period_deviation_us.p50', 'period_deviation_us.p99',
                         'period_deviation_us.max', 'periods_over_2ms', 'missed_periods',
                         'latency_us.p50',
                         'latency_us.p99', 'latency_us.max', 'late_command_share',
                         'messages_lost', 'cpu.total', 'cpu.plant_node', 'cpu.controller',
                         'cpu.evaluator_node', 'cpu.reference_node')


def percentiles(values):
    """{'p50', 'p99', 'max', 'count'} of ``values`` (NaN when empty)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan, 'count': 0}
    p50, p99 = np.percentile(values, [50, 99])
    return {'p50': float(p50), 'p99': float(p99), 'max': float(values.max()),
            'count': int(values.size)}


def parse_histogram(text):
    """{bin_us: count} of a histogram as plant_node publishes it ("us:count us:count")."""
    histogram = {}
    for item in text.split():
        key, _, count = item.partition(':')
        histogram[int(key)] = int(count)
    return histogram


def histogram_difference(later, earlier):
    """The counts added between two snapshots of one cumulative histogram."""
    difference = {k: n - earlier.get(k, 0) for k, n in later.items()}
    if any(n < 0 for n in difference.values()) or set(earlier) - set(later):
        raise ValueError('the later histogram has fewer counts than the earlier one')
    return {k: n for k, n in difference.items() if n}


def histogram_percentiles(histogram, bin_width=lambda us: 1):
    """{'p50', 'p99', 'max', 'count'} in us of a {bin lower edge us: count} histogram.

    A percentile is the lower edge of the bin holding that rank (the nearest-rank
    definition), so it is exact to the bin width (plant_node's: 1 us below 100 us, 10 us
    below 1 ms, 100 us below 10 ms); max is the highest bin's upper edge."""
    if not histogram:
        return {'p50': math.nan, 'p99': math.nan, 'max': math.nan, 'count': 0}
    keys = np.array(sorted(histogram), dtype=np.int64)
    counts = np.array([histogram[k] for k in keys], dtype=np.int64)
    cumulative = np.cumsum(counts)
    total = int(cumulative[-1])

    def rank(q):
        return float(keys[np.searchsorted(cumulative, max(1, math.ceil(q * total)))])

    top = int(keys[-1])
    return {'p50': rank(0.50), 'p99': rank(0.99), 'max': float(top + bin_width(top)),
            'count': total}


def count_over(histogram, threshold_us):
    """Values in bins at or above ``threshold_us``."""
    return sum(n for k, n in histogram.items() if k >= threshold_us)


def cpu_seconds(stat_text, clock_ticks):
    """utime + stime (s) from the text of /proc/<pid>/stat (all the process' threads)."""
    fields = stat_text[stat_text.rindex(')') + 2:].split()
    # fields[0] is field 3 (state) of proc(5); utime and stime are fields 14 and 15.
    return (int(fields[11]) + int(fields[12])) / clock_ticks


def read_cpu_seconds(pid):
    """CPU seconds used so far by process ``pid`` (None when it has gone)."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    return cpu_seconds(text, os.sysconf('SC_CLK_TCK'))


def cpu_shares(start, end, wall_seconds):
    """{name: cores used} from two {name: cpu seconds} snapshots, plus 'total'."""
    shares = {name: (end[name] - start[name]) / wall_seconds
              for name in start if start[name] is not None and end.get(name) is not None}
    shares['total'] = sum(shares.values())
    return shares


def published_in_window(first, last, published_key, stamp_key):
    """(count, (stamp_lo, stamp_hi]) published between two diagnostics snapshots."""
    return (int(last[published_key]) - int(first[published_key]),
            (int(first[stamp_key]), int(last[stamp_key])))


def count_in_window(stamps_ns, window):
    """Stamps in the half-open window (lo, hi], each counted once."""
    lo, hi = window
    stamps = np.unique(np.asarray(stamps_ns, dtype=np.int64))
    return int(np.count_nonzero((stamps > lo) & (stamps <= hi)))


def unrecorded_tail_ms(stamps_ns, window):
    """ms from the last stamp recorded in the window (lo, hi] to hi (the whole window when
    none is): > 0 when the recording stops short of the window's end."""
    lo, hi = window
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    inside = stamps[(stamps > lo) & (stamps <= hi)]
    return ((hi - (int(inside.max()) if inside.size else lo)) * 1e-6)


def window_counts(stamps_ns, window, published):
    """{published, recorded, lost, unrecorded_tail_ms} of one topic in a window."""
    recorded = count_in_window(stamps_ns, window)
    return {'published': published, 'recorded': recorded, 'lost': published - recorded,
            'unrecorded_tail_ms': unrecorded_tail_ms(stamps_ns, window)}


def realtime_figures(plant_start, plant_end, controller_start, controller_end, stamps):
    """The realtime figures from two snapshots of the plant's and the controller's
    /diagnostics values ({key: string}) and the stamps (ns) recorded in the bag per topic.

    Samples: the plant's ``samples_published`` between its snapshots against the recorded
    stamps in (``sample_stamp_ns`` at the first, at the second]. Commands: the
    controller's ``samples_answered`` between its snapshots against the recorded command
    stamps in (``last_answered_stamp_ns`` at the first, at the second]; both counters are
    taken at the same moment in the controller, so the two counts are of the same samples.
    """
    from pneumatic_common.timing import bin_width
    deviation = histogram_difference(parse_histogram(plant_end['period_deviation_histogram_us']),
                                     parse_histogram(plant_start['period_deviation_histogram_us']))
    latency = histogram_difference(parse_histogram(plant_end['latency_histogram_us']),
                                   parse_histogram(plant_start['latency_histogram_us']))

    def delta(values_start, values_end, key):
        return int(values_end[key]) - int(values_start[key])

    samples = delta(plant_start, plant_end, 'samples_published')
    late = delta(plant_start, plant_end, 'late_commands')
    messages = {}
    published, window = published_in_window(plant_start, plant_end, 'samples_published',
                                            'sample_stamp_ns')
    for topic in SAMPLE_TOPICS:
        messages[topic] = window_counts(stamps[topic], window, published)
    answered, command_window = published_in_window(controller_start, controller_end,
                                                   'samples_answered', 'last_answered_stamp_ns')
    messages[COMMAND_TOPIC] = window_counts(stamps[COMMAND_TOPIC], command_window, answered)
    received = delta(plant_start, plant_end, 'commands_received')
    return {
        'periods': sum(deviation.values()),
        'samples_published': samples,
        'period_deviation_us': histogram_percentiles(deviation, bin_width),
        'periods_over_2ms': delta(plant_start, plant_end, 'long_periods'),
        'missed_periods': delta(plant_start, plant_end, 'missed_periods'),
        'latency_us': histogram_percentiles(latency, bin_width),
        'late_commands': late,
        'late_command_share': late / samples if samples else math.nan,
        'commands_received_by_plant': received,
        'controller_sync_timeouts': delta(controller_start, controller_end, 'sync_timeouts'),
        'controller_superseded': delta(controller_start, controller_end, 'superseded'),
        'messages': messages,
        'messages_lost': sum(m['lost'] for m in messages.values()),
    }


def loss_lines(run):
    """Lines that say why a realtime run lost messages (empty when it lost none): per topic
    published vs recorded, the recorder's own count of publication sequence gaps
    (report.json ``lost_messages``, when the evaluator gives it) and its warnings."""
    if not run.get('messages_lost'):
        return []
    lines = [f'{run["messages_lost"]} messages lost in the recording']
    for topic, m in run['messages'].items():
        if m['lost']:
            tail = m.get('unrecorded_tail_ms') or 0.0
            lines.append(f'{topic}: {m["published"]} published in the window, '
                         f'{m["recorded"]} recorded ({m["lost"]} lost'
                         + (f'; none recorded in the last {tail:.0f} ms of the window)'
                            if tail >= 1.0 else ')'))
    gaps = run.get('recorder_lost_messages')
    if gaps is None:
        lines.append('the evaluator\'s report.json gives no lost_messages (recorder '
                     'sequence gaps): not counted by the recorder')
    elif gaps:
        lines.append('the recorder counted publication sequence gaps (whole recording): '
                     + ', '.join(f'{topic} {n}' for topic, n in gaps.items()))
    else:
        lines.append('the recorder counted no publication sequence gap (lost_messages {})')
    for warning in run.get('evaluator_warnings') or []:
        lines.append(f'evaluator warning: {warning}')
    return lines


def window_trial(trial, window):
    """``trial`` with only the state samples whose stamps are in the window (lo, hi] (ns);
    the other streams whole (they are matched to the samples by stamp)."""
    from dataclasses import replace
    lo, hi = window
    state = trial.state
    keep = (state.stamp_ns > lo) & (state.stamp_ns <= hi)
    return replace(trial, state=replace(
        state, log_ns=state.log_ns[keep], stamp_ns=state.stamp_ns[keep],
        position=state.position[keep], velocity=state.velocity[keep],
        effort=state.effort[keep]))


def ratio(ours, baseline):
    """ours / baseline, NaN when undefined (0/0 is 1: equal)."""
    if ours is None or baseline is None:
        return math.nan
    if baseline == 0:
        return 1.0 if ours == 0 else math.inf
    return ours / baseline


def get_path(figures, path):
    """figures['a']['b'] for path 'a.b' (None when absent)."""
    value = figures
    for key in path.split('.'):
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def realtime_ratios(ours, baseline):
    """{field: ours / baseline} for the realtime figures (lower is better for all)."""
    return {field: ratio(get_path(ours, field), get_path(baseline, field))
            for field in REALTIME_RATIO_FIELDS}


def floor_ratios(figures):
    """Our realtime latency, lockstep factor and CPU as multiples of the floor's (the CPU
    also of the recorded phase's: the loop's whole message shape)."""
    floor = figures['floor']
    ours = get_path(figures, 'realtime.ours') or {}
    lockstep = figures.get('lockstep', {}).get('realtime_factor')
    return {'latency_us.p50': ratio(get_path(ours, 'latency_us.p50'),
                                    floor['round_trip_us']['p50']),
            'latency_us.p99': ratio(get_path(ours, 'latency_us.p99'),
                                    floor['round_trip_us']['p99']),
            'lockstep.realtime_factor': ratio(lockstep, floor['lockstep_ceiling']),
            'cpu.total': ratio(get_path(ours, 'cpu.total'),
                               get_path(floor, 'cpu_cores.total')),
            'recorded.cpu.total': ratio(get_path(ours, 'cpu.total'),
                                        get_path(floor, 'recorded.cpu_cores.total'))}




def load_average():
    """The 1, 5 and 15 minute load averages, rounded."""
    return [round(x, 2) for x in os.getloadavg()]
