"""The study engine: independent tasks on a Dask cluster, results back in this process.

    run_tasks(fn, tasks, on_result=write_row)                  # a local cluster, one worker per core
    run_tasks(fn, tasks, scheduler='tcp://HOST:8786', on_result=write_row)   # an existing cluster

``fn(task) -> row`` runs on the workers (``fn`` must be importable there, ``task`` and the row
picklable); ``on_result(task, row)`` runs here, once per task, in the order tasks complete, so
the caller writes each row exactly once. Tasks go out in chunks of several tasks (one Dask task
each: Dask's per-task overhead is milliseconds, a compiled trial is too) sized to about
:data:`CHUNK_SECONDS` of work from the durations measured so far, with a bounded number of
chunks in flight, so memory stays small for any number of tasks. A worker that dies costs a re-run
of the chunks it held (Dask reschedules them; a chunk that killed
``distributed.scheduler.allowed-failures`` workers stops the run with :class:`EngineError`).
Ctrl-C cancels what is in flight, stops the local cluster and re-raises KeyboardInterrupt: the
rows already handed to ``on_result`` stay.
"""
import contextlib
import importlib
import logging
import math
import os
import signal
import sys
import time
from typing import Any, Callable, Iterable, Optional, Sequence

CHUNK_SECONDS = 0.5               # s of work per Dask task, from the measured task durations
MAX_CHUNK = 256                   # tasks per Dask task at most
CHUNKS_PER_THREAD = 2             # chunks in flight per worker thread
TAIL_CHUNKS_PER_THREAD = 4        # the last tasks go in chunks small enough to balance the end
START_TIMEOUT_S = 120.0           # s to start the local cluster or see a worker of a remote one
CONNECT_TIMEOUT_S = 30.0          # s to reach a remote scheduler
#: The local workers' Dask settings: no statistical profiler (it samples the running thread
#: every 10 ms), and glibc's heap trimmed only past 128 MiB instead of Dask's 64 KiB (every
#: trial frees its arrays; trimming at 64 KiB made a trial 15-25 % slower in a worker than
#: in the study's process: docs/performance.md).
WORKER_CONFIG = {'distributed.worker.profile.enabled': False,
                 'distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_': 128 * 2 ** 20}
NUMBA_THREADS = '1'               # one thread per worker process: the process is the unit


class EngineError(RuntimeError):
    """The cluster cannot be used, or a task failed (the message names it)."""


def _run_chunk(fn: Callable[[Any], Any], chunk: Sequence[Any]) -> list:
    """On a worker: [(row, seconds)] of ``fn`` over the chunk's tasks, in order."""
    out = []
    for task in chunk:
        started = time.perf_counter()
        row = fn(task)
        out.append((row, time.perf_counter() - started))
    return out


def dask_setup(worker) -> None:
    """Worker preload (``preload=['pneumatic_eval.study.engine']``): SIGINT ignored."""
    with contextlib.suppress(ValueError):          # not the main thread: nothing to do
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored in this process meanwhile (main thread only; elsewhere a no-op)."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _quiet_logs(level: int = logging.CRITICAL):
    """Dask's own loggers at ``level`` while the engine runs (worker loss, reconnection
    attempts, shutdown chatter): what stops a run reaches the caller as EngineError."""
    # tornado.application: Dask's loop thread logs there what a Ctrl-C that lands inside
    # one of the client's blocking calls leaves behind (a traceback of its own cancel).
    names = ('distributed', 'distributed.client', 'distributed.scheduler',
             'distributed.nanny', 'distributed.worker', 'distributed.core',
             'tornado.application')
    loggers = [logging.getLogger(n) for n in names]
    before = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(level)
    try:
        yield
    finally:
        for lg, lvl in zip(loggers, before):
            lg.setLevel(lvl)


