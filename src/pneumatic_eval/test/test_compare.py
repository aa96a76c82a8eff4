"""compare without ROS: its output directory (--out, --force, re-runs), the table and
summary.json when a figure cannot be computed, and the exit code of an incomplete trial.

The trials are replaced by a fake ``run_trial`` that writes what a run writes (logs, a bag
directory with report.json) and returns the report; the reports' metrics come from
:func:`pneumatic_eval.metrics.trial_metrics` on synthetic samples, made JSON as the
evaluator makes them (NaN as null).
"""
import json
import os
import signal
import socket

import numpy as np
import pytest

from pneumatic_common.params import load_parameters
from pneumatic_eval import compare, compare_summary, compare_trial, metrics, run_directory
from pneumatic_eval.json_finite import finite
from pneumatic_plant.model import Valve

TOPICS = {'state': '/state', 'pressure_1': '/chamber_1/pressure',
          'pressure_2': '/chamber_2/pressure', 'command': '/valve/command',
          'reference': '/reference'}


def report(duration_s=5.0, commands=True, missing=(), warnings=()):
    """An evaluator report of a trial of the paper's sine at 1 kHz, tracked to 1 mm."""
    t = np.arange(int(duration_s * 1000)) * 1e-3
    stamps = (t * 1e9).astype(np.int64) + 10**18
    y_d = 0.25 + 0.15 * np.sin(2 * np.pi * t)
    voltage = np.full(t.size, 1.0) if commands else np.full(t.size, np.nan)
    m = metrics.trial_metrics(stamps, y_d + 1e-3, y_d, voltage, Valve(10.0, 1e-7))
    result = {'metrics': finite(m.as_dict()), 'topics': dict(TOPICS)}
    if missing or warnings:
        result.update(missing_topics=list(missing), warnings=list(warnings))
    return result


class FakeTrials:
    """run_trial's stand-in: writes DIR/<c>/logs/<c>_node.log and DIR/<c>/bag/report.json
    (refusing an existing bag, as the evaluator does); ``fail`` names a controller whose
    trial fails after its logs are written."""

    def __init__(self, reports=None, fail=None, tag='run'):
        self.reports, self.fail, self.tag, self.ran = reports or {}, fail, tag, []

    def __call__(self, controller, out_dir, duration, mode, env, timeout, plant_kind='sim',
                 priority=0, params_files=()):
        run = out_dir / controller
        (run / 'logs').mkdir(parents=True, exist_ok=True)
        (run / 'logs' / f'{controller}_node.log').write_text(f'{self.tag}\n')
        self.ran.append(controller)
        if controller == self.fail:
            raise compare.RunError(f'{controller}: {controller}_node exited with code 1')
        bag = run / 'bag'
        bag.mkdir()          # raises if the bag exists: the evaluator refuses it too
        value = self.reports.get(controller) or report()
        (bag / 'report.json').write_text(json.dumps(value))
        return value


@pytest.fixture
def figures(monkeypatch):
    written = []
    monkeypatch.setattr(compare, 'write_figures',
                        lambda out, controllers, params_files=():
                        written.append(list(controllers)) or 0)
    return written


def run(monkeypatch, out, *args, trials=None):
    trials = trials or FakeTrials()
    monkeypatch.setattr(compare, 'run_trial', trials)
    return compare.main(['--out', str(out), *args])


def test_a_new_directory_is_made_and_marked(monkeypatch, tmp_path, figures):
    out = tmp_path / 'a' / 'run'
    assert run(monkeypatch, out, '--controllers', 'pid,smc') == 0
    assert (out / run_directory.MARKER).is_file()
    summary = json.loads((out / 'summary.json').read_text())
    assert list(summary['controllers']) == ['pid', 'smc']
    assert summary['warnings'] == []
    assert figures == [['pid', 'smc']]


def test_a_users_directory_is_refused_untouched_without_force(monkeypatch, tmp_path, figures,
                                                              capsys):
    out = tmp_path / 'mine'
    (out / 'smc').mkdir(parents=True)
    (out / 'summary.json').write_text('my notes\n')
    (out / 'smc' / 'data.csv').write_text('1,2\n')
    trials = FakeTrials()
    assert run(monkeypatch, out, '--controllers', 'smc', trials=trials) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'not made by compare' in err and '--force' in err
    assert trials.ran == [] and figures == []
    assert (out / 'summary.json').read_text() == 'my notes\n'
    assert sorted(p.name for p in out.rglob('*')) == ['data.csv', 'smc', 'summary.json']


