"""``bench --load N``: N busy processes beside the loop, as a slower or busier machine.

Each is a Python process at normal priority (SCHED_OTHER, nice 0) spinning an empty
``while True: pass`` (no allocation, no system call in the loop). They are stopped when
the ``with`` block ends, normally, by an exception or by Ctrl-C/SIGTERM (which the bench
turns into KeyboardInterrupt), and each dies with the bench however it dies (kill -9
included): it arms Linux's parent-death signal (SIGKILL) for itself before it spins, and
exits at once if its starter is already gone. As with node processes
(:mod:`pneumatic_eval.processes`), the signal comes when the *thread* that started the
process ends: start the load from the main thread.
"""
import os
import select
import signal
import subprocess
import sys
from typing import List

#: The busy process's program; argv[1] is the starter's pid. It says "ready" on stdout
#: once the parent-death signal is armed, then spins.
READY = 'ready'
START_TIMEOUT_S = 30.0
BUSY_LOOP = (
    'import ctypes, os, signal, sys\n'
    'if sys.platform.startswith("linux"):\n'
    '    ctypes.CDLL(None).prctl(1, int(signal.SIGKILL), 0, 0, 0)   # PR_SET_PDEATHSIG\n'
    'if os.getppid() != int(sys.argv[1]):\n'
    '    sys.exit(0)\n'
    'try:\n'
    '    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))\n'
    '    os.setpriority(os.PRIO_PROCESS, 0, 0)\n'
    'except OSError:\n'
    '    pass\n'
    f'sys.stdout.write("{READY}")\n'
    'sys.stdout.close()\n'
    'while True:\n'
    '    pass\n'
)


class LoadError(RuntimeError):
    """A busy process did not start."""


class BusyLoad:
    """``count`` busy processes for the duration of a ``with`` block (0: none).

    :param count: number of processes (``--load N``; one per core makes a 2-core
        machine look like one with half the CPU left for the loop).
    """

    def __init__(self, count: int):
        if count < 0:
            raise ValueError(f'load must be >= 0, got {count}')
        self.count = count
        self.processes: List[subprocess.Popen] = []

    @property
    def pids(self) -> List[int]:
        return [p.pid for p in self.processes]

    def start(self) -> 'BusyLoad':
        """Start the processes (each sets itself to normal priority, whatever the bench's)
        and return once every one has armed its parent-death signal and spins.

        :raises LoadError: one exited or said nothing within START_TIMEOUT_S.
        """
        for _ in range(self.count):
            self.processes.append(subprocess.Popen(
                [sys.executable, '-c', BUSY_LOOP, str(os.getpid())],
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE))
        for process in self.processes:
            with process.stdout:
                ready = select.select([process.stdout], [], [], START_TIMEOUT_S)[0]
                said = process.stdout.read(len(READY)) if ready else b''
            if said != READY.encode():
                raise LoadError(f'--load: a busy process (pid {process.pid}) did not start: '
                                   f'exit code {process.poll()}')
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """SIGKILL every process and reap it (a busy loop has nothing to clean up)."""
        for process in self.processes:
            if process.poll() is None:
                process.send_signal(signal.SIGKILL)
        for process in self.processes:
            try:
                process.wait(timeout)
            except subprocess.TimeoutExpired:    # a process in uninterruptible sleep
                pass

    def __enter__(self) -> 'BusyLoad':
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False

