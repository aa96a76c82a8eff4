"""identify with the applied valve voltage (``valve/applied``, docs/interfaces.md).

A realtime device applies whichever command is newest at its tick; a command that arrives a
period late leaves the previous voltage applied one period more, and the bag's commands
(stamped with the sample they answer) do not show it. A bag with ``valve/applied`` tells:
``voltage[i]`` is the applied voltage recorded with the next sample, the
command where there is none (identification.data's rule). Bags are written offline as the
evaluator records them (pneumatic_eval.mcap_recorder, synthetic's message templates).
"""

import numpy as np
import pytest

from pneumatic_eval import bag_reader
from pneumatic_eval.identification import data as data_module, report, simulation_fit
from pneumatic_plant.simulator import Simulator

from test_identification import excitation_data, hidden
from test_identification_bag import write_bag as bag_writer

START_NS = 5 * 10 ** 9


def write_bag(directory, position, velocity, pressure_1, pressure_2, command, applied,
              skip=()):
    """A bag as the evaluator records driver_node's topics (test_identification_bag's
    writer): sample k stamped START_NS + k ms with its pressures, the command answering it
    (``command[k]``) and, where ``applied[k]`` is finite, ``valve/applied`` = applied[k];
    no messages at all for the samples in ``skip``."""
    samples = data_module.from_arrays(1e-3, position, velocity, pressure_1, pressure_2,
                                      command)
    return bag_writer(directory, samples, START_NS, skip=skip, applied=applied)


def late_device(params, command, late, seed=3):
    """What a device does with ``command`` (V, answering each sample) when the commands of
    the samples in ``late`` reach it a period late: (the voltage held over each period,
    measured y, dy, p1, p2 per sample, the model stepped with the held voltage)."""
    sim = Simulator(params, 1e-3)
    held, states, previous = np.zeros(command.size), [], 0.0
    for k, voltage in enumerate(command):
        states.append(sim.state)
        held[k] = previous if k in late else voltage
        previous = held[k]
        sim.step(held[k])
    return held, np.asarray(states).T


@pytest.fixture(scope='module')
def record():
    """2 s of the excitation's commands, 5 % of them late at the device (noise-free hidden
    plant, so that a model with the true parameters and the true voltage runs exactly)."""
    command = excitation_data(hidden(), duration=2.0).voltage
    rng = np.random.default_rng(7)
    late = set(int(k) for k in rng.choice(np.arange(1, command.size), command.size // 20,
                                          replace=False))
    held, (y, dy, p1, p2) = late_device(hidden(noise=False), command, late)
    # valve/applied of sample k: the voltage over the period that ended there (k >= 1)
    applied = np.concatenate(([np.nan], held[:-1]))
    return dict(command=command, held=held, late=late, y=y, dy=dy, p1=p1, p2=p2,
                applied=applied)


def test_the_bag_reader_reads_valve_applied_when_present(record, tmp_path):
    r = record
    bag = write_bag(tmp_path / 'bag', r['y'], r['dy'], r['p1'], r['p2'], r['command'],
                    r['applied'])
    assert bag_reader.read_bag(bag).applied.stamp_ns.size == 0     # not asked for
    recording = bag_reader.read_bag(bag, with_applied=True)
    assert recording.topics['applied'] == '/valve/applied'
    assert recording.applied.stamp_ns.size == r['y'].size - 1
    assert np.array_equal(recording.applied.voltage, r['applied'][1:])
    assert not any('applied' in w for w in recording.warnings)


def test_the_voltage_is_the_applied_one_of_the_next_sample(record, tmp_path):
    """voltage[i] = applied of the next sample, across a missed period too (the device held
    that voltage over every period up to it); the last sample and a sample whose next one
    carries no applied value keep the command; --commands-only's load uses the commands
    throughout."""
    r = record
    n = r['y'].size
    applied = r['applied'].copy()
    applied[801] = np.nan                     # sample 801 published without valve/applied
    bag = write_bag(tmp_path / 'bag', r['y'], r['dy'], r['p1'], r['p2'], r['command'],
                    applied, skip=(500,))
    data = data_module.load([bag])
    assert data.segments() == [(0, 500), (500, n - 1)]
    row = np.delete(np.arange(n), 500)        # record sample of each row
    fallback = {800, n - 1}                   # next without applied, the last sample
    # sample 499's next is 501: it holds what the device reported applying up to 501
    expected = np.array([r['command'][k] if k in fallback else
                         r['applied'][501] if k == 499 else r['held'][k] for k in row])
    assert np.array_equal(data.voltage, expected)
    assert data.applied.tolist() == [k not in fallback for k in row]
    assert data.applied_share() == pytest.approx((n - 1 - 2) / (n - 1))
    late_rows = [i for i, k in enumerate(row) if k in r['late'] and k not in fallback]
    differs = data.voltage != r['command'][row]
    # only late commands (and the sample before the skipped one, which holds sample 500's
    # voltage too) make a difference, and (but where two equal commands follow each
    # other) every late one does
    assert not differs[~np.isin(np.arange(row.size), late_rows + [499])].any()
    assert np.mean(differs[late_rows]) > 0.9
    commands = data_module.load([bag], use_applied=False)
    assert not commands.applied.any()
    assert np.array_equal(commands.voltage, r['command'][row])
    result = {'voltage_source': {'applied_share': data.applied_share(),
                                 'applied_samples': int(data.applied.sum()),
                                 'command_samples': int((~data.applied).sum())}}
    assert 'valve/applied' in report.voltage_source_text(result)
    assert 'no valve/applied' in report.voltage_source_text({})


def test_with_the_applied_voltage_the_true_model_runs_free_exactly(record, tmp_path):
    """The true parameters' free run on the late device's record: with the applied voltage
    only the windows' smoothed start states err (measured: 0.01 mm RMS), with the answering
    commands the late ones add the rest (measured: 0.87 mm RMS)."""
    r = record
    bag = write_bag(tmp_path / 'bag', r['y'], r['dy'], r['p1'], r['p2'], r['command'],
                    r['applied'])
    true = hidden(noise=False)
    errors = {}
    for name, use in (('applied', True), ('command', False)):
        data = data_module.load([bag], use_applied=use)
        errors[name] = simulation_fit.free_run_error(data, true)['rms']['position_m']
    print(f'free-run RMS with the true parameters: {errors}')
    assert errors['applied'] < 0.1 * errors['command']