def test_force_writes_into_a_users_directory_without_taking_it(monkeypatch, tmp_path, figures):
    out = tmp_path / 'mine'
    out.mkdir()
    (out / 'notes.txt').write_text('keep\n')
    assert run(monkeypatch, out, '--controllers', 'fl', '--force') == 0
    assert (out / 'notes.txt').read_text() == 'keep\n'
    assert (out / 'fl' / 'bag' / 'report.json').is_file()
    assert not (out / run_directory.MARKER).exists()


def test_an_empty_directory_or_a_file_as_out(monkeypatch, tmp_path, figures, capsys):
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert run(monkeypatch, empty, '--controllers', 'pid') == 0
    assert (empty / run_directory.MARKER).is_file()
    afile = tmp_path / 'file'
    afile.write_text('x')
    assert run(monkeypatch, afile, '--controllers', 'pid') == 2
    assert 'not a directory' in capsys.readouterr().err
    assert afile.read_text() == 'x'


def test_a_rerun_replaces_only_the_runs_it_makes(monkeypatch, tmp_path, figures):
    out = tmp_path / 'run'
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=FakeTrials(tag='first')) == 0
    pid_files = {p: p.read_bytes() for p in (out / 'pid').rglob('*') if p.is_file()}
    before = json.loads((out / 'summary.json').read_text())
    assert run(monkeypatch, out, '--controllers', 'fl', trials=FakeTrials(tag='second')) == 0
    assert {p: p.read_bytes() for p in (out / 'pid').rglob('*') if p.is_file()} == pid_files
    assert (out / 'fl' / 'logs' / 'fl_node.log').read_text() == 'second\n'
    assert sorted(p.name for p in out.iterdir()) == [
        run_directory.MARKER, 'fl', 'pid', 'summary.json']
    # summary.json still describes the pid run it did not replace, as the first run wrote it
    first, second = before['controllers'], json.loads((out / 'summary.json').read_text())
    assert list(second['controllers']) == ['pid', 'fl']
    assert second['controllers']['pid'] == first['pid']
    assert second['paper']['pid'] == before['paper']['pid']
    assert second['carried_over'] == ['pid']
    assert figures[-1] == ['pid', 'fl']         # the overlay keeps the run it did not replace


def test_a_rerun_carries_over_only_runs_still_on_disk(monkeypatch, tmp_path, figures):
    out = tmp_path / 'run'
    assert run(monkeypatch, out, '--controllers', 'pid,fl,smc') == 0
    run_directory._remove(out / 'smc')          # the user removed it by hand
    assert run(monkeypatch, out, '--controllers', 'fl') == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert list(summary['controllers']) == ['pid', 'fl'] and summary['carried_over'] == ['pid']


def test_a_rerun_carries_over_the_complete_run_a_killed_compare_was_replacing(
        monkeypatch, tmp_path, figures):
    out = tmp_path / 'run'
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=FakeTrials(tag='first')) == 0
    (out / 'pid').rename(out / 'pid.previous')           # a pid re-run killed with kill -9
    (out / 'pid' / 'logs').mkdir(parents=True)
    (out / 'pid' / 'logs' / 'pid_node.log').write_text('killed\n')
    assert run(monkeypatch, out, '--controllers', 'fl') == 0
    summary = consistent(out)
    assert summary['carried_over'] == ['pid']
    assert (out / 'pid' / 'logs' / 'pid_node.log').read_text() == 'first\n'
    assert (out / 'pid.incomplete' / 'logs' / 'pid_node.log').read_text() == 'killed\n'


def test_a_forced_rerun_does_not_read_a_users_summary(monkeypatch, tmp_path, figures):
    out = tmp_path / 'mine'
    (out / 'pid' / 'bag').mkdir(parents=True)
    (out / 'summary.json').write_text('my notes\n')
    assert run(monkeypatch, out, '--controllers', 'fl', '--force') == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert list(summary['controllers']) == ['fl'] and summary['carried_over'] == []


def test_a_failed_rerun_destroys_nothing(monkeypatch, tmp_path, figures, capsys):
    out = tmp_path / 'run'
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=FakeTrials(tag='first')) == 0
    before = {p: p.read_bytes() for p in out.rglob('*') if p.is_file()}
    capsys.readouterr()
    # pid completes again, then fl fails: the earlier pid and fl runs come back whole
    trials = FakeTrials(fail='fl', tag='second')
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=trials) == 1
    assert trials.ran == ['pid', 'fl']
    err = capsys.readouterr().err
    assert 'fl_node exited with code 1' in err and f'kept in {out / "fl"}' in err
    after = {p: p.read_bytes() for p in out.rglob('*') if p.is_file()
             if not p.relative_to(out).parts[0].endswith(run_directory.INCOMPLETE)}
    assert after == before
    assert (out / 'fl.incomplete' / 'logs' / 'fl_node.log').read_text() == 'second\n'
    assert (out / 'pid.incomplete' / 'bag' / 'report.json').is_file()


