"""device_emulator: the simulated axis behind the rig's UDP protocol (docs/hardware.md).

A plain process (no ROS) that does what the rig's I/O board does, so that the hardware
path (driver_node) can run on loopback: every period it takes the newest valid command
frame, runs its watchdog, advances the model (:class:`pneumatic_plant.simulator.Simulator`
with config/axis.yaml) one period with the applied voltage held, and sends a sensor frame
in raw counts (the calibration of the ``device_emulator`` section of config/nodes.yaml; the
sensors' noise and resolution, ``sensor.*`` of config/axis.yaml, through
:func:`pneumatic_plant.sensor_model.measure`).

    device_emulator [--params-file F] [--local-port 47300] [--watchdog-timeout 0.02] ...

Every parameter of the section has a flag (``--name value``, dots kept, '_' or '-').
The loop sleeps to absolute deadlines t0 + k * period on the monotonic clock, so it does
not drift; a late wake-up advances the model over every elapsed period and sends one frame
(the missed periods are counted, as plant_node does).
"""
import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from pneumatic_common import stop_signals
from pneumatic_common.parameter_schema import Param, Schema
from pneumatic_common.params import ConfigError, load_parameters, read_file

from . import device_protocol as protocol
from . import sensor_model
from .device_calibration import SensorCalibration
from .model import AxisParameters
from .simulator import Simulator
from .transport import DatagramTransport, UdpTransport

NODE_NAME = 'device_emulator'


def _non_negative(name, description, unit):
    return Param(name, 'double', description, unit, gt_eq=0.0, finite=True)


#: The emulator's parameters (config/nodes.yaml ``device_emulator``; the sensor calibration
#: ``calibration.*`` is :class:`SensorCalibration`'s).
SCHEMA = Schema(
    Param('local_address', 'string', 'address the emulated I/O board listens on'),
    Param('local_port', 'int', 'UDP port the emulated I/O board listens on',
          bounds=(0, 65535)),
    Param('host_address', 'string', "where sensor frames go (driver_node's local address)"),
    Param('host_port', 'int', "where sensor frames go (driver_node's local port)",
          bounds=(1, 65535)),
    Param('rate_hz', 'double', 'sensor frames per second', 'Hz', gt=0.0, lt_eq=10000.0),
    Param('watchdog_timeout', 'double', 'time without a valid command -> valve 0 V, '
          'WATCHDOG_TRIPPED', 's', gt=0.0, finite=True),
    Param('send_velocity', 'bool', 'frames carry the velocity (false: the driver estimates '
          'it)'),
    Param('seed', 'int', 'seed of the sensor noise (sensor.position_noise, '
          'sensor.pressure_noise of the axis)', bounds=sensor_model.SEED_RANGE),
    _non_negative('duration', 'model time to run; 0 = until stopped', 's'),
    _non_negative('status_period', 'time between status lines on stdout; 0 = none', 's'),
)


@dataclass(frozen=True)
class EmulatorSettings:
    """The emulator's parameters (config/nodes.yaml ``device_emulator``, config/axis.yaml)."""

    axis: AxisParameters
    calibration: SensorCalibration
    local_address: str
    local_port: int
    host_address: str
    host_port: int
    rate_hz: float
    watchdog_timeout: float   # s without a valid command -> valve 0 V
    send_velocity: bool       # frames carry the model's velocity (HAS_VELOCITY)
    seed: int                 # of the sensor noise (axis sensor.*)
    duration: float           # s of model time, 0 = until stopped
    status_period: float      # s between status lines on stdout, 0 = none

    @classmethod
    def from_parameters(cls, values):
        axis = AxisParameters.from_parameters(values)
        return cls(axis=axis, calibration=SensorCalibration.from_parameters(values, axis),
                   **SCHEMA.validate(values))

    @property
    def period(self):
        return 1.0 / self.rate_hz


@dataclass
class EmulatorCounters:
    frames_sent: int = 0
    commands_applied: int = 0
    commands_rejected: dict = field(default_factory=lambda: dict.fromkeys(
        protocol.ERROR_KINDS, 0))
    commands_old: int = 0        # sequence not newer than the last applied one
    commands_clamped: int = 0    # voltage beyond the valve's range
    watchdog_trips: int = 0
    missed_periods: int = 0


