"""How fast the closed loop runs, compiled and in Python, and what stepping many trials at
once as numpy arrays could reach at best (docs/performance.md, "The compiled closed loop").

    python -m pneumatic_eval.fast_loop_bench [--law smc] [--runs 5] [--cold]

prints the real-time factor (simulated s per CPU s of this process: one core) of
closed_loop.run and fast_loop.run_fast on the paper's trial as compare runs it (config's
plant, reference and law, 5 s), the first run_fast call's time (``--cold``: with an empty
numba cache in a temporary directory), and the array approach's bound: the CPU time of
one numpy elementwise operation on arrays of 300 and 1000 floats, times
:data:`OPS_PER_RK4_STAGE` operations per RK4 stage, 4 stages per sub-step, the trial's mean
sub-steps per period.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

#: numpy elementwise operations (one ufunc call each: +, *, /, compare, sqrt, exp, tanh,
#: maximum, where) that one RK4 stage of the model needs on arrays of trials, each trial
#: with its own parameters and valve, every branch computed and selected with np.where:
#: the chamber volumes and their floors (7), per chamber the flow's direction, ratio,
#: choked / subsonic / laminar branches and sign (19 x 2), force and viscous friction (6),
#: Coulomb and Stribeck friction (10), both end stops (24), the leak (4), the four
#: derivatives (15), the stage's argument x + c h k (8) and its share of the RK4 sum (7).
OPS_PER_RK4_STAGE = {'chamber volumes': 7, 'orifice flows': 38, 'force, viscous': 6,
                     'Coulomb, Stribeck': 10, 'end stops': 24, 'leak': 4, 'derivatives': 15,
                     'stage argument': 8, 'RK4 sum share': 7}


def paper_trial(law_name: str):
    """(law factory, profile, plant) of the paper's trial as compare runs it."""
    from pneumatic_common.params import load_parameters
    from pneumatic_controllers import laws, profiles
    from pneumatic_plant.model import AxisParameters
    plant = AxisParameters.from_parameters(load_parameters('plant_node'))
    profile = profiles.from_parameters(load_parameters('reference_node'))
    values = load_parameters(laws.section(law_name))
    return (lambda: laws.build(law_name, values)), profile, plant


def loop_speed(law_name: str = 'smc', runs: int = 5, duration: float = 5.0) -> dict:
    """{first_call_s, python: [factors], fast: [factors], substeps}: the first run_fast
    call's wall time, then ``runs`` real-time factors (CPU time) of each loop, and the
    trial's mean RK4 sub-steps per period."""
    from pneumatic_plant.simulator import Simulator

    from . import closed_loop, fast_loop
    law, profile, plant = paper_trial(law_name)
    started = time.perf_counter()
    result = fast_loop.run_fast(law(), profile, plant, duration)
    first = time.perf_counter() - started
    factors = {'python': [], 'fast': []}
    for _ in range(runs):
        for name, loop in (('python', closed_loop.run), ('fast', fast_loop.run_fast)):
            controller = law()
            started = time.process_time()
            loop(controller, profile, plant, duration)
            factors[name].append(duration / (time.process_time() - started))
    simulator = Simulator(plant, 1e-3)
    substeps = []
    for voltage in result.voltage.tolist():
        simulator.step(voltage)
        substeps.append(simulator.last_substeps)
    return {'first_call_s': first, **factors, 'substeps': float(np.mean(substeps))}


def numpy_operation_us(size: int, repeats: int = 7, calls: int = 20000) -> dict:
    """{operation: CPU us per call, best of ``repeats``} on arrays of ``size`` floats."""
    rng = np.random.default_rng(0)
    a, b = rng.random(size) + 0.5, rng.random(size) + 0.5
    out, mask = np.empty(size), a > 0.9
    operations = {'multiply': lambda: np.multiply(a, b, out=out),
                  'divide': lambda: np.divide(a, b, out=out),
                  'compare': lambda: np.less_equal(a, b),
                  'sqrt': lambda: np.sqrt(a, out=out),
                  'where': lambda: np.where(mask, a, b)}
    result = {}
    for name, operation in operations.items():
        best = []
        for _ in range(repeats):
            started = time.process_time()
            for _ in range(calls):
                operation()
            best.append((time.process_time() - started) / calls)
        result[name] = min(best) * 1e6
    return result


def array_bound(trials: int, operation_us: float, substeps: float,
                period: float = 1e-3) -> float:
    """Upper bound of the real-time factor per trial and core when ``trials`` trials step
    together as arrays: simulated s per CPU s, counting the model's RK4 operations only
    (no law, valve or sensors), ``substeps`` sub-steps per period for every trial."""
    per_period = 4 * substeps * sum(OPS_PER_RK4_STAGE.values()) * operation_us * 1e-6
    return trials * period / per_period


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--law', default='smc')
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--cold', action='store_true',
                        help='compile into an empty numba cache (a temporary directory)')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as cold:
        if args.cold:
            os.environ['NUMBA_CACHE_DIR'] = cold
        speed = loop_speed(args.law, args.runs)
    print(f"{args.law}, paper trial 5 s: first run_fast call {speed['first_call_s']:.2f} s"
          f" ({'empty' if args.cold else 'existing'} numba cache); mean RK4 sub-steps "
          f"per period {speed['substeps']:.2f}")
    for name in ('python', 'fast'):
        values = speed[name]
        print(f'  {name:6s} real-time factor {min(values):.0f}-{max(values):.0f}x '
              f'(CPU time, {len(values)} runs: {", ".join(f"{v:.0f}" for v in values)})')
    ops = sum(OPS_PER_RK4_STAGE.values())
    for size in (300, 1000):
        costs = numpy_operation_us(size)
        low, high = min(costs.values()), max(costs.values())
        print(f'  numpy, {size} trials: {low:.2f}-{high:.2f} us per operation '
              f'({", ".join(f"{k} {v:.2f}" for k, v in costs.items())}); {ops} per RK4 stage '
              f'-> at most {array_bound(size, high, speed["substeps"]):.0f}-'
              f'{array_bound(size, low, speed["substeps"]):.0f}x real time per trial')


if __name__ == '__main__':
    main()
