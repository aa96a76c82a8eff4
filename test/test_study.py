"""The robustness study (pneumatic_eval.study, docs/robustness.md) without a Dask cluster:
the spec's errors, the draws, one trial, the results directory, the summary statistics, and
a tiny study through the CLI in this process (--workers 0)."""
import json
import math

import numpy as np
import pyarrow as pa
import pytest
import yaml

from pneumatic_common.params import default_files
from pneumatic_eval.study import cli, draws, results, spec as spec_module, summary, trial

#: A small valid spec document; tests change what they need.
BASE = {
    'laws': ['pid', 'smc'],
    'trial': {'profile': 'sine', 'duration': 0.12, 'steady_state_after': 0.05},
    'trials_per_law': 3,
    'seed': 7,
    'distributions': {
        'model.mass': {'uniform': [4.0, 10.0]},
        'model.viscous_friction': {'uniform': [0.7, 1.3], 'relative': True},
        'valve.transport_delay_samples': {'choice': [0, 1, 2]},
    },
}


def document(**changes):
    doc = json.loads(json.dumps(BASE))
    doc.update(changes)
    return doc


def parsed(**changes):
    return spec_module.parse(document(**changes))


def write_spec(path, **changes):
    path.write_text(yaml.safe_dump(document(**changes)))
    return path


@pytest.mark.parametrize('changes, key, words', [
    ({'colour': 1}, 'colour', 'unknown key'),
    ({'laws': ['pid', 'nosuchlaw']}, 'laws', 'no such law nosuchlaw'),
    ({'seed': -1}, 'seed', 'integer >= 0'),
    ({'trials_per_law': 0}, 'trials_per_law', 'integer >= 1'),
    ({'law_model': 'exact'}, 'law_model', 'nominal, true, both'),
    ({'trial': {'profile': 'sine'}}, 'trial.duration', 'missing'),
    ({'trial': {'duration': 1.0, 'speed': 2}}, 'trial.speed', 'unknown'),
    ({'distributions': {'p': {'uniform': [0, 1]}}}, 'distributions.p',
     'not a parameter of the plant'),
    ({'distributions': {'model.mass': {'uniform': [10, 4]}}}, 'distributions.model.mass.uniform',
     'lo <= hi'),
    ({'distributions': {'model.mass': {'uniform': [4, 10], 'normal': [5, 1]}}},
     'distributions.model.mass', 'exactly one of'),
    ({'distributions': {'model.mass': {'lognormal': [0, 0.1]}}},
     'distributions.model.mass.lognormal', 'median > 0'),
    ({'distributions': {'valve.transport_delay_samples': {'uniform': [0, 2]}}},
     'distributions.valve.transport_delay_samples', 'integer parameter'),
    ({'distributions': {'model.mass': {'grid': [4, 4]}}}, 'distributions.model.mass.grid',
     'repeats'),
    ({'failure': {'max_steady_error': 0}}, 'failure.max_steady_error', '> 0'),
])
def test_a_bad_spec_is_one_line_naming_the_key(changes, key, words):
    with pytest.raises(spec_module.SpecError) as error:
        parsed(**changes)
    message = str(error.value)
    assert f'key "{key}"' in message and words in message
    assert '\n' not in message


