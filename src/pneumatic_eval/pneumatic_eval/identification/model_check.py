"""The three-way check: a law on one plant, carrying each of several models.

Issue 14's acceptance: FL and SMC run on the (hidden) plant with the nominal model, with the
identified one and with the true parameters; the identified model must track within 1.5x of
the true one's error index while the nominal one does measurably worse.

Each run is one trial of the robustness study (:func:`pneumatic_eval.study.trial.simulate`),
so the loop, the failure rules and the metrics are the study's: reference_node's sine
(config/nodes.yaml, the paper's 1 Hz, with :data:`DEFAULT_PROFILE`'s amplitude) for
``duration`` s, the plant with every effect of its
file (dead zone, spool lag, asymmetry, sensor noise seeded by ``seed``), the law's own
section of config/nodes.yaml with the axis parameters replaced by the model's. I(e, u) uses
the nominal valve (config/axis.yaml's voltage_max and C_max) in every row, as in the study,
so u is the same function of the commanded voltage in every row and the indices compare.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

from pneumatic_common.params import default_files, load_parameters
from pneumatic_plant.model import PARAMETER_NAMES, AxisParameters

from ..study import cli as study_cli
from ..study import spec as study_spec
from ..study import trial as study_trial

#: The paper's trial length is 5 s; the check runs 10 s (ten periods of the 1 Hz sine).
DEFAULT_DURATION = 10.0
#: The check's reference: the paper's 1 Hz sine about 0.25 m with 0.10 m amplitude, not
#: 0.15 m. A reference must need less force than the plant can give (the study's
#: force_ratio < 1, each row's force_ratio): on issue 14's hidden axis (more mass and
#: friction, less supply) the paper's 0.15 m needs more, and where the valve is at its limit
#: the model a law carries does not change what it can do.
DEFAULT_PROFILE = {'sine_amplitude': 0.10}


@dataclass(frozen=True)
class CheckRow:
    """One law carrying one model on the plant. ``I_eu`` is I(e, u) (paper, sec. I);
    errors in m (steady: from the evaluator's steady_state_after on); ``saturated_share``
    of the samples at the law's output limit; ``force_ratio`` the study's (the reference's
    peak force need per the plant's largest force); ``failure`` the
    study's failure kind ('' for none) and ``reason``."""

    law: str
    model: str
    I_eu: float
    rms_error_m: float
    max_abs_error_m: float
    steady_max_abs_error_m: float
    saturated_share: float
    force_ratio: float
    failure: str
    reason: str


def flat_values(params: AxisParameters) -> dict:
    """{ROS name: value} of every axis parameter (config/axis.yaml's names)."""
    return {PARAMETER_NAMES[f.name]: getattr(params, f.name) for f in fields(params)}


def _tasks(plant: AxisParameters, models: dict, laws: tuple, duration: float, seed: int,
           files, profile) -> list:
    """[(law, model name, the study's TrialTask)] of :func:`three_way`."""
    files = list(default_files() if files is None else files)
    trial = {**(profile or {}), 'duration': float(duration)}
    spec = study_spec.parse({'laws': list(laws), 'trial': trial,
                             'trials_per_law': 1, 'seed': int(seed), 'distributions': {}},
                            where='three_way')
    settings, law_values = study_cli.settings_of(spec, files)
    draw = tuple(sorted(flat_values(plant).items()))
    tasks = []
    for law in laws:
        for name, carried in models.items():
            values = dict(law_values[law])
            values.update(flat_values(carried))
            # Mode 'nominal': the law keeps law_values, here the carried model's.
            tasks.append((law, name, study_trial.TrialTask(
                law, 0, 'nominal', draw, int(seed), settings, tuple(sorted(values.items())),
                '')))
    return tasks


def three_way(plant: AxisParameters, models: dict[str, AxisParameters],
              laws: tuple = ('fl', 'smc'), duration: float = DEFAULT_DURATION,
              seed: int = 0, files: list | None = None,
              profile: dict | None = DEFAULT_PROFILE) -> list[CheckRow]:
    """Run each law of ``laws`` on ``plant`` once per model of ``models`` (name -> the
    parameters the law carries): rows in the order law, model.

    :param duration: s of the sine; ``seed``: the sensor noise's seed (the same in every
        row, so rows differ only in the model); ``files``: the parameter files of the
        laws' settings and the sine (default config/axis.yaml + config/nodes.yaml);
        ``profile``: reference_node parameters replacing the files' (None: the files' own,
        the paper's sine).
    :raises ConfigError: a law's settings or the profile are unusable.
    """
    rows = []
    for law, name, task in _tasks(plant, models, laws, duration, seed, files, profile):
        row = study_trial.run_trial(task)
        rows.append(CheckRow(law, name, row['I_eu'], row['rms_error_m'],
                             row['max_abs_error_m'], row['steady_max_abs_error_m'],
                             row['saturation_share'], row['force_ratio'], row['failure'],
                             row['reason']))
    return rows


def trajectories(plant: AxisParameters, models: dict[str, AxisParameters],
                 laws: tuple = ('fl', 'smc'), duration: float = DEFAULT_DURATION,
                 seed: int = 0, files: list | None = None,
                 profile: dict | None = DEFAULT_PROFILE) -> dict:
    """{(law, model): the run's LoopResult (t, y, y_d, voltage, ...)} of :func:`three_way`'s
    runs (the same arguments), for figures."""
    return {(law, name): study_trial.simulate(task, keep=True)[1]
            for law, name, task in _tasks(plant, models, laws, duration, seed, files, profile)}


_COLUMNS = (('law', 'law', '{}'), ('model', 'model', '{}'),
            ('I(e,u)', 'I_eu', '{:.4g}'), ('RMS e [mm]', 'rms_error_m', '{:.3f}'),
            ('max |e| [mm]', 'max_abs_error_m', '{:.3f}'),
            ('steady max |e| [mm]', 'steady_max_abs_error_m', '{:.3f}'),
            ('saturated [%]', 'saturated_share', '{:.1f}'),
            ('force ratio', 'force_ratio', '{:.2f}'), ('failure', 'failure', '{}'))
_SCALE = {'rms_error_m': 1e3, 'max_abs_error_m': 1e3, 'steady_max_abs_error_m': 1e3,
          'saturated_share': 100.0}


def _cells(row: CheckRow) -> list[str]:
    cells = []
    for _, attr, fmt in _COLUMNS:
        value = getattr(row, attr)
        cells.append(fmt.format(value * _SCALE.get(attr, 1)) if attr in _SCALE
                     else fmt.format(value) if value != '' else '-')
    return cells


def ratio_to(rows: list[CheckRow], reference: str = 'true') -> dict:
    """{(law, model): I(e,u) / I(e,u) of the same law carrying ``reference``}."""
    base = {r.law: r.I_eu for r in rows if r.model == reference}
    return {(r.law, r.model): r.I_eu / base[r.law] for r in rows if r.law in base}


def table_text(rows: list[CheckRow], reference: str = 'true') -> str:
    """Aligned text table, with each row's I(e,u) per the ``reference`` model's."""
    ratios = ratio_to(rows, reference)
    head = [c[0] for c in _COLUMNS] + [f'I / I_{reference}']
    body = [_cells(r) + [f'{ratios.get((r.law, r.model), float("nan")):.3f}'] for r in rows]
    widths = [max(len(x) for x in col) for col in zip(head, *body)]
    lines = ['  '.join(c.ljust(w) for c, w in zip(line, widths)) for line in [head] + body]
    return '\n'.join(lines)


def table_markdown(rows: list[CheckRow], reference: str = 'true') -> str:
    """The same table in markdown."""
    ratios = ratio_to(rows, reference)
    head = [c[0].replace('|', '\\|') for c in _COLUMNS] + [f'I / I_{reference}']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(_cells(r) + [f'{ratios.get((r.law, r.model), float("nan")):.3f}'])
              + ' |' for r in rows]
    return '\n'.join(lines)


def axis_from_file(path=None) -> AxisParameters:
    """The axis parameters a node reads with ``--params-file path`` (config/ first, the file
    winning; None: config/ alone). :raises ConfigError: the file is unusable."""
    extra = [] if path is None else [path]
    return AxisParameters.from_parameters(load_parameters('plant_node',
                                                          default_files() + extra))
