"""The hardware path over real topics and real UDP on loopback.

device_emulator <-> UdpRelay (test/udp_relay.py) <-> driver_node <-> controller. The relay
(in the test process) sits on the wire: it forwards frames both ways, records every frame (so
the test sees the voltage the emulated valve applies and every command frame the driver
sends), and cuts the link or injects bad frames. Every socket is on 127.0.0.1.

A busy machine (the tests run beside one busy process per core in .ci/run) stalls each
process now and then, for hundreds of ms at a load of 20-30, so:

* the driver's stale timeout (5 s) and the emulator's watchdog (2 s) are far above such a
  stall (the defaults, for a rig, are much shorter); a test of the stale or watchdog
  reaction cuts the link itself, and the behaviour does not depend on the value;
* the test's own position loop (in the test process, which also relays every frame) has a
  low gain, stable with a loop delay of a few hundred ms, and a test asks it to *reach* a
  position (one sample within a tolerance) where holding one is not what it tests;
* the emulator runs at 250 Hz.

Each test prints the reaction times and errors it measured.
"""
import collections
import signal
import socket
import struct
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from udp_relay import LOOPBACK, UdpRelay

from pneumatic_common import contract
from pneumatic_common.params import load_parameters
from pneumatic_plant import device_protocol as protocol
from pneumatic_plant.device_protocol import SensorStatus
from pneumatic_plant.model import AxisParameters, pneumatic_force
from pneumatic_plant.transport import free_udp_ports

pytestmark = pytest.mark.ros

STALE_TIMEOUT = 5.0       # s, driver
COMMAND_TIMEOUT = 0.1     # s, driver
WATCHDOG_TIMEOUT = 2.0    # s, emulator
START_TIMEOUT = 60.0      # s for processes to start on a busy machine
RATE_HZ = 250.0           # emulator (= sample) rate, Hz
DRIVER_SERVICES = (contract.ESTOP_SERVICE, contract.RESET_ESTOP_SERVICE)


class Topics:
    """The test's view of the driver's topics, and a PD controller it can run itself.

    The gains are low for a valve that moves the piston at some 2 m/s per volt, so that the
    loop delay of a loaded machine (a few hundred ms: this process also relays every frame)
    does not make it oscillate; it is slow (about a second to settle) for that."""

    KP = 1.5                  # V/m
    KD = 0.1                  # V/(m/s)

    def __init__(self, ros, pressures=False):
        self.ros = ros
        node = ros.node
        self.states, self.pressures = {}, ({}, {})
        self.recent = collections.deque(maxlen=1000)   # positions, newest last
        self.newest = 0           # stamp of the newest sample
        self.received_at = {}
        self.diagnostics = None
        self.diagnostics_at = 0.0  # monotonic receipt time of the latest
        self.reports = 0          # driver reports received
        self.target = None        # m; None = the test process sends no command
        self.voltage = None       # V answering every sample (open loop), before target
        self.reference = {}       # stamp ns -> position, from reference_node
        self.command_pub = node.create_publisher(
            JointState, contract.COMMAND_TOPIC, contract.sample_publisher_qos())
        # Like a controller: a shallow queue, so a busy test process answers fresh samples.
        node.create_subscription(JointState, contract.STATE_TOPIC, self._on_state,
                                 contract.control_subscriber_qos())
        for i, topic in enumerate(contract.PRESSURE_TOPICS if pressures else ()):
            node.create_subscription(
                FluidPressure, topic,
                lambda msg, i=i: self.pressures[i].__setitem__(
                    contract.stamp_to_ns(msg.header.stamp), msg.fluid_pressure),
                contract.recorder_subscriber_qos())
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                 self._on_diagnostics, 10)
        node.create_subscription(JointTrajectory, contract.REFERENCE_TOPIC,
                                 self._on_reference, contract.reference_subscriber_qos())

    def _on_state(self, msg):
        stamp = contract.stamp_to_ns(msg.header.stamp)
        y, v = msg.position[0], msg.velocity[0]
        self.states[stamp] = (y, v, msg.effort[0])
        self.recent.append(y)
        self.newest = max(self.newest, stamp)
        self.received_at[stamp] = time.monotonic()
        if self.voltage is not None or self.target is not None:
            voltage = self.voltage if self.voltage is not None else \
                max(-10.0, min(10.0, self.KP * (self.target - y) - self.KD * v))
            cmd = JointState(name=[contract.VALVE_NAME], effort=[voltage])
            cmd.header.stamp = msg.header.stamp
            self.command_pub.publish(cmd)

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith('driver_node'):
                self.diagnostics = (status.level, status.message,
                                    {kv.key: kv.value for kv in status.values})
                self.diagnostics_at = time.monotonic()
                self.reports += 1

    def _on_reference(self, msg):
        start = contract.stamp_to_ns(msg.header.stamp)
        for point in msg.points:
            offset = point.time_from_start.sec * 1_000_000_000 + point.time_from_start.nanosec
            self.reference[start + offset] = point.positions[0]

    def counter(self, name):
        return int(self.diagnostics[2][name]) if self.diagnostics else -1

    def settled(self, target, tolerance, count=200):
        """The last ``count`` samples (stamps increase: arrival order) within tolerance."""
        if len(self.recent) < count:
            return False
        return all(abs(self.recent[-i] - target) < tolerance for i in range(1, count + 1))

    def latest(self):
        return self.states[self.newest] if self.states else None

    def states_since(self, t):
        return [s for s, r in self.received_at.items() if r > t]

    def call(self, service):
        return self.ros.call(Trigger, service, Trigger.Request(), 10)


