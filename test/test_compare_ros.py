"""compare over real topics: the paper's trial in realtime, with plant_node and through the
hardware path (device_emulator + driver_node), and its command-line checks.

The realtime runs assert that the loop closes and tracks at 1 kHz (a steady error of a
few tenths of a millimetre here; an open loop is off by ~100 mm); how close the two
plants come is measured in docs/hardware.md, not asserted. Run with ``-s`` to see them.
"""
import json
import subprocess

import pytest

from pneumatic_eval import analyze, compare
from pneumatic_eval.processes import executable, ros_environment

TRIAL_S = 4.0
STEADY_AFTER_S = 2.0


@pytest.mark.ros
@pytest.mark.parametrize('plant', ['sim', 'emulator'])
def test_realtime_trial_tracks_with_either_plant(ros_domain, tmp_path, plant):
    out = tmp_path / plant
    result = subprocess.run(
        [executable('pneumatic_eval', 'compare'), '--out', str(out), '--controllers', 'smc',
         '--mode', 'realtime', '--plant', plant, '--duration', str(TRIAL_S),
         '--priority', '70'],
        env=ros_environment(ros_domain), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['assumptions']['plant'] == plant
    assert summary['assumptions']['mode'] == 'realtime'
    entry = summary['controllers']['smc']
    assert entry['samples'] >= 0.95 * TRIAL_S * 1000
    report = out / 'a.json'
    assert analyze.main([str(out / 'smc' / 'bag'), '--steady-state-after',
                         str(STEADY_AFTER_S), '--json', str(report), '--quiet']) == 0
    metrics = json.loads(report.read_text())[0]['metrics']
    print(f'{plant}: steady max |e| {metrics["steady_max_abs_error_m"] * 1e3:.3f} mm, '
          f'unmatched commands {metrics["unmatched_command"]} of {metrics["samples"]}')
    assert metrics['steady_max_abs_error_m'] < 5e-3
    assert metrics['unmatched_command'] < 0.1 * metrics['samples']


@pytest.mark.parametrize('argv, words', [
    (['--plant', 'emulator'], '--mode realtime'),
    (['--controllers', 'lqr'], 'unknown controller'),
    (['--duration', '0'], '--duration'),
    (['--priority', '95'], '--priority'),
])
def test_bad_options_are_refused_with_the_reason(argv, words, capsys):
    with pytest.raises(SystemExit) as exit_info:
        compare.parse_args(['--out', '/nonexistent', *argv])
    assert exit_info.value.code == 2
    assert words in capsys.readouterr().err


def test_realtime_priority_arguments():
    assert compare.realtime_arguments(0) == ([], [])
    plant, controller = compare.realtime_arguments(70)
    assert plant == ['-p', 'realtime_priority:=80', '-p', 'lock_memory:=true']
    assert controller == ['-p', 'realtime_priority:=70', '-p', 'lock_memory:=true']
