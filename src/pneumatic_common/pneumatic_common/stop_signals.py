"""SIGINT and SIGTERM as a request to stop, never an interruption (ROS-free).

Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread is (in a
callback, half-way through a publish or a bag write), and rclpy's handlers shut the
context down from another thread at once, so that the next publish of a running callback
or loop fails (``RCLError: publisher's context is invalid``). :func:`take_over` replaces
both: a signal only marks the stop as requested and calls the registered wakers (which
wake an executor's wait); the program's loop sees :attr:`StopRequest.requested` between
two steps and ends, and the clean-up runs in order with everything still valid. Further
signals while it runs change nothing, so a second Ctrl-C cannot cut the clean-up short.

A signal ignored when the process started (SIG_IGN, as a shell sets SIGINT for a
background job) stays ignored, as Python itself does for SIGINT.
"""
import ctypes
import faulthandler
import os
import signal
import sys
import threading
from typing import Callable, Optional

_PR_SET_PDEATHSIG = 1

#: The signals that request a stop.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Prints every thread's Python stack to stderr (faulthandler), from take_over on.
DUMP_SIGNAL = signal.SIGUSR1


def _call(wake: Callable[[], None]) -> None:
    """``wake()``; an error in one waker is reported in one line and the others still run."""
    try:
        wake()
    except Exception as exc:  # noqa: BLE001 - a waker must not end the stop
        print(f'[WARN] stop_signals: a waker failed: {exc!r}', file=sys.stderr, flush=True)


class StopRequest:
    """Whether a stop was requested, and who to wake when it is."""

    def __init__(self) -> None:
        self.signal = None           # the first stop signal received, or None
        self._wakers = []
        self._lock = threading.Lock()
        self._woken = False

    @property
    def requested(self) -> bool:
        """True once a stop signal came (or :meth:`request` was called)."""
        return self.signal is not None

    def _mark(self, signum):
        # Called in the main thread from the Python-level handler: plain assignments
        # only (no lock: the handler may run while the main thread holds one).
        if self.signal is None:
            self.signal = signum

    def request(self, signum: int = signal.SIGTERM) -> None:
        """Request the stop (as a signal does) and call every waker once; thread-safe,
        not for a signal handler."""
        self._mark(signum)
        with self._lock:
            if self._woken:
                return
            self._woken = True
            wakers = list(self._wakers)
            for wake in wakers:
                _call(wake)

    def add_waker(self, wake: Callable[[], None]) -> None:
        """Call ``wake()`` (from another thread) when the stop is requested; at once if it
        already was."""
        with self._lock:
            self._wakers.append(wake)
            if not self._woken:
                return
        _call(wake)

    def remove_waker(self, wake: Callable[[], None]) -> None:
        """No call of ``wake`` happens after this returns (call it before destroying what
        ``wake`` touches)."""
        with self._lock:
            if wake in self._wakers:
                self._wakers.remove(wake)


_request = None


def take_over() -> StopRequest:
    """Handle SIGINT and SIGTERM from now on as stop requests; returns the process's one
    :class:`StopRequest` (a second call returns the same). Main thread only.

    Python runs a signal's handler in the main thread, and only between two bytecodes, so
    not while that thread waits in C (an executor's wait). The handler is therefore also
    woken through ``signal.set_wakeup_fd``: a daemon thread reads the signal number and
    calls :meth:`StopRequest.request`, whose wakers end such a wait. A process started by
    ``pneumatic_eval.processes`` also stops when its starter dies (:func:`arm_parent_death`).
    SIGUSR1 prints every thread's Python stack to stderr (``faulthandler``), for a node that
    does not stop or does not answer.
    """
    global _request
    if _request is not None:
        return _request
    faulthandler.register(DUMP_SIGNAL, all_threads=True)
    request = StopRequest()
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    taken = [s for s in STOP_SIGNALS if signal.getsignal(s) is not signal.SIG_IGN]
    for signum in taken:
        signal.signal(signum, lambda signum, _frame: request._mark(signum))
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)

    def watch():
        while True:
            data = os.read(read_fd, 64)
            for signum in data:
                if signum in taken:
                    request.request(signal.Signals(signum))

    threading.Thread(target=watch, name='stop_signals', daemon=True).start()
    _request = request
    arm_parent_death(request)
    return request


#: The environment variable by which a starter (pneumatic_eval.processes) asks its child to
#: stop when the starter dies: the starter's pid.
PARENT_PID_VARIABLE = 'PNEUMATIC_PARENT_PID'


def die_with_parent(signum: int = signal.SIGTERM) -> bool:
    """If :data:`PARENT_PID_VARIABLE` is set (and consumed: not passed on): have Linux send
    ``signum`` to this process when the thread that started it dies (PR_SET_PDEATHSIG).
    Returns False when the parent named there is already gone (the signal will not come)."""
    value = os.environ.pop(PARENT_PID_VARIABLE, None)
    if not value or not value.isdigit():
        return True
    if sys.platform.startswith('linux'):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
    return os.getppid() == int(value)


def arm_parent_death(request: StopRequest) -> None:
    """SIGTERM, so a stop request, when the process's starter dies (:func:`die_with_parent`);
    a stop request at once if it is already gone."""
    if not die_with_parent(signal.SIGTERM):
        request.request(signal.SIGTERM)


def stop_request() -> Optional[StopRequest]:
    """The process's StopRequest once :func:`take_over` ran, else None."""
    return _request
