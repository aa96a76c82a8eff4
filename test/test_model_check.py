"""The three-way check (pneumatic_eval.identification.model_check) on issue 14's hidden axis.

The bounds are the check's purpose, with margin over the measured values (the report of
issue 14): FL carrying the true model has a markedly lower I(e, u) than carrying the nominal
one, and so has the sliding mode carrying its axis model (config/smc_axis_model.yaml); a law carrying a model read from a params file gives the same row as one carrying
the same parameters; a reference beyond the plant's force is flagged by its force ratio.
"""
import dataclasses
from pathlib import Path

import pytest

from pneumatic_common.params import default_files
from pneumatic_eval.identification import model_check

ROOT = Path(__file__).resolve().parents[1]
HIDDEN = ROOT / 'test' / 'identification' / 'hidden_axis.yaml'
SMC_AXIS_MODEL = ROOT / 'config' / 'smc_axis_model.yaml'


@pytest.fixture(scope='module')
def axes():
    return model_check.axis_from_file(HIDDEN), model_check.axis_from_file()


def test_hidden_axis_file_is_the_issue_14_plant(axes):
    hidden, nominal = axes
    expected = dict(mass=7.5, viscous_friction=300.0, coulomb_friction=20.0,
                    conductance_max=0.8e-7, negative_conductance_ratio=1.125, dead_zone=0.3,
                    spool_time_constant=5e-3, dead_volume_1=1.8e-5, dead_volume_2=2.2e-5,
                    supply_pressure=5.8e5, position_noise=1e-5, pressure_noise=300.0,
                    position_resolution=1e-6, pressure_resolution=50.0)
    for name, value in expected.items():
        assert getattr(hidden, name) == pytest.approx(value), name
    # Every other value is the nominal one.
    rest = {f.name for f in dataclasses.fields(hidden)} - set(expected)
    assert {n: getattr(hidden, n) for n in rest} == {n: getattr(nominal, n) for n in rest}


@pytest.fixture(scope='module')
def rows(axes):
    hidden, nominal = axes
    return model_check.three_way(hidden, {'nominal': nominal, 'true': hidden,
                                          'file': model_check.axis_from_file(HIDDEN)})


def test_true_model_beats_nominal_for_fl(rows):
    by = {(r.law, r.model): r for r in rows}
    assert [(r.law, r.model) for r in rows] == [
        (law, m) for law in ('fl', 'smc') for m in ('nominal', 'true', 'file')]
    assert all(r.failure == '' for r in rows), [r.reason for r in rows if r.failure]
    assert by['fl', 'nominal'].I_eu > 2.0 * by['fl', 'true'].I_eu
    assert by['fl', 'nominal'].rms_error_m > 2.0 * by['fl', 'true'].rms_error_m
    for law in ('fl', 'smc'):
        assert by[law, 'true'].force_ratio < 1.0


def test_true_model_beats_nominal_for_smc_carrying_its_axis_model(axes):
    hidden, nominal = axes
    rows = model_check.three_way(hidden, {'nominal': nominal, 'true': hidden}, laws=('smc',),
                                 files=[*default_files(), SMC_AXIS_MODEL])
    by = {r.model: r for r in rows}
    assert by['nominal'].I_eu > 1.05 * by['true'].I_eu
    assert by['nominal'].steady_max_abs_error_m > 3.0 * by['true'].steady_max_abs_error_m


def test_model_from_a_file_gives_the_same_row(rows):
    by = {(r.law, r.model): r for r in rows}
    for law in ('fl', 'smc'):
        assert dataclasses.replace(by[law, 'file'], model='true') == by[law, 'true']


def test_tables_name_every_row_and_the_ratio(rows):
    text = model_check.table_text(rows)
    markdown = model_check.table_markdown(rows)
    ratios = model_check.ratio_to(rows)
    assert ratios['fl', 'true'] == 1.0 and ratios['fl', 'nominal'] > 2.0
    assert len(text.splitlines()) == 1 + len(rows)
    assert len(markdown.splitlines()) == 2 + len(rows)
    assert f'{ratios["fl", "nominal"]:.3f}' in markdown


def test_papers_sine_is_beyond_the_hidden_plant(axes):
    hidden, nominal = axes
    (row,) = model_check.three_way(hidden, {'nominal': nominal}, laws=('fl',), duration=1.0,
                                   profile=None)
    assert row.force_ratio > 1.0
