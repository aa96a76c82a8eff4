"""bench's other parts: the lockstep trial, the offline core loop, the analysis reader.

Each returns its figures as a dict (docs/performance.md names every field).
"""
import math
import time
from pathlib import Path

from pneumatic_common.params import load_parameters
from pneumatic_controllers import laws

from .realtime import BenchError, steady_tracking

LOCKSTEP_TRIAL_S = 5.0            # s of simulated time: compare's default trial
OFFLINE_SIM_S = 20.0              # s simulated by the offline loop


def run_lockstep(controller, work_dir, watcher, env, duration=LOCKSTEP_TRIAL_S):
    """compare's run_trial in lockstep; simulated s per wall s, whole run and steady part
    (between the plant's first and last /diagnostics, start-up excluded)."""
    from ..compare_trial import RunError, run_trial
    import resource
    watcher.clear()
    started = time.monotonic()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        report = run_trial(controller, Path(work_dir) / 'lockstep', duration, 'lockstep', env,
                           60.0 + 20.0 * duration)
    except RunError as exc:
        raise BenchError(f'lockstep: {exc}') from None
    wall = time.monotonic() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
    points = [(t, float(v['sample_time_s'])) for t, n, v in watcher.history
              if n == 'plant_node' and float(v['sample_time_s']) > 0.0]
    steady = math.nan
    if len(points) >= 2 and points[-1][0] > points[0][0]:
        steady = (points[-1][1] - points[0][1]) / (points[-1][0] - points[0][0])
    from ..bag_reader import BagError, read_bag
    bag = Path(work_dir) / 'lockstep' / controller / 'bag'
    try:
        tracking = steady_tracking(read_bag(bag).trial)
    except BagError as exc:
        raise BenchError(f'lockstep: {exc}') from None
    return {'controller': laws.node_name(controller), 'simulated_s': duration,
            'wall_s': round(wall, 3), 'realtime_factor': steady,
            'realtime_factor_with_startup': duration / wall,
            'cpu_seconds': round(cpu, 3), 'cpu_seconds_per_simulated_second': cpu / duration,
            'samples': report['metrics']['samples'], 'I_eu': report['metrics']['I_eu'],
            'steady_max_abs_error_m': tracking['steady_max_abs_error_m'],
            'rms_voltage_v': tracking['rms_voltage_v']}


def build_law(controller):
    """The control law core of ``controller`` (a registry name) from config/, as its node
    builds it."""
    return laws.build(controller, load_parameters(laws.section(controller)))


def run_offline(controller, simulated_s=OFFLINE_SIM_S):
    """The simulator and the control law in one loop, no ROS; simulated s per wall s."""
    from pneumatic_controllers import profiles
    from pneumatic_plant.model import AxisParameters

    from .. import closed_loop
    params = AxisParameters.from_parameters(load_parameters('plant_node'))
    profile = profiles.from_parameters(load_parameters('reference_node'))
    law = build_law(controller)
    started, cpu_started = time.perf_counter(), time.process_time()
    result = closed_loop.run(law, profile, params, simulated_s)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    # The simulator alone on the same trajectory: the loop's voltages replayed open loop
    # give the same states, so the same sub-steps, without the law and the loop around it.
    from pneumatic_plant.simulator import Simulator
    simulator = Simulator(params, 1e-3)
    voltages = result.voltage.tolist()
    replay_started = time.perf_counter()
    for voltage in voltages:
        simulator.step(voltage)
    replay_seconds = time.perf_counter() - replay_started
    return {'controller': laws.node_name(controller), 'simulated_s': simulated_s,
            'wall_s': round(seconds, 3), 'realtime_factor': simulated_s / seconds,
            'cpu_realtime_factor': simulated_s / cpu,
            'simulator_only_realtime_factor': simulated_s / replay_seconds,
            'steady_max_abs_error_m': result.steady_state()[0]}


def run_analysis(work_dir, minutes, bag=None, rosbags_seconds=15.0):
    """analyze's reader on a bag of ``minutes`` at 1 kHz, and the rosbags baseline."""
    from .. import synthetic
    from ..bag_reader import read_bag
    from .reader import rosbags_rate
    figures = {}
    if bag is None:
        bag = Path(work_dir) / 'synthetic'
        started = time.perf_counter()
        synthetic.write_synthetic_bag(bag, duration_s=minutes * 60.0)
        figures['bag_written_s'] = round(time.perf_counter() - started, 2)
        figures['bag_minutes'] = minutes
    bag = Path(bag)
    recording = read_bag(bag)
    figures.update(bag=str(bag), bag_bytes=sum(f.stat().st_size for f in recording.files),
                   messages=recording.messages_read, seconds=round(recording.read_seconds, 3),
                   messages_per_second=recording.messages_per_second)
    count, failed, seconds, complete = rosbags_rate(bag, set(recording.topics.values()),
                                                    rosbags_seconds)
    figures.update(rosbags_messages=count, rosbags_failed=failed,
                   rosbags_seconds=round(seconds, 3), rosbags_complete=complete,
                   rosbags_messages_per_second=(count + failed) / seconds)
    figures['speedup'] = figures['messages_per_second'] / figures['rosbags_messages_per_second']
    return figures
