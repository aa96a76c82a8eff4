"""bench's study part: its figures as text (no timing is asserted: make bench prints them)."""
from pneumatic_eval.bench import report as bench_report, study as bench_study


def figures():
    return {'trials': 240, 'laws': ['fl', 'pid', 'smc'], 'trial_duration_s': 5.0,
            'in_process': {'warm_up_s': 1.25, 'trials': 60, 'wall_s': 0.5, 'cpu_s': 0.48,
                           'trials_per_s': 120.0, 'trials_per_cpu_s': 125.0,
                           'simulated_s_per_wall_s': 600.0, 'failed': 3},
            'dask': {'1': {'workers': 1, 'startup_s': 2.5, 'warm_up_s': 0.75, 'wall_s': 2.4,
                           'trials_per_s': 100.0, 'chunks': 20, 'close_s': 0.5,
                           'worker_cpu_s': 2.3, 'cores_used': 0.96},
                     '2': {'workers': 2, 'startup_s': 3.0, 'warm_up_s': 0.8, 'wall_s': 1.3,
                           'trials_per_s': 184.6, 'chunks': 37, 'close_s': 0.6,
                           'worker_cpu_s': 2.4, 'cores_used': 1.85}},
            'speedup': 1.846, 'engine_efficiency': 100.0 / 120.0}


def test_the_study_lines_give_each_rate_start_up_and_the_speedup():
    lines = bench_study.format_lines(figures())
    assert lines[0] == 'study (240 trials of config/study.yaml: fl, pid, smc, 5 s each):'
    assert lines[1] == ('  one core, in process: 120.0 trials/s (125.0 per CPU s, 600x real '
                        'time; 60 trials in 0.50 s after a 1.2 s warm-up; 3 failed)')
    assert lines[2] == ('  Dask, 1 worker: 100.0 trials/s (2.40 s, 20 chunks, 0.96 cores used); '
                        'start-up 2.5 s, warm-up 0.8 s, close 0.5 s')
    assert lines[3].startswith('  Dask, 2 workers: 184.6 trials/s (1.30 s, 37 chunks, 1.85 cores')
    assert lines[4] == ('  speed-up 1 -> 2 workers: 1.85x (target >= 1.7x); 1 worker = 0.83 '
                        'of the in-process rate')


def test_the_bench_table_carries_the_study_lines():
    table = bench_report.format_table({
        'study': figures(), 'targets': [],
        'machine': {'cpus': 2, 'load_average_start': 0.1, 'load_average_end': 0.2}})
    assert '  speed-up 1 -> 2 workers: 1.85x (target >= 1.7x)' in table
    assert table.index('study (240 trials') < table.index('targets:')


def test_one_task_per_law_warms_a_process_up():
    class Task:
        def __init__(self, law, index):
            self.law, self.index = law, index
    tasks = [Task(law, i) for i in range(3) for law in ('pid', 'fl', 'smc')]
    assert [(t.law, t.index) for t in bench_study.first_of_each_law(tasks)] == [
        ('pid', 0), ('fl', 0), ('smc', 0)]
