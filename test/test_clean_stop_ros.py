"""Every node stops cleanly on SIGINT and SIGTERM, whenever the signal comes (issue 10, 3).

Each node process gets one signal at a random moment, SIGTERM and SIGINT in turn, and must
exit with code 0 and print no 'Traceback', 'FATAL' or 'Error'; the evaluator's bag must be
closed (its summary readable) and the driver's last command frame to the device must be
0 V with ENABLE clear. A moment is uniform in [0, WINDOW] s after the process has taken over
SIGTERM (read from /proc/<pid>/status: before that the interpreter is still loading the
node's modules, where no program code can act), so it falls anywhere from building the node
through discovery to steady running; on a busy machine more moments fall into the start.
The seed is printed (set CLEAN_STOP_SEED to repeat a run).

* the simulation: plant_node, reference_node, a controller (pid, fl and smc in turn) and
  evaluator_node together, realtime and lockstep in turn, ROUNDS rounds, each in a domain
  of its own, LANES rounds at a time;
* the controllers: pid_node, fl_node and smc_node CONTROLLER_ROUNDS times each (their
  rounds run at once, CONTROLLER_LANES of each) beside one plant_node and reference_node,
  which are stopped last;
* the hardware path: driver_node (autostart) against device_emulator through the recording
  relay of test/udp_relay.py, with reference_node and smc_node answering its samples,
  ROUNDS drivers, DRIVER_LANES at once, each lane in a domain of its own (timeouts wide
  enough that a loaded machine does not trip them: the stop is what is tested). Every odd
  round is signalled within DRIVEN_WINDOW s of the driver's first non-zero command frame
  (an event of the relay), so that the check of the last frame (0 V, disabled) always
  follows a driven valve, whatever the load;
* device_emulator on its own (a plain process), ROUNDS times.
"""
import os
import random
import signal
import socket
import time

import pytest
from mcap.reader import make_reader

from ros_harness import NodeProcess, acquire_domain
from udp_relay import UdpRelay

from pneumatic_common import stop_signals

pytestmark = pytest.mark.ros

ROUNDS = 20
LANES = 2                 # simulation rounds running at once, each in its own domain
WINDOW = 3.0              # s after the signal take-over within which the signal comes
DRIVER_WINDOW = 5.0       # s, the same for the driver (configure and activate come first)
DRIVEN_WINDOW = 0.5       # s after the driver's first non-zero command frame (odd rounds)
DRIVEN_TIMEOUT = 60.0     # s from the take-over for that frame
DRIVER_STALE_TIMEOUT = 10.0   # s: far above a stall of a loaded machine (the stop is tested)
CONTROLLER_ROUNDS = 20    # stops of each controller beside one plant_node + reference_node
CONTROLLER_LANES = 2      # processes of each controller running at once
DRIVER_LANES = 2          # drivers running at once, each with its own emulator and domain
READY_TIMEOUT = 90.0      # s for a process to take over SIGTERM on a busy machine
STOP_TIMEOUT = 30.0       # s for a process to exit after its signal
FORBIDDEN = ('Traceback', 'FATAL', 'Error')
LOOPBACK = '127.0.0.1'
SEED = int(os.environ.get('CLEAN_STOP_SEED', time.time_ns() % 2**32))
CONTROLLERS = ('pid_node', 'fl_node', 'smc_node')