class Rig:
    """Emulator, proxy (unless ``proxy`` is False: a direct link) and driver on fresh
    loopback ports."""

    def __init__(self, ros, launch, driver_args=(), emulator_args=(), rate_hz=RATE_HZ,
                 pressures=False, proxy=True, autostart=True):
        self.topics = Topics(ros, pressures)
        for service in DRIVER_SERVICES:             # before the driver (ros_harness)
            ros.client(Trigger, service)
        driver_port, emulator_port = free_udp_ports(2, LOOPBACK)
        self.proxy = UdpRelay(driver_port, emulator_port) if proxy else None
        to_driver, to_emulator = self.proxy.ports if proxy else (emulator_port, driver_port)
        self.emulator = launch('pneumatic_plant', 'device_emulator',
                               '--local-port', str(emulator_port),
                               '--host-port', str(to_emulator),
                               '--watchdog-timeout', str(WATCHDOG_TIMEOUT),
                               '--rate-hz', str(rate_hz), *emulator_args)
        self.driver = launch('pneumatic_plant', 'driver_node', '--ros-args',
                             '-p', f'local_port:={driver_port}',
                             '-p', f'device_port:={to_driver}',
                             '-p', f'stale_timeout:={STALE_TIMEOUT}',
                             '-p', f'command_timeout:={COMMAND_TIMEOUT}',
                             '-p', 'safe_frame_period:=0.1',
                             '-p', 'diagnostics_period:=0.1',
                             '-p', f'autostart:={str(autostart).lower()}',
                             '-p', f'configure_timeout:={START_TIMEOUT}', *driver_args)
        self.ros = ros
        self.launch = launch

    def command(self, name, *args, timeout=START_TIMEOUT):
        """Run the shell command ``name`` (pneumatic_plant) while this process keeps
        spinning (its PD loop answers the samples); returns (exit code, its output)."""
        process = self.launch('pneumatic_plant', name, *args, '--timeout', str(timeout))
        self.wait(lambda: process.poll() is not None, timeout + START_TIMEOUT,
                  f'{name} {" ".join(args)} to finish')
        return process.poll(), process.output().strip()

    def wait(self, predicate, timeout=20.0, what=''):
        ok = self.ros.spin_until(predicate, timeout)
        assert ok, f'timed out waiting for {what}; latest state {self.topics.latest()}, ' \
                   f'diagnostics {self.topics.diagnostics}' \
                   f'\n--- driver:\n{self.driver.output()}' \
                   f'\n--- emulator:\n{self.emulator.output()[-2000:]}'

    def wait_counter_steady(self, name, period=0.5):
        """Assert that counter ``name`` on /diagnostics does not change over ``period`` s."""
        value = self.topics.counter(name)
        until = time.monotonic() + period
        self.wait(lambda: time.monotonic() > until and self.topics.diagnostics_at > until,
                  what=f'diagnostics after {period} s')
        assert self.topics.counter(name) == value, name

    def start(self, target=None):
        """Wait until the driver publishes and (with ``target``) the PD loop holds it."""
        self.wait(lambda: len(self.topics.states) > 50, START_TIMEOUT, 'the first samples')
        if target is not None:
            self.hold(target)

    def hold(self, target, tolerance=0.005, timeout=START_TIMEOUT):
        """Run the PD loop to ``target`` until the last 200 samples are within tolerance."""
        self.topics.target, self.topics.voltage = target, None
        self.wait(lambda: self.topics.settled(target, tolerance), timeout,
                  f'the piston at {target} m')

    def reach(self, target, tolerance=0.005, timeout=START_TIMEOUT):
        """Run the PD loop to ``target`` until a sample within ``tolerance`` of it arrives
        (the piston went where the controller says; not that it stays there)."""
        self.topics.target, self.topics.voltage = target, None
        recent = self.topics.recent      # the predicate runs after each callback
        self.wait(lambda: recent and abs(recent[-1] - target) < tolerance, timeout,
                  f'the piston within {tolerance * 1e3:g} mm of {target} m')

    def close(self):
        if self.proxy is not None:
            self.proxy.close()


