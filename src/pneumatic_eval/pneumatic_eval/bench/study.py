"""bench's ``study`` part: the compiled trial's rate on one core, and the Dask engine's
start-up and speed-up from 1 to 2 workers on the same task list (docs/performance.md).

The tasks are the first ``trials`` of the default study (config/study.yaml: its laws, trial,
draws), made as ``ros2 run pneumatic_eval study`` makes them. Each phase is timed apart:
the first trial of each law in a process compiles the loop or loads it from numba's disk
cache ("warm-up"); the rates are measured after it.
"""
import time
from pathlib import Path

from pneumatic_common.params import config_dir, default_files

DEFAULT_TRIALS = 600              # tasks of the speed-up list (of every law in turn)
IN_PROCESS_TRIALS = 150           # tasks timed in this process (trials per second per core)
SPEEDUP_WORKERS = (1, 2)


def study_tasks(spec_path=None, limit=None):
    """The study's tasks (``spec_path`` default config/study.yaml), the first ``limit``."""
    from ..study import cli, results, spec as spec_module
    spec = spec_module.load(Path(spec_path) if spec_path else config_dir() / 'study.yaml')
    settings, law_values = cli.settings_of(spec, default_files())
    common = results.study_hash(spec, settings)
    hashes = {law: results.law_hash(common, law, law_values[law]) for law in spec.laws}
    tasks = cli.make_tasks(spec, settings, law_values, hashes)
    return tasks[:limit] if limit else tasks


def first_of_each_law(tasks):
    """One task per law (the first), in order: what a process's warm-up runs."""
    seen, out = set(), []
    for task in tasks:
        if task.law not in seen:
            seen.add(task.law)
            out.append(task)
    return out


def rate_in_process(tasks):
    """{warm_up_s, trials, wall_s, cpu_s, trials_per_s, trials_per_cpu_s, failed,
    simulated_s_per_wall_s}: ``tasks`` run here after one warm-up trial of each law."""
    from ..study.trial import run_trial
    started = time.perf_counter()
    for task in first_of_each_law(tasks):
        run_trial(task)
    warm = time.perf_counter() - started
    started, cpu_started = time.perf_counter(), time.process_time()
    failed = sum(bool(run_trial(task)['failed']) for task in tasks)
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    simulated = sum(task.settings.duration for task in tasks)
    return {'warm_up_s': warm, 'trials': len(tasks), 'wall_s': wall, 'cpu_s': cpu,
            'trials_per_s': len(tasks) / wall, 'trials_per_cpu_s': len(tasks) / cpu,
            'simulated_s_per_wall_s': simulated / wall, 'failed': failed}


def rate_on_dask(tasks, workers):
    """{workers, startup_s, warm_up_s, wall_s, trials_per_s, chunks, close_s, worker_cpu_s,
    cores_used}: a local cluster of ``workers`` started, every worker warmed up (one trial
    of each law), then ``tasks`` run through :meth:`Engine.run`. ``cores_used``: the
    workers' CPU s per wall s of the run (below ``workers``: the machine gave them less)."""
    from ..study.engine import Engine
    from ..study.trial import run_trial
    with Engine(workers=workers) as engine:
        figures = {'workers': workers, 'startup_s': engine.startup_seconds}
        figures['warm_up_s'] = max(engine.warm_up(run_trial, first_of_each_law(tasks)))
        count = [0]
        cpu_before = engine.client.run(time.process_time)
        stats = engine.run(run_trial, tasks, lambda task, row: count.__setitem__(0, count[0] + 1),
                           progress=False)
        cpu_after = engine.client.run(time.process_time)
        closing = time.perf_counter()
    figures.update(wall_s=stats['seconds'], trials_per_s=count[0] / stats['seconds'],
                   chunks=stats['chunks'], close_s=time.perf_counter() - closing,
                   worker_cpu_s=sum(cpu_after[a] - cpu_before[a] for a in cpu_after
                                    if a in cpu_before))
    figures['cores_used'] = figures['worker_cpu_s'] / stats['seconds']
    return figures


def run_study_bench(trials=DEFAULT_TRIALS, in_process=IN_PROCESS_TRIALS, spec_path=None):
    """The ``study`` part's figures (docs/performance.md names each)."""
    tasks = study_tasks(spec_path, max(trials, in_process))
    figures = {'trials': min(trials, len(tasks)),
               'laws': sorted({t.law for t in tasks}),
               'trial_duration_s': tasks[0].settings.duration,
               'in_process': rate_in_process(tasks[:in_process])}
    figures['dask'] = {str(n): rate_on_dask(tasks[:trials], n) for n in SPEEDUP_WORKERS}
    one, two = (figures['dask'][str(n)] for n in SPEEDUP_WORKERS)
    figures['speedup'] = two['trials_per_s'] / one['trials_per_s']
    figures['engine_efficiency'] = one['trials_per_s'] / figures['in_process']['trials_per_s']
    return figures


def format_lines(f):
    """The part's lines of bench's table."""
    p = f['in_process']
    lines = [f'study ({f["trials"]} trials of config/study.yaml: {", ".join(f["laws"])}, '
             f'{f["trial_duration_s"]:g} s each):',
             f'  one core, in process: {p["trials_per_s"]:.1f} trials/s '
             f'({p["trials_per_cpu_s"]:.1f} per CPU s, {p["simulated_s_per_wall_s"]:.0f}x real '
             f'time; {p["trials"]} trials in {p["wall_s"]:.2f} s after a {p["warm_up_s"]:.1f} s '
             f'warm-up; {p["failed"]} failed)']
    for n, d in f['dask'].items():
        lines.append(f'  Dask, {n} worker{"s" if n != "1" else ""}: {d["trials_per_s"]:.1f} '
                     f'trials/s ({d["wall_s"]:.2f} s, {d["chunks"]} chunks, '
                     f'{d["cores_used"]:.2f} cores used); start-up '
                     f'{d["startup_s"]:.1f} s, warm-up {d["warm_up_s"]:.1f} s, close '
                     f'{d["close_s"]:.1f} s')
    lines.append(f'  speed-up 1 -> 2 workers: {f["speedup"]:.2f}x (target >= 1.7x); 1 worker '
                 f'= {f["engine_efficiency"]:.2f} of the in-process rate')
    return lines