def catches_sigterm(pid):
    """True once process ``pid`` has a handler for SIGTERM, None if it has exited."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('SigCgt:'):
                    return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def thread_stacks(process, timeout=5.0):
    """The Python stacks of every thread of a hung node: it prints them on DUMP_SIGNAL
    (stop_signals.take_over); its log is read until they are in, at most ``timeout`` s."""
    process.process.send_signal(stop_signals.DUMP_SIGNAL)
    deadline = time.monotonic() + timeout
    while 'most recent call first' not in (output := process.output()):
        if time.monotonic() > deadline:
            return 'none printed'
        time.sleep(0.05)
    lines = output.splitlines()
    first = next(k for k, line in enumerate(lines) if 'most recent call first' in line)
    return ' / '.join(line.strip() for line in lines[first:first + 60])


class Stop:
    """One process, to be signalled ``delay`` s after it took over SIGTERM, or (with
    ``armed``, a callable) after ``armed()`` first returns true once it has."""

    def __init__(self, process, sig, delay, label, armed=None, arm_timeout=60.0):
        self.process, self.sig, self.delay, self.label = process, sig, delay, label
        self.armed, self.arm_timeout = armed, arm_timeout
        self.ready_at = self.armed_at = self.signalled_at = None
        self.started_at = time.monotonic()
        self.problem = None

    def step(self, now):
        """Advance; True once the process has exited (or was given up on)."""
        if self.process.poll() is not None:
            if self.signalled_at is None and self.problem is None:
                self.problem = f'exited with {self.process.poll()} before its signal'
            return True
        if self.ready_at is None:
            if catches_sigterm(self.process.pid):
                self.ready_at = now
            elif now - self.started_at > READY_TIMEOUT:
                self.problem = f'did not take over SIGTERM within {READY_TIMEOUT:g} s'
                self.process.stop(signal.SIGKILL)
                return True
            return False
        if self.armed_at is None:
            if self.armed is None or self.armed():
                self.armed_at = now
            elif now - self.ready_at > self.arm_timeout:
                self.problem = f'not armed within {self.arm_timeout:g} s of the take-over'
                self.process.stop(signal.SIGKILL)
                return True
            return False
        if self.signalled_at is None:
            if now >= self.armed_at + self.delay:
                self.process.process.send_signal(self.sig)
                self.signalled_at = now
            return False
        if now - self.signalled_at > STOP_TIMEOUT:
            self.problem = (f'still running {STOP_TIMEOUT:g} s after {self.sig.name}; its '
                            f'threads: {thread_stacks(self.process)}')
            self.process.stop(signal.SIGKILL)
            return True
        return False

    def check(self):
        """Problems found (empty: a clean stop)."""
        code = self.process.stop()
        problems = [self.problem] if self.problem else []
        if code != 0 and not self.problem:
            problems.append(f'exit code {code}')
        output = self.process.output()
        bad = [line for line in output.splitlines() if any(w in line for w in FORBIDDEN)]
        if bad:
            problems.append('printed: ' + ' / '.join(bad[:6]))
        after = 'take-over' if self.armed is None else 'armed'
        return [f'{self.label} ({self.sig.name} {self.delay:.2f} s after {after}): {p}'
                for p in problems], output


def run_until_stopped(stops):
    """Drive every Stop until its process has exited."""
    pending = list(stops)
    while pending:
        now = time.monotonic()
        pending = [s for s in pending if not s.step(now)]
        time.sleep(0.002)


def signal_for(k):
    return signal.SIGTERM if k % 2 == 0 else signal.SIGINT


def report(failures, moments):
    print(f'seed {SEED} (CLEAN_STOP_SEED): {moments} signals')
    assert not failures, f'seed {SEED}:\n' + '\n'.join(failures)


def bag_closed(bag):
    """'' if ``bag`` holds a closed mcap bag (summary readable), else what is wrong."""
    files = sorted(bag.glob('*.mcap')) if bag.is_dir() else []
    if not files:
        return f'no bag in {bag}'
    for path in files:
        with open(path, 'rb') as f:
            try:
                summary = make_reader(f, validate_crcs=True).get_summary()
            except Exception as exc:  # noqa: BLE001 - any reader failure is the finding
                return f'{path.name} unreadable: {exc!r}'
        if summary is None:
            return f'{path.name} has no summary (not closed)'
    return ''


def test_simulation_nodes_stop_cleanly_at_any_moment(tmp_path):
    rng = random.Random(SEED)
    failures, moments = [], 0
    lanes = [acquire_domain() for _ in range(LANES)]
    try:
        rounds = list(range(ROUNDS))
        active = {}                # lane -> (round, stops, bag)
        while rounds or active:
            for lane, (domain, _) in enumerate(lanes):
                if lane not in active and rounds:
                    k = rounds.pop(0)
                    active[lane] = start_simulation_round(k, domain, tmp_path / f'r{k}', rng)
            now = time.monotonic()
            for lane in list(active):
                k, stops, bag = active[lane]
                if all([s.step(now) for s in stops]):
                    del active[lane]
                    for s in stops:
                        found, _ = s.check()
                        failures += found
                        moments += 1
                    evaluator = stops[-1]
                    if evaluator.signalled_at is not None:
                        closed = bag_closed(bag)
                        if closed:
                            failures.append(f'round {k} evaluator: {closed}')
            time.sleep(0.002)
    finally:
        for _, lock in lanes:
            lock.close()
    report(failures, moments)


def start_simulation_round(k, domain, directory, rng):
    lockstep = k % 2 == 1
    sim_time = ['-p', f'use_sim_time:={"true" if lockstep else "false"}']
    bag = directory / 'bag'
    plant_mode = (['-p', 'clock_mode:=lockstep', '-p', 'lockstep_subscribers:=2'] if lockstep
                  else ['-p', 'clock_mode:=realtime'])
    controller = CONTROLLERS[k % len(CONTROLLERS)]
    commands = [('pneumatic_plant', 'plant_node', plant_mode),
                ('pneumatic_controllers', 'reference_node', sim_time),
                ('pneumatic_controllers', controller, []),
                ('pneumatic_eval', 'evaluator_node', ['-p', f'output:={bag}', *sim_time])]
    stops = []
    for index, (package, name, args) in enumerate(commands):
        process = NodeProcess(package, name, ['--ros-args', *args], domain, directory)
        stops.append(Stop(process, signal_for(k + index), rng.uniform(0.0, WINDOW),
                          f'round {k} {"lockstep" if lockstep else "realtime"} {name}'))
    return k, stops, bag


def test_controllers_stop_cleanly_at_any_moment(ros_domain, tmp_path):
    """Each controller CONTROLLER_ROUNDS times beside one plant_node (realtime, 250 Hz)
    and reference_node, CONTROLLER_LANES of each at once; then the plant and the reference."""
    rng = random.Random(SEED + 1)
    shared = [NodeProcess('pneumatic_plant', 'plant_node',
                          ['--ros-args', '-p', 'clock_mode:=realtime', '-p', 'rate_hz:=250.0'],
                          ros_domain, tmp_path),
              NodeProcess('pneumatic_controllers', 'reference_node', ['--ros-args'],
                          ros_domain, tmp_path)]
    pending = [(name, k) for k in range(CONTROLLER_ROUNDS) for name in CONTROLLERS]
    failures, active, moments = [], [], 0
    try:
        while pending or active:
            for name in CONTROLLERS:
                running_now = sum(1 for s in active if s.process.name == name)
                for _ in range(CONTROLLER_LANES - running_now):
                    k = next((k for n, k in pending if n == name), None)
                    if k is None:
                        break
                    pending.remove((name, k))
                    process = NodeProcess('pneumatic_controllers', name, ['--ros-args'],
                                          ros_domain, tmp_path)
                    stop = Stop(process, signal_for(k), rng.uniform(0.0, WINDOW),
                                f'{name} {k}')
                    active.append(stop)
            now = time.monotonic()
            for stop in [s for s in active if s.step(now)]:
                active.remove(stop)
                failures += stop.check()[0]
                moments += 1
            time.sleep(0.002)
        for k, process in enumerate(shared):
            stop = Stop(process, signal_for(k), 0.0, f'shared {process.name}')
            run_until_stopped([stop])
            failures += stop.check()[0]
            moments += 1
    finally:
        for stop in active:
            stop.process.stop(signal.SIGKILL)
        for process in shared:
            process.stop(signal.SIGKILL)
    report(failures, moments)


def free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((LOOPBACK, 0))
    port = s.getsockname()[1]
    s.close()
    return port


class DriverLane:
    """device_emulator, the recording relay, reference_node and smc_node in ``domain``,
    for one driver_node at a time."""

    def __init__(self, domain, log_dir):
        self.domain, self.log_dir = domain, log_dir
        self.relay = UdpRelay()
        self.to_driver, to_emulator = self.relay.ports
        self.emulator = NodeProcess('pneumatic_plant', 'device_emulator', [
            '--local-port', str(self.relay.emulator_port), '--host-port', str(to_emulator),
            '--watchdog-timeout', '2.0', '--rate-hz', '250'], domain, log_dir)
        self.helpers = [NodeProcess('pneumatic_controllers', name, ['--ros-args'], domain,
                                    log_dir) for name in ('reference_node', 'smc_node')]
        self.k = self.stop = None

    def start(self, k, delay):
        """Start driver ``k``: odd rounds are signalled ``delay`` s after its first
        non-zero command frame, even rounds ``delay`` s after the take-over."""
        process = NodeProcess('pneumatic_plant', 'driver_node', [
            '--ros-args', '-p', f'local_port:={self.relay.driver_port}',
            '-p', f'device_port:={self.to_driver}',
            '-p', f'stale_timeout:={DRIVER_STALE_TIMEOUT}', '-p', 'command_timeout:=0.2',
            '-p', 'autostart:=true', '-p', f'configure_timeout:={READY_TIMEOUT}'],
            self.domain, self.log_dir)
        if k % 2 == 1:
            self.stop = Stop(process, signal_for(k), delay, f'driver {k} (driving)',
                             armed=self.relay.driven.is_set, arm_timeout=DRIVEN_TIMEOUT)
        else:
            self.stop = Stop(process, signal_for(k), delay, f'driver {k}')
        self.k = k

    def finish(self):
        """(problems, whether the driver sent a non-zero voltage) of the ended round."""
        failures, _ = self.stop.check()
        frames = self.relay.take_commands()
        if frames and (frames[-1].voltage_mv != 0 or frames[-1].enabled):
            failures.append(f'driver {self.k}: last command frame {frames[-1]}: not 0 V, '
                            'disabled')
        self.k = self.stop = None
        return failures, any(f.voltage_mv != 0 for f in frames)

    def close(self):
        """Stop the lane's processes with a signal each; their problems."""
        failures = []
        for k, process in enumerate([*self.helpers, self.emulator]):
            if process.stop(signal_for(k)) != 0:
                failures.append(f'{process.name}: exit code {process.poll()}')
        return failures

    def kill(self):
        for process in [*self.helpers, self.emulator]:
            process.stop(signal.SIGKILL)
        if self.stop is not None:
            self.stop.process.stop(signal.SIGKILL)
        self.relay.close()


