"""The identification dither (pneumatic_controllers.dither): a pure function of the sample
stamp, off by default, the same in controller_node's settings and the offline loop."""
import numpy as np
import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_controllers import controller_settings, laws
from pneumatic_controllers.dither import OFF, Dither

MS = 1_000_000   # ns


def test_the_dither_is_a_pure_function_of_the_stamp_held_over_each_interval():
    dither = Dither(1.0, 0.02, seed=3)
    stamps = np.arange(0, 2000) * MS                       # 2 s at 1 kHz
    forward = [dither.voltage(int(s)) for s in stamps]
    backward = [dither.voltage(int(s)) for s in stamps[::-1]][::-1]
    assert forward == backward                              # no state: order does not matter
    assert forward == [Dither(1.0, 0.02, seed=3).voltage(int(s)) for s in stamps]
    assert set(forward) == {-1.0, 1.0}
    values = np.array(forward).reshape(100, 20)             # 100 intervals of 20 samples
    assert np.all(values == values[:, :1])                  # held over each interval
    changes = np.count_nonzero(np.diff(values[:, 0]))
    assert 30 < changes < 70                                # ~ half the intervals switch
    assert 35 < np.count_nonzero(values[:, 0] > 0) < 65
    other = [Dither(1.0, 0.02, seed=4).voltage(int(s)) for s in stamps]
    assert other != forward                                 # the seed picks the sequence


def test_off_returns_the_command_itself_and_invalid_commands_stay_zero():
    command = -0.0
    assert OFF.add(command, 123 * MS) is command
    assert Dither(0.0, 0.02).voltage(5 * MS) == 0.0
    on = Dither(2.0, 0.01, voltage_max=10.0)
    assert on.add(0.0, 7 * MS, invalid=True) == 0.0
    assert on.add(1.0, 7 * MS) == 1.0 + on.voltage(7 * MS)
    assert {on.add(9.5, s * 10 * MS) for s in range(50)} == {7.5, 10.0}    # limited
    assert {on.add(-9.5, s * 10 * MS) for s in range(50)} == {-7.5, -10.0}


def test_the_default_config_has_the_dither_off_and_a_bad_value_names_itself():
    values = load_parameters('pid_node')
    settings = controller_settings.ControllerSettings.from_parameters(
        values, laws.load('pid'))
    assert settings.dither.amplitude == 0.0
    assert settings.dither.voltage_max == values['valve.voltage_max']
    for name, bad in (('controller.dither_amplitude', -1.0),
                      ('controller.dither_hold', 0.0),
                      ('controller.dither_seed', 1.5)):
        with pytest.raises(ConfigError, match=f'"{name}"'):
            controller_settings.ControllerSettings.from_parameters(
                dict(values, **{name: bad}), laws.load('pid'))
    on = controller_settings.ControllerSettings.from_parameters(
        dict(values, **{'controller.dither_amplitude': 1, 'controller.dither_seed': 7}),
        laws.load('pid'))
    assert on.dither == Dither(1.0, values['controller.dither_hold'], 7,
                               values['valve.voltage_max'])
