"""bench's targets and its printed table.

Timing and CPU targets are stated against rclpy's floor measured in the same run
(:mod:`pneumatic_eval.bench.floor`), and tracking against the lockstep trial, so that
they mean the same on any machine; a target whose reference figure was not measured
(its part not run) is reported as not checked, with the reason, never as met.
"""
import math
from dataclasses import dataclass
from typing import Optional

from pneumatic_common.realtime import LATE_COMMAND_SHARE_LIMIT

from .realtime import CONFIGS
from .stats import get_path, loss_lines


@dataclass(frozen=True)
class Target:
    """``figure`` ``op`` ``limit``, or with ``relative_to``: ``figure`` ``op`` ``limit``
    times the figure at ``relative_to`` (figure paths as in the JSON, 'a.b.c')."""

    name: str
    figure: str
    op: str                           # '<=' or '>='
    limit: float
    relative_to: Optional[str] = None


#: The targets, idle and with ``--load N`` alike (docs/performance.md, "Targets").
TARGETS = (
    Target("loop latency p99 <= 1.5x the floor's round-trip p99",
           'realtime.ours.latency_us.p99', '<=', 1.5, 'floor.round_trip_us.p99'),
    Target('late commands <= 1 % (answered before the next sample)',
           'realtime.ours.late_command_share', '<=', LATE_COMMAND_SHARE_LIMIT),
    Target('no period over 2 ms', 'realtime.ours.periods_over_2ms', '<=', 0),
    Target('p99 |period - 1 ms| <= 100 us', 'realtime.ours.period_deviation_us.p99',
           '<=', 100.0),
    Target('no message lost in the recording', 'realtime.ours.messages_lost', '<=', 0),
    Target("all four nodes' CPU <= 1.5x the floor's (ping + pong)",
           'realtime.ours.cpu.total', '<=', 1.5, 'floor.cpu_cores.total'),
    Target("lockstep >= 0.6 of the floor's handshake ceiling",
           'lockstep.realtime_factor', '>=', 0.6, 'floor.lockstep_ceiling'),
    Target("realtime steady max |e| <= 2x lockstep's",
           'realtime.ours.steady_max_abs_error_m', '<=', 2.0,
           'lockstep.steady_max_abs_error_m'),
    Target('offline core simulation >= 20x', 'offline.realtime_factor', '>=', 20.0),
    Target('analyze >= 10x the rosbags reader', 'analysis.speedup', '>=', 10.0),
)


def _measured(value):
    return value is not None and not (isinstance(value, float) and math.isnan(value))


def _missing_reason(figures, path):
    """Why the figure at ``path`` is absent: its part (or realtime config) not run, or
    run without giving it."""
    keys = path.split('.')
    part = keys[0]
    if part not in figures:
        return f'{part} not run'
    if part == 'realtime' and keys[1] not in figures['realtime']:
        return f'realtime "{keys[1]}" not run'
    return f'{path} not measured'


def check_target(target, figures):
    """{name, figure, value, target, limit, relative_to, reference_value, met, reason}:
    ``met`` True or False, or None (not checked: ``reason`` says why)."""
    value = get_path(figures, target.figure)
    result = {'name': target.name, 'figure': target.figure, 'value': value,
              'target': f'{target.op} {target.limit:g}'
                        + (f' x {target.relative_to}' if target.relative_to else ''),
              'limit': None, 'relative_to': target.relative_to, 'reference_value': None,
              'met': None, 'reason': None}
    own = _missing_reason(figures, target.figure)
    if value is None and own.endswith('not run'):
        result['reason'] = own
        return result
    limit = target.limit
    if target.relative_to is not None:
        reference = get_path(figures, target.relative_to)
        result['reference_value'] = reference
        if not _measured(reference):
            result['reason'] = _missing_reason(figures, target.relative_to)
            return result
        limit *= reference
    result['limit'] = limit
    if not _measured(value):
        result.update(met=False, reason='no value measured')
        return result
    result['met'] = bool(value <= limit if target.op == '<=' else value >= limit)
    return result


def check_targets(figures, targets=TARGETS):
    """:func:`check_target` of every target, in order."""
    return [check_target(t, figures) for t in targets]