def test_a_failed_first_run_leaves_its_attempts_as_incomplete(monkeypatch, tmp_path, figures,
                                                              capsys):
    out = tmp_path / 'run'
    trials = FakeTrials(fail='fl')
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=trials) == 1
    assert sorted(p.name for p in out.iterdir()) == [
        run_directory.MARKER, 'fl.incomplete', 'pid.incomplete']
    assert (out / 'fl.incomplete' / 'logs' / 'fl_node.log').read_text() == 'run\n'
    err = capsys.readouterr().err
    assert f'no earlier fl run; this attempt is in {out / "fl.incomplete"}' in err
    # the next run starts as on a new directory: nothing of the failed one is taken as a run
    assert run(monkeypatch, out, '--controllers', 'fl') == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert list(summary['controllers']) == ['fl']


def consistent(out):
    """The run directory after a compare ended: no run waiting in <c>.previous, and every
    run summary.json describes has its bag."""
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.endswith(run_directory.PREVIOUS)], names
    summary = json.loads((out / 'summary.json').read_text())
    for entry in summary['controllers'].values():
        assert (out / entry['bag'] / 'report.json').is_file()
    return summary


@pytest.mark.parametrize('where', ['write_figures', 'format_table'])
def test_an_interrupt_after_the_trials_exits_130_with_the_directory_consistent(
        monkeypatch, tmp_path, figures, capsys, where):
    out = tmp_path / 'run'
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=FakeTrials(tag='first')) == 0
    capsys.readouterr()

    def interrupted(*args):
        raise KeyboardInterrupt
    monkeypatch.setattr(compare, where, interrupted)
    assert run(monkeypatch, out, '--controllers', 'fl', trials=FakeTrials(tag='second')) == 130
    assert 'compare: interrupted' in capsys.readouterr().err
    summary = consistent(out)      # the new run is committed: summary.json describes it
    assert list(summary['controllers']) == ['pid', 'fl']
    assert (out / 'fl' / 'logs' / 'fl_node.log').read_text() == 'second\n'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_commit_waits_until_it_is_done(monkeypatch, tmp_path, figures,
                                                         capsys, sig):
    out = tmp_path / 'run'
    handler = signal.getsignal(sig)
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=FakeTrials(tag='first')) == 0
    commit = run_directory.Replacements.commit

    def signalled_commit(self):
        os.kill(os.getpid(), sig)           # between the summary's replacement and the commit
        commit(self)
    monkeypatch.setattr(run_directory.Replacements, 'commit', signalled_commit)
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=FakeTrials(tag='second')) \
        == 130
    summary = consistent(out)
    assert list(summary['controllers']) == ['pid', 'fl'] and summary['carried_over'] == []
    assert (out / 'fl' / 'logs' / 'fl_node.log').read_text() == 'second\n'
    assert signal.getsignal(sig) is handler        # main() put the handler back


def test_an_interrupted_trial_puts_the_earlier_runs_back(monkeypatch, tmp_path, figures):
    out = tmp_path / 'run'
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=FakeTrials(tag='first')) == 0
    before = {p: p.read_bytes() for p in out.rglob('*') if p.is_file()}

    class Interrupted(FakeTrials):
        def __call__(self, controller, *args, **kwargs):
            if controller == 'fl':
                raise KeyboardInterrupt
            return super().__call__(controller, *args, **kwargs)
    assert run(monkeypatch, out, '--controllers', 'pid,fl', trials=Interrupted(tag='x')) == 130
    after = {p: p.read_bytes() for p in out.rglob('*') if p.is_file()
             if not p.relative_to(out).parts[0].endswith(run_directory.INCOMPLETE)}
    assert after == before


