"""Record an identification bag over ROS from the device emulator running a given axis.

The rig's workflow (docs/identification.md, step 1) on the simulated path: device_emulator
simulates the axis of ``plant_file`` (the "hidden" plant: only the emulator reads it),
driver_node talks the rig protocol to it (docs/hardware.md), reference_node and pid_node run
the excitation (``params_files``, e.g. config/excitation.yaml; every node reads them after
config/), evaluator_node records ``duration`` s of sample time into a bag, realtime at the
emulator's rate (config/nodes.yaml: 1 kHz). The processes are
:func:`pneumatic_eval.compare_trial.run_trial`'s (mode realtime, plant kind emulator).

:func:`bag_statistics` says how complete the bag is for an identification: the samples in
it, the periods missing between them (each starts a new segment,
:mod:`pneumatic_eval.identification.data`), the samples no recorded command answered and the
timing; :func:`driver_counters` what driver_node did with the commands (a dropped one is in
the bag but never reached the valve); :func:`emulator_counts` the periods the emulator itself
skipped.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from pneumatic_common import realtime

from .. import mcap_reading
from ..bag_reader import read_bag
from ..compare_trial import run_trial
from ..processes import ros_environment
from . import data as identification_data

#: The controller of the excitation (its node: pid_node, section pid_node of the files).
EXCITATION_LAW = 'pid'
#: SCHED_FIFO priority of the excitation's controller (the other nodes and the emulator
#: above it: pneumatic_common.realtime.LOOP_PRIORITIES). An identification wants every
#: period sampled and every command applied as recorded, so the recording takes the rig's
#: real-time priorities where the system grants them (docs/hardware.md); 0: none.
PRIORITY = realtime.LOOP_PRIORITIES['controller']
#: The emulator's link to the driver runs on the machine that also runs the nodes: a stall of
#: either process on a loaded machine is not a broken link. The simulated path's link
#: timeouts (s) are wider than a rig's (config/nodes.yaml: 0.02 s each), so that the stale
#: latch (driver) and the watchdog (emulator) do not end the recording; what the driver did
#: with late commands is still counted (:func:`driver_counters`).
LINK_PARAMETERS = {'driver_node': {'stale_timeout': 0.25},
                   'device_emulator': {'watchdog_timeout': 0.25}}
#: driver_node's /diagnostics counters that say whether the valve got what the bag holds
#: (docs/hardware.md, "Commands"): a dropped or late command is in the bag but not applied.
DRIVER_COUNTERS = ('frames_lost', 'stale_events', 'unmatched_commands', 'stale_commands',
                   'late_commands', 'command_timeouts', 'commands_blocked',
                   'device_watchdog_trips', 'command_echo_p50_s', 'command_echo_p99_s',
                   'frame_interval_max_s')


@dataclass(frozen=True)
class Recording:
    """A recorded bag (its directory), the evaluator's report.json and the node logs."""

    bag: Path
    report: dict
    logs: Path


