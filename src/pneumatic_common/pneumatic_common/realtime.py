"""A node's real-time settings: SCHED_FIFO priority, locked memory, CPU affinity, and the
middleware's publication mode; applied once at start from the node's parameters.

The priorities a loop needs (docs/performance.md, "Real-time priorities"): the plant above
the controller, the reference above the controller that waits for it, and the recorder above
them all, so that an overloaded loop degrades itself, never the recording.
"""
from __future__ import annotations

import ctypes
import os
from threading import get_native_id as threading_native_id
from typing import TYPE_CHECKING, Any

from .parameter_schema import Param, Schema
from .params import ConfigError

if TYPE_CHECKING:
    from rclpy.node import Node

#: SCHED_FIFO priorities for a loop at real-time priority, by role (the bench's "ours", the
#: overload test): the recorder above everything, so that it can never be starved by the loop;
#: the plant (or driver) above the controller; the reference above the controller that
#: waits for it.
LOOP_PRIORITIES = {'recorder': 85, 'plant': 80, 'reference': 75, 'controller': 70}
#: Roles whose memory is locked beside their priority: the loop's, of fixed size (the
#: recorder grows with the trial: with a finite memlock limit MCL_FUTURE would make its
#: allocations fail).
LOCKED_ROLES = ('plant', 'controller')
#: The highest SCHED_FIFO priority Linux grants.
MAX_PRIORITY = 99
#: A realtime loop is too slow when more than this share of its samples had no command in
#: time: plant_node's overload WARN, the evaluator's report line, the bench's target.
LATE_COMMAND_SHARE_LIMIT = 0.01


def role_priority(role: str, controller_priority: int = LOOP_PRIORITIES['controller']) -> int:
    """SCHED_FIFO priority of ``role`` with the controller at ``controller_priority`` and the
    other roles as far above it as LOOP_PRIORITIES puts them."""
    return controller_priority + LOOP_PRIORITIES[role] - LOOP_PRIORITIES['controller']


def max_controller_priority() -> int:
    """The highest controller priority whose roles all stay within MAX_PRIORITY."""
    return MAX_PRIORITY - (max(LOOP_PRIORITIES.values()) - LOOP_PRIORITIES['controller'])


def realtime_arguments(role: str,
                       controller_priority: int = LOOP_PRIORITIES['controller']) -> list:
    """``-p`` arguments that run ``role`` at :func:`role_priority` (with lock_memory for
    LOCKED_ROLES); none for ``controller_priority`` <= 0 (config/ decides)."""
    if controller_priority <= 0:
        return []
    args = ['-p', f'realtime_priority:={role_priority(role, controller_priority)}']
    return args + (['-p', 'lock_memory:=true'] if role in LOCKED_ROLES else [])

#: Applied once at start (:func:`apply_realtime_settings`): read-only while a node runs.
REALTIME_PARAMETERS = ('realtime_priority', 'lock_memory', 'cpu_affinity')
#: The executors a node can spin in (parameter ``executor``, :mod:`.node_runtime`).
EXECUTORS = ('events', 'single_threaded')

#: The parameters every node has (config/nodes.yaml ``/**``); read once at start.
NODE_SCHEMA = Schema(
    Param('executor', 'string', 'executor the node spins in: events (rclpy EventsExecutor, '
          'lower latency) or single_threaded', one_of=EXECUTORS, read_only=True),
    Param('realtime_priority', 'int', 'SCHED_FIFO priority of every thread of the node; '
          '0 = normal scheduling (needs permission, warns if refused)', gt_eq=0,
          lt_eq=MAX_PRIORITY, read_only=True),
    Param('lock_memory', 'bool', 'mlockall: no page faults in the loop (needs permission, '
          'warns if refused)', read_only=True),
    Param('cpu_affinity', 'int', 'the CPU every thread of the node runs on; -1 = any',
          gt_eq=-1, read_only=True))