def test_the_cli_exits_2_on_a_bad_spec_without_a_traceback(tmp_path, capsys):
    bad = write_spec(tmp_path / 'bad.yaml', distributions={'model.mass': {'uniform': [1]}})
    assert cli.main([str(bad), '--out', str(tmp_path / 'out'), '--workers', '0']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'distributions.model.mass.uniform' in err
    assert not (tmp_path / 'out').exists()


NOMINAL = {'model.mass': 5.8, 'model.viscous_friction': 240.0,
           'valve.transport_delay_samples': 0}


def test_draws_are_reproducible_and_independent_of_order_and_of_other_parameters():
    spec = parsed()
    forward = [draws.draw(spec, i, NOMINAL) for i in range(20)]
    backward = [draws.draw(spec, i, NOMINAL) for i in reversed(range(20))][::-1]
    assert forward == backward
    assert forward != [draws.draw(parsed(seed=8), i, NOMINAL) for i in range(20)]
    assert all(4.0 <= d['model.mass'] <= 10.0 and 168.0 <= d['model.viscous_friction'] <= 312.0
               and d['valve.transport_delay_samples'] in (0, 1, 2) for d in forward)
    assert all(isinstance(d['valve.transport_delay_samples'], int) for d in forward)
    # a distribution added leaves the others' draws as they were
    more = document()
    more['distributions']['model.coulomb_friction'] = {'uniform': [0.0, 40.0]}
    extended = [draws.draw(spec_module.parse(more), i, NOMINAL) for i in range(20)]
    assert [{k: v for k, v in d.items() if k != 'model.coulomb_friction'}
            for d in extended] == forward
    # the i-th child of SeedSequence(seed).spawn, as documented
    assert (draws.trial_sequence(7, 5).generate_state(4)
            == np.random.SeedSequence(7).spawn(6)[5].generate_state(4)).all()


def test_a_grid_is_a_full_factorial_cycled_over_the_trials():
    spec = parsed(distributions={'model.mass': {'grid': [4.0, 8.0]},
                                 'model.coulomb_friction': {'grid': [0.0, 10.0, 20.0]}})
    cells = [(d['model.coulomb_friction'], d['model.mass'])
             for d in (draws.draw(spec, i, NOMINAL) for i in range(12))]
    # names in order (coulomb_friction before mass), the last varying fastest
    first = [(c, m) for c in (0.0, 10.0, 20.0) for m in (4.0, 8.0)]
    assert cells == first + first


@pytest.fixture(scope='module')
def study_parts():
    spec = parsed(law_model='both')
    settings, law_values = cli.settings_of(spec, default_files())
    common = results.study_hash(spec, settings)
    hashes = {law: results.law_hash(common, law, law_values[law]) for law in spec.laws}
    return spec, settings, law_values, hashes


def test_every_law_and_mode_gets_the_same_plant_for_a_trial(study_parts):
    spec, settings, law_values, hashes = study_parts
    tasks = cli.make_tasks(spec, settings, law_values, hashes)
    assert len(tasks) == 3 * 2 * 2
    by_index = {}
    for task in tasks:
        by_index.setdefault(task.index, set()).add((task.draw, task.noise_seed))
    assert all(len(v) == 1 for v in by_index.values())
    assert len({next(iter(v)) for v in by_index.values()}) == 3


def _task(study_parts, index=0, law='pid', mode='nominal', **settings_changes):
    spec, settings, law_values, hashes = study_parts
    tasks = cli.make_tasks(spec, settings, law_values, hashes)
    task = next(t for t in tasks if t.key == (law, mode, index))
    if settings_changes:
        import dataclasses
        task = dataclasses.replace(task, settings=dataclasses.replace(settings,
                                                                      **settings_changes))
    return task


def test_a_trial_is_one_reproducible_row(study_parts):
    task = _task(study_parts, index=1, law='smc')
    row = trial.run_trial(task)
    again = trial.run_trial(task)
    assert not row['failed'], row['reason']
    for name in trial.METRIC_COLUMNS + ('saturation_share',):
        assert math.isfinite(row[name]) and row[name] == again[name]
    assert row['draw.model.mass'] == dict(task.draw)['model.mass']
    assert (row['law'], row['mode'], row['trial']) == task.key
    assert set(row) == {n for n, _ in trial.ROW_COLUMNS} | {
        'draw.' + n for n, _ in task.draw}


def test_the_force_ratio_of_the_nominal_plant_on_the_paper_sine():
    from pneumatic_common.params import load_parameters
    from pneumatic_controllers.profiles import Sine
    from pneumatic_plant.model import AxisParameters
    plant = AxisParameters.from_parameters(load_parameters('plant_node'))
    settings = trial.TrialSettings((), 5.0, 1e-3, 1.0, (), 0.05, 1e-4)
    # y_d = a sin(w t): M ddy + B dy peaks at a w sqrt(B^2 + (M w)^2); F_max = A (p_s - p_atm)
    a, w = 0.15, 2 * math.pi
    need = a * w * math.hypot(plant.viscous_friction, plant.mass * w)
    available = plant.piston_area_1 * (plant.supply_pressure - plant.atmospheric_pressure)
    assert trial.force_ratio(plant, Sine(a, 1.0, 0.25), settings) == pytest.approx(
        need / available, rel=1e-3)


def test_an_invalid_draw_is_a_failed_trial_with_the_reason(study_parts):
    import dataclasses
    task = dataclasses.replace(_task(study_parts), draw=(('model.mass', -1.0),))
    row = trial.run_trial(task)
    assert row['failed'] and row['failure'] == 'invalid_parameters'
    assert 'model.mass' in row['reason'] and '-1.0' in row['reason']


def test_a_steady_error_beyond_the_bound_fails_the_trial(study_parts):
    row = trial.run_trial(_task(study_parts, max_steady_error=1e-9))
    assert row['failed'] and row['failure'] == 'error_bound'
    assert 'steady max |e|' in row['reason']


def _rows(directory):
    table = results.read_rows(directory)
    return [] if table is None else list(zip(*(table.column(c).to_pylist()
                                               for c in ('law', 'mode', 'trial'))))


def test_a_study_resumes_running_only_the_missing_trials(tmp_path, monkeypatch, capsys):
    ran = []

    def counting(task):
        ran.append(task.key)
        return trial.run_trial(task)

    monkeypatch.setattr(cli, 'run_trial', counting)
    out = tmp_path / 'out'
    small = write_spec(tmp_path / 'spec.yaml', trials_per_law=2, laws=['pid'])
    args = [str(small), '--out', str(out), '--workers', '0', '--no-figures']
    assert cli.main(args[:-1]) == 0
    assert sorted(ran) == [('pid', 'nominal', 0), ('pid', 'nominal', 1)]
    assert {p.name for p in (out / 'figures').iterdir()} == {
        'distributions.png', 'parameters.png', 'worst_pid_nominal.png'}
    assert 'the re-run' not in capsys.readouterr().err    # the re-run reproduced its row
    parts = sorted(p.name for p in results.part_files(out))
    ran.clear()
    assert cli.main(args) == 0          # nothing missing: nothing runs, nothing is written
    assert ran == [] and sorted(p.name for p in results.part_files(out)) == parts
    ran.clear()
    write_spec(small, trials_per_law=3, laws=['pid'])
    assert cli.main(args) == 0
    assert ran == [('pid', 'nominal', 2)]
    rows = _rows(out)
    assert sorted(rows) == [('pid', 'nominal', i) for i in range(3)]   # each exactly once
    written = json.loads((out / 'summary.json').read_text())
    assert written['groups'][0]['trials'] == 3 and written['run']['trials_run_now'] == 1
    # another spec's rows are refused, naming the reason; nothing is run or written
    ran.clear()
    write_spec(small, trials_per_law=3, laws=['pid'], seed=8)
    capsys.readouterr()
    assert cli.main(args) == 2
    assert 'another spec' in capsys.readouterr().err and ran == []
    assert sorted(_rows(out)) == sorted(rows)


def test_a_directory_that_is_not_a_study_is_refused(tmp_path, capsys):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'notes.txt').write_text('mine')
    small = write_spec(tmp_path / 'spec.yaml', trials_per_law=1, laws=['pid'])
    assert cli.main([str(small), '--out', str(out), '--workers', '0']) == 2
    assert 'not a study' in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ['notes.txt']