class EmulatorCore:
    """The device's behaviour, period by period, on any clock and transport.

    :param settings: :class:`EmulatorSettings`.
    :param transport: a :class:`pneumatic_plant.transport.DatagramTransport` to the host.
    """

    def __init__(self, settings: EmulatorSettings, transport: DatagramTransport) -> None:
        self.settings = settings
        self.transport = transport
        self.sim = Simulator(settings.axis, settings.period)
        self.sensors = sensor_model.Sensors(settings.axis, settings.seed)
        self.counters = EmulatorCounters()
        self.voltage = 0.0           # V applied to the valve
        self.enabled = False
        self.tripped = True          # at power-up no command has arrived: valve at 0 V
        self.sequence = 0            # of the last sensor frame sent
        self.last_command_sequence = 0
        self._last_command_s = None

    # -- commands --------------------------------------------------------------------
    def receive_commands(self, now_s: float) -> None:
        """Apply every command frame waiting in the transport (the newest valid wins)."""
        while True:
            data = self.transport.receive(0.0)
            if data is None:
                return
            self.handle_command(data, now_s)

    def handle_command(self, data: bytes, now_s: float) -> None:
        c = self.counters
        try:
            frame = protocol.unpack_command(data)
        except protocol.ProtocolError as exc:
            c.commands_rejected[exc.kind] += 1
            return
        if not self.tripped and self.last_command_sequence and \
                protocol.sequence_delta(frame.sequence, self.last_command_sequence) <= 0:
            c.commands_old += 1
            return
        voltage = protocol.millivolts_to_volts(frame.voltage_mv)
        limit = self.settings.axis.voltage_max
        if abs(voltage) > limit:
            c.commands_clamped += 1
            voltage = math.copysign(limit, voltage)
        self.enabled = frame.enabled
        self.voltage = voltage if self.enabled else 0.0
        self.tripped = False
        self.last_command_sequence = frame.sequence
        self._last_command_s = now_s
        c.commands_applied += 1

    def check_watchdog(self, now_s: float) -> None:
        """Valve to 0 V, output disabled, once no valid command came for the timeout."""
        if self.tripped:
            return
        if now_s - self._last_command_s > self.settings.watchdog_timeout:
            self.tripped = True
            self.enabled = False
            self.voltage = 0.0
            self.counters.watchdog_trips += 1

    # -- sampling --------------------------------------------------------------------
    def tick(self, now_s: float, periods: int = 1) -> None:
        """One period at device time ``now_s`` (s since start): commands, watchdog, model
        over ``periods`` periods (> 1 after a late wake-up), one sensor frame.

        A late wake-up is this process stalling, which a device's own loop does not do: it
        sent no frame in the ``periods - 1`` missed periods, so the host had none to answer,
        and that time does not count against the watchdog.
        """
        if periods > 1 and self._last_command_s is not None:
            self._last_command_s += (periods - 1) * self.settings.period
        self.receive_commands(now_s)
        self.check_watchdog(now_s)
        for _ in range(periods):
            self.sim.step(self.voltage)
        self.counters.missed_periods += periods - 1
        self.transport.send(protocol.pack_sensor(self.sensor_frame(now_s)))
        self.counters.frames_sent += 1

    def sensor_frame(self, now_s: float) -> protocol.SensorFrame:
        """The frame for the current model state as the sensors read it (noise and
        resolution of the axis's sensor.*, then raw counts)."""
        s, cal = self.settings, self.settings.calibration
        y, velocity, p1, p2 = self.sensors.read(self.sequence, self.sim.state)
        status = protocol.SensorStatus(0)
        if self.enabled:
            status |= protocol.SensorStatus.ENABLED
        if self.tripped:
            status |= protocol.SensorStatus.WATCHDOG_TRIPPED
        if s.send_velocity:
            status |= protocol.SensorStatus.HAS_VELOCITY
        self.sequence = (self.sequence + 1) & 0xFFFFFFFF
        return protocol.SensorFrame(
            sequence=self.sequence, device_time_us=int(round(now_s * 1e6)),
            position_raw=cal.position.to_counts(y), pressure_1_raw=cal.pressure_1.to_counts(p1),
            pressure_2_raw=cal.pressure_2.to_counts(p2),
            velocity_raw=cal.velocity_to_counts(velocity) if s.send_velocity else 0,
            applied_voltage_mv=protocol.volts_to_millivolts(self.voltage), status=int(status),
            last_command_sequence=self.last_command_sequence)

    def status_line(self) -> str:
        y, velocity, p1, p2 = self.sim.state
        c = self.counters
        return (f'device_emulator: t={self.sim.time:.3f} s y={y:.4f} m v={velocity:+.3f} m/s '
                f'p1={p1:.0f} p2={p2:.0f} Pa valve={self.voltage:+.3f} V '
                f'enabled={int(self.enabled)} tripped={int(self.tripped)} '
                f'frames={c.frames_sent} commands={c.commands_applied} '
                f'rejected={sum(c.commands_rejected.values())} old={c.commands_old} '
                f'watchdog_trips={c.watchdog_trips} missed={c.missed_periods}')