class Engine:
    """A Dask client on a local cluster (``workers`` processes, default one per core, one
    thread each, no dashboard) or on the cluster at ``scheduler`` ('tcp://HOST:8786').
    Use as a context manager; :attr:`startup_seconds` is the wall time to get a worker."""

    def __init__(self, workers: Optional[int] = None, scheduler: Optional[str] = None,
                 start_timeout: float = START_TIMEOUT_S):
        if workers is not None and workers < 1:
            raise EngineError(f'workers must be >= 1, got {workers}')
        self.scheduler = scheduler
        self.cluster = None
        self.client = None
        importlib.import_module('distributed')      # it sets its log levels on import
        self._quiet = _quiet_logs()
        self._quiet.__enter__()
        started = time.perf_counter()
        try:
            # Ctrl-C reaches the whole process group; the workers must not die (and print)
            # on their own: the client stops them. They inherit an ignored SIGINT from here
            # (a Ctrl-C during these seconds of start-up is lost), and dask_setup ignores it
            # in a worker its nanny restarts later.
            with _sigint_ignored():
                self._start(workers, scheduler, start_timeout)
        except BaseException:
            self.close()
            raise
        self.startup_seconds = time.perf_counter() - started

    def _start(self, workers, scheduler, timeout):
        import dask
        from dask.distributed import Client, LocalCluster
        if scheduler is None:
            n = workers or os.cpu_count() or 1
            os.environ.setdefault('NUMBA_NUM_THREADS', NUMBA_THREADS)
            # No dashboard; the scheduler's HTTP server (health checks) on a free port.
            with dask.config.set(WORKER_CONFIG):
                self.cluster = LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=logging.ERROR,
                    scheduler_kwargs={'dashboard': False, 'dashboard_address': '127.0.0.1:0'},
                    worker_dashboard_address=None, preload=[__name__])
            self.client = Client(self.cluster, timeout=timeout)
        else:
            try:
                self.client = Client(scheduler, timeout=min(timeout, CONNECT_TIMEOUT_S))
            except (OSError, TimeoutError) as exc:
                raise EngineError(f'cannot connect to the Dask scheduler at {scheduler}: '
                                  f'{exc}') from None
            try:
                self.client.wait_for_workers(1, timeout=timeout)
            except TimeoutError:
                raise EngineError(f'no Dask worker joined {scheduler} within {timeout:g} s '
                                  '(start one: dask worker ' + scheduler + ')') from None

    # -- the cluster ------------------------------------------------------------------------

    def threads(self) -> int:
        """Worker threads in the cluster now (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def close(self) -> None:
        """Close the client, and the local cluster if this engine started it."""
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close()
            self.client = None
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()
            self.cluster = None
        if self._quiet is not None:
            self._quiet.__exit__(None, None, None)
            self._quiet = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def warm_up(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> list:
        """Run ``tasks`` on every worker now connected (numba compiles, or loads its cache,
        once per process); returns each worker's wall time (s)."""
        futures = [self.client.submit(_run_chunk, fn, list(tasks), workers=[address],
                                      allow_other_workers=False, pure=False)
                   for address in self.client.nthreads()]
        return [sum(s for _, s in _chunk_result(f, fn, list(tasks))) for f in futures]

    # -- running ----------------------------------------------------------------------------

    def run(self, fn: Callable[[Any], Any], tasks: Iterable[Any],
            on_result: Callable[[Any, Any], None], progress: bool = True,
            unit: str = 'trial') -> dict:
        """``on_result(task, fn(task))`` here for every task, exactly once, as they complete.
        Returns {tasks, chunks, seconds, task_seconds}: task_seconds is the sum of the tasks'
        own durations on the workers (s)."""
        from dask.distributed import as_completed
        tasks = list(tasks)
        pending = list(range(len(tasks)))[::-1]          # indices; pop() takes the next
        done = [False] * len(tasks)
        durations = []                                    # s per task, the latest chunks
        in_flight = {}                                    # future -> task indices
        stats = {'tasks': len(tasks), 'chunks': 0, 'seconds': 0.0, 'task_seconds': 0.0}
        started = time.perf_counter()
        bar = _progress_bar(len(tasks), progress, unit)
        threads, threads_checked = self.threads(), time.monotonic()
        completed = as_completed()
        try:
            while pending or in_flight:
                if time.monotonic() - threads_checked > 2.0:
                    threads, threads_checked = self.threads(), time.monotonic()
                while pending and len(in_flight) < CHUNKS_PER_THREAD * threads:
                    size = chunk_size(durations, len(pending), threads)
                    indices = [pending.pop() for _ in range(min(size, len(pending)))]
                    future = self.client.submit(_run_chunk, fn, [tasks[i] for i in indices],
                                                pure=False)
                    in_flight[future] = indices
                    completed.add(future)
                    stats['chunks'] += 1
                future = next(completed)
                indices = in_flight.pop(future)
                rows = _chunk_result(future, fn, [tasks[i] for i in indices])
                future.release()
                for i, (row, seconds) in zip(indices, rows):
                    durations.append(seconds)
                    stats['task_seconds'] += seconds
                    if done[i]:
                        continue                          # a chunk is reported once; defensive
                    done[i] = True
                    on_result(tasks[i], row)
                    bar.update(1)
                del durations[:-64]
        except BaseException:
            for future in in_flight:
                future.cancel()
            raise
        finally:
            bar.close()
            stats['seconds'] = time.perf_counter() - started
        return stats

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> list:
        """[fn(item) for item in items] on the cluster, in order (scipy's ``workers=``)."""
        items = list(items)
        results = [None] * len(items)
        self.run(_Second(fn), list(enumerate(items)),
                 lambda pair, row: results.__setitem__(pair[0], row), progress=False)
        return results


