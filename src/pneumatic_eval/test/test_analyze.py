"""The analyze command as a user runs it: exit codes, one-line errors, table, JSON, figures."""
import json
import subprocess
import sys

import pytest

from pneumatic_eval import bag_reader, synthetic, trial
from pneumatic_eval.processes import executable
from pneumatic_plant.model import AxisParameters
from pneumatic_plant.params import load_parameters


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
    expected = trial.evaluate(bag_reader.read_bag(bags / 'first').trial,
                              params.conductance_max, params.voltage_max).metrics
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