def record(out_dir: str | Path, duration: float, plant_file: str | Path,
           params_files: tuple = (), domain: int | None = None,
           timeout: float | None = None, priority: int = PRIORITY) -> Recording:
    """Record ``duration`` s (sample time) of the excitation on the emulated ``plant_file``.

    :param out_dir: directory of the run (the bag is ``out_dir/pid/bag``).
    :param params_files: files every node reads (the excitation), then
        ``out_dir/emulator_link.yaml`` (:data:`LINK_PARAMETERS`); the emulator reads
        ``plant_file`` after them.
    :param domain: ROS domain of the nodes (None: this process's ROS_DOMAIN_ID).
    :param timeout: wall-clock limit in s (default 60 s + 3x ``duration``: the start on a
        loaded machine takes up to the evaluator's start_timeout of 30 s).
    :param priority: > 0: SCHED_FIFO for the controller at that priority and the other nodes
        and the emulator above it (:func:`pneumatic_eval.compare_trial.run_trial`; refused
        without the privilege: the nodes warn and run at normal priority).
    :raises pneumatic_eval.compare_trial.RunError: a node failed or the run timed out.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    link = out_dir / 'emulator_link.yaml'
    link.write_text(yaml.safe_dump({node: {'ros__parameters': values}
                                    for node, values in LINK_PARAMETERS.items()}))
    limit = 60.0 + 3.0 * duration if timeout is None else timeout
    report = run_trial(EXCITATION_LAW, out_dir, float(duration), 'realtime',
                       ros_environment(domain), limit, plant_kind='emulator', priority=priority,
                       params_files=(*params_files, link), device_params_files=(plant_file,))
    run_dir = out_dir / EXCITATION_LAW
    return Recording(run_dir / 'bag', report, run_dir / 'logs')


def bag_statistics(bag: str | Path, report: dict | None = None) -> dict:
    """How complete ``bag`` is for an identification, from its samples as
    :func:`pneumatic_eval.identification.data.load` reads them: ``samples``, ``period_s``,
    ``missed_periods`` (periods between the first and last sample without a sample),
    ``segments``, ``longest_gap_periods``, ``unanswered`` (samples without a recorded command)
    and their shares; ``command_delay_p50_ms`` / ``_p99_ms``: the command's receive time in
    the bag less its sample's stamp (the loop's latency plus the recorder's receive delay);
    ``stamp_step_p1_ms`` / ``_p99_ms``: percentiles of the steps between sample stamps (the
    driver stamps a sample when it receives it: the jitter of the receive times); with the
    evaluator's ``report``, also its ``lost_messages``, ``missing_topics`` and
    ``recorder_lag_s``."""
    loaded = identification_data.load([Path(bag)])
    index = np.asarray(loaded.index)
    steps = np.diff(index) if index.size > 1 else np.zeros(0, dtype=int)
    span = int(index[-1] - index[0] + 1) if index.size else 0
    stats = {'samples': int(index.size), 'period_s': float(loaded.period),
             'missed_periods': int(span - index.size),
             'missed_share': float((span - index.size) / span) if span else float('nan'),
             'segments': int(np.unique(loaded.segment).size),
             'longest_gap_periods': int(steps.max() - 1) if steps.size else 0,
             'unanswered': int(np.sum(~loaded.answered)),
             'unanswered_share': float(np.mean(~loaded.answered)) if index.size else float('nan')}
    trial = read_bag(Path(bag)).trial
    delay_ms = (trial.command.log_ns - trial.command.stamp_ns) * 1e-6
    steps_ms = np.diff(np.unique(trial.state.stamp_ns)) * 1e-6
    for q in (50, 99):
        stats[f'command_delay_p{q}_ms'] = (float(np.percentile(delay_ms, q)) if delay_ms.size
                                           else float('nan'))
    for q in (1, 99):
        stats[f'stamp_step_p{q}_ms'] = (float(np.percentile(steps_ms, q)) if steps_ms.size
                                        else float('nan'))
    if report is not None:
        stats.update(lost_messages=report.get('lost_messages', {}),
                     missing_topics=report.get('missing_topics', []),
                     recorder_lag_s=report.get('recorder_lag_s'))
    return stats


def statistics_text(stats: dict) -> str:
    """One line per figure of :func:`bag_statistics`."""
    return '\n'.join(f'{name}: {value}' for name, value in stats.items())


def emulator_counts(logs: str | Path) -> dict:
    """The device emulator's own counters from the status line it prints on exit
    (``frames``, ``commands``, ``missed`` periods it skipped, ``watchdog_trips``, ...), as
    ints; {} when its log has no status line."""
    text = ''.join(p.read_text(errors='replace') for p in Path(logs).glob('device_emulator*.log'))
    lines = [line for line in text.splitlines() if ' frames=' in line]
    if not lines:
        return {}
    return {key: int(value) for key, value in re.findall(r'(\w+)=(\d+)(?:\s|$)', lines[-1])}


def driver_counters(bag: str | Path, name: str = 'driver_node') -> dict:
    """:data:`DRIVER_COUNTERS` from the last /diagnostics status of ``name`` recorded in
    ``bag`` (numbers as floats), {} when none is recorded. Decodes with rclpy
    (diagnostic_msgs), imported here: the rest of the module is ROS-free."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    last = {}
    for path in mcap_reading.bag_files(bag):
        mcap = mcap_reading.McapFile(path)
        try:
            wanted = {c.id for c in mcap.channels.values() if c.topic == '/diagnostics'}
            for _, data, offsets in mcap_reading.messages(mcap, wanted):
                for offset in offsets.tolist():
                    length = int(np.frombuffer(data[offset + 1:offset + 9], '<u8')[0])
                    body = bytes(data[offset + mcap_reading.MESSAGE_PREFIX:offset + 9 + length])
                    for status in deserialize_message(body, DiagnosticArray).status:
                        if status.name.split(':')[0] == name:
                            last = {kv.key: kv.value for kv in status.values}
        finally:
            mcap.close()
    counters = {}
    for key in DRIVER_COUNTERS:
        try:
            counters[key] = float(last[key])
        except (KeyError, ValueError):
            continue
    return counters
