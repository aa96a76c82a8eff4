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
* the hardware path: driver_node (autostart) against device_emulator through a recording
  relay, with reference_node and smc_node answering its samples, ROUNDS drivers (timeouts
  wide enough that a loaded machine does not trip them: the stop is what is tested);
* device_emulator on its own (a plain process), ROUNDS times.
"""
import os
import random
import select
import signal
import socket
import threading
import time

import pytest
from mcap.reader import make_reader

from pneumatic_plant import device_protocol as protocol
from ros_harness import NodeProcess, acquire_domain

pytestmark = pytest.mark.ros

ROUNDS = 20
LANES = 2                 # simulation rounds running at once, each in its own domain
WINDOW = 3.0              # s after the signal take-over within which the signal comes
DRIVER_WINDOW = 5.0       # s, the same for the driver (configure and activate come first)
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


class Stop:
    """One process, to be signalled ``delay`` s after it took over SIGTERM."""

    def __init__(self, process, sig, delay, label):
        self.process, self.sig, self.delay, self.label = process, sig, delay, label
        self.ready_at = self.signalled_at = None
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
        if self.signalled_at is None:
            if now >= self.ready_at + self.delay:
                self.process.process.send_signal(self.sig)
                self.signalled_at = now
            return False
        if now - self.signalled_at > STOP_TIMEOUT:
            self.problem = f'still running {STOP_TIMEOUT:g} s after {self.sig.name}'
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
        return [f'{self.label} ({self.sig.name} {self.delay:.2f} s after take-over): {p}'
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


def free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((LOOPBACK, 0))
    port = s.getsockname()[1]
    s.close()
    return port


class CommandRecorder:
    """A UDP relay between driver_node and device_emulator that keeps every command frame
    the driver sends (the test's view of what the valve was told)."""

    def __init__(self):
        self.driver_side = self._bind()    # the driver's device address
        self.device_side = self._bind()    # the emulator's host address
        self.emulator_port = free_port()
        self.driver_port = free_port()
        self.frames = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @staticmethod
    def _bind():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((LOOPBACK, 0))
        return s

    def _run(self):
        driver, emulator = (LOOPBACK, self.driver_port), (LOOPBACK, self.emulator_port)
        while not self._stop.is_set():
            ready, _, _ = select.select([self.driver_side, self.device_side], [], [], 0.05)
            for sock in ready:
                data, sender = sock.recvfrom(2048)
                if sock is self.device_side and sender == emulator:
                    self.driver_side.sendto(data, driver)
                elif sock is self.driver_side and sender == driver:
                    with self._lock:
                        self.frames.append(protocol.unpack_command(data))
                    self.device_side.sendto(data, emulator)

    def take(self):
        with self._lock:
            frames, self.frames = self.frames, []
        return frames

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2)
        self.driver_side.close()
        self.device_side.close()


def test_driver_stops_cleanly_at_any_moment_leaving_the_valve_at_0v(ros_domain, tmp_path):
    rng = random.Random(SEED)
    relay = CommandRecorder()
    emulator = NodeProcess('pneumatic_plant', 'device_emulator', [
        '--local-port', str(relay.emulator_port),
        '--host-port', str(relay.device_side.getsockname()[1]),
        '--watchdog-timeout', '0.5', '--rate-hz', '250'], ros_domain, tmp_path)
    helpers = [NodeProcess('pneumatic_controllers', name, ['--ros-args'], ros_domain, tmp_path)
               for name in ('reference_node', 'smc_node')]
    failures, driven = [], 0
    try:
        for k in range(ROUNDS):
            process = NodeProcess('pneumatic_plant', 'driver_node', [
                '--ros-args', '-p', f'local_port:={relay.driver_port}',
                '-p', f'device_port:={relay.driver_side.getsockname()[1]}',
                '-p', 'stale_timeout:=5.0', '-p', 'command_timeout:=0.2',
                '-p', 'autostart:=true', '-p', 'configure_timeout:=60.0'],
                ros_domain, tmp_path)
            stop = Stop(process, signal_for(k), rng.uniform(0.0, DRIVER_WINDOW),
                        f'driver {k}')
            run_until_stopped([stop])
            found, _ = stop.check()
            failures += found
            frames = relay.take()
            if any(f.voltage_mv != 0 for f in frames):
                driven += 1
            if frames and (frames[-1].voltage_mv != 0 or frames[-1].enabled):
                failures.append(f'driver {k}: last command frame {frames[-1]}: not 0 V, '
                                'disabled')
        for k, process in enumerate([*helpers, emulator]):
            if process.stop(signal_for(k)) != 0:
                failures.append(f'{process.name}: exit code {process.poll()}')
    finally:
        for process in [*helpers, emulator]:
            process.stop(signal.SIGKILL)
        relay.close()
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