# ---------------------------------------------------------------------------------------
# The table.

def _fmt(value, digits=1):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if isinstance(value, int):
        return str(value)
    return f'{value:.{digits}f}'


def _short(value):
    """A figure in a target line: integers as such, floats to 4 significant digits."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    return str(value) if isinstance(value, int) else f'{value:.4g}'


#: (label, figure path, decimals, scale) of the realtime table.
REALTIME_ROWS = (
    ('window [s]', 'window_s', 1, 1),
    ('period |T-1ms| p50 [us]', 'period_deviation_us.p50', 0, 1),
    ('period |T-1ms| p99 [us]', 'period_deviation_us.p99', 0, 1),
    ('period |T-1ms| max [us]', 'period_deviation_us.max', 0, 1),
    ('periods over 2 ms', 'periods_over_2ms', 0, 1),
    ('missed (skipped) periods', 'missed_periods', 0, 1),
    ('loop latency p50 [us]', 'latency_us.p50', 0, 1),
    ('loop latency p99 [us]', 'latency_us.p99', 0, 1),
    ('loop latency max [us]', 'latency_us.max', 0, 1),
    ('late commands [%]', 'late_command_share', 2, 100),
    ('messages lost', 'messages_lost', 0, 1),
    ('steady max |e| [mm]', 'steady_max_abs_error_m', 3, 1e3),
    ('RMS voltage [V]', 'rms_voltage_v', 2, 1),
    ('CPU plant [cores]', 'cpu.plant_node', 3, 1),
    ('CPU controller [cores]', 'cpu.controller', 3, 1),
    ('CPU reference [cores]', 'cpu.reference_node', 3, 1),
    ('CPU evaluator [cores]', 'cpu.evaluator_node', 3, 1),
    ('CPU all nodes [cores]', 'cpu.total', 3, 1),
)


def _scaled(value, scale):
    return value * scale if isinstance(value, (int, float)) and scale != 1 else value


def _realtime_lines(figures):
    realtime = figures['realtime']
    configs = [c for c in CONFIGS if c in realtime]
    ratios = realtime.get('ratio', {})
    lines = [f'realtime, {figures["settings"]["duration_s"]:g} s window{"":<25}'
             + ''.join(f'{c:>10}' for c in configs) + (f'{"ratio":>8}' if ratios else '')]
    for label, path, digits, scale in REALTIME_ROWS:
        row = f'  {label:<44}'
        for config in configs:
            row += f'{_fmt(_scaled(get_path(realtime[config], path), scale), digits):>10}'
        if ratios:
            row += f'{_fmt(ratios.get(path), 2):>8}'
        lines.append(row)
    for topic in realtime[configs[0]]['messages']:
        lines.append(f'  {topic + " published/recorded":<44}' + ''.join(
            f'{m["published"]:>6}/{m["recorded"]:<6}'
            for m in (realtime[c]['messages'][topic] for c in configs)))
    for config in configs:
        for line in loss_lines(realtime[config]):
            lines.append(f'  LOST ({config}): {line}')
    return lines


def _heading(figures):
    machine = figures['machine']
    load = figures.get('settings', {}).get('load', 0)
    beside = (f', {load} busy process{"es" if load != 1 else ""} beside (--load {load}; '
              'realtime, lockstep and floor)'
              if load else ', no load added')
    return (f'bench on {machine["cpus"]} cores{beside}, load average '
            f'{machine["load_average_start"]} -> {machine["load_average_end"]}')


def _target_line(t):
    """'[ok] name: value <= limit (factor x reference)', or [MISS], or [n/a] with why."""
    state = {True: 'ok', False: 'MISS', None: 'n/a'}[t['met']]
    op, factor = t['target'].split()[:2]
    line = f'  [{state}] {t["name"]}: {_short(t["value"]) if t["value"] is not None else "-"}'
    if t['limit'] is not None:
        line += f' {op} {_short(t["limit"])}'
        if t['relative_to']:
            line += f' ({factor} x {_short(t["reference_value"])})'
    if t['reason']:
        line += f' ({t["reason"]})'
    return line


def format_table(figures):
    """The bench's figures as text."""
    lines = [_heading(figures)]
    if figures.get('realtime'):
        lines += _realtime_lines(figures)
    if 'lockstep' in figures:
        f = figures['lockstep']
        lines.append(f'lockstep ({f["simulated_s"]:g} s trial): {_fmt(f["realtime_factor"], 2)}x '
                     f'real time ({_fmt(f["realtime_factor_with_startup"], 2)}x with start-up, '
                     f'{f["wall_s"]:.1f} s wall; all nodes {f["cpu_seconds_per_simulated_second"]:.2f} '
                     'CPU s per simulated s, start-up included); steady max |e| '
                     f'{_fmt(_scaled(f.get("steady_max_abs_error_m"), 1e3), 3)} mm')
    if 'offline' in figures:
        f = figures['offline']
        lines.append(f'offline core ({f["simulated_s"]:g} s, simulator + law): '
                     f'{f["realtime_factor"]:.1f}x real time ({f["cpu_realtime_factor"]:.1f}x '
                     f'per CPU second); the simulator alone on the same trajectory '
                     f'{f["simulator_only_realtime_factor"]:.1f}x')
    if 'analysis' in figures:
        f = figures['analysis']
        lines.append(f'analysis: bag_reader {f["messages_per_second"]:,.0f} msg/s '
                     f'({f["messages"]} messages in {f["seconds"]:.2f} s); rosbags '
                     f'{f["rosbags_messages_per_second"]:,.0f} msg/s '
                     f'({f["rosbags_messages"]} in {f["rosbags_seconds"]:.1f} s'
                     f'{"" if f["rosbags_complete"] else ", from the start"}); '
                     f'{f["speedup"]:.0f}x')
    if 'floor' in figures:
        f, r = figures['floor'], figures['floor'].get('ratio', {})
        rt, cpu = f['round_trip_us'], f.get('cpu_cores') or {}
        lines.append(f'floor (rclpy alone: 3 messages out, 1 back, no work): round trip p50 '
                     f'{rt["p50"]:.0f} / p99 {rt["p99"]:.0f} / max {rt["max"]:.0f} us; '
                     f'handshake {f["handshakes_per_s"]:.0f}/s = lockstep ceiling '
                     f'{f["lockstep_ceiling"]:.2f}x; CPU ping {_fmt(cpu.get("ping"), 3)} + pong '
                     f'{_fmt(cpu.get("pong"), 3)} = {_fmt(cpu.get("total"), 3)} cores')
        recorded = f.get('recorded')
        if recorded is not None:
            rt, cpu = recorded['round_trip_us'], recorded['cpu_cores']
            lines.append(f'  with a recorder (all reliable, 4 topics recorded): round trip p50 '
                         f'{rt["p50"]:.0f} / p99 {rt["p99"]:.0f} us; CPU ping '
                         f'{_fmt(cpu.get("ping"), 3)} + pong {_fmt(cpu.get("pong"), 3)} + '
                         f'recorder {_fmt(cpu.get("recorder"), 3)} = '
                         f'{_fmt(cpu.get("total"), 3)} cores')
        lines.append(f'  ours as multiples of the floor: latency p50 '
                     f'{_fmt(r.get("latency_us.p50"), 2)}x, p99 {_fmt(r.get("latency_us.p99"), 2)}x, '
                     f'lockstep {_fmt(r.get("lockstep.realtime_factor"), 2)}x, CPU '
                     f'{_fmt(r.get("cpu.total"), 2)}x (with a recorder '
                     f'{_fmt(r.get("recorded.cpu.total"), 2)}x)')
    if 'study' in figures:
        from .study import format_lines
        lines += format_lines(figures['study'])
    targets = figures['targets']
    checked = [t for t in targets if t['met'] is not None]
    lines.append(f'targets: {sum(t["met"] for t in checked)} of {len(checked)} met'
                 + (f', {len(targets) - len(checked)} not checked'
                    if len(checked) < len(targets) else ''))
    lines += [_target_line(t) for t in targets]
    return '\n'.join(lines)
