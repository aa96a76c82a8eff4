"""The recording loses nothing when the loop is overloaded: overload degrades the loop
(counted late commands, skipped periods), never the bag (docs/performance.md, "The
recording under overload").

The loop runs at real-time priority as the bench's "ours" (realtime.LOOP_PRIORITIES: the
recorder above the plant, the reference and the controller, as docs/performance.md
prescribes), beside one busy process per core. A recorder that the loop's real-time processes can preempt falls
behind, its share of the shared-memory transport overflows and the reliable repairs, sent by
the plant at its own priority, keep it starved: after tens of seconds it is further behind
than the publishers' history and loses samples. The trial is long enough for that.
"""
import json
import signal

import pytest
from ros_harness import busy_processes, stop_busy
from test_evaluator_ros import assert_nothing_lost_between_reports, plant_reports

from pneumatic_common.realtime import realtime_arguments

pytestmark = pytest.mark.ros

TRIAL_S = 60.0


def test_an_overloaded_realtime_loop_records_every_published_sample(launch, tmp_path):
    bag = tmp_path / 'overloaded'
    load = busy_processes()
    try:
        evaluator = launch('pneumatic_eval', 'evaluator_node', '--ros-args',
                           '-p', f'output:={bag}', *realtime_arguments('recorder'))
        launch('pneumatic_controllers', 'pid_node', '--ros-args', *realtime_arguments('controller'))
        launch('pneumatic_controllers', 'reference_node', '--ros-args',
               *realtime_arguments('reference'))
        plant = launch('pneumatic_plant', 'plant_node', '--ros-args',
                       '-p', f'duration:={TRIAL_S}', '-p', 'diagnostics_period:=0.5',
                       *realtime_arguments('plant'))
        assert plant.wait(timeout=TRIAL_S + 120) == 0, plant.output()
    finally:
        stop_busy(load)
    assert evaluator.stop(signal.SIGINT) == 0, evaluator.output()
    report = json.loads((bag / 'report.json').read_text())
    assert report['lost_messages'] == {}, (report['lost_messages'], report['warnings'])
    published = assert_nothing_lost_between_reports(bag, plant_reports(bag))
    assert published > 10 * 1000        # the loop ran, skipping periods as it must
