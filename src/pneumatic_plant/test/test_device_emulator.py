"""The device emulator (ROS-free) on a fake link and a fake clock: its watchdog, command
checks, sensor frames and deadline loop, without sleeping."""
import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_plant import device_protocol as protocol
from pneumatic_plant.device_emulator import (EmulatorCore, EmulatorSettings, parse_arguments,
                                             run_realtime)
from pneumatic_plant.device_protocol import CommandFlags, CommandFrame, SensorStatus
from pneumatic_plant.simulator import Simulator


class FakeLink:
    """DatagramTransport stand-in: ``inbox`` is what the emulator will receive."""

    def __init__(self):
        self.inbox, self.sent = [], []

    def send(self, data):
        self.sent.append(data)

    def receive(self, timeout):
        return self.inbox.pop(0) if self.inbox else None

    def close(self):
        pass

    def frames(self):
        return [protocol.unpack_sensor(data) for data in self.sent]


def make_emulator(**overrides):
    values = load_parameters('device_emulator')
    values.update(overrides)
    link = FakeLink()
    return EmulatorCore(EmulatorSettings.from_parameters(values), link), link


def command(sequence, volts, enable=True):
    flags = CommandFlags.ENABLE if enable else CommandFlags(0)
    return protocol.pack_command(CommandFrame(sequence, 0, round(volts * 1000), flags))


def test_the_valve_stays_at_zero_until_the_first_valid_command():
    emulator, link = make_emulator()
    for k in range(5):
        emulator.tick(k * 1e-3)
    first = link.frames()[-1]
    assert first.applied_voltage_mv == 0
    assert first.status & SensorStatus.WATCHDOG_TRIPPED
    assert not first.status & SensorStatus.ENABLED
    link.inbox.append(command(1, 2.5))
    emulator.tick(5e-3)
    frame = link.frames()[-1]
    assert frame.applied_voltage_mv == 2500 and frame.last_command_sequence == 1
    assert frame.status & SensorStatus.ENABLED and not frame.status & SensorStatus.WATCHDOG_TRIPPED


def test_watchdog_zeroes_the_valve_when_commands_stop_and_reports_it():
    emulator, link = make_emulator(watchdog_timeout=0.02)
    link.inbox.append(command(1, 4.0))
    emulator.tick(0.0)
    for k in range(1, 40):
        emulator.tick(k * 1e-3)
    frames = link.frames()
    applied = [f.applied_voltage_mv for f in frames]
    assert applied[:21] == [4000] * 21           # held up to and including t = 20 ms
    assert applied[21:] == [0] * 19              # zero from 21 ms on
    assert all(f.status & SensorStatus.WATCHDOG_TRIPPED for f in frames[21:])
    assert not any(f.status & SensorStatus.ENABLED for f in frames[21:])
    assert emulator.counters.watchdog_trips == 1
    link.inbox.append(command(2, -1.0))          # a valid command clears the trip
    emulator.tick(0.040)
    assert link.frames()[-1].applied_voltage_mv == -1000
    assert not link.frames()[-1].status & SensorStatus.WATCHDOG_TRIPPED


def test_a_stall_of_the_emulator_itself_does_not_trip_the_watchdog():
    """The host cannot answer frames that were never sent: after a 0.5 s late wake-up the
    watchdog still waits its 20 ms of frames without a command."""
    emulator, link = make_emulator(watchdog_timeout=0.02)
    link.inbox.append(command(1, 4.0))
    emulator.tick(0.0)
    emulator.tick(0.5, periods=500)              # woke up 499 periods late
    assert link.frames()[-1].applied_voltage_mv == 4000
    assert emulator.counters.watchdog_trips == 0
    for k in range(1, 16):                       # as after a command at 0.499 s: held
        emulator.tick(0.5 + k * 1e-3)
    assert emulator.counters.watchdog_trips == 0
    for k in range(16, 26):                      # ... until 20 ms after that
        emulator.tick(0.5 + k * 1e-3)
    assert emulator.counters.watchdog_trips == 1
    assert link.frames()[-1].applied_voltage_mv == 0


def test_invalid_or_old_commands_neither_apply_nor_feed_the_watchdog():
    emulator, link = make_emulator(watchdog_timeout=0.005)
    link.inbox.append(command(10, 3.0))
    emulator.tick(0.0)
    good = command(11, -6.0)
    link.inbox += [good[:-1] + bytes([good[-1] ^ 1]),  # checksum
                   b'XY' + good[2:],                     # magic
                   good[:9],                             # truncated
                   command(10, -6.0),                    # repeated sequence
                   command(9, -6.0)]                     # older sequence
    emulator.tick(1e-3)
    assert link.frames()[-1].applied_voltage_mv == 3000
    rejected = emulator.counters.commands_rejected
    assert (rejected['checksum'], rejected['magic'], rejected['length']) == (1, 1, 1)
    assert emulator.counters.commands_old == 2
    for k in range(2, 8):                                 # nothing valid since t = 0
        emulator.tick(k * 1e-3)
    assert link.frames()[-1].applied_voltage_mv == 0 and emulator.tripped
    link.inbox.append(command(1, 1.5))                    # a restarted host: accepted
    emulator.tick(8e-3)
    assert link.frames()[-1].applied_voltage_mv == 1500


