"""Issue 14 end to end over ROS: a bag of the excitation on a hidden axis -> identify -> a
params file that makes FL and SMC track as with the true parameters.

device_emulator runs test/identification/hidden_axis.yaml (the nodes keep config/axis.yaml:
they do not know it), driver_node talks the rig protocol to it, reference_node and pid_node
run config/excitation.yaml, evaluator_node records :data:`RECORD_S` s in realtime
(:mod:`pneumatic_eval.identification.emulator_session`). The installed ``identify`` fits the
bag; the params file it writes must load, give each identified parameter within
:data:`TOLERANCE` of the hidden value, and make the laws track within 1.5x of the true
model's I(e, u) (:func:`pneumatic_eval.identification.model_check.three_way`, offline on the
hidden plant; the sliding mode as the workflow runs it, with config/smc_axis_model.yaml),
while the nominal model does measurably worse.

Must pass on a busy machine (.ci/run runs it beside one busy process per core): the nodes
and the emulator record at the rig's SCHED_FIFO priorities (emulator_session.PRIORITY; the
test is skipped where the system refuses them), and the tolerances are those the bags of a
busy machine meet (the report of issue 14 gives the measurements); what share of the samples
and commands the bag holds depends on the load and is printed (``-s``), not asserted.
"""
import json
import os
import subprocess
from pathlib import Path

import pytest

from pneumatic_common.params import default_files
from pneumatic_eval.identification import (coverage, data, emulator_session, model_check,
                                           parameters)
from pneumatic_eval.processes import executable, ros_environment

ROOT = Path(__file__).resolve().parents[1]
HIDDEN = ROOT / 'test' / 'identification' / 'hidden_axis.yaml'
EXCITATION = ROOT / 'config' / 'excitation.yaml'
#: The sliding mode as the workflow runs it with an identified file: n0, d1, d2 of eq. (22)
#: from the axis model it carries (docs/identification.md, step 4).
SMC_AXIS_MODEL = ROOT / 'config' / 'smc_axis_model.yaml'
#: s of sample time recorded: three periods of the excitation's multisine (20 s each).
RECORD_S = 60.0
#: Relative tolerance per identified parameter (config/axis.yaml key): the largest error of
#: the fits of 60 s bags recorded at the rig's priorities beside busy processes, with the
#: valve's applied voltage recorded (issue 14's report), with a margin of three or more.
#: How good they must be for the laws is the three-way check's question.
TOLERANCE = {
    'model.mass': 0.05,
    'model.viscous_friction': 0.03,
    'model.coulomb_friction': 0.10,
    'valve.conductance_max': 0.05,
    'valve.negative_conductance_ratio': 0.03,
    'model.critical_pressure_ratio': 0.05,
    'valve.dead_zone': 0.10,
    'valve.spool_time_constant': 0.10,
    'model.dead_volume_1': 0.15,
    'model.dead_volume_2': 0.10,
    'model.supply_pressure': 0.01,
}
#: Relative error beyond which identify must name the parameter in a warning (its report's
#: rule: a relative standard error above 30 %, or a correlation above 0.95): an estimate
#: that far off is never given silently.
UNTRUSTED = 0.30
#: Standard errors an estimate may be from the hidden value at most: the reported standard
#: errors (cluster-robust, fit_report.json) mean what they say.
STANDARD_ERRORS = 5.0
#: The identified model's I(e, u) per the true model's, at most (issue 14).
IDENTIFIED_RATIO = 1.5
#: A law carrying the nominal model: I(e, u) per the true model's, at least ("measurably
#: worse"): FL's error grows with the model's; the sliding mode's switching term covers most
#: of it, its I(e, u) includes the start transient that no model shortens.
NOMINAL_RATIO = {'fl': 2.0, 'smc': 1.05}

#: s per test: the recording (the evaluator may wait 30 s for the streams at the start), the
#: fit and the three-way runs, on a busy machine.
pytestmark = [pytest.mark.ros, pytest.mark.timeout(900)]


def real_time_granted() -> bool:
    """True if this process may take SCHED_FIFO (then so may the nodes it starts)."""
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, before[0], before[1])
        return True
    except (OSError, AttributeError):
        return False


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    from ros_harness import acquire_domain
    if not real_time_granted():
        # Without it, beside a busy process per core, the emulator skips periods and the
        # driver drops commands as late: the bag does not hold what the valve got.
        pytest.skip('needs SCHED_FIFO for the recording nodes (docs/hardware.md)')
    domain, lock = acquire_domain()
    out = tmp_path_factory.mktemp('identification')
    try:
        recorded = emulator_session.record(out / 'run', RECORD_S, HIDDEN,
                                           params_files=(EXCITATION,), domain=domain)
    finally:
        lock.close()
    return out, recorded