def test_the_writer_writes_each_key_once(tmp_path):
    spec = parsed()
    schema = results.arrow_schema(spec.distributions)
    done = {('pid', 'nominal', 0)}
    writer = results.RowWriter(tmp_path, schema, done)

    def row(index):
        return {'law': 'pid', 'mode': 'nominal', 'trial': index, 'failed': False}

    assert not writer.add(row(0))           # already in the dataset
    assert writer.add(row(1)) and not writer.add(row(1))
    writer.close()
    assert _rows(tmp_path) == [('pid', 'nominal', 1)] and writer.dropped == 2
    # a part a killed study did not rename into place is not part of the dataset
    (tmp_path / results.ROWS / '.part-x.parquet.tmp').write_bytes(b'torn')
    assert _rows(tmp_path) == [('pid', 'nominal', 1)]
    assert results.remove_partial_parts(tmp_path) == 1


def test_the_failure_interval_of_0_in_300_is_exact():
    low, high = summary.clopper_pearson(0, 300)
    assert low == 0.0 and high == pytest.approx(1 - 0.025 ** (1 / 300), rel=1e-9)
    assert summary.upper_bound(0, 300) == pytest.approx(1 - 0.05 ** (1 / 300), rel=1e-9)
    assert summary.upper_bound(0, 300) < 0.01 < high
    low, high = summary.clopper_pearson(30, 300)
    assert low < 0.1 < high


