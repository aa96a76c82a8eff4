"""compare over real topics: the paper's trial in realtime, with plant_node and through the
hardware path (device_emulator + driver_node), a trial shorter than the steady-state window
in lockstep, and the command-line checks (re-running into a run: test_compare.py).

The realtime runs assert what compare's realtime mode must do on any machine, a busy one
included (.ci/run runs them beside one busy process per core): the trial runs to its end
(the evaluator's duration of sample time) with every contract topic recorded, the
controller answers the plant's samples (commands stamped with recorded samples) and the
plant side receives the commands; and the trial is either complete (exit 0) or, when the
evaluator finds a stream missing, compare says so loudly and exits 3. What share of the
samples a command answers in time depends on the load (below the evaluator's 10 % the
command stream counts as missing), and so does how closely the loop tracks at 1 kHz:
both are measured by ``make bench`` (part realtime, docs/performance.md) and in docs/hardware.md,
and printed here (run with ``-s``), not asserted. Tracking itself is asserted in lockstep
(test_controllers_ros.py), where it does not depend on the load.
"""
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pneumatic_common.params import load_parameters
from pneumatic_eval import bag_reader, compare, compare_trial, trial
from pneumatic_eval.processes import executable, ros_environment
from pneumatic_plant.model import AxisParameters

TRIAL_S = 4.0
STEADY_AFTER_S = 2.0
CONTRACT_TOPICS = ('/state', '/chamber_1/pressure', '/chamber_2/pressure', '/valve/command',
                   '/reference')


def run_compare(domain, out, *args, timeout=240):
    return subprocess.run([executable('pneumatic_eval', 'compare'), '--out', str(out), *args],
                          env=ros_environment(domain), capture_output=True, text=True,
                          timeout=timeout)


def evaluate(bag: Path):
    """(Evaluation, metrics as a dict) of a bag, as analyze computes them."""
    axis = AxisParameters.from_parameters(load_parameters('evaluator_node'))
    recording = bag_reader.read_bag(bag)
    evaluation = trial.evaluate(recording.trial, axis.valve, STEADY_AFTER_S)
    return evaluation, evaluation.metrics.as_dict()


def last_diagnostics(bag: Path, name: str) -> dict:
    """{key: value string} of the last DiagnosticStatus called ``name`` in the bag."""
    from diagnostic_msgs.msg import DiagnosticArray
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    values = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            for _, _, message in make_reader(stream).iter_messages(topics=['/diagnostics']):
                for status in deserialize_message(message.data, DiagnosticArray).status:
                    if status.name == name:
                        values = {kv.key: kv.value for kv in status.values}
    return values


@pytest.mark.ros
@pytest.mark.parametrize('plant', ['sim', 'emulator'])
def test_realtime_trial_closes_the_loop_with_either_plant(ros_domain, tmp_path, plant):
    out = tmp_path / plant
    result = run_compare(ros_domain, out, '--controllers', 'smc', '--mode', 'realtime',
                         '--plant', plant, '--duration', str(TRIAL_S), '--priority', '70')
    # 3: the evaluator found a stream missing (on a busy machine: commands answering fewer
    # than 10 % of the samples in time); compare must then say so, never stay silent.
    assert result.returncode in (0, compare.EXIT_INCOMPLETE), result.stdout + result.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['assumptions']['plant'] == plant
    assert summary['assumptions']['mode'] == 'realtime'
    entry = summary['controllers']['smc']
    if result.returncode == compare.EXIT_INCOMPLETE:
        assert entry['incomplete'] and entry['missing_topics'] and entry['I_eu'] is None
        assert f'compare: WARNING: {entry["incomplete"]}' in result.stderr
        assert entry['incomplete'] in summary['warnings']
    else:
        assert entry['incomplete'] is None and entry['missing_topics'] == []
    bag = out / 'smc' / 'bag'
    report = json.loads((bag / 'report.json').read_text())
    assert report['end_reason'] == 'duration reached'
    recorded = report['recorded_messages']
    assert all(recorded.get(topic, 0) > 0 for topic in CONTRACT_TOPICS), recorded
    evaluation, m = evaluate(bag)
    e = evaluation.y_d - evaluation.y
    steady = (evaluation.t_s >= STEADY_AFTER_S) & np.isfinite(e)
    assert steady.any()
    plant_side = last_diagnostics(bag, 'plant_node: loop' if plant == 'sim'
                                  else 'driver_node: device link')
    print(f'{plant}: evaluator warnings {entry["warnings"]}')
    print(f'{plant}: after {STEADY_AFTER_S:g} s: RMS e '
          f'{np.sqrt(np.mean(np.square(e[steady]))) * 1e3:.3f} mm, max |e| '
          f'{np.max(np.abs(e[steady])) * 1e3:.3f} mm; unmatched commands '
          f'{m["unmatched_command"]} of {m["samples"]}; plant side: ' + ', '.join(
              f'{k} {plant_side.get(k)}' for k in ('commands_received', 'late_commands',
                                                  'stale_events', 'device_watchdog_trips')
              if k in plant_side))
    assert m['samples'] - m['unmatched_command'] > 0       # commands answer samples
    assert int(plant_side['commands_received']) > 0


@pytest.mark.ros
def test_a_trial_shorter_than_the_steady_state_window(ros_domain, tmp_path):
    out = tmp_path / 'short'
    result = run_compare(ros_domain, out, '--controllers', 'smc', '--duration', '0.5')
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Traceback' not in result.stderr
    assert '[1] smc: n/a: no error sample from 1 s on' in result.stdout
    entry = json.loads((out / 'summary.json').read_text())['controllers']['smc']
    assert entry['steady_max_abs_error_m'] is None and entry['I_eu'] > 0
    assert 'steady_max_abs_error_m' in entry['unavailable']
    assert (out / 'figures' / 'smc' / 'trajectory.png').is_file()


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


def test_realtime_priority_arguments_put_the_recorder_above_the_loop():
    assert all(args == [] for args in compare_trial.realtime_arguments(0).values())
    args = compare_trial.realtime_arguments(60)
    priorities = {role: int(a[1].split(':=')[1]) for role, a in args.items()}
    assert priorities == {'recorder': 75, 'plant': 70, 'reference': 65, 'controller': 60}
    locked = {role for role, a in args.items() if a[2:] == ['-p', 'lock_memory:=true']}
    assert locked == {'plant', 'controller'}        # the recorder grows with the trial