class _Second:
    """fn of a pair's second element (picklable when ``fn`` is)."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, pair):
        return self.fn(pair[1])


def chunk_size(durations: Sequence[float], remaining: int, threads: int) -> int:
    """Tasks in the next chunk: about CHUNK_SECONDS of work at the median measured task
    duration (1 until one is measured), at most MAX_CHUNK, and small enough near the end that
    every thread gets TAIL_CHUNKS_PER_THREAD more chunks."""
    if not durations:
        return 1
    ordered = sorted(durations)
    median = ordered[len(ordered) // 2]
    by_time = int(CHUNK_SECONDS / median) if median > 0 else MAX_CHUNK
    by_tail = math.ceil(remaining / (threads * TAIL_CHUNKS_PER_THREAD))
    return max(1, min(by_time, by_tail, MAX_CHUNK))


def _chunk_result(future, fn, chunk):
    """The chunk's [(row, seconds)], or EngineError naming the task (first of the chunk
    when the cause is a lost worker)."""
    from distributed.scheduler import KilledWorker
    try:
        return future.result()
    except KilledWorker:
        raise EngineError(f'the workers running {chunk[0]!r} (and {len(chunk) - 1} more '
                          f'tasks with it) died repeatedly; stopped') from None
    except Exception as exc:
        name = getattr(fn, '__name__', repr(fn))
        raise EngineError(f'{name} failed in a chunk starting with {chunk[0]!r}: '
                          f'{type(exc).__name__}: {exc}') from exc


def _progress_bar(total, progress, unit, desc=None):
    """tqdm on stderr: done / total, rate and ETA."""
    from tqdm import tqdm
    return tqdm(total=total, unit=unit, file=sys.stderr, disable=not progress, desc=desc,
                mininterval=0.5, smoothing=0.1, dynamic_ncols=True)


def run_tasks(fn: Callable[[Any], Any], tasks: Iterable[Any], *, workers: Optional[int] = None,
              scheduler: Optional[str] = None, on_result: Callable[[Any, Any], None],
              progress: bool = True, warm_up: Sequence[int] = ()) -> None:
    """Run ``fn`` over ``tasks`` on a local cluster of ``workers`` processes (default one per
    core) or on the Dask cluster at ``scheduler``, handing each ``(task, row)`` to
    ``on_result`` here exactly once (see the module's docstring). Raises EngineError (a task
    failed, or no cluster) or KeyboardInterrupt (Ctrl-C, after a clean shutdown).

    ``warm_up``: indices of tasks run first in this process, before a local cluster starts
    (their rows handed over like the others): one task of each compiled loop fills numba's
    disk cache once, which the local workers then load instead of each compiling it.
    Ignored with ``scheduler`` (remote workers do not share this machine's cache)."""
    tasks = list(tasks)
    if not tasks:
        return
    first = [] if scheduler else sorted(set(warm_up))
    bar = _progress_bar(len(first), progress and bool(first), 'trial', 'warm-up, here')
    try:
        for i in first:
            on_result(tasks[i], fn(tasks[i]))
            bar.update(1)
    finally:
        bar.close()
    skip = set(first)
    rest = [t for i, t in enumerate(tasks) if i not in skip]
    if not rest:
        return
    with Engine(workers=workers, scheduler=scheduler) as engine:
        engine.run(fn, rest, on_result, progress=progress)
