"""tune: gains tuned against a study's draws, written as a parameter file the law loads."""
import math

import pytest

from pneumatic_common.params import ConfigError, default_files, load_parameters, read_file
from pneumatic_controllers import laws
from pneumatic_eval.study import tune

SPEC = """laws: [smc]
trial: {profile: sine, duration: 0.5}
trials_per_law: 300
seed: 11
distributions:
  model.mass: {uniform: [4.0, 10.0]}
  model.viscous_friction: {uniform: [0.7, 1.3], relative: true}
  valve.dead_zone: {uniform: [0.0, 0.3]}
"""


def nominal(law):
    return load_parameters(laws.section(law), default_files())


def test_bounds_come_from_explicit_ranges_else_a_factor_around_the_nominal_gain():
    dims = tune.dimensions('smc', nominal('smc'), ['lambda', 'k_s', 'phi'],
                           {'k_s': (1.0, 40.0)}, factor=4.0)
    by = {d.label: d for d in dims}
    assert (by['lambda'].lo, by['lambda'].hi) == pytest.approx((150.0 / 4, 150.0 * 4))
    assert (by['k_s'].lo, by['k_s'].hi) == (1.0, 40.0)
    assert all(d.log for d in dims)
    assert by['lambda'].from_search(by['lambda'].to_search(150.0)) == pytest.approx(150.0)
    # a list parameter: one dimension per element, negative poles on a log scale of |x|
    poles = tune.dimensions('fl', nominal('fl'), ['poles'], {}, factor=2.0)
    assert [d.label for d in poles] == ['poles[0]', 'poles[1]', 'poles[2]']
    assert (poles[0].lo, poles[0].hi) == pytest.approx((-12.0, -3.0))
    assert poles[0].from_search(poles[0].to_search(-6.0)) == pytest.approx(-6.0)
    gains = tune.gain_values(poles, [p.to_search(2 * p.nominal) for p in poles],
                             nominal('fl'))
    assert gains == {'poles': pytest.approx([-12.0, -200.0, -200.0])}


def test_a_gain_without_a_usable_range_is_a_clear_error():
    with pytest.raises(ConfigError, match='no parameter "nope"'):
        tune.dimensions('smc', nominal('smc'), ['nope'], {})
    with pytest.raises(ConfigError, match='--bounds i_clamp_min=LO:HI'):
        tune.dimensions('pid', nominal('pid'), ['i_clamp_min'], {})
    with pytest.raises(ConfigError, match='outside'):
        tune.dimensions('smc', nominal('smc'), ['k_s'], {'k_s': (30.0, 40.0)})


def test_the_objective_adds_saturation_and_failures_to_the_statistic():
    rows = [{'I_eu': 1.0, 'failed': False, 'saturation_share': 0.5},
            {'I_eu': 3.0, 'failed': False, 'saturation_share': 0.0},
            {'I_eu': math.nan, 'failed': True, 'saturation_share': 1.0},
            {'I_eu': 2.0, 'failed': False, 'saturation_share': 0.5}]
    s = tune.score(rows, 'mean', saturation_weight=0.1, failure_weight=10.0)
    assert s['statistic_value'] == pytest.approx(2.0)
    assert s['objective'] == pytest.approx(2.0 + 0.1 * 0.5 + 10.0 * 0.25)
    assert s['failed'] == 1
    p95 = tune.score(rows, 'p95', saturation_weight=0.0, failure_weight=0.0)
    assert p95['statistic_value'] == pytest.approx(2.9)          # numpy's linear p95 of 1, 2, 3
    all_failed = tune.score([dict(rows[2])], 'mean', failure_weight=10.0)
    assert all_failed['objective'] == 20.0


def test_a_tiny_tune_run_writes_gains_the_law_loads_and_no_worse_than_the_start(tmp_path):
    spec = tmp_path / 'spec.yaml'
    spec.write_text(SPEC)
    out = tmp_path / 'gains.yaml'
    code = tune.main([str(spec), '--law', 'smc', '--out', str(out), '--workers', '0',
                      '--trials', '3', '--maxiter', '2', '--popsize', '3', '--no-progress'])
    assert code == 0
    written = read_file(out)
    assert list(written) == [laws.node_name('smc')]
    assert set(written['smc_node']) == {'lambda', 'k_s', 'phi'}
    values = load_parameters('smc_node', default_files() + [out])
    assert {k: values[k] for k in ('lambda', 'k_s', 'phi')} == written['smc_node']
    laws.build('smc', values)                      # the law's from_parameters takes them
    # the written gains against the starting ones, on the same draws (common random numbers)
    _, tasks, start_values = tune.tuning_tasks(spec, 'smc', 3, default_files())
    dims = tune.dimensions('smc', start_values, ['lambda', 'k_s', 'phi'], {})
    objective = tune.Objective(tasks, dims, start_values, 'mean', tune.SATURATION_WEIGHT,
                               tune.FAILURE_WEIGHT)
    start = objective([d.to_search(d.nominal) for d in dims])
    tuned = objective([d.to_search(written['smc_node'][d.name]) for d in dims])
    assert tuned <= start
    assert any(written['smc_node'][d.name] != d.nominal for d in dims)


def test_bad_options_exit_2_naming_them(tmp_path, capsys):
    spec = tmp_path / 'spec.yaml'
    spec.write_text(SPEC)
    with pytest.raises(SystemExit) as exit_info:
        tune.main([str(spec), '--law', 'nope', '--out', str(tmp_path / 'g.yaml')])
    assert exit_info.value.code == 2
    assert '--law' in capsys.readouterr().err
    code = tune.main([str(spec), '--law', 'smc', '--out', str(tmp_path / 'g.yaml'),
                      '--gains', 'nope', '--workers', '0'])
    assert code == 2
    assert 'no parameter "nope"' in capsys.readouterr().err
    assert not (tmp_path / 'g.yaml').exists()