@pytest.fixture
def rig(ros, launch):
    made = []

    def make(**kwargs):
        made.append(Rig(ros, launch, **kwargs))
        return made[-1]

    yield make
    for r in made:
        r.close()


# -- closed loop -------------------------------------------------------------------------
def test_closed_loop_through_the_hardware_path(rig):
    r = rig(pressures=True)
    r.start(target=0.35)
    topics, proxy = r.topics, r.proxy
    t0 = time.monotonic()
    r.wait(lambda: len(topics.states_since(t0)) > 500, what='500 more samples')
    sensors, commands = proxy.since(t0)
    stamps = sorted(topics.states_since(t0))[:-5]
    axis = AxisParameters.from_parameters(load_parameters('driver_node'))
    # One sample = state + both pressures with one stamp; effort = A1 p1 - A2 p2 - ...
    # (A test process starved of CPU falls ever further behind the three topics, so this
    # checks the samples whose three messages have arrived, at least 100.)
    def complete():
        return [s for s in stamps if s in topics.pressures[0] and s in topics.pressures[1]]

    r.wait(lambda: len(complete()) >= min(100, len(stamps)), what='the pressures of samples')
    for stamp in complete():
        y, v, effort = topics.states[stamp]
        p1, p2 = topics.pressures[0][stamp], topics.pressures[1][stamp]
        assert effort == pytest.approx(pneumatic_force(axis, p1, p2), abs=1e-9)
    # (start() saw the loop settle within 5 mm; what a stall of the busy test process does
    # to the PD loop afterwards is printed, not asserted.)
    errors = [abs(topics.states[s][0] - 0.35) for s in stamps]
    print(f'\nclosed loop (PD in the test process): {len(stamps)} samples after settling, '
          f'{len(complete())} with both pressures received, '
          f'max |error| {max(errors) * 1e3:.2f} mm')
    # Every command frame answers a sensor frame that the emulator sent.
    sent_sequences = {f.sequence for _, f in proxy.sensors}
    assert commands and all(c.sensor_sequence in sent_sequences for c in commands)
    assert all(c.enabled for c in commands)
    # The emulated valve applies exactly what the driver sent.
    sent_mv = {c.voltage_mv for _, c in proxy.commands} | {0}
    assert {f.applied_voltage_mv for f in sensors} <= sent_mv
    assert not any(f.status & SensorStatus.WATCHDOG_TRIPPED for f in sensors)
    r.wait(lambda: topics.diagnostics and topics.counter('frames_published') > 1000,
           what='diagnostics')
    level, message, values = topics.diagnostics
    assert values['stream'] == 'running' and values['velocity_source'] == 'device'
    assert int(values['unmatched_commands']) == 0
    print(f'\nclosed loop: command echo p50 {float(values["command_echo_p50_s"]) * 1e3:.2f} ms '
          f'p99 {float(values["command_echo_p99_s"]) * 1e3:.2f} ms; frame interval p99 '
          f'{float(values["frame_interval_p99_s"]) * 1e3:.2f} ms; stale commands '
          f'{values["stale_commands"]}, late {values["late_commands"]}; keep-alives '
          f'{values["sent_keepalive"]}')
    # A clean stop leaves the device disabled at 0 V.
    assert r.driver.stop() == 0
    r.wait(lambda: any(not f.enabled for f in proxy.since(t0)[1][-3:]), 10, 'a last frame')
    last = proxy.since(t0)[1][-1]
    assert (last.voltage_mv, last.enabled) == (0, False)


