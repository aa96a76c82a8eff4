"""The study engine on a Dask cluster of separate processes: a scheduler and two workers
started with the .venv's ``dask`` command on localhost, a small study through the address,
one worker killed mid-study. Every trial's row must come back exactly once and equal the
same trial run alone in this process. Not a ROS test (no node, no DDS)."""
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pneumatic_common.params import default_files
from pneumatic_eval.study import cli, results, spec as spec_module
from pneumatic_eval.study.engine import (CHUNK_SECONDS, MAX_CHUNK, Engine, EngineError,
                                         chunk_size, run_tasks)
from pneumatic_eval.study.trial import run_trial

from engine_probe import LoggedTrial

HERE = Path(__file__).resolve().parent
DASK = Path(sys.executable).with_name('dask')
HANG_GUARD_S = 240.0             # s: only a guard against a hang, never a timing target
TRIALS = 8
SPEC = """laws: [smc]
trial: {profile: sine, duration: 0.5}
trials_per_law: %d
seed: 7
distributions:
  model.mass: {uniform: [4.0, 10.0]}
  valve.dead_zone: {uniform: [0.0, 0.3]}
  valve.transport_delay_samples: {choice: [0, 1, 2]}
""" % TRIALS


def study_tasks(tmp_path):
    path = tmp_path / 'spec.yaml'
    path.write_text(SPEC)
    spec = spec_module.load(path)
    settings, law_values = cli.settings_of(spec, default_files())
    common = results.study_hash(spec, settings)
    hashes = {law: results.law_hash(common, law, law_values[law]) for law in spec.laws}
    return cli.make_tasks(spec, settings, law_values, hashes)


def wait_for(predicate, what, timeout=HANG_GUARD_S):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out waiting for {what}')
        time.sleep(0.05)


class DaskCluster:
    """``dask scheduler`` (a free port, no dashboard) and ``dask worker --no-nanny
    --nthreads 1`` processes, each its own process; stopped on close."""

    def __init__(self, directory: Path, workers: int):
        self.directory = directory
        self.processes = []
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(HERE)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
        scheduler_file = directory / 'scheduler.json'
        scheduler_file.unlink(missing_ok=True)
        self.scheduler = self._start(
            [str(DASK), 'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
             '--dashboard-address', '127.0.0.1:0', '--scheduler-file', str(scheduler_file)],
            env, 'scheduler')
        wait_for(scheduler_file.exists, 'the scheduler file')
        import json
        wait_for(lambda: scheduler_file.stat().st_size > 0, 'the scheduler address')
        self.address = json.loads(scheduler_file.read_text())['address']
        self.workers = [self._start(
            [str(DASK), 'worker', self.address, '--nthreads', '1', '--no-nanny',
             '--no-dashboard', '--name', f'w{i}', '--death-timeout', '60'], env, f'worker{i}')
            for i in range(workers)]

    def _start(self, command, env, name):
        log = open(self.directory / f'{name}.log', 'w')
        process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL)
        log.close()
        self.processes.append(process)
        return process

    def wait_for_workers(self, n):
        from dask.distributed import Client
        with Client(self.address, timeout=HANG_GUARD_S) as client:
            client.wait_for_workers(n, timeout=HANG_GUARD_S)

    def close(self):
        for process in reversed(self.processes):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.fixture
def cluster(tmp_path):
    directory = tmp_path / 'cluster'
    directory.mkdir()
    started = DaskCluster(directory, workers=2)
    yield started
    started.close()


def same_row(a, b):
    """Equal rows: every column but the wall time, NaN equal to NaN."""
    keys = set(a) | set(b)
    keys.discard('wall_time_s')
    for key in keys:
        x, y = a.get(key), b.get(key)
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True