def test_the_summary_of_known_rows():
    rng = np.random.default_rng(1)
    values = rng.lognormal(0.0, 0.5, 300)
    n = 300
    kinds = ['invalid_parameters'] * 2 + ['error_bound'] * 3 + [''] * (n - 5)
    rows = {'law': ['pid'] * n, 'mode': ['nominal'] * n, 'trial': list(range(n)),
            'failed': [k != '' for k in kinds], 'failure': kinds,
            'reason': ['r' if k else '' for k in kinds]}
    for name in summary.FIGURES:
        rows[name] = values.tolist()
    table = pa.table(rows)
    entry = summary.summarize(table, [('pid', 'nominal')], n)['groups'][0]
    ok = values[5:]
    assert entry['invalid_draws'] == 2 and entry['valid_trials'] == 298
    assert entry['failures'] == 3 and entry['failures_by_kind'] == {'error_bound': 3}
    assert entry['failure_rate'] == pytest.approx(3 / 298)
    stats = entry['figures']['I_eu']
    assert stats['n'] == n - 5 and stats['median'] == pytest.approx(np.median(ok))
    assert stats['p95'] == pytest.approx(np.percentile(ok, 95))
    assert stats['worst'] == ok.max() and stats['worst_trial'] == 5 + int(np.argmax(ok))
    low, high = stats['median_ci95']
    assert low < stats['median'] < high and high - low < 0.3
    # fixed seed: the same rows give the same summary, in whatever order they were written
    shuffled = table.take(rng.permutation(n))
    assert summary.summarize(shuffled, [('pid', 'nominal')], n)['groups'][0] == entry


def test_the_trials_every_law_failed_are_named():
    def rows(law, failing):
        return {'law': [law] * 6, 'mode': ['nominal'] * 6, 'trial': list(range(6)),
                'failed': [i in failing for i in range(6)],
                'failure': ['invalid_parameters' if i == 0 else 'error_bound' if i in failing
                            else '' for i in range(6)],
                'reason': [''] * 6, **{name: [1.0] * 6 for name in summary.FIGURES}}
    table = pa.concat_tables([pa.table(rows('pid', {0, 2, 3, 4})),
                              pa.table(rows('fl', {0, 3, 4, 5}))])
    result = summary.summarize(table, [('pid', 'nominal'), ('fl', 'nominal')], 6)
    assert result['failed_for_every_law'] == {'nominal': [3, 4]}
    assert 'nominal: 2 trial(s) failed for every law' in summary.format_table(result)


def test_the_nominal_point_of_a_study_gives_make_demos_figures():
    """A study with nothing drawn runs each law on the nominal plant: the compiled loop's
    trial is the one compare records in lockstep (samples 0 .. duration inclusive), so its
    I(e,u) is the README's figure to the printed digit."""
    import re
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    spec = parsed(laws=['pid', 'fl', 'smc'], distributions={}, trials_per_law=1,
                  trial={'profile': 'sine',
                         'duration': 5.0})
    settings, law_values = cli.settings_of(spec, default_files())
    common = results.study_hash(spec, settings)
    hashes = {law: results.law_hash(common, law, law_values[law]) for law in spec.laws}
    for task in cli.make_tasks(spec, settings, law_values, hashes):
        row = trial.run_trial(task)
        figure = re.search(rf'^{task.law}\s+\S+\s+(\S+)\s', readme, re.M).group(1)
        assert f'{row["I_eu"]:.4e}' == figure, (task.law, row['I_eu'], figure)
