"""The identification excitation run offline, as the nodes run it (ROS-free).

config/excitation.yaml is a params file for reference_node (the multisine) and pid_node
(the PID and the dither); :func:`run_excitation` builds both from it over config/ (as the
nodes do with ``--params-file config/excitation.yaml``: their axis is config/axis.yaml's)
and runs them against a plant (its effects and sensor noise included) in
:func:`pneumatic_eval.closed_loop.run`, the lockstep loop's twin. The samples are those
the sensors report, with the command answering each (docs/identification.md).

``python -m pneumatic_eval.identification.excitation_run [--plant FILE] [--duration S]
[--seed N] [--excitation FILE]`` prints the coverage (:mod:`.coverage`) of a run.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from pneumatic_common.params import ConfigError, config_dir, default_files, load_parameters
from pneumatic_controllers import laws, profiles
from pneumatic_controllers.dither import Dither
from pneumatic_eval import closed_loop
from pneumatic_plant.model import AxisParameters

from .coverage import coverage, coverage_text

#: The excitation's params file, beside config/axis.yaml.
EXCITATION_FILE = 'excitation.yaml'
#: s: the run's default length (docs/identification.md: why).
DEFAULT_DURATION = 60.0


def default_excitation() -> Path:
    """config/excitation.yaml (the installed config/ or the checkout's)."""
    return config_dir() / EXCITATION_FILE


def excitation_parts(excitation: str | Path | None = None, files=()) -> tuple:
    """(profile, pid law, dither, period s) of the excitation file over config/ and
    ``files`` (further params files, e.g. a rig's axis, given to the controller too).

    :raises ConfigError: naming the parameter that is unusable."""
    chain = default_files() + [Path(f) for f in files] + [
        Path(excitation) if excitation is not None else default_excitation()]
    reference = load_parameters('reference_node', chain)
    controller = load_parameters(laws.node_name('pid'), chain)
    profile = profiles.from_parameters(reference)
    law = laws.build('pid', controller)
    period = float(reference['sample_period'])
    return profile, law, Dither.from_parameters(controller), period


def run_excitation(plant_params: AxisParameters, duration: float = DEFAULT_DURATION,
                   seed: int = 0, excitation: str | Path | None = None) -> dict:
    """The excitation (config/excitation.yaml, or ``excitation``) on ``plant_params``.

    :param plant_params: the simulated axis, its effects and sensor noise included.
    :param duration: s; ``seed``: of the sensor noise (closed_loop.run's).
    :returns: {'period': s, 'time': s, 'position': m, 'velocity': m/s, 'pressure_1': Pa,
        'pressure_2': Pa (as the sensors measured them), 'voltage': V (the command
        answering each sample), 'true_position': m, 'reference': m}; numpy arrays but
        'period'.
    :raises RuntimeError: the plant's state became non-finite.
    """
    profile, law, dither, period = excitation_parts(excitation)
    result = closed_loop.run(law, profile, plant_params, duration, period=period, seed=seed,
                             dither=dither, measured=True)
    if result.failure is not None:
        raise RuntimeError(result.failure)
    measured = result.measured
    return dict(period=period, time=result.t, position=measured[:, 0],
                velocity=measured[:, 1], pressure_1=measured[:, 2],
                pressure_2=measured[:, 3], voltage=result.voltage, true_position=result.y,
                reference=result.y_d)


def run_coverage(plant_params: AxisParameters, duration: float = DEFAULT_DURATION,
                 seed: int = 0, excitation: str | Path | None = None) -> dict:
    """:func:`coverage` of :func:`run_excitation` (the true position for the end-stop
    margin; the measured samples for the rest)."""
    run = run_excitation(plant_params, duration, seed, excitation)
    values = coverage(plant_params, run['position'], run['velocity'], run['pressure_1'],
                      run['pressure_2'], run['voltage'], run['period'])
    values['stroke_margin'] = float(min(np.min(run['true_position']),
                                        plant_params.stroke - np.max(run['true_position'])))
    return values


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m pneumatic_eval.identification.excitation_run',
        description='Run the identification excitation offline; print what it covers.')
    parser.add_argument('--plant', action='append', default=[], metavar='FILE',
                        help='params file of the simulated axis over config/axis.yaml '
                             '(repeatable); default: config/axis.yaml')
    parser.add_argument('--duration', type=float, default=DEFAULT_DURATION, help='s')
    parser.add_argument('--seed', type=int, default=0, help='of the sensor noise')
    parser.add_argument('--excitation', default=None, metavar='FILE',
                        help='default: config/excitation.yaml')
    args = parser.parse_args(argv)
    try:
        plant = AxisParameters.from_parameters(
            load_parameters('plant_node', default_files() + [Path(f) for f in args.plant]))
        if not args.duration > 0.0:
            raise ConfigError(f'--duration {args.duration!r}: must be > 0 s')
        values = run_coverage(plant, args.duration, args.seed, args.excitation)
    except (ConfigError, RuntimeError) as exc:
        print(f'excitation_run: {exc}', file=sys.stderr)
        return 2
    print(coverage_text(values))
    return 0


if __name__ == '__main__':
    sys.exit(main())