def test_valve_applied_is_what_the_device_applied(rig, ros):
    """driver_node publishes valve/applied with every sample: effort[0] = the frame's
    applied_voltage_mv in V (the emulator stepped its model with it over the period that
    ended at the frame), stamped as the sample. Each published (position of the state of
    that stamp, applied voltage) is that of a frame the emulator sent (the relay saw them;
    positions calibrated as the driver does)."""
    from pneumatic_plant.driver_settings import DriverSettings
    position = DriverSettings.from_parameters(load_parameters('driver_node')).calibration.position
    r = rig()
    topics, proxy = r.topics, r.proxy
    applied, states = {}, {}             # stamp -> (name, V); stamp -> m (as a recorder)
    ros.node.create_subscription(
        JointState, contract.APPLIED_TOPIC,
        lambda msg: applied.__setitem__(contract.stamp_to_ns(msg.header.stamp),
                                        (list(msg.name), msg.effort[0])),
        contract.recorder_subscriber_qos())
    ros.node.create_subscription(
        JointState, contract.STATE_TOPIC,
        lambda msg: states.__setitem__(contract.stamp_to_ns(msg.header.stamp),
                                       msg.position[0]),
        contract.recorder_subscriber_qos())
    r.start(target=0.35)
    topics.target = 0.25                 # moving: the voltages vary from frame to frame
    r.wait(lambda: sum(s in states for s in list(applied)) > 400,
           what='400 valve/applied messages with their states')
    topics.target = None
    first = min(s for s in list(applied) if s in states)
    stamps = sorted(s for s in list(applied) if s >= first)
    # both reliable and deep: from the first stamp both have, every sample has both
    r.wait(lambda: all(s in states for s in stamps), what='the state of every valve/applied')
    assert all(name == [contract.VALVE_NAME] for name, _ in applied.values())
    published = [(states[s], round(applied[s][1] * 1000.0)) for s in stamps]
    assert all(abs(applied[s][1] * 1000.0 - mv) < 1e-6 for s, (_, mv) in zip(stamps, published))
    assert len({mv for _, mv in published}) > 20, 'the valve was not driven with varying voltages'
    sent = {(position.to_physical(f.position_raw), f.applied_voltage_mv)
            for f in proxy.since(0.0)[0]}
    unknown = [p for p in published if p not in sent]
    assert not unknown, f'{len(unknown)} of {len(published)} not a frame\'s, e.g. {unknown[:3]}'
    print(f'\nvalve/applied: {len(published)} messages, each the (position, applied voltage) '
          f'of a frame the emulator sent; {len({mv for _, mv in published})} distinct voltages')


def test_smc_node_runs_unchanged_on_the_hardware_path_then_dies(rig, launch):
    """smc_node + reference_node with their default parameters, on a direct link (no proxy:
    what the device applies is read from the driver's /diagnostics, as the device reports it)."""
    r = rig(proxy=False)
    r.start()
    topics = r.topics
    launch('pneumatic_controllers', 'reference_node')
    smc = launch('pneumatic_controllers', 'smc_node')
    r.wait(lambda: topics.counter('sent_command') > 0, START_TIMEOUT,
           'the first command of smc_node')
    t0 = time.monotonic()
    r.wait(lambda: topics.received_at[max(topics.received_at)] - t0 > 4.0, 30, '4 s of loop')
    stamps = sorted(topics.states_since(t0 + 1.0))
    ref_t = np.array(sorted(topics.reference))
    ref_y = np.array([topics.reference[t] for t in ref_t])
    stamps = [s for s in stamps if ref_t[0] <= s <= ref_t[-1]]
    y = np.array([topics.states[s][0] for s in stamps])
    error = y - np.interp(stamps, ref_t, ref_y)
    rms, peak = float(np.sqrt(np.mean(error ** 2))), float(np.max(np.abs(error)))
    median = float(np.median(np.abs(error)))
    values = topics.diagnostics[2]
    print(f'\nsmc_node through driver_node + device_emulator: {len(stamps)} samples, '
          f'RMS error {rms * 1e3:.2f} mm, median |error| {median * 1e3:.2f} mm, max '
          f'{peak * 1e3:.2f} mm, stroke used {(y.max() - y.min()) * 1e3:.0f} mm; command '
          f'echo p50 {float(values["command_echo_p50_s"]) * 1e3:.1f} ms, p99 '
          f'{float(values["command_echo_p99_s"]) * 1e3:.1f} ms')
    # It follows the 0.3 m peak-to-peak sine. Offline at 250 Hz the RMS error is 0.8 mm; at
    # rest (open loop) the median |error| is 106 mm. The bound only asks for a closed loop:
    # on a loaded machine a stall of the processes throws the piston off for a while
    # (measured RMS 4-15 mm for plant_node + smc_node at load 4-5 on 2 cores), hence the
    # median.
    assert y.max() - y.min() > 0.2
    assert median < 0.01
    assert values['velocity_source'] == 'device' and int(values['unmatched_commands']) == 0
    # The controller dies: the driver's command timeout zeroes the valve (enabled, so the
    # device watchdog does not trip) and says so once.
    warnings = r.driver.output().count('no valve command for')
    # Trips so far, from a report made now (a stall of the driver's machine may have
    # tripped the watchdog in the loop; the kill must add none).
    asked = time.monotonic()
    r.wait(lambda: topics.diagnostics_at > asked, what='a fresh report')
    keepalives = topics.counter('sent_keepalive')
    trips = topics.counter('device_watchdog_trips')
    smc.stop(signal.SIGKILL)
    t_kill = time.monotonic()

    def device_at_zero():
        values = topics.diagnostics[2]
        return (topics.diagnostics_at > t_kill + 0.5 and float(values['device_voltage']) == 0.0
                and values['device_enabled'] == 'True' and values['output_enabled'] == 'True'
                and int(values['sent_keepalive']) > keepalives + 50)

    r.wait(device_at_zero, what='keep-alive 0 V frames applied by the device')
    values = topics.diagnostics[2]
    assert values['device_watchdog_tripped'] == 'False'
    assert int(values['device_watchdog_trips']) == trips
    assert int(values['command_timeouts']) >= 1
    r.wait(lambda: r.driver.output().count('no valve command for') > warnings,
           what='the warning')
    r.wait_counter_steady('command_timeouts')               # one timeout, warned once
    assert r.driver.output().count('no valve command for') == warnings + 1


