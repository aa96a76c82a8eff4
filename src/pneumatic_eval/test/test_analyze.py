"""The analyze command as a user runs it: exit codes, one-line errors, table, JSON, figures."""
import json
import subprocess
import sys

import pytest
import yaml

from pneumatic_common.params import load_parameters
from pneumatic_eval import bag_reader, synthetic, trial
from pneumatic_eval.processes import executable
from pneumatic_plant.model import AxisParameters, Valve


def analyze(*args):
    try:
        command = [executable('pneumatic_eval', 'analyze')]
    except FileNotFoundError:
        command = [sys.executable, '-m', 'pneumatic_eval.analyze']
    return subprocess.run(command + [str(a) for a in args], capture_output=True, text=True,
                          timeout=120)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('analyze')
    synthetic.write_synthetic_bag(root / 'first', duration_s=2.0, chunk_size=32 * 1024)
    synthetic.write_synthetic_bag(root / 'second', duration_s=1.5)
    data = (root / 'first' / 'first_0.mcap').read_bytes()
    (root / 'cut').mkdir()
    (root / 'cut' / 'cut_0.mcap').write_bytes(data[:len(data) // 2])
    (root / 'empty.mcap').write_bytes(b'')
    (root / 'text.mcap').write_text('not a bag\n')
    return root


def one_line_error(result, text):
    assert result.returncode == 1, result.stderr
    assert 'Traceback' not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('analyze: ') and text in lines[0], lines


def test_table_and_json_match_the_evaluation(bags, tmp_path):
    result = analyze(bags / 'first', bags / 'second', '--json', tmp_path / 'r.json', '-v')
    assert result.returncode == 0, result.stderr
    header = [line for line in result.stdout.splitlines() if 'first' in line and 'second' in line]
    assert header, result.stdout
    assert 'msg/s' in result.stdout
    document = json.loads((tmp_path / 'r.json').read_text())
    assert [d['name'] for d in document] == ['first', 'second']
    params = AxisParameters.from_parameters(load_parameters('evaluator_node'))
    expected = trial.evaluate(bag_reader.read_bag(bags / 'first').trial, params.valve).metrics
    assert document[0]['metrics'] == expected.as_dict()
    assert document[0]['read']['messages'] == 2000 * 4 + 40
    assert document[0]['truncated'] is False
    index_row = next(line for line in result.stdout.splitlines() if line.startswith('I(e,u)'))
    assert f'{expected.I_eu:.6g}' in index_row


def test_figures_per_bag_and_overlays(bags, tmp_path):
    result = analyze(bags / 'first', bags / 'second', '--plots', tmp_path / 'fig')
    assert result.returncode == 0, result.stderr
    for name in ('first', 'second'):
        written = sorted(p.name for p in (tmp_path / 'fig' / name).iterdir())
        assert written == ['control.png', 'index.png', 'mass_flows.png', 'pressures.png',
                           'trajectory.png']
    overlays = sorted(p.name for p in (tmp_path / 'fig').glob('overlay_*.png'))
    assert overlays == ['overlay_control.png', 'overlay_error.png', 'overlay_index.png']
    assert (tmp_path / 'fig' / 'first' / 'trajectory.png').read_bytes()[:4] == b'\x89PNG'


def test_labels_name_the_bags_and_quiet_prints_no_table(bags, tmp_path):
    result = analyze(bags / 'first', bags / 'second', '--labels', 'pid,smc', '--quiet',
                     '--plots', tmp_path / 'fig')
    assert result.returncode == 0, result.stderr
    assert result.stdout == ''
    assert (tmp_path / 'fig' / 'pid' / 'index.png').is_file()
    assert (tmp_path / 'fig' / 'smc' / 'index.png').is_file()
    assert analyze(bags / 'first', '--labels', 'a,b').returncode == 2


def test_truncated_bag_is_analyzed_with_a_warning(bags):
    result = analyze(bags / 'cut')
    assert result.returncode == 0, result.stderr
    assert 'is truncated' in result.stderr and 'Traceback' not in result.stderr
    truncated_row = next(line for line in result.stdout.splitlines()
                         if line.startswith('truncated'))
    assert truncated_row.split()[-1] == 'yes'


@pytest.mark.parametrize('name, text', [
    ('missing', 'no such file or directory'),
    ('empty.mcap', 'empty file'),
    ('text.mcap', 'not an MCAP file'),
])
def test_unreadable_bags_give_one_line_and_exit_1(bags, name, text):
    one_line_error(analyze(bags / name), text)


def test_a_bad_bag_among_good_ones_still_fails(bags):
    result = analyze(bags / 'first', bags / 'missing')
    assert result.returncode == 1
    assert 'I(e,u)' in result.stdout and 'no such file' in result.stderr


def test_foreign_topic_names_are_options(bags):
    result = analyze(bags / 'first', '--state-topic', 'joint_states')
    one_line_error(result, 'no topic /joint_states')


def test_bad_options_and_parameters_exit_2(bags, tmp_path):
    assert analyze().returncode == 2
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    valve:\n      voltage_max: -1.0\n')
    result = analyze(bags / 'first', '--params-file', bad)
    assert result.returncode == 2 and 'voltage_max' in result.stderr
    assert 'Traceback' not in result.stderr


def config_valve():
    return AxisParameters.from_parameters(load_parameters('evaluator_node')).valve


@pytest.fixture(scope='module')
def other_valve_bags(tmp_path_factory):
    """Bags of a valve with 10^4 times config/'s C_max (so that u weighs visibly in I(e,u)):
    one closed, one cut as by kill -9, one recorded as the evaluator did before the record
    existed (the valve in metadata.yaml's custom_data only)."""
    root = tmp_path_factory.mktemp('other_valve')
    valve = config_valve()
    recorded = {'valve.conductance_max': repr(1e4 * valve.conductance_max),
                'valve.voltage_max': repr(valve.voltage_max), 'steady_state_after': '0.5'}
    synthetic.write_synthetic_bag(root / 'whole', duration_s=1.5, parameters=recorded)
    cut = synthetic.write_synthetic_bag(root / 'killed', duration_s=1.5, chunk_size=32 * 1024,
                                        parameters=recorded, close=False)
    cut._file.close()
    synthetic.write_synthetic_bag(root / 'older', duration_s=1.5)
    metadata = root / 'older' / 'metadata.yaml'
    info = yaml.safe_load(metadata.read_text())
    info['rosbag2_bagfile_information']['custom_data'] = {
        k: v for k, v in recorded.items() if k.startswith('valve.')}
    metadata.write_text(yaml.safe_dump(info))
    return root, Valve(valve.voltage_max, 1e4 * valve.conductance_max)


def index_row(stdout):
    return next(line for line in stdout.splitlines() if line.startswith('I(e,u)')).split()[1:]


@pytest.mark.parametrize('name', ['whole', 'killed', 'older'])
def test_a_bag_is_evaluated_with_the_valve_it_was_recorded_with(other_valve_bags, tmp_path,
                                                                 name):
    root, valve = other_valve_bags
    bag = root / name
    result = analyze(bag, '--json', tmp_path / 'r.json')
    assert result.returncode == 0, result.stderr
    recording = bag_reader.read_bag(bag)
    steady = 0.5 if name != 'older' else 1.0
    expected = trial.evaluate(recording.trial, valve, steady).metrics
    wrong = trial.evaluate(recording.trial, config_valve(), steady).metrics
    assert f'{expected.I_eu:.6g}' != f'{wrong.I_eu:.6g}'
    assert index_row(result.stdout) == [f'{expected.I_eu:.6g}']
    document = json.loads((tmp_path / 'r.json').read_text())[0]
    assert document['metrics']['I_eu'] == expected.I_eu
    assert document['metrics']['steady_max_abs_error_m'] == expected.steady_max_abs_error_m
    assert document['metrics']['steady_state_after_s'] == steady
    assert document['parameters']['valve.conductance_max'] == valve.conductance_max
    assert document['parameters_from']['valve.conductance_max'] == 'bag'
    assert 'in the bag,' not in result.stderr
    if name == 'older':      # the valve from custom_data; steady_state_after is not there
        assert document['parameters_from']['steady_state_after'] == 'config/'
        assert result.stderr.count('analyze: note: ') == 1
        assert 'does not record steady_state_after = 1.0' in result.stderr


def test_a_params_file_that_disagrees_with_the_bag_is_named_and_the_bag_wins(
        other_valve_bags, tmp_path):
    root, valve = other_valve_bags
    mine = tmp_path / 'mine.yaml'
    mine.write_text('/**:\n  ros__parameters:\n    valve:\n      conductance_max: 3.0e-7\n')
    result = analyze(root / 'whole', '--params-file', mine)
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines == [f'analyze: warning: {root / "whole"}: valve.conductance_max = '
                     f'{valve.conductance_max!r} in the bag, 3e-07 in --params-file {mine}: '
                     "using the bag's, which its figures were recorded with"]
    expected = trial.evaluate(bag_reader.read_bag(root / 'whole').trial, valve, 0.5).metrics
    assert index_row(result.stdout) == [f'{expected.I_eu:.6g}']
    # --steady-state-after chooses the window: it overrides the bag's without a warning.
    result = analyze(root / 'whole', '--steady-state-after', '1.0', '--json', tmp_path / 's.json')
    assert result.returncode == 0 and result.stderr == ''
    document = json.loads((tmp_path / 's.json').read_text())[0]
    assert document['parameters']['steady_state_after'] == 1.0
    assert document['metrics']['steady_state_after_s'] == 1.0


def test_a_bag_without_recorded_parameters_uses_the_config_with_a_note(bags, tmp_path):
    mine = tmp_path / 'mine.yaml'
    mine.write_text('/**:\n  ros__parameters:\n    valve:\n      conductance_max: 3.0e-7\n')
    result = analyze(bags / 'second', '--params-file', mine, '--json', tmp_path / 'r.json')
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'analyze: note: {bags / "second"}: the bag '
                                                   'does not record valve.conductance_max = 3e-07')
    valve = Valve(config_valve().voltage_max, 3.0e-7)
    expected = trial.evaluate(bag_reader.read_bag(bags / 'second').trial, valve).metrics
    assert json.loads((tmp_path / 'r.json').read_text())[0]['metrics']['I_eu'] == expected.I_eu


def test_a_bag_recording_a_bad_value_gives_one_line_and_exit_1(tmp_path):
    synthetic.write_synthetic_bag(tmp_path / 'bad', duration_s=0.2,
                                  parameters={'valve.conductance_max': '-1e-7'})
    one_line_error(analyze(tmp_path / 'bad'), 'recorded valve.conductance_max')


def test_a_figure_that_cannot_be_computed_is_n_a_with_its_reason(tmp_path):
    synthetic.write_synthetic_bag(tmp_path / 'short', duration_s=0.5)
    result = analyze(tmp_path / 'short', '--json', tmp_path / 'r.json')
    assert result.returncode == 0, result.stderr
    row = next(line for line in result.stdout.splitlines() if line.startswith('steady max'))
    assert row.split()[-1] == '[1]' and 'n/a [1]' in row
    assert '[1] short: n/a: no error sample from 1 s on' in result.stdout
    document = json.loads((tmp_path / 'r.json').read_text())[0]
    assert document['metrics']['steady_max_abs_error_m'] is None
    assert set(document['unavailable']) == {'steady_max_abs_error_m'}
