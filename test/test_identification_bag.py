"""identify from bags: a bag written offline (pneumatic_eval.mcap_recorder, the messages the
nodes publish: pneumatic_eval.synthetic's templates) reads into IdentificationData with its
missed period and its unanswered command; a bag without pressures is refused in one line;
the command line runs bag -> rig.yaml + report.
"""
import json

import numpy as np
import pytest

from pneumatic_common import contract
from pneumatic_common.params import default_files, load_parameters
from pneumatic_eval import synthetic
from pneumatic_eval.identification import cli, data as data_module, parameters as P
from pneumatic_eval.identification.data import IdentificationError
from pneumatic_eval.mcap_recorder import BagRecorder, QosProfile
from pneumatic_plant.model import AxisParameters

from test_identification import HIDDEN, excitation_data, hidden

MS = 1_000_000


def write_bag(directory, data, start_ns=5 * 10 ** 9, skip=(), unanswered=(), pressures=True,
              applied=None):
    """A bag of ``data`` (IdentificationData, one segment) as the evaluator records it:
    sample k stamped start_ns + k ms, its pressures of that stamp, its command stamped with
    it; no messages at all for the samples in ``skip``, no command for ``unanswered``;
    with ``applied`` (V per sample), ``valve/applied`` = applied[k] where it is finite (the
    voltage over the period that ended at sample k, as driver_node publishes it)."""
    templates = synthetic._templates()
    qos = [QosProfile.from_rclpy(contract.sample_publisher_qos())]
    recorder = BagRecorder(directory)
    topics = [contract.STATE_TOPIC, contract.COMMAND_TOPIC]
    if pressures:
        topics += list(contract.PRESSURE_TOPICS)
    if applied is not None:
        topics.append(contract.APPLIED_TOPIC)
    channel = {t: recorder.add_topic('/' + t, contract.TOPIC_TYPES[t], qos) for t in topics}
    reference = recorder.add_topic('/reference', contract.TOPIC_TYPES['reference'],
                                   [QosProfile.from_rclpy(contract.reference_publisher_qos())])
    points = np.full(synthetic.REFERENCE_POINTS, 0.3)
    zeros = np.zeros(synthetic.REFERENCE_POINTS)
    recorder.write(reference, templates['reference'].fill(start_ns, y=points, dy=zeros,
                                                          ddy=zeros, dddy=zeros),
                   start_ns, start_ns)
    state, pressure, command = (templates[k] for k in ('state', 'pressure', 'command'))
    skip, unanswered = set(skip), set(unanswered)
    for k in range(len(data)):
        if k in skip:
            continue
        stamp = start_ns + k * MS
        write = recorder.write
        write(channel[contract.STATE_TOPIC], state.fill(stamp, y=data.position[k],
                                                        dy=data.velocity[k], effort=0.0),
              stamp + 100_000, stamp)
        if pressures:
            for topic, values in zip(contract.PRESSURE_TOPICS,
                                     (data.pressure_1, data.pressure_2)):
                write(channel[topic], pressure.fill(stamp, p=values[k]), stamp + 100_000,
                      stamp)
        if applied is not None and np.isfinite(applied[k]):
            write(channel[contract.APPLIED_TOPIC], command.fill(stamp, v=applied[k]),
                  stamp + 100_000, stamp)
        if k not in unanswered:
            write(channel[contract.COMMAND_TOPIC], command.fill(stamp, v=data.voltage[k]),
                  stamp + 300_000, stamp)
    recorder.close()
    return directory


@pytest.fixture(scope='module')
def short():
    return excitation_data(hidden(), duration=2.0)


def test_a_bag_reads_into_identification_data(short, tmp_path):
    bag = write_bag(tmp_path / 'bag', short, skip=(500,), unanswered=(700,))
    data = data_module.load([bag])
    assert data.period == pytest.approx(1e-3)
    assert len(data) == len(short) - 1
    assert data.segments() == [(0, 500), (500, len(short) - 1)]
    keep = np.ones(len(short), dtype=bool)
    keep[500] = False
    for name in ('position', 'velocity', 'pressure_1', 'pressure_2'):
        assert np.array_equal(getattr(data, name), getattr(short, name)[keep]), name
    assert np.allclose(data.time, short.time[keep])
    # sample 700 of the record is row 699: no command, the one of sample 699 held
    assert not data.answered[699] and data.answered[698]
    assert data.voltage[699] == short.voltage[699]
    assert data.source == (str(bag),)


def test_bags_keep_their_own_segments_and_held_out_parts(short, tmp_path):
    first = write_bag(tmp_path / 'one', short)
    second = write_bag(tmp_path / 'two', short, start_ns=900 * 10 ** 9, skip=(100,))
    data = data_module.load([first, second])
    assert data.source == (str(first), str(second))
    assert len(data) == 2 * len(short) - 1
    assert data.segments() == [(0, 2000), (2000, 2100), (2100, 3999)]
    assert data.bag.tolist() == [0] * 2000 + [1] * 1999
    held = data_module.held_out_mask(data, 0.25)
    assert held[1500:2000].all() and not held[:1500].any()
    assert held[3500:].all() and not held[2000:3499].any()


def test_a_bag_without_pressures_is_refused_in_one_line(short, tmp_path, capsys):
    bag = write_bag(tmp_path / 'bag', short, pressures=False)
    with pytest.raises(IdentificationError, match='pressure'):
        data_module.load([bag])
    assert cli.main([str(bag), '--out', str(tmp_path / 'rig.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('identify: ') and err.count('\n') == 1 and 'pressure' in err
    assert not (tmp_path / 'rig.yaml').exists()


@pytest.mark.parametrize('options', [['--fix', 'model.nonsense=1'], ['--holdout', '1.5'],
                                     ['--free', 'model.stroke'],
                                     ['--fix', 'valve.transport_delay_samples=1.5']])
def test_bad_options_exit_2(options, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([str(tmp_path), '--out', str(tmp_path / 'rig.yaml')] + options)
    assert exit_info.value.code == 2


def test_identify_from_a_bag_writes_the_params_file_and_the_report(tmp_path, capsys):
    """bag -> identify -> rig.yaml (an axis every node reads) and the report. The
    estimates' accuracy is test_identification's subject; here 30 s of data, 22.5 s
    fitted, must still land within 2 % of the hidden values (measured: 0.5 % at most)."""
    bag = write_bag(tmp_path / 'bag', excitation_data(hidden(), duration=30.0))
    out, report_dir = tmp_path / 'rig.yaml', tmp_path / 'report'
    assert cli.main([str(bag), '--out', str(out), '--report', str(report_dir)]) == 0
    printed = capsys.readouterr().out
    assert 'model.mass' in printed and 'held-out free run' in printed
    rig = AxisParameters.from_parameters(load_parameters('smc_node', default_files() + [out]))
    for field, value in HIDDEN.items():
        assert getattr(rig, field) == pytest.approx(value, rel=0.02), field
    for name in ('fit_report.txt', 'fit_report.json', 'free_run.png', 'residuals.png'):
        assert (report_dir / name).stat().st_size > 0, name
    written = json.loads((report_dir / 'fit_report.json').read_text())
    assert {r['key'] for r in written['parameters']} == set(P.DEFAULT_FREE)
    assert written['held_out']['identified']['rms']['position_m'] < 1e-3