def test_the_emulator_path_gives_the_driver_time_and_ports_of_its_own(monkeypatch, tmp_path):
    started = []

    class Process:
        def __init__(self, name):
            self.name, self.pid, self.log_path = name, 0, tmp_path / f'{name}.log'

        def poll(self):
            return 0

    class Group:
        def __init__(self, env, logs):
            self.processes = []

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def start(self, package, name, *args, log_name=None):
            started.append((name, list(args)))
            self.processes.append(Process(name))
            return self.processes[-1]

    def finished(processes, timeout):
        bag = tmp_path / 'fl' / 'bag'
        bag.mkdir(parents=True)
        (bag / compare_trial.REPORT_NAME).write_text(json.dumps(report()))
        return processes[0]                             # the evaluator
    monkeypatch.setattr(compare_trial, 'ProcessGroup', Group)
    monkeypatch.setattr(compare_trial, 'wait_any', finished)
    # The files' ports busy (as when another emulator runs): the run takes ports of its own.
    files_port = load_parameters('device_emulator')['local_port']
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        busy.bind(('127.0.0.1', files_port))
    except OSError:
        pass                                        # in use already, which is the case
    with busy:
        compare_trial.run_trial('fl', tmp_path, 5.0, 'realtime', {}, 60.0,
                                plant_kind='emulator')
    driver, emulator = dict(started)['driver_node'], dict(started)['device_emulator']
    assert driver[driver.index('autostart:=true') - 1] == '-p'
    assert driver[driver.index('configure_timeout:=30.0') - 1] == '-p'
    device_port = int(emulator[emulator.index('--local_port') + 1])
    assert device_port != files_port
    assert f'device_port:={device_port}' in driver
    assert f"local_port:={emulator[emulator.index('--host_port') + 1]}" in driver
    # The law runs in the generic node under its own node name.
    assert dict(started)['controller_node'] == [
        '--ros-args', '-p', 'law:=fl', '-r', '__node:=fl_node']


def test_a_killed_compare_leaves_the_last_complete_run(tmp_path):
    out = tmp_path / 'run'
    run_directory.claim(out)
    (out / 'smc.previous').mkdir()
    (out / 'smc.previous' / 'good').write_text('complete run\n')
    (out / 'smc').mkdir()
    (out / 'smc' / 'partial').write_text('killed attempt\n')
    replacements = run_directory.Replacements(out)
    assert not replacements.begin('smc').exists()
    assert (out / 'smc.incomplete' / 'partial').is_file()
    assert replacements.abort() == [f'the earlier smc run is kept in {out / "smc"}']
    assert (out / 'smc' / 'good').read_text() == 'complete run\n'
    replacements.begin('smc')
    (out / 'smc').mkdir()
    replacements.commit()
    assert sorted(p.name for p in out.iterdir()) == [
        run_directory.MARKER, 'smc', 'smc.incomplete']


def test_a_trial_shorter_than_the_steady_state_window(monkeypatch, tmp_path, figures, capsys):
    out = tmp_path / 'short'
    short = report(duration_s=0.5)
    assert short['metrics']['steady_max_abs_error_m'] is None
    trials = FakeTrials(reports={'pid': short, 'smc': short})
    assert run(monkeypatch, out, '--controllers', 'pid,smc', '--duration', '0.5',
               trials=trials) == 0
    table = capsys.readouterr().out
    assert 'n/a [1]' in table and 'n/a [2]' in table
    assert '[1] pid: n/a: no error sample from 1 s on' in table
    entry = json.loads((out / 'summary.json').read_text())['controllers']['pid']
    assert entry['steady_max_abs_error_m'] is None
    assert entry['unavailable'] == {
        'steady_max_abs_error_m': 'no error sample from 1 s on, where the steady state '
                                  'starts (the trial is shorter)'}
    assert entry['I_eu'] == pytest.approx(short['metrics']['I_eu'])
    assert entry['incomplete'] is None


@pytest.mark.parametrize('missing', [['command'], []])
def test_a_trial_without_commands_is_reported_loudly(monkeypatch, tmp_path, figures, capsys,
                                                     missing):
    out = tmp_path / 'run'
    warnings = ['0 of 5000 samples answered by a command'] if missing else []
    bad = report(commands=False, missing=missing, warnings=warnings)
    assert bad['metrics']['I_eu'] is None
    trials = FakeTrials(reports={'fl': bad})
    assert run(monkeypatch, out, '--controllers', 'pid,fl,smc', trials=trials) == \
        compare.EXIT_INCOMPLETE
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    fl_row = next(line for line in lines if line.startswith('fl '))
    assert fl_row.count('n/a [1]') == 2 and '[1] fl: n/a:' in captured.out
    assert 'ranking by I(e,u): ' in captured.out and 'not ranked: fl' in captured.out
    summary = json.loads((out / 'summary.json').read_text())
    entry = summary['controllers']['fl']
    assert entry['missing_topics'] == missing
    if missing:
        text = 'the fl trial is incomplete: /valve/command missing; its I(e,u) is not reported'
        assert entry['unavailable']['I_eu'] == \
            "/valve/command missing (the evaluator's warnings say why)"
        assert summary['warnings'] == [text, f'fl: {warnings[0]}']
    else:
        text = 'the fl trial has no I(e,u): no command answered any sample'
        assert summary['warnings'] == [text]
    assert entry['incomplete'] == text
    assert f'compare: WARNING: {text}' in captured.err
    assert f'exit {compare.EXIT_INCOMPLETE}' in captured.err
    assert figures == [['pid', 'smc']]          # an incomplete bag may lack a topic
    assert 'no figures of the incomplete trial(s) fl' in captured.err


