"""compare over the law registry (ROS-free): every installed law is accepted, an unknown
one is refused naming the installed ones, a law the paper does not treat gets n/a with the
reason in the paper's columns (no KeyError), and --params-file reaches the trials."""
import json
from importlib.metadata import EntryPoint

import pytest

from pneumatic_controllers import laws
from pneumatic_eval import compare, compare_summary, paper

from test_compare import FakeTrials, report


@pytest.fixture
def registry(monkeypatch):
    """The installed laws plus ``mpc`` (a law of another distribution, never loaded here)."""
    installed = [EntryPoint(name, f'{name}:from_parameters', laws.GROUP)
                 for name in (*laws.names(), 'mpc')]
    monkeypatch.setattr(laws, 'entry_points', lambda group: [
        p for p in installed if p.group == group])
    laws._registered.cache_clear()
    yield
    laws._registered.cache_clear()


@pytest.fixture
def no_figures(monkeypatch):
    monkeypatch.setattr(compare, 'write_figures', lambda out, controllers, params_files=(): 0)


def test_the_controllers_to_choose_from_are_the_installed_laws(registry, capsys):
    assert compare.parse_args(['--out', '/x', '--controllers', 'mpc,smc']).controllers == \
        ['mpc', 'smc']
    with pytest.raises(SystemExit) as exit_info:
        compare.parse_args(['--out', '/x', '--controllers', 'lqr'])
    assert exit_info.value.code == 2
    assert "unknown controller(s) ['lqr']; choose from the installed laws: fl, mpc, pid, " \
           "smc" in capsys.readouterr().err


def test_a_law_without_a_paper_figure_shows_n_a_with_the_reason(registry, no_figures,
                                                                 monkeypatch, tmp_path, capsys):
    trials = FakeTrials()
    monkeypatch.setattr(compare, 'run_trial', trials)
    assert compare.main(['--out', str(tmp_path / 'out'), '--controllers', 'mpc,smc']) == 0
    assert trials.ran == ['mpc', 'smc']
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert summary['paper']['smc'] == paper.REPORTED['smc']
    reason = summary['paper']['mpc']['unavailable']['I_eu']
    assert summary['paper']['mpc']['I_eu'] is None and 'paper reports no figure' in reason
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith('mpc '))
    assert row.split()[1:3] == ['n/a', '[1]'], row      # the paper's I(e,u)
    assert f'[1] mpc: n/a: {reason}' in out
    assert summary['controllers']['mpc']['I_eu'] > 0    # ours: computed as for any law


def test_the_paper_laws_keep_their_figures():
    for name in ('pid', 'fl', 'smc'):
        assert paper.reported(name) is paper.REPORTED[name]
    table = compare_summary.format_table({
        'paper': {'smc': paper.reported('smc')},
        'controllers': {'smc': compare_summary.summary_entry(report(), 'smc', 'lockstep')}})
    assert table.splitlines()[1].startswith('smc            1.8213e-03')


def test_a_params_file_reaches_every_trial_and_a_bad_one_is_refused(
        no_figures, monkeypatch, tmp_path, capsys):
    seen = []

    def trial(controller, out_dir, duration, mode, env, timeout, plant_kind='sim',
              priority=0, params_files=()):
        seen.append(params_files)
        return FakeTrials()(controller, out_dir, duration, mode, env, timeout)

    monkeypatch.setattr(compare, 'run_trial', trial)
    good = tmp_path / 'mine.yaml'
    good.write_text('smc_node:\n  ros__parameters:\n    k_s: 20.0\n')
    assert compare.main(['--out', str(tmp_path / 'out'), '--controllers', 'smc',
                         '--params-file', str(good)]) == 0
    assert seen == [(good,)]
    bad = tmp_path / 'bad.yaml'
    bad.write_text('smc_node: [1, 2]\n')
    with pytest.raises(SystemExit) as exit_info:
        compare.parse_args(['--out', '/x', '--params-file', str(bad)])
    assert exit_info.value.code == 2
    assert f'--params-file: parameter file {bad}' in capsys.readouterr().err