def test_a_worker_killed_mid_study_costs_a_rerun_never_a_lost_or_doubled_row(tmp_path,
                                                                              cluster):
    tasks = study_tasks(tmp_path)
    assert len(tasks) == TRIALS
    cluster.wait_for_workers(2)
    log = tmp_path / 'log'
    log.mkdir()
    victim = tasks[0].index
    by_pid = {p.pid: p for p in cluster.workers}
    received, killed = [], []

    def on_result(task, row):
        received.append((task.key, row))
        if not killed:        # the first result is in: kill the worker holding the victim
            wait_for((log / 'victim.pid').exists, 'the victim trial to start')
            pid = int((log / 'victim.pid').read_text())
            by_pid[pid].kill()
            by_pid[pid].wait(timeout=HANG_GUARD_S)
            killed.append(pid)

    run_tasks(LoggedTrial(str(log), victim), tasks, scheduler=cluster.address,
              on_result=on_result, progress=False)

    assert killed, 'no worker was killed'
    [dead] = killed
    assert (log / f'{victim}.{dead}.started').exists()
    assert not (log / f'{victim}.{dead}.finished').exists()
    survivor = next(pid for pid in by_pid if pid != dead)
    assert (log / f'{victim}.{survivor}.finished').exists(), 'the victim was not re-run'
    keys = [key for key, _ in received]
    assert sorted(keys) == sorted(t.key for t in tasks), 'a row lost or doubled'
    rows = dict(received)
    for task in tasks:
        alone = run_trial(task)
        assert not alone['failed'], alone['reason']
        assert same_row(rows[task.key], alone), task.key


def test_a_scheduler_nobody_listens_on_is_a_clear_error():
    import socket
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]                  # free, and nothing will listen on it
    with pytest.raises(EngineError, match=f'tcp://127.0.0.1:{port}'):
        Engine(scheduler=f'tcp://127.0.0.1:{port}', start_timeout=3.0)


CTRL_C_CHILD = """
import sys, time
from pneumatic_eval.study.engine import run_tasks
rows = open(sys.argv[1], 'a')
def on_result(task, row):
    rows.write(f'{task}\\n')
    rows.flush()
    print('result', flush=True)
try:
    run_tasks(time.sleep, [0.05] * 2000, workers=2, on_result=on_result)
except KeyboardInterrupt:
    print('study: interrupted', file=sys.stderr)
    sys.exit(130)
"""


def test_ctrl_c_to_the_process_group_stops_the_local_cluster_cleanly(tmp_path):
    """Ctrl-C reaches every process of the terminal's group, the local workers too: the
    client stops them itself, nobody prints a traceback, the rows handed over stay."""
    rows = tmp_path / 'rows.txt'
    child = subprocess.Popen([sys.executable, '-c', CTRL_C_CHILD, str(rows)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        assert child.stdout.readline() == 'result\n'      # the cluster is up and working
        os.killpg(child.pid, signal.SIGINT)
        _, err = child.communicate(timeout=HANG_GUARD_S)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
    assert child.returncode == 130, err
    assert 'Traceback' not in err, err
    assert err.rstrip().endswith('study: interrupted'), err
    assert len(rows.read_text().splitlines()) >= 1

    def group_gone():
        try:
            os.killpg(child.pid, 0)
        except ProcessLookupError:
            return True
        return False
    wait_for(group_gone, 'the workers to exit')


def test_chunks_hold_about_chunk_seconds_of_work_and_shrink_towards_the_end():
    assert chunk_size([], remaining=1000, threads=2) == 1             # nothing measured yet
    assert chunk_size([0.01] * 5, remaining=10_000, threads=2) == round(CHUNK_SECONDS / 0.01)
    assert chunk_size([0.01, 0.01, 5.0], remaining=10_000, threads=2) == round(
        CHUNK_SECONDS / 0.01)                                         # the median, not a compile
    assert chunk_size([1e-6], remaining=10 ** 6, threads=2) == MAX_CHUNK
    assert chunk_size([0.001], remaining=40, threads=2) == 5          # 4 more chunks per thread
    assert chunk_size([10.0], remaining=3, threads=2) == 1