def test_enable_clear_or_an_out_of_range_voltage_is_made_safe():
    emulator, link = make_emulator()
    link.inbox.append(command(1, 5.0, enable=False))
    emulator.tick(0.0)
    frame = link.frames()[-1]
    assert frame.applied_voltage_mv == 0 and not frame.status & SensorStatus.ENABLED
    link.inbox.append(command(2, 30.0))
    emulator.tick(1e-3)
    limit = emulator.settings.axis.voltage_max
    assert link.frames()[-1].applied_voltage_mv == round(limit * 1000)
    assert emulator.counters.commands_clamped == 1


def test_sensor_frames_carry_the_model_state_in_raw_counts():
    emulator, link = make_emulator()
    reference = Simulator(emulator.settings.axis, emulator.settings.period)
    for k in range(50):
        link.inbox.append(command(k + 1, 3.0))
        emulator.tick(k * 1e-3)
        reference.step(3.0)
    frames = link.frames()
    assert [f.sequence for f in frames] == list(range(1, 51))
    assert frames[-1].device_time_us == 49_000
    cal = emulator.settings.calibration
    y, velocity, p1, p2 = reference.state
    last = frames[-1]
    assert cal.position.to_physical(last.position_raw) == pytest.approx(y, abs=1e-6)
    assert cal.velocity_to_physical(last.velocity_raw) == pytest.approx(velocity, abs=1e-6)
    assert cal.pressure_1.to_physical(last.pressure_1_raw) == pytest.approx(p1, abs=20)
    assert cal.pressure_2.to_physical(last.pressure_2_raw) == pytest.approx(p2, abs=20)
    assert last.status & SensorStatus.HAS_VELOCITY


def test_noise_is_seeded_and_velocity_can_be_left_out():
    runs = []
    for _ in range(2):
        emulator, link = make_emulator(**{'sensor.position_noise': 1e-4,
                                          'sensor.pressure_noise': 500.0},
                                       seed=3, send_velocity=False)
        for k in range(20):
            emulator.tick(k * 1e-3)
        runs.append([(f.position_raw, f.pressure_1_raw) for f in link.frames()])
        assert not any(f.status & SensorStatus.HAS_VELOCITY for f in link.frames())
    assert runs[0] == runs[1]
    assert len({raw for raw, _ in runs[0]}) > 10      # noisy: readings differ


class FakeClock:
    """A clock that only moves when the loop sleeps (plus an optional late wake-up)."""

    def __init__(self, late=None):
        self.t = 100.0
        self.late = late or {}
        self.sleeps = 0

    def __call__(self):
        return self.t

    def sleep(self, seconds):
        self.sleeps += 1
        self.t += seconds + self.late.get(self.sleeps, 0.0)


def test_the_loop_keeps_absolute_deadlines_and_catches_up_a_late_wake_up():
    emulator, link = make_emulator(duration=1.0)
    clock = FakeClock(late={100: 0.0035})   # the 100th sleep oversleeps by 3.5 ms
    periods = run_realtime(emulator, clock=clock, sleep=clock.sleep)
    assert periods == 1000 and emulator.sim.steps == 1000
    assert emulator.counters.missed_periods == 3
    assert len(link.sent) == 1000 - 3
    times = [f.device_time_us for f in link.frames()]
    assert times[:3] == [1000, 2000, 3000]
    assert times[-1] == 1_000_000               # no drift after 1000 periods


def test_configuration_errors_and_command_line_overrides():
    values = parse_arguments(['--local-port', '47999', '--watchdog_timeout', '0.05',
                              '--send-velocity', 'false', '--model.mass', '7.5'])
    settings = EmulatorSettings.from_parameters(values)
    assert (settings.local_port, settings.watchdog_timeout) == (47999, 0.05)
    assert settings.send_velocity is False and settings.axis.mass == 7.5
    values['watchdog_timeout'] = 0.0
    with pytest.raises(ConfigError, match='"watchdog_timeout"'):
        EmulatorSettings.from_parameters(values)


def test_emulator_sensors_match_the_driver_calibration_by_default():
    """The loopback defaults only work if the emulated sensors are the driver's."""
    emulator = load_parameters('device_emulator')
    driver = load_parameters('driver_node')
    names = [n for n in driver if n.startswith('calibration.')]
    assert len(names) == 6
    assert {n: emulator[n] for n in names} == {n: driver[n] for n in names}
    assert (emulator['host_address'], emulator['host_port']) == (driver['local_address'],
                                                                 driver['local_port'])
    assert (emulator['local_address'], emulator['local_port']) == (driver['device_address'],
                                                                   driver['device_port'])
    assert driver['device_address'] == '127.0.0.1' == driver['local_address']


def test_main_stops_with_exit_code_2_naming_a_bad_parameter(capsys):
    from pneumatic_plant.device_emulator import main
    assert main(['--rate-hz', '0', '--local-port', '0']) == 2
    assert '"rate_hz"' in capsys.readouterr().err
    assert main(['--host-address', '127.0.0.300', '--local-port', '0']) == 2
    assert '"host_address"' in capsys.readouterr().err