def test_every_figure_missing_is_explained():
    m = finite(metrics.trial_metrics(np.array([1], dtype=np.int64), [0.1], [np.nan], [np.nan],
                                     Valve(10.0, 1e-7)).as_dict())
    reasons = compare_summary.unavailable(m)
    assert set(reasons) == set(compare_summary.FIGURES)
    assert set(reasons.values()) == {'1 state sample(s): too few for a figure'}
    summary = {'paper': {'pid': compare.paper.REPORTED['pid']},
               'controllers': {'pid': compare_summary.summary_entry({'metrics': m}, 'pid', 'lockstep')}}
    table = compare_summary.format_table(summary)
    assert table.count('n/a [1]') == 4 and 'ranking by I(e,u): none' in table


def test_a_missing_pressure_topic_is_named_as_the_reason():
    full = report()
    full['metrics']['I_eu'] = None              # the evaluator withholds the index
    entry = compare_summary.summary_entry(dict(full, missing_topics=['pressure_2'], warnings=[]),
                                  'smc', 'lockstep')
    assert entry['unavailable'] == {
        'I_eu': "/chamber_2/pressure missing (the evaluator's warnings say why)"}
    assert entry['incomplete'] == ('the smc trial is incomplete: /chamber_2/pressure missing; '
                                   'its I(e,u) is not reported')
    assert entry['rms_error_m'] == pytest.approx(1e-3)


def test_the_table_keeps_its_layout_and_shows_a_law_without_a_paper_figure():
    """The README's make demo table, from the figures of that run: the metric table makes
    the same text. A law the paper has no figure for gets '-' there."""
    figures = {'I_eu': 0.00260230329102237, 'steady_max_abs_error_m': 0.00016682073576892997,
               'rms_error_m': 0.0026023, 'rms_voltage_v': 7.04, 'max_abs_error_m': 0.0208,
               'max_abs_voltage_v': 10.0, 'unavailable': {}}
    summary = {'paper': {'smc': compare.paper.REPORTED['smc']},
               'controllers': {'smc': figures, 'mine': dict(figures, I_eu=0.003)}}
    lines = compare_summary.format_table(summary).splitlines()
    assert lines[0] == ('controller   I(e,u) paper  I(e,u) ours  max|e| paper  max|e| ours*  '
                        'RMS e ours   RMS V')
    assert lines[1] == ('smc            1.8213e-03   2.6023e-03       0.40 mm      0.167 mm    '
                        '2.602 mm    7.04')
    assert lines[2] == ('mine                    -   3.0000e-03             -      0.167 mm    '
                        '2.602 mm    7.04')
    assert 'ranking by I(e,u): smc < mine' in lines[3]


def test_a_new_metric_is_one_entry(monkeypatch):
    """One Metric appended to metrics.METRICS reaches the report's metrics, summary.json
    (with its n/a reason) and compare's table, with no other edit."""
    extra = metrics.Metric('max_abs_conductance', 'max |u|', 'm^3/(s Pa)', 1.0, '.4g',
                           lambda s: metrics._max_abs(s.u, s.u_valid), needs='voltage',
                           summary=True, column=metrics.Column('max|u|', 10, '.2e'))
    monkeypatch.setattr(metrics, 'METRICS', metrics.METRICS + (extra,))
    ours = report()
    assert ours['metrics']['max_abs_conductance'] == pytest.approx(1e-8)
    entry = compare_summary.summary_entry(ours, 'pid', 'lockstep')
    assert entry['max_abs_conductance'] == pytest.approx(1e-8)
    silent = compare_summary.summary_entry(report(commands=False), 'fl', 'lockstep')
    assert silent['max_abs_conductance'] is None
    assert silent['unavailable']['max_abs_conductance'] == 'no command answered any sample'
    table = compare_summary.format_table({'paper': compare.paper.REPORTED,
                                          'controllers': {'pid': entry, 'fl': silent}})
    assert table.splitlines()[0].endswith('  max|u|')
    assert table.splitlines()[1].endswith('  1.00e-08')
    assert 'fl: n/a: no command answered any sample' in table