# -- faults ------------------------------------------------------------------------------
def test_device_silent_mid_trial_goes_safe_latches_and_resets(rig):
    r = rig()
    r.start()
    r.reach(0.40, tolerance=0.02)
    topics, proxy = r.topics, r.proxy
    topics.target = 0.20                                 # moving when the link breaks
    r.wait(lambda: topics.latest()[0] < 0.36, what='motion')
    t_cut = time.monotonic()
    proxy.forward_sensors = proxy.forward_commands = False
    r.wait(lambda: any(not c.enabled for c in proxy.since(t_cut)[1]), what='a safe frame')
    r.wait(lambda: any(f.status & SensorStatus.WATCHDOG_TRIPPED for f in proxy.since(t_cut)[0]),
           what='the emulator watchdog')
    t_safe = next(t for t, c in proxy.commands if t > t_cut and not c.enabled)
    t_trip = next(t for t, f in proxy.sensors if t > t_cut and
                  f.status & SensorStatus.WATCHDOG_TRIPPED)
    r.wait(lambda: topics.diagnostics and topics.diagnostics[2]['stream'] == 'stale',
           what='stale on /diagnostics')
    level, message, values = topics.diagnostics
    assert level == DiagnosticStatus.ERROR
    assert 'stale' in message
    assert values['lifecycle_state'] == 'active'          # a latch, not a transition
    # Nothing is published without a frame: the count of samples stands still while the
    # link is down (and every frame received was published). The valve is off at the device.
    assert topics.counter('frames_published') == topics.counter('frames_received')
    r.wait_counter_steady('frames_published')
    tripped = [f for f in proxy.since(t_trip - 1e-6)[0]]
    assert all(f.applied_voltage_mv == 0 and not f.status & SensorStatus.ENABLED
               for f in tripped)
    safe = proxy.since(t_safe - 1e-6)[1]
    assert all(c.voltage_mv == 0 and not c.enabled for c in safe)
    print(f'\nlink cut: driver safe frame after {(t_safe - t_cut) * 1e3:.0f} ms (stale_timeout '
          f'{STALE_TIMEOUT * 1e3:.0f} ms), emulator watchdog after '
          f'{(t_trip - t_cut) * 1e3:.0f} ms (watchdog {WATCHDOG_TIMEOUT * 1e3:.0f} ms)')
    assert t_safe - t_cut >= STALE_TIMEOUT * 0.9 and t_trip - t_cut >= WATCHDOG_TIMEOUT * 0.9
    # The link comes back: samples flow again, the output stays off until reset_estop.
    t_back = time.monotonic()
    proxy.forward_sensors = proxy.forward_commands = True
    r.wait(lambda: len(topics.states_since(t_back)) > 100, what='samples after the link')
    assert all(not c.enabled and c.voltage_mv == 0 for c in proxy.since(t_back)[1])
    r.wait(lambda: topics.counter('commands_blocked') > 0, what='blocked commands')
    t_reset = time.monotonic()
    response = topics.call(contract.RESET_ESTOP_SERVICE)
    assert response.success, response.message
    r.wait(lambda: device_driven(proxy, t_reset), what='the valve driven after the reset')
    assert any(c.enabled and c.voltage_mv for c in proxy.since(t_reset)[1])
    r.reach(0.20)


