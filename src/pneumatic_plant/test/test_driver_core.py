"""The driver's core (ROS-free): calibration, frame checks, commands, soft limits, e-stop
latch, stale detection and the keep-alive, on a fake clock and a fake link."""
import math

import pytest

from pneumatic_common.params import ConfigError, load_parameters
from pneumatic_common.velocity import VelocityEstimator
from pneumatic_plant import device_protocol as protocol
from pneumatic_plant.device_protocol import SensorFrame, SensorStatus
from pneumatic_plant.driver import DriverCore
from pneumatic_plant.driver_settings import DriverSettings
from pneumatic_plant.model import pneumatic_force

MS = 1_000_000  # ns
ENABLED = SensorStatus.ENABLED | SensorStatus.HAS_VELOCITY


def make_settings(**overrides):
    values = load_parameters('driver_node')
    values.update(overrides)
    return DriverSettings.from_parameters(values)


class Rig:
    """A DriverCore on a fake link and a fake clock; builds device frames in SI units."""

    def __init__(self, active=True, **overrides):
        self.settings = make_settings(**overrides)
        self.sent = []
        self.core = DriverCore(self.settings, self.sent.append)
        self.sequence = 0
        self.now = 1000 * MS
        # active=True: as activate() leaves it (activate itself needs a fresh frame and is
        # tested on its own).
        self.core.active = active

    def frame(self, y=0.25, v=0.0, p1=3.5e5, p2=3.0e5, status=ENABLED, sequence=None,
              time_us=None):
        if sequence is None:
            self.sequence += 1
            sequence = self.sequence
        cal = self.settings.calibration
        return protocol.pack_sensor(SensorFrame(
            sequence=sequence, device_time_us=time_us if time_us is not None else sequence * 1000,
            position_raw=cal.position.to_counts(y), pressure_1_raw=cal.pressure_1.to_counts(p1),
            pressure_2_raw=cal.pressure_2.to_counts(p2),
            velocity_raw=cal.velocity_to_counts(v), status=int(status)))

    def receive(self, data, advance=MS):
        """Advance the clock, deliver ``data``; the sample stamp is the clock + 7 ns."""
        self.now += advance
        sample = self.core.on_datagram(data, self.now, self.now + 7)
        self.core.poll(self.now)
        return sample

    def command(self, voltage, sample, delay=MS // 5):
        self.now += delay
        return self.core.on_command(voltage, sample.stamp_ns, self.now)

    def advance(self, ns):
        self.now += ns
        self.core.poll(self.now)

    def commands(self):
        """Every command frame sent so far, decoded."""
        return [protocol.unpack_command(data) for data in self.sent]


# -- calibration and configuration -------------------------------------------------------
def test_raw_counts_become_si_values_and_the_net_force():
    rig = Rig(**{'calibration.position_scale': -2.0e-6, 'calibration.position_offset': 0.6,
                 'calibration.pressure_1_offset': 1.0e5, 'calibration.pressure_1_scale': 10.0})
    data = protocol.pack_sensor(SensorFrame(
        sequence=1, device_time_us=0, position_raw=100_000, pressure_1_raw=30_000,
        pressure_2_raw=15_000, velocity_raw=-50_000, status=int(ENABLED)))
    sample = rig.receive(data)
    assert sample.position == pytest.approx(0.6 - 0.2)
    assert sample.velocity == pytest.approx(0.1)   # -2e-6 m/count * -5e4 counts/s
    assert sample.velocity_measured
    assert sample.pressure_1 == pytest.approx(1.0e5 + 3.0e5)
    assert sample.pressure_2 == pytest.approx(3.0e5)
    assert sample.force == pytest.approx(pneumatic_force(rig.settings.axis, 4.0e5, 3.0e5))
    assert sample.stamp_ns == rig.now + 7 and sample.sequence == 1


@pytest.mark.parametrize('name, value, words', [
    ('calibration.position_scale', 0.0, 'non-zero'),
    ('calibration.pressure_2_scale', float('nan'), 'non-zero'),
    ('calibration.position_scale', 1.0e-12, 'i32 field'),
    ('calibration.pressure_1_offset', 5.0e10, 'i32 field'),
    ('pressure_range_max', 5.0e5, 'model.supply_pressure'),
    ('pressure_range_min', 1.5e5, 'model.atmospheric_pressure'),
    ('pressure_range_min', -1.0, 'absolute'),
    ('soft_limit_margin', 0.4, 'model.stroke'),
    ('valve_voltage_limit', 12.0, 'valve.voltage_max'),
    ('stale_timeout', 0.001, 'command_timeout'),
    ('command_timeout', 0.0, '> 0'),
    ('local_port', 'abc', 'int'),
])
def test_impossible_configuration_is_refused_naming_the_parameter(name, value, words):
    with pytest.raises(ConfigError) as err:
        make_settings(**{name: value})
    assert f'"{name}"' in str(err.value) and words in str(err.value)


def test_default_soft_limits_and_voltage_limit_follow_the_axis():
    settings = make_settings()
    assert settings.soft_limits == pytest.approx((0.01, settings.axis.stroke - 0.01))
    assert settings.voltage_limit == settings.axis.voltage_max
    assert make_settings(valve_voltage_limit=3.0).voltage_limit == 3.0


# -- sensor frame checks -----------------------------------------------------------------
def resealed(data, offset, value):
    raw = bytearray(data)
    raw[offset:offset + len(value)] = value
    raw[-2:] = protocol.crc16(bytes(raw[:-2])).to_bytes(2, 'little')
    return bytes(raw)


def test_every_bad_frame_is_dropped_counted_and_never_published():
    rig = Rig()
    good = rig.frame()
    assert rig.receive(good) is not None
    bad = {
        'checksum': good[:-1] + bytes([good[-1] ^ 0xFF]),
        'magic': resealed(good, 0, b'XX'),
        'version': resealed(good, 2, b'\x07'),
        'type': resealed(good, 3, b'\x02'),
        'length': good[:30],
    }
    for data in bad.values():
        assert rig.receive(data) is None
    counters = rig.core.counters
    assert counters.frames_rejected == {kind: 1 for kind in protocol.ERROR_KINDS}
    assert rig.receive(good) is None                            # repeat of sequence 1
    assert rig.receive(rig.frame(sequence=0)) is None           # older than 1
    assert rig.receive(rig.frame(y=0.7)) is None                # beyond the stroke
    assert rig.receive(rig.frame(y=-0.01)) is None
    assert rig.receive(rig.frame(p1=0.0)) is None               # wire break
    assert rig.receive(rig.frame(p2=2.0e6)) is None
    assert rig.receive(rig.frame(v=8.0)) is None                # measured velocity too high
    assert rig.receive(rig.frame(status=ENABLED | SensorStatus.SENSOR_FAULT)) is None
    assert (counters.frames_repeated, counters.frames_old) == (1, 1)
    assert counters.frames_out_of_range == 5 and counters.frames_sensor_fault == 1
    assert counters.frames_published == 1
    assert rig.receive(rig.frame(y=0.3)).position == pytest.approx(0.3)
    level, message, values = rig.core.diagnostics(rig.now)
    assert level == 'warn' and '13 sensor frames rejected' in message
    assert values['frames_bad_checksum'] == 1 and values['frames_published'] == 2


def test_gaps_in_the_sequence_are_counted_as_lost_and_the_frame_kept():
    rig = Rig()
    rig.receive(rig.frame(sequence=10))
    sample = rig.receive(rig.frame(sequence=14))
    assert sample is not None and sample.sequence == 14
    assert rig.core.counters.frames_lost == 3


def test_sequences_wrap_around_without_a_rejection():
    rig = Rig()
    for sequence in (0xFFFFFFFE, 0xFFFFFFFF, 0, 1):
        assert rig.receive(rig.frame(sequence=sequence)) is not None
    assert rig.core.counters.frames_lost == 0


def test_stamps_strictly_increase_even_if_the_clock_does_not():
    rig = Rig()
    first = rig.core.on_datagram(rig.frame(), rig.now, 5_000)
    second = rig.core.on_datagram(rig.frame(), rig.now, 5_000)
    assert second.stamp_ns == first.stamp_ns + 1


def test_velocity_is_estimated_when_the_device_sends_none():
    rig = Rig(velocity_filter_cutoff=50.0)
    speed = 0.2  # m/s
    for k in range(200):
        sample = rig.receive(rig.frame(y=0.1 + speed * k * 1e-3, status=SensorStatus.ENABLED,
                                       time_us=k * 1000))
    assert not sample.velocity_measured
    assert sample.velocity == pytest.approx(speed, rel=1e-3)


def test_filtered_difference_is_a_first_order_lag_of_the_difference():
    estimator = VelocityEstimator(10.0)
    assert estimator.update_at(0.0, 0.0) == 0.0
    dt = 1e-3
    velocity = estimator.update_at(1e-3, dt)   # one step of 1 m/s
    a = math.exp(-2 * math.pi * 10.0 * dt)
    assert velocity == pytest.approx((1 - a) * 1.0)
    assert estimator.update_at(1e-3, dt) == velocity    # no time passed: unchanged
    estimator.reset()
    assert estimator.update_at(5.0, 1.0) == 0.0


# -- commands ----------------------------------------------------------------------------
def test_a_command_echoes_the_sequence_of_the_sample_it_answers():
    rig = Rig()
    first = rig.receive(rig.frame(sequence=40))
    second = rig.receive(rig.frame(sequence=41))
    assert rig.command(2.5, first) == 2.5
    assert rig.command(-1.25, second) == -1.25
    sent = [f for f in rig.commands() if f.voltage_mv != 0]
    assert [(f.sensor_sequence, f.voltage_mv, f.enabled) for f in sent] == [
        (40, 2500, True), (41, -1250, True)]
    assert len({f.sequence for f in rig.commands()}) == len(rig.commands())  # unique


def test_samples_left_unanswered_when_the_next_arrives_count_as_late():
    rig = Rig()
    for answered in (True, True, False, True, False, False, True):
        sample = rig.receive(rig.frame())
        if answered:
            rig.command(1.0, sample)
    rig.receive(rig.frame())
    assert rig.core.counters.late_commands == 3


def test_unsafe_commands_are_dropped_or_clamped_and_counted():
    rig = Rig(valve_voltage_limit=4.0)
    sample = rig.receive(rig.frame())
    before = len(rig.sent)
    assert rig.command(float('nan'), sample) is None
    assert rig.command(float('inf'), sample) is None
    assert rig.command(9.0, sample) == 4.0
    assert rig.command(-9.0, sample) == -4.0
    assert rig.core.on_command(1.0, sample.stamp_ns + 1, rig.now) is None   # no such sample
    assert rig.command(1.0, sample, delay=6 * MS) is None                   # too late
    values = rig.core.diagnostics(rig.now)[2]
    assert (values['commands_nonfinite'], values['commands_clamped']) == (2, 2)
    assert (values['unmatched_commands'], values['stale_commands']) == (1, 1)
    assert [f.voltage_mv for f in rig.commands()[before:]] == [4000, -4000]


def test_a_silent_controller_gets_the_valve_zeroed_after_the_command_timeout():
    rig = Rig(command_timeout=0.005)
    sample = rig.receive(rig.frame())
    assert rig.commands()[-1].voltage_mv == 0          # no controller yet: keep-alive 0 V
    rig.command(3.0, sample)
    for _ in range(4):                                  # 1 ms frames: still in time
        rig.receive(rig.frame())
    assert rig.commands()[-1].voltage_mv == 3000
    rig.core.take_events()
    rig.receive(rig.frame(), advance=2 * MS)            # 5.8 ms since the command
    last = rig.commands()[-1]
    assert (last.voltage_mv, last.enabled) == (0, True)
    assert [level for level, _ in rig.core.take_events()] == ['warn']
    for _ in range(5):
        rig.receive(rig.frame())
    assert rig.core.take_events() == []                 # warned once
    assert rig.core.guard.counters.timeouts == 1
    assert rig.core.counters.frames_sent['keepalive'] >= 6


# -- soft limits -------------------------------------------------------------------------
@pytest.mark.parametrize('y, voltage, sent', [
    (0.595, 5.0, 0.0), (0.595, -5.0, -5.0),     # near y = L: only moving away passes
    (0.005, -5.0, 0.0), (0.005, 5.0, 5.0),      # near y = 0
    (0.30, 5.0, 5.0), (0.30, -5.0, -5.0),
])
def test_commands_into_an_end_stop_beyond_the_soft_limit_are_cut(y, voltage, sent):
    rig = Rig()
    sample = rig.receive(rig.frame(y=y))
    assert rig.command(voltage, sample) == sent
    assert rig.commands()[-1].voltage_mv == round(sent * 1000)
    assert rig.core.counters.soft_limit_cuts == (sent != voltage)


def test_a_held_command_is_cut_when_the_piston_crosses_the_soft_limit():
    rig = Rig()
    sample = rig.receive(rig.frame(y=0.58))
    rig.command(6.0, sample)
    rig.receive(rig.frame(y=0.592), advance=MS // 2)
    last = rig.commands()[-1]
    assert (last.voltage_mv, last.enabled, last.sensor_sequence) == (0, True, rig.sequence)
    assert rig.core.counters.frames_sent['limit'] == 1


# -- e-stop ------------------------------------------------------------------------------
def test_estop_latches_zero_volts_and_enable_off_until_reset():
    rig = Rig()
    sample = rig.receive(rig.frame())
    rig.command(4.0, sample)
    ok, message = rig.core.estop(rig.now)
    assert ok and 'reset_estop' in message
    last = rig.commands()[-1]
    assert (last.voltage_mv, last.enabled) == (0, False)
    for _ in range(3):
        sample = rig.receive(rig.frame())
        assert sample is not None                      # the state stream continues
        assert rig.command(4.0, sample) is None        # but no command reaches the valve
        assert all(not f.enabled and f.voltage_mv == 0 for f in rig.commands()[-1:])
    assert rig.core.counters.commands_blocked == 3
    assert rig.core.diagnostics(rig.now)[0] == 'warn'
    ok, message = rig.core.reset_estop(rig.now)
    assert ok and 'e-stop' in message
    sample = rig.receive(rig.frame())
    assert rig.command(4.0, sample) == 4.0
    last = rig.commands()[-1]
    assert (last.voltage_mv, last.enabled) == (4000, True)


# -- lifecycle: inactive until activate ---------------------------------------------------
def test_a_new_core_is_inactive_answers_every_frame_disabled_and_blocks_commands():
    rig = Rig(active=False)
    for _ in range(5):
        sample = rig.receive(rig.frame())
        assert sample is not None                      # the state stream flows
        assert rig.command(4.0, sample) is None
    assert rig.commands() and all(
        (f.voltage_mv, f.enabled) == (0, False) for f in rig.commands())
    assert len(rig.commands()) == 5                    # one safe answer per frame
    assert rig.core.counters.commands_blocked == 5
    level, message, values = rig.core.diagnostics(rig.now)
    assert level == 'warn' and 'inactive' in message and values['active'] is False


def test_activate_forwards_commands_and_deactivate_holds_zero_volts_disabled():
    rig = Rig(active=False)
    rig.receive(rig.frame())
    ok, message = rig.core.activate(rig.now)
    assert ok and 'active' in message
    sample = rig.receive(rig.frame())                   # keep-alive until the first command
    assert (rig.commands()[-1].voltage_mv, rig.commands()[-1].enabled) == (0, True)
    assert rig.command(3.0, sample) == 3.0
    assert (rig.commands()[-1].voltage_mv, rig.commands()[-1].enabled) == (3000, True)
    sent = len(rig.sent)
    ok, message = rig.core.deactivate(rig.now)
    assert ok and 'activate' in message
    assert len(rig.sent) == sent + 1                    # at once, not at the next frame
    for _ in range(3):
        sample = rig.receive(rig.frame())
        assert rig.command(3.0, sample) is None
    assert all((f.voltage_mv, f.enabled) == (0, False) for f in rig.commands()[sent:])
    assert rig.core.activate(rig.now)[0]
    sample = rig.receive(rig.frame())
    assert rig.command(-2.0, sample) == -2.0


def test_activate_is_refused_while_estopped_or_stale_and_clears_a_fault():
    rig = Rig(active=False, stale_timeout=0.02)
    ok, message = rig.core.activate(rig.now)
    assert not ok and 'no valid sensor frame' in message     # the board never answered
    rig.receive(rig.frame())
    rig.core.estop(rig.now)
    ok, message = rig.core.activate(rig.now)
    assert not ok and 'e-stop' in message and 'reset_estop' in message
    ok, message = rig.core.reset_estop(rig.now)
    assert ok and 'until activate' in message           # reset does not enable the valve
    assert rig.core.holding
    rig.advance(30 * MS)                                # stale while inactive: latched
    assert rig.core.fault and not rig.core.activate(rig.now)[0]
    rig.receive(rig.frame())
    ok, message = rig.core.activate(rig.now)            # fresh again: the explicit start
    assert ok and 'cleared: sensor frames stale' in message and rig.core.fault is None
    sample = rig.receive(rig.frame())
    assert rig.command(2.0, sample) == 2.0


def test_a_driver_fault_latches_zero_volts_until_reset():
    rig = Rig()
    sample = rig.receive(rig.frame())
    rig.command(2.0, sample)
    rig.core.fail('driver error: boom', rig.now)
    assert (rig.commands()[-1].voltage_mv, rig.commands()[-1].enabled) == (0, False)
    sample = rig.receive(rig.frame())
    assert rig.command(2.0, sample) is None
    assert rig.core.diagnostics(rig.now)[0] == 'error'
    assert [lvl for lvl, _ in rig.core.take_events()].count('error') == 1
    assert rig.core.reset_estop(rig.now)[0]
    sample = rig.receive(rig.frame())
    assert rig.command(2.0, sample) == 2.0             # still active after the reset


def test_a_reopened_link_waits_for_its_first_frame_and_keeps_the_latches():
    rig = Rig(stale_timeout=0.02)
    rig.receive(rig.frame(sequence=900))
    rig.core.estop(rig.now)
    rig.core.link_opened()
    rig.advance(100 * MS)                               # no stale fault for the old link
    assert rig.core.stream == 'waiting' and rig.core.fault is None
    sample = rig.receive(rig.frame(sequence=1))         # a restarted board, sequence 1
    assert sample is not None and rig.core.estopped


# -- stale sensor stream -----------------------------------------------------------------
def test_a_silent_device_stops_the_stream_sends_safe_frames_and_latches():
    rig = Rig(stale_timeout=0.02, safe_frame_period=0.01)
    sample = rig.receive(rig.frame(sequence=500))
    rig.command(5.0, sample)
    rig.advance(19 * MS)
    assert rig.core.stream == 'running'
    rig.advance(2 * MS)                                 # 21 ms since the last frame
    assert rig.core.stream == 'stale'
    last = rig.commands()[-1]
    assert (last.voltage_mv, last.enabled, last.sensor_sequence) == (0, False, 500)
    level, message, values = rig.core.diagnostics(rig.now)
    assert level == 'error' and 'stale' in message and values['stream'] == 'stale'
    assert [level for level, _ in rig.core.take_events()].count('error') == 1
    sent = len(rig.sent)
    for _ in range(10):
        rig.advance(5 * MS)                             # 50 ms more: a safe frame per 10 ms
    assert len(rig.sent) - sent == 5
    assert rig.core.reset_estop(rig.now)[0] is False    # refused while stale
    # The device restarts: its sequence begins again and is accepted after the stale gap.
    sample = rig.receive(rig.frame(sequence=1))
    assert sample is not None and rig.core.stream == 'running'
    assert rig.command(2.0, sample) is None             # still latched
    assert not rig.commands()[-1].enabled
    assert rig.core.reset_estop(rig.now)[0] is True
    sample = rig.receive(rig.frame(sequence=2))
    assert rig.command(2.0, sample) == 2.0


def test_device_watchdog_trips_are_counted_once_per_trip():
    rig = Rig()
    sample = rig.receive(rig.frame())
    rig.command(1.0, sample)
    tripped = SensorStatus.WATCHDOG_TRIPPED
    for status in (ENABLED, tripped, tripped, ENABLED, tripped):
        rig.receive(rig.frame(status=status))
    values = rig.core.diagnostics(rig.now)[2]
    assert values['device_watchdog_trips'] == 2 and values['device_watchdog_tripped'] is True
