"""The driver's counters and its diagnostics report (ROS-free).

:class:`DriverCounters` counts every frame and command :class:`pneumatic_plant.driver.DriverCore`
received or sent, by what happened to it; :func:`report` turns the core's state and
counters into the (level, message, values) that driver_node publishes on /diagnostics.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from . import device_protocol as protocol

if TYPE_CHECKING:
    from .driver import DriverCore

#: Counter name of each frame type the driver sends.
SENT_KINDS = ('command', 'keepalive', 'limit', 'safe')


@dataclass
class DriverCounters:
    """Every frame and command the driver received or sent, by what happened to it."""

    frames_received: int = 0
    frames_published: int = 0
    frames_rejected: dict = field(default_factory=lambda: dict.fromkeys(
        protocol.ERROR_KINDS, 0))
    frames_repeated: int = 0       # same sequence as the last accepted frame
    frames_old: int = 0            # older sequence (reordered, replayed)
    frames_lost: int = 0           # gaps in the sequence
    frames_sensor_fault: int = 0   # the device flagged SENSOR_FAULT
    frames_out_of_range: int = 0   # a calibrated value outside the sensors' range
    commands_received: int = 0
    unmatched_commands: int = 0    # stamp of no recent sample: dropped
    stale_commands: int = 0        # answering a sample received > command_timeout ago: dropped
    late_commands: int = 0         # samples not answered before the next one (as plant_node)
    commands_blocked: int = 0      # arrived while inactive, e-stopped or faulted: dropped
    soft_limit_cuts: int = 0
    stale_events: int = 0
    estops: int = 0
    device_watchdog_trips: int = 0
    frames_sent: dict = field(default_factory=lambda: dict.fromkeys(SENT_KINDS, 0))


def report(core: DriverCore, now_ns: int) -> tuple[str, str, dict[str, Any]]:
    """(level, message, {key: value}) of ``core`` at ``now_ns`` (monotonic ns), with level
    'ok' | 'warn' | 'error'."""
    c, g = core.counters, core.guard.counters
    status = protocol.SensorStatus
    rejected = sum(c.frames_rejected.values()) + c.frames_repeated + c.frames_old + \
        c.frames_sensor_fault + c.frames_out_of_range
    problems, level = [], 'ok'
    if core.fault:
        problems.append(f'fault latched: {core.fault}')
        level = 'error'
    if core.stream == 'stale':
        problems.append('no valid sensor frames')
        level = 'error'
    if core.estopped:
        problems.append('e-stop latched')
    if not core.active:
        problems.append('inactive (valve disabled until activate)')
    if core.stream == 'waiting':
        problems.append('waiting for the device')
    if core.device_status & status.WATCHDOG_TRIPPED and core.stream == 'running':
        problems.append('device watchdog tripped')
    if rejected:
        problems.append(f'{rejected} sensor frames rejected')
    if g.nonfinite or c.unmatched_commands or c.stale_commands:
        problems.append('commands dropped')
    if problems and level == 'ok':
        level = 'warn'
    echo, intervals = core.echo_latency.summary(), core.frame_intervals.summary()
    last = core.last_sample
    last_valid_ns = core.last_valid_ns
    values = {
        'stream': core.stream,
        'active': core.active,
        'estop': core.estopped,
        'fault': core.fault or '',
        'last_frame_age_s': ((now_ns - last_valid_ns) * 1e-9
                             if last_valid_ns is not None else float('nan')),
        'frames_received': c.frames_received,
        'frames_published': c.frames_published,
        **{f'frames_bad_{kind}': n for kind, n in c.frames_rejected.items()},
        'frames_repeated': c.frames_repeated,
        'frames_old': c.frames_old,
        'frames_lost': c.frames_lost,
        'frames_sensor_fault': c.frames_sensor_fault,
        'frames_out_of_range': c.frames_out_of_range,
        'commands_received': c.commands_received,
        'unmatched_commands': c.unmatched_commands,
        'stale_commands': c.stale_commands,
        'late_commands': c.late_commands,
        'commands_nonfinite': g.nonfinite,
        'commands_clamped': g.clamped,
        'commands_blocked': c.commands_blocked,
        'command_timeouts': g.timeouts,
        'soft_limit_cuts': c.soft_limit_cuts,
        'stale_events': c.stale_events,
        'estops': c.estops,
        **{f'sent_{kind}': n for kind, n in c.frames_sent.items()},
        'output_voltage': core.output_voltage,
        'output_enabled': core.output_enabled,
        'device_voltage': core.device_voltage,
        'device_enabled': bool(core.device_status & status.ENABLED),
        'device_watchdog_tripped': bool(core.device_status & status.WATCHDOG_TRIPPED),
        'device_watchdog_trips': c.device_watchdog_trips,
        'device_time_s': last.device_time_us * 1e-6 if last else float('nan'),
        'velocity_source': ('device' if last and last.velocity_measured else 'estimated'),
        'command_echo_p50_s': echo['p50'],
        'command_echo_p99_s': echo['p99'],
        'frame_interval_p50_s': intervals['p50'],
        'frame_interval_p99_s': intervals['p99'],
        'frame_interval_max_s': intervals['max'],
    }
    return level, '; '.join(problems) or 'ok', values