def test_bad_frames_on_the_wire_are_dropped_counted_and_never_published(rig):
    r = rig(pressures=True)
    r.start()
    r.reach(0.30, tolerance=0.02)        # the loop closed through the driver
    topics, proxy = r.topics, r.proxy
    plan = ['duplicate', 'reorder', 'out_of_range', 'pass'] * 5
    held = []

    def rewrite(data):
        action = plan.pop(0) if plan else 'pass'
        if action == 'duplicate':
            return [data, data]
        if action == 'reorder':              # this frame goes out after the next one
            held.append(data)
            return []
        out = [data]
        if action == 'out_of_range':         # chamber 1 reads 0 Pa (a broken wire)
            raw = bytearray(data)
            raw[20:24] = struct.pack('<i', 0)
            raw[-2:] = struct.pack('<H', protocol.crc16(bytes(raw[:-2])))
            out = [bytes(raw)]
        if held:
            out += [held.pop()]
        return out

    r.wait(lambda: topics.diagnostics is not None, what='diagnostics')
    before = dict(topics.diagnostics[2])
    proxy.rewrite = rewrite
    good = proxy.sensors[-1][1]
    frame = protocol.pack_sensor(good)
    injected = {
        'frames_bad_magic': [b'\x00' * 42, b'garbage that is not a frame'],
        'frames_bad_version': [frame[:2] + b'\x09' + frame[3:]],
        'frames_bad_type': [frame[:3] + b'\x02' + frame[4:]],
        'frames_bad_length': [frame[:17], frame + b'\x00'],
        'frames_bad_checksum': [frame[:-2] + bytes([frame[-2] ^ 0x10, frame[-1]])],
    }
    for datagrams in injected.values():
        for data in datagrams:
            proxy.inject(data)
    r.wait(lambda: not plan and not held, what='the planned frames')

    def grown(name):
        return topics.counter(name) - int(before[name])

    expected = {name: len(d) for name, d in injected.items()}
    expected.update(frames_repeated=5, frames_old=5, frames_out_of_range=5)
    r.wait(lambda: all(grown(n) >= v for n, v in expected.items()), what='the counters')
    assert {n: grown(n) for n in expected} == expected
    values = topics.diagnostics[2]
    rejected = sum(int(values[n]) for n in values if n.startswith('frames_bad_')) + \
        int(values['frames_repeated']) + int(values['frames_old']) + \
        int(values['frames_out_of_range']) + int(values['frames_sensor_fault'])
    assert int(values['frames_received']) == int(values['frames_published']) + rejected
    assert min(topics.pressures[0].values()) > 2.0e4     # the 0 Pa readings never went out
    assert len(set(topics.states)) == len(topics.states)
    # The loop carried on regardless: commands answering the samples are still forwarded.
    assert values['stream'] == 'running' and values['estop'] == 'False'
    forwarded = topics.counter('sent_command')
    r.wait(lambda: topics.counter('sent_command') > forwarded + 100, what='commands forwarded')


def test_sensor_out_of_range_for_longer_than_the_stale_time_goes_safe(rig):
    r = rig()
    r.start()
    r.reach(0.30, tolerance=0.02)
    topics, proxy = r.topics, r.proxy

    def broken_position(data):                          # the encoder reads 1 m
        raw = bytearray(data)
        raw[16:20] = struct.pack('<i', 1_000_000)
        raw[-2:] = struct.pack('<H', protocol.crc16(bytes(raw[:-2])))
        return [bytes(raw)]

    t_fault = time.monotonic()
    proxy.rewrite = broken_position
    r.wait(lambda: any(not c.enabled for c in proxy.since(t_fault)[1]), what='a safe frame')
    r.wait(lambda: topics.diagnostics[2]['stream'] == 'stale', what='stale')
    assert all(topics.states[s][0] < 0.61 for s in topics.states)
    assert topics.counter('frames_out_of_range') > 50
    r.wait_counter_steady('frames_published')            # nothing published since


def test_estop_during_motion_holds_the_valve_until_reset(rig):
    r = rig()
    r.start()
    r.reach(0.20, tolerance=0.01)
    topics, proxy = r.topics, r.proxy
    # A slow motion towards 0.45 m (open loop, 30 mV: some 0.07 m/s, so seconds pass before
    # the piston could get there), that the e-stop interrupts.
    topics.voltage = 0.03
    r.wait(lambda: topics.latest()[1] > 0.02, what='motion')
    t_stop = time.monotonic()
    response = topics.call(contract.ESTOP_SERVICE)
    assert response.success and 'reset_estop' in response.message
    r.wait(lambda: (lambda s: len(s) > 50)(proxy.since(t_stop)[0]), what='frames after e-stop')
    first_off = next(t for t, c in proxy.commands if t > t_stop and not c.enabled)
    after = proxy.since(first_off - 1e-6)
    assert all(c.voltage_mv == 0 and not c.enabled for c in after[1])
    r.wait(lambda: (lambda s: s and all(f.applied_voltage_mv == 0 and
                                        not f.status & SensorStatus.ENABLED
                                        for f in s[-20:]))(proxy.since(first_off)[0]),
           what='the valve off')
    r.wait(lambda: topics.counter('commands_blocked') > 20, what='blocked commands')
    assert topics.diagnostics[2]['estop'] == 'True'
    stopped_at = topics.latest()[0]
    assert stopped_at < 0.45 - 0.01                      # it did not reach the target
    t_reset = time.monotonic()
    response = topics.call(contract.RESET_ESTOP_SERVICE)
    assert response.success, response.message
    r.wait(lambda: device_driven(proxy, t_reset), what='the valve driven after the reset')
    r.reach(0.45)
    print(f'\ne-stop at {stopped_at:.3f} m; after reset the piston reached 0.45 m')


