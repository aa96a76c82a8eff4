"""One trial of ``compare``: the node processes of one law started in the caller's ROS
domain, waited for until the evaluator has written its report, and stopped.

:func:`run_trial` starts evaluator_node (recording), controller_node running the law (as
node ``<law>_node``), reference_node and the plant side (plant_node, lockstep or realtime;
or in realtime device_emulator + driver_node), waits until the evaluator ends the trial
and returns its report.json; every process is stopped on the way out
(:class:`pneumatic_eval.processes.ProcessGroup`). :mod:`pneumatic_eval.compare` runs one
after another and writes the run directory.
"""
import json
import os
import sys
import time
from pathlib import Path

from pneumatic_common import realtime
from pneumatic_common.realtime import LOOP_PRIORITIES
from pneumatic_controllers import laws
from pneumatic_plant.transport import free_udp_ports

from .processes import ProcessGroup, wait_any

REPORT_NAME = 'report.json'


class RunError(RuntimeError):
    """A run did not complete; the message says which node and where its log is."""




def realtime_arguments(priority: int) -> dict:
    """role -> ``-p`` arguments (:func:`pneumatic_common.realtime.realtime_arguments`) with
    the controller at SCHED_FIFO ``priority``; every role empty for 0 (config/ decides)."""
    return {role: realtime.realtime_arguments(role, priority) for role in LOOP_PRIORITIES}


def run_trial(controller: str, out_dir: Path, duration: float, mode: str, env: dict,
              timeout: float, plant_kind: str = 'sim', priority: int = 0,
              params_files: tuple = (), device_params_files: tuple = ()) -> dict:
    """Run one trial; returns the evaluator's report (dict). Raises RunError.

    ``duration`` and ``timeout`` (the wall-clock limit of the run) in s; ``mode``
    'lockstep' or 'realtime'; ``env`` the nodes' environment (:func:`ros_environment`).

    ``plant_kind``: 'sim' (plant_node) or, in realtime, 'emulator' (device_emulator +
    driver_node). ``priority`` > 0: SCHED_FIFO for the controller at that priority and the
    other nodes above it (:func:`realtime_arguments`; device_emulator as the plant side).
    ``params_files``: parameter files every node reads after config/ (``--params-file``).
    ``device_params_files``: files the simulated axis alone reads after those (device_emulator
    or plant_node): a plant the other nodes do not know (issue 14's hidden axis)."""
    run_dir = out_dir / controller
    bag = run_dir / 'bag'
    logs = run_dir / 'logs'
    lockstep = mode == 'lockstep'
    files = [a for f in params_files for a in ('--params-file', str(f))]
    device_files = files + [a for f in device_params_files for a in ('--params-file', str(f))]
    # Every ROS node gets the parameter files first: its -p arguments come after them.
    sim_time = [*files, '-p', f'use_sim_time:={"true" if lockstep else "false"}']
    rt = realtime_arguments(priority)
    plant_rt = rt['plant']
    with ProcessGroup(env, logs) as group:
        evaluator = group.start('pneumatic_eval', 'evaluator_node', '--ros-args', *sim_time,
                                '-p', f'output:={bag}', '-p', f'duration:={duration}',
                                *rt['recorder'])
        # Lockstep: no command before the plant and the recorder both receive commands.
        command_readers = ['-p', 'controller.lockstep_command_subscribers:=2'] if lockstep else []
        group.start('pneumatic_controllers', 'controller_node', '--ros-args', *files,
                    *laws.node_arguments(controller), *command_readers, *rt['controller'],
                    log_name=laws.node_name(controller))
        if lockstep:
            group.start('pneumatic_controllers', 'reference_node', '--ros-args', *sim_time,
                        *rt['reference'])
            plant = group.start('pneumatic_plant', 'plant_node', '--ros-args', *device_files,
                                '-p', 'clock_mode:=lockstep', '-p', f'duration:={duration}',
                                '-p', 'lockstep_subscribers:=2', *plant_rt)
        else:
            # Realtime: the reference first, so that the plant's samples (from which the
            # evaluator counts the trial) start within it; the plant side runs until
            # stopped (a wall-clock limit of its own would cut a trial that starts late
            # on a busy machine): the run's timeout and compare's exit bound it.
            group.start('pneumatic_controllers', 'reference_node', '--ros-args', *sim_time,
                        *rt['reference'])
            if plant_kind == 'emulator':
                # Both ends of the link are this run's: ports of their own, so that runs
                # side by side do not meet (the files' ports are a rig's).
                driver_port, device_port = free_udp_ports(2)
                emulator = group.start('pneumatic_plant', 'device_emulator', *device_files,
                                       '--duration', '0', '--local_port', str(device_port),
                                       '--host_port', str(driver_port))
                if priority > 0:      # a plain process: its priority is set from here
                    try:
                        os.sched_setscheduler(emulator.pid, os.SCHED_FIFO, os.sched_param(
                            realtime.role_priority('plant', priority)))
                    except OSError as exc:
                        print(f'compare: device_emulator stays at normal priority ({exc})',
                              file=sys.stderr)
                # The emulator is the simulated path: the managed driver configures and
                # activates itself (on a rig this stays off: docs/hardware.md).
                # configure waits for the emulator's first frame: a slow start on a
                # loaded machine must not fail the trial (the rig's default is 5 s).
                plant = group.start('pneumatic_plant', 'driver_node', '--ros-args', *files,
                                    '-p', 'autostart:=true', '-p', 'configure_timeout:=30.0',
                                    '-p', f'local_port:={driver_port}',
                                    '-p', f'device_port:={device_port}', *plant_rt)
            else:
                plant = group.start('pneumatic_plant', 'plant_node', '--ros-args', *device_files,
                                    '-p', 'clock_mode:=realtime', '-p', 'duration:=0.0',
                                    *plant_rt)
        deadline = time.monotonic() + timeout
        finished = wait_any([evaluator, plant] + group.processes, timeout)
        if finished is None:
            raise RunError(f'{controller}: no result within {timeout:.0f} s; logs in {logs}')
        if finished is not evaluator:
            if finished.poll() != 0 or finished is not plant:
                raise RunError(f'{controller}: {finished.name} exited with code '
                               f'{finished.poll()} before the trial ended; see '
                               f'{finished.log_path}')
            try:
                evaluator.wait(max(1.0, deadline - time.monotonic()))
            except Exception as exc:
                raise RunError(f'{controller}: evaluator did not finish; see '
                               f'{evaluator.log_path}') from exc
        if evaluator.poll() != 0:
            raise RunError(f'{controller}: evaluator_node exited with code {evaluator.poll()}; '
                           f'see {evaluator.log_path}')
    report_path = bag / REPORT_NAME
    if not report_path.is_file():
        raise RunError(f'{controller}: no {REPORT_NAME} in {bag}')
    return json.loads(report_path.read_text())