def run_realtime(core: EmulatorCore, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], Any] = time.sleep,
                 should_stop: Callable[[], bool] = lambda: False, out: TextIO = sys.stdout) -> int:
    """Tick ``core`` at absolute deadlines t0 + k * period until stopped or its duration.

    Returns the number of periods run.
    """
    settings = core.settings
    period = settings.period
    total = math.ceil(settings.duration / period - 1e-9) if settings.duration else None
    start = clock()
    done = 0
    next_status = settings.status_period
    while not should_stop() and (total is None or done < total):
        delay = start + (done + 1) * period - clock()
        if delay > 0.0:
            sleep(delay)
        now = clock() - start
        elapsed = max(done + 1, int(now / period))
        if total is not None:
            elapsed = min(elapsed, total)
        core.tick(now, elapsed - done)
        done = elapsed
        if settings.status_period and now >= next_status:
            next_status += settings.status_period
            print(core.status_line(), file=out, flush=True)
    return done


# -- command line --------------------------------------------------------------------
def _flag(name):
    return '--' + name.replace('_', '-')


def _parse_value(text, default):
    if isinstance(default, bool):
        if text.lower() not in ('true', 'false', '1', '0'):
            raise argparse.ArgumentTypeError(f'{text!r} is not true/false')
        return text.lower() in ('true', '1')
    if isinstance(default, int):
        return int(text)
    if isinstance(default, float):
        return float(text)
    return text


def parse_arguments(argv: list[str]) -> dict[str, Any]:
    """{parameter: value} from config/ (+ --params-file files) and the command line."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument('--params-file', action='append', default=[])
    known, _ = pre.parse_known_args(argv)
    values = load_parameters(NODE_NAME)
    for path in known.params_file:
        nodes = read_file(path)
        for key in ('/**', NODE_NAME, '/' + NODE_NAME):
            values.update(nodes.get(key, {}))
    parser = argparse.ArgumentParser(
        prog=NODE_NAME, description='The simulated pneumatic axis behind the rig protocol '
        '(docs/hardware.md). Defaults: config/nodes.yaml section device_emulator.')
    parser.add_argument('--params-file', action='append', default=[],
                        help='extra ROS 2 parameter file (later files win)')
    for name, default in sorted(values.items()):
        if isinstance(default, (list, dict)):
            continue
        flags = [_flag(name)] + ([('--' + name)] if '_' in name else [])
        parser.add_argument(*flags, dest=name, default=default, metavar='VALUE',
                            type=lambda text, d=default: _parse_value(text, d),
                            help=f'(default {default!r})')
    args = vars(parser.parse_args(argv))
    args.pop('params_file')
    values.update(args)
    return values


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        settings = EmulatorSettings.from_parameters(parse_arguments(argv))
        transport = UdpTransport(
            (settings.local_address, settings.local_port),
            (settings.host_address, settings.host_port),
            names=('local_address', 'local_port', 'host_address', 'host_port'))
    except ConfigError as exc:
        print(f'[FATAL] {NODE_NAME}: {exc}', file=sys.stderr)
        return 2
    core = EmulatorCore(settings, transport)
    # From here SIGINT and SIGTERM end the loop between two periods (stop_signals).
    stop = stop_signals.take_over()
    host, port = transport.local_address
    print(f'{NODE_NAME}: listening on {host}:{port}, frames to {settings.host_address}:'
          f'{settings.host_port} at {settings.rate_hz:g} Hz, watchdog '
          f'{settings.watchdog_timeout * 1e3:g} ms', flush=True)
    try:
        run_realtime(core, should_stop=lambda: stop.requested)
    finally:
        transport.close()
        print(core.status_line(), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