def realtime_settings(values: dict[str, Any]) -> tuple[int, bool, int]:
    """(realtime_priority, lock_memory, cpu_affinity) from a node's parameter values,
    validated (a CPU must be one this process may run on)."""
    checked = NODE_SCHEMA.validate(values, REALTIME_PARAMETERS)
    cpu = checked['cpu_affinity']
    allowed = sorted(os.sched_getaffinity(0))
    if cpu != -1 and cpu not in allowed:
        raise ConfigError(f'parameter "cpu_affinity" = {cpu}: must be -1 (any CPU) or one of '
                          f'the CPUs this process may use: {allowed}')
    return checked['realtime_priority'], checked['lock_memory'], cpu


def apply_realtime_settings(node: Node, priority: int, lock_memory: bool,
                            cpu_affinity: int = -1) -> None:
    """Opt-in OS settings for a 1 kHz loop, each with a clear warning when refused.

    * always: timer slack 1 us (prctl PR_SET_TIMERSLACK), so sleeps wake on time;
    * ``priority`` > 0: SCHED_FIFO at that priority (needs CAP_SYS_NICE or rtprio limits)
      for every thread of the process, the middleware's receive threads included (a
      sample reaches the executor through them), and so for the threads they start later;
    * ``lock_memory``: mlockall(MCL_CURRENT | MCL_FUTURE), no page faults in the loop;
    * ``cpu_affinity`` >= 0: every thread of the process on that CPU (threads started
      later inherit it), as ros2_control's controller manager offers.

    Call it once the node exists (its DDS participant and threads are created with it).
    """
    logger = node.get_logger()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, 1000, 0, 0, 0)  # PR_SET_TIMERSLACK, 1000 ns
    except (OSError, AttributeError):
        libc = None
    if priority > 0:
        try:
            param = os.sched_param(int(priority))
            os.sched_setscheduler(0, os.SCHED_FIFO, param)
            threads = 1
            for tid in os.listdir('/proc/self/task'):
                if int(tid) != threading_native_id():
                    try:
                        os.sched_setscheduler(int(tid), os.SCHED_FIFO, param)
                        threads += 1
                    except ProcessLookupError:
                        pass      # a thread that ended meanwhile
            logger.info(f'real-time priority SCHED_FIFO {int(priority)} ({threads} threads)')
        except (OSError, AttributeError) as exc:
            logger.warn(f'realtime_priority {int(priority)} refused by the OS ({exc}); '
                        'running at normal priority')
    if cpu_affinity >= 0:
        try:
            threads = 0
            for tid in os.listdir('/proc/self/task'):
                try:
                    os.sched_setaffinity(int(tid), {cpu_affinity})
                    threads += 1
                except ProcessLookupError:
                    pass          # a thread that ended meanwhile
            logger.info(f'pinned to CPU {cpu_affinity} ({threads} threads)')
        except OSError as exc:
            logger.warn(f'cpu_affinity {cpu_affinity} refused by the OS ({exc}); not pinned')
    if lock_memory:
        if libc is not None and libc.mlockall(3) == 0:  # MCL_CURRENT | MCL_FUTURE
            logger.info('memory locked (mlockall)')
        else:
            err = ctypes.get_errno() if libc is not None else 0
            logger.warn(f'lock_memory refused by the OS ({os.strerror(err)}); memory not locked')


#: Fast DDS publication mode (environment variable of rmw_fastrtps).
PUBLICATION_MODE_VARIABLE = 'RMW_FASTRTPS_PUBLICATION_MODE'


def prefer_asynchronous_publication() -> None:
    """Have Fast DDS send this process's messages from its own thread (ASYNCHRONOUS), unless
    the environment already chooses a mode.

    A synchronous write now and then blocks on the transport for milliseconds (a reliable
    reader behind, a lock held by a DDS thread), longer than a period; asynchronous
    publication does not hold the caller (docs/performance.md). The
    middleware reads the variable when the node is created: call this before rclpy.init.
    """
    os.environ.setdefault(PUBLICATION_MODE_VARIABLE, 'ASYNCHRONOUS')