def test_driver_killed_the_device_watchdog_zeroes_the_valve(rig):
    r = rig()
    r.start()
    r.reach(0.40, tolerance=0.02)
    topics, proxy = r.topics, r.proxy
    topics.target = 0.10
    t_drive = time.monotonic()
    r.wait(lambda: any(f.applied_voltage_mv < -100 for f in proxy.since(t_drive)[0]),
           what='the valve driven')
    t_kill = time.monotonic()
    r.driver.stop(signal.SIGKILL)
    r.wait(lambda: any(f.status & SensorStatus.WATCHDOG_TRIPPED
                       for f in proxy.since(t_kill)[0]), what='the watchdog')
    t_trip = next(t for t, f in proxy.sensors if t > t_kill and
                  f.status & SensorStatus.WATCHDOG_TRIPPED)
    r.wait(lambda: len(proxy.since(t_trip)[0]) > 20, what='frames after the trip')
    held = proxy.since(t_kill)[0]
    assert all(f.applied_voltage_mv == 0 for f in proxy.since(t_trip - 1e-6)[0])
    assert any(f.applied_voltage_mv != 0 for f in held[:5])   # it was driving until then
    print(f'\ndriver killed: emulator watchdog tripped after {(t_trip - t_kill) * 1e3:.0f} ms '
          f'(watchdog {WATCHDOG_TIMEOUT * 1e3:.0f} ms)')


# -- lifecycle and the shell commands -----------------------------------------------------
def held_off_since(proxy, t):
    """From the first disabled command frame sent after ``t``: (every command frame sent
    since, every sensor frame in which the device reports applying one of them)."""
    first = next(c for s, c in proxy.commands if s > t and not c.enabled).sequence
    with proxy._lock:
        commands = [c for _, c in proxy.commands
                    if protocol.sequence_delta(c.sequence, first) >= 0]
        applied = [f for _, f in proxy.sensors
                   if protocol.sequence_delta(f.last_command_sequence, first) >= 0]
    return commands, applied


def assert_held_off(proxy, t):
    """Since the first disabled command after ``t``: only 0 V disabled frames were sent,
    and the device applied 0 V with its output disabled."""
    commands, applied = held_off_since(proxy, t)
    assert all((c.voltage_mv, c.enabled) == (0, False) for c in commands)
    assert applied and all(f.applied_voltage_mv == 0 and not f.status & SensorStatus.ENABLED
                           for f in applied)


def device_off(proxy, t, count=20):
    """True once the last ``count`` sensor frames after ``t`` report 0 V, output disabled."""
    frames = proxy.since(t)[0]
    return len(frames) >= count and all(
        f.applied_voltage_mv == 0 and not f.status & SensorStatus.ENABLED
        for f in frames[-count:])


def device_driven(proxy, t):
    """True once a sensor frame after ``t`` reports the output enabled at a voltage."""
    return any(f.status & SensorStatus.ENABLED and f.applied_voltage_mv
               for f in proxy.since(t)[0])