@pytest.fixture(scope='module')
def identified(recording):
    out, recorded = recording
    rig = out / 'rig.yaml'
    report = out / 'report'
    result = subprocess.run([executable('pneumatic_eval', 'identify'), str(recorded.bag),
                             '--out', str(rig), '--report', str(report)],
                            env=ros_environment(), capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    print(result.stdout)
    return rig, report


def test_the_bag_holds_the_excitation(recording):
    _, recorded = recording
    stats = emulator_session.bag_statistics(recorded.bag, recorded.report)
    print(emulator_session.statistics_text(stats))
    print('driver_node:', emulator_session.driver_counters(recorded.bag))
    print('device_emulator:', emulator_session.emulator_counts(recorded.logs))
    assert recorded.report['end_reason'] == 'duration reached', recorded.report
    assert recorded.report['missing_topics'] == []
    assert stats['samples'] > 0 and stats['unanswered'] < stats['samples']
    # What the excitation must visit on the hidden axis (issue 14, item 1), over ROS.
    d = data.load([recorded.bag])
    visited = coverage.coverage(model_check.axis_from_file(HIDDEN), d.position, d.velocity,
                                d.pressure_1, d.pressure_2, d.voltage, d.period)
    print(coverage.coverage_text(visited))
    assert visited['stroke_margin'] > 0.0                    # no end stop touched
    assert visited['velocity_min'] < -0.3 and visited['velocity_max'] > 0.3
    assert visited['valve_open_positive_share'] > 0.1
    assert visited['valve_open_negative_share'] > 0.1
    for chamber in ('chamber_1', 'chamber_2'):
        for regime in coverage.REGIMES:
            assert visited[f'{chamber}_{regime}'] > 0.01, (chamber, regime)
        assert visited[f'{chamber}_pressure_min'] < 0.1
        assert visited[f'{chamber}_pressure_max'] > 0.9


def test_identified_parameters_are_near_the_hidden_ones(identified):
    rig, report = identified
    found = model_check.axis_from_file(rig)        # loads as every node's --params-file
    hidden = model_check.axis_from_file(HIDDEN)
    fit = json.loads((Path(report) / 'fit_report.json').read_text())
    warned = ' '.join(fit['warnings'])
    free = [p for p in parameters.TABLE if p.free]
    assert {p.key for p in free} == set(TOLERANCE)
    errors = {p.key: getattr(found, p.field) / getattr(hidden, p.field) - 1.0 for p in free}
    print(json.dumps({k: f'{v:+.1%}' for k, v in errors.items()}, indent=1))
    outside = {k: f'{v:+.1%} (tolerance {TOLERANCE[k]:.0%})' for k, v in errors.items()
               if not abs(v) <= TOLERANCE[k]}
    assert not outside, outside
    in_se = {}
    for row in fit['parameters']:
        if row['key'] in TOLERANCE:
            miss = row['estimate'] - getattr(hidden, parameters.FIELDS[row['key']])
            se = row['standard_error']
            in_se[row['key']] = miss / se if se and se > 0 else float('inf')
    assert set(in_se) == set(TOLERANCE)
    far = {k: f'{z:+.1f} SE' for k, z in in_se.items() if not abs(z) <= STANDARD_ERRORS}
    assert not far, far
    # An estimate off by more than UNTRUSTED is one the report must warn about.
    silent = {k: f'{v:+.1%}' for k, v in errors.items()
              if abs(v) > UNTRUSTED and k not in warned}
    assert not silent, (silent, fit['warnings'])


def test_identified_model_tracks_as_the_true_one(identified):
    rig, _ = identified
    hidden = model_check.axis_from_file(HIDDEN)
    rows = model_check.three_way(hidden, {'nominal': model_check.axis_from_file(),
                                          'identified': model_check.axis_from_file(rig),
                                          'true': hidden},
                                 files=[*default_files(), SMC_AXIS_MODEL])
    print(model_check.table_text(rows))
    assert all(r.failure == '' for r in rows), [r.reason for r in rows if r.failure]
    ratio = model_check.ratio_to(rows)
    for law in ('fl', 'smc'):
        assert ratio[law, 'identified'] <= IDENTIFIED_RATIO, (law, ratio)
        assert ratio[law, 'nominal'] >= NOMINAL_RATIO[law], (law, ratio)