def test_driver_stops_cleanly_at_any_moment_leaving_the_valve_at_0v(tmp_path):
    rng = random.Random(SEED)
    delays = [rng.uniform(0.0, DRIVEN_WINDOW if k % 2 else DRIVER_WINDOW)
              for k in range(ROUNDS)]
    domains = [acquire_domain() for _ in range(DRIVER_LANES)]
    lanes = []
    failures, driven = [], 0
    try:
        lanes = [DriverLane(domain, tmp_path / f'lane{i}')
                 for i, (domain, _) in enumerate(domains)]
        pending = list(range(ROUNDS))
        while pending or any(lane.stop for lane in lanes):
            now = time.monotonic()
            for lane in lanes:
                if lane.stop is None and pending:
                    k = pending.pop(0)
                    lane.start(k, delays[k])
                elif lane.stop is not None and lane.stop.step(now):
                    found, drove = lane.finish()
                    failures += found
                    driven += drove
            time.sleep(0.002)
        for lane in lanes:
            failures += lane.close()
    finally:
        for lane in lanes:
            lane.kill()
        for _, lock in domains:
            lock.close()
    print(f'{driven} of {ROUNDS} drivers had sent a non-zero voltage before their stop')
    report(failures, ROUNDS)
    assert driven, 'no driver ever drove the valve: the 0 V check proved nothing'


def test_device_emulator_stops_cleanly_at_any_moment(tmp_path):
    rng = random.Random(SEED)
    stops = []
    for k in range(ROUNDS):
        process = NodeProcess('pneumatic_plant', 'device_emulator',
                              ['--local-port', str(free_port()), '--host-port', str(free_port())],
                              None, tmp_path)
        stops.append(Stop(process, signal_for(k), rng.uniform(0.0, WINDOW / 3),
                          f'device_emulator {k}'))
    run_until_stopped(stops)
    failures = [p for s in stops for p in s.check()[0]]
    report(failures, ROUNDS)