def test_driver_starts_unconfigured_and_drives_the_valve_only_while_active(rig):
    """autostart false (a rig): a controller that publishes from the start moves nothing
    until activate; deactivate and the e-stop command hold 0 V, output disabled."""
    r = rig(autostart=False)
    topics, proxy = r.topics, r.proxy
    topics.target = 0.40                 # a controller answering every sample from the start
    r.wait(lambda: topics.diagnostics is not None and len(proxy.sensors) > 50,
           START_TIMEOUT, 'the driver up and the board sending')
    reports = topics.reports
    r.wait(lambda: topics.reports > reports + 10, what='ten more reports of the driver')
    assert proxy.commands == [] and topics.states == {}     # nothing sent, nothing published
    assert topics.diagnostics[2]['lifecycle_state'] == 'unconfigured'
    # configure: samples flow, the controller answers them, the valve stays off.
    code, out = r.command('lifecycle', 'driver_node', 'configure')
    assert code == 0 and 'configure: unconfigured -> inactive' in out, out
    r.wait(lambda: topics.counter('commands_blocked') > 100, what='blocked commands')
    assert topics.diagnostics[2]['lifecycle_state'] == 'inactive'
    sensors, commands = proxy.since(0.0)
    assert commands and all((c.voltage_mv, c.enabled) == (0, False) for c in commands)
    assert all(f.applied_voltage_mv == 0 and not f.status & SensorStatus.ENABLED
               for f in sensors)
    # activate: the valve is driven and the piston goes where the controller says.
    t_active = time.monotonic()
    code, out = r.command('lifecycle', 'driver_node', 'activate')
    assert code == 0 and 'activate: inactive -> active' in out, out
    r.wait(lambda: topics.latest()[0] > 0.35, what='the piston driven towards 0.40 m')
    assert any(c.enabled and c.voltage_mv for c in proxy.since(t_active)[1])
    topics.target = 0.20
    r.wait(lambda: topics.latest()[0] < 0.25, what='the piston driven back towards 0.20 m')
    # The estop command latches the driver's e-stop: every command is blocked, the device
    # applies 0 V, disabled (where the piston then goes is the trapped air's business),
    # until reset_estop.
    t_stop = time.monotonic()
    code, out = r.command('estop')
    assert code == 0 and out.startswith('estop: /estop: e-stop latched'), out
    r.wait(lambda: device_off(proxy, t_stop), what='the valve off after estop')
    r.wait(lambda: topics.diagnostics[2]['estop'] == 'True', what='the latch reported')
    topics.target = 0.40
    blocked = topics.counter('commands_blocked')
    r.wait(lambda: topics.counter('commands_blocked') > blocked + 100, what='blocked commands')
    assert_held_off(proxy, t_stop)
    t_reset = time.monotonic()
    code, out = r.command('reset_estop')
    assert code == 0 and 'reset (e-stop' in out, out
    r.wait(lambda: device_driven(proxy, t_reset), what='the valve driven after the reset')
    # deactivate: 0 V, output disabled at once and for every later sample.
    t_off = time.monotonic()
    code, out = r.command('lifecycle', 'driver_node', 'deactivate')
    assert code == 0 and 'deactivate: active -> inactive' in out, out
    r.wait(lambda: device_off(proxy, t_off), what='the valve off after deactivate')
    topics.target = 0.20
    blocked = topics.counter('commands_blocked')
    r.wait(lambda: topics.counter('commands_blocked') > blocked + 100, what='blocked commands')
    assert_held_off(proxy, t_off)
    # shutdown: finalized, the socket closed, the process still up until stopped.
    code, out = r.command('lifecycle', 'driver_node', 'shutdown')
    assert code == 0 and 'shutdown: inactive -> finalized' in out, out
    assert r.driver.poll() is None
    assert r.driver.stop() == 0


def test_configure_without_a_board_fails_cleanly_and_bad_transitions_are_refused(
        ros, launch):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    driver_port, silent_port = free_udp_ports(2, LOOPBACK)   # nothing listens on silent_port
    ros.client(ChangeState, '/driver_node/change_state')    # before the node (ros_harness)
    driver = launch('pneumatic_plant', 'driver_node', '--ros-args',
                    '-p', f'local_port:={driver_port}', '-p', f'device_port:={silent_port}',
                    '-p', 'configure_timeout:=1.0')

    def command(*args, timeout=START_TIMEOUT):
        process = launch('pneumatic_plant', *args, '--timeout', str(timeout))
        return process.wait(timeout + START_TIMEOUT), process.output().strip()

    code, out = command('lifecycle', 'driver_node', 'configure')
    assert code == 1 and "configure failed, state 'unconfigured'" in out, out
    assert f'no valid sensor frame from 127.0.0.1:{silent_port} within 1 s' in driver.output()
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind((LOOPBACK, driver_port))                # the driver closed its socket
    probe.close()
    code, out = command('lifecycle', 'driver_node')
    assert (code, out) == (0, 'lifecycle: /driver_node: unconfigured')
    code, out = command('lifecycle', 'driver_node', 'activate')
    assert code == 1 and "cannot activate from 'unconfigured'" in out, out
    # A raw request with a transition id this state does not have is refused, not fatal.
    assert ros.call(ChangeState, '/driver_node/change_state', ChangeState.Request(
        transition=Transition(id=Transition.TRANSITION_ACTIVATE)), START_TIMEOUT).success is False
    code, out = command('lifecycle', 'driver_node')
    assert (code, out) == (0, 'lifecycle: /driver_node: unconfigured')
    assert driver.stop() == 0


# -- configuration -----------------------------------------------------------------------
@pytest.mark.parametrize('override, name', [
    ('calibration.position_scale:=0.0', 'calibration.position_scale'),
    ('pressure_range_max:=3.0e5', 'pressure_range_max'),
    ('device_address:=127.0.0.300', 'device_address'),
    ('local_address:=192.0.2.1', 'local_address'),   # not this machine's: bind fails
])
def test_bad_configuration_stops_the_driver_naming_it(launch, override, name):
    driver = launch('pneumatic_plant', 'driver_node', '--ros-args', '-p', override,
                    '-p', 'local_port:=0', '-p', 'autostart:=true')
    assert driver.wait(timeout=30) == 2
    assert f'"{name}"' in driver.output()
