"""plant_node with the effects of a real axis on (docs/model.md): in lockstep it publishes
exactly what the offline Simulator and sensor model give for the same parameters and seed."""
from dataclasses import replace

import pytest

from pneumatic_common.params import load_parameters
from pneumatic_plant.model import AxisParameters, pneumatic_force
from pneumatic_plant.sensor_model import Sensors
from pneumatic_plant.simulator import Simulator
from test_plant_ros import SampleCollector, scripted_voltage

pytestmark = pytest.mark.ros

#: ROS parameter -> value: every effect on at once.
EFFECTS = {'valve.transport_delay_samples': 2, 'valve.dead_zone': 0.3,
           'valve.spool_time_constant': 0.004, 'valve.negative_conductance_ratio': 0.8,
           'model.leakage_conductance': 2e-11, 'sensor.position_noise': 1e-5,
           'sensor.pressure_noise': 200.0, 'sensor.position_resolution': 1e-6,
           'sensor.pressure_resolution': 10.0}
SEED = 7


def test_lockstep_plant_with_every_effect_equals_the_offline_plant(ros, launch):
    samples = 400
    collector = SampleCollector(ros, answer=lambda k, stamp: scripted_voltage(stamp // 1_000_000))
    overrides = [arg for name, value in EFFECTS.items() for arg in ('-p', f'{name}:={value}')]
    plant = launch('pneumatic_plant', 'plant_node', '--ros-args',
                   '-p', 'clock_mode:=lockstep', '-p', 'lockstep_subscribers:=1',
                   '-p', f'noise_seed:={SEED}', *overrides)
    assert ros.spin_until(lambda: len(collector.states) > samples and all(
        len(p) > samples for p in collector.pressures), timeout=60), plant.output()

    params = AxisParameters.from_parameters(dict(load_parameters('plant_node'), **EFFECTS))
    sim, sensors = Simulator(params, 1e-3), Sensors(params, SEED)
    stamps = sorted(collector.states)[:samples + 1]
    assert stamps == [k * 1_000_000 for k in range(samples + 1)]
    noisy = 0
    for k, stamp in enumerate(stamps):
        y, velocity, force = collector.states[stamp]
        expected = sensors.read(stamp, sim.state)
        assert (y, velocity) == expected[:2], f'sample {k}'
        assert (collector.pressures[0][stamp], collector.pressures[1][stamp]) == expected[2:]
        assert force == pneumatic_force(params, *expected[2:])
        noisy += expected != sim.state
        sim.step(scripted_voltage(k))
    assert noisy > samples // 2                       # the readings are not the state
    # and the effects act: the plain plant ends elsewhere
    plain = Simulator(replace(params, transport_delay_samples=0, dead_zone=0.0,
                              spool_time_constant=0.0, negative_conductance_ratio=1.0,
                              leakage_conductance=0.0), 1e-3)
    for k in range(samples):
        plain.step(scripted_voltage(k))
    assert abs(plain.state[0] - sim.state[0]) > 1e-3
