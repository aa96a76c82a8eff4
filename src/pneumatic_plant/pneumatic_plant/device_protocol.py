"""The binary protocol between the driver and the rig's I/O board (docs/hardware.md).

One datagram carries one frame. Every frame is little-endian with a fixed layout:

    magic 'PA' (2 bytes) | version u8 | frame type u8 | ... fields ... | CRC-16 u16

The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection,
no final XOR; check value 0x29B1 for b'123456789') over every byte before it.

* A *sensor frame* (device -> driver, :data:`SENSOR_FRAME_SIZE` = 42 bytes) is sent at the
  device's sample rate: sequence, device time, raw position / pressures / velocity counts,
  the voltage the device applies to the valve right now, status bits and the sequence of the
  last command it applied.
* A *command frame* (driver -> device, :data:`COMMAND_FRAME_SIZE` = 18 bytes): sequence,
  the sensor sequence it answers, the valve voltage in millivolts and flag bits (enable).

Unpacking checks, in this order, magic, version, frame type, length and checksum, and
raises a :class:`ProtocolError` whose ``kind`` names the failed check so that a receiver can
count each kind. Sequence and value checks are the receiver's (they need its state).
"""
import binascii
import enum
import math
import struct
from dataclasses import dataclass

MAGIC = b'PA'
VERSION = 1

#: Frame layouts after the 4-byte header (magic, version, type) and before the CRC.
_HEADER = struct.Struct('<2sBB')
_SENSOR_BODY = struct.Struct('<IQiiiihHI')
_COMMAND_BODY = struct.Struct('<IIhH')
_CRC = struct.Struct('<H')

SENSOR_FRAME_SIZE = _HEADER.size + _SENSOR_BODY.size + _CRC.size    # 42 bytes
COMMAND_FRAME_SIZE = _HEADER.size + _COMMAND_BODY.size + _CRC.size  # 18 bytes

#: Largest valve voltage the i16 millivolt field can carry, V.
MILLIVOLT_FIELD_LIMIT = 32.767


class FrameType(enum.IntEnum):
    """Byte 3 of every frame."""

    SENSOR = 1
    COMMAND = 2


class SensorStatus(enum.IntFlag):
    """Status bits of a sensor frame (u16; bits not listed are reserved, sent as 0)."""

    ENABLED = 1 << 0           # the valve output is enabled (last command had ENABLE)
    WATCHDOG_TRIPPED = 1 << 1  # no valid command for the watchdog time: valve held at 0 V
    SENSOR_FAULT = 1 << 2      # the device found a sensor reading invalid (wire break, ADC)
    HAS_VELOCITY = 1 << 3      # velocity_raw holds a measured velocity


class CommandFlags(enum.IntFlag):
    """Flag bits of a command frame (u16; bits not listed are reserved, sent as 0)."""

    ENABLE = 1 << 0            # apply the voltage; clear = valve to 0 V and output disabled


@dataclass(frozen=True)
class SensorFrame:
    """Contents of a sensor frame; raw values are in the sensors' counts.

    :param sequence: u32, +1 per frame, wraps at 2**32.
    :param device_time_us: u64, device clock at sampling, microseconds.
    :param position_raw: i32 position counts.
    :param pressure_1_raw: i32 chamber 1 pressure counts.
    :param pressure_2_raw: i32 chamber 2 pressure counts.
    :param velocity_raw: i32 velocity in position counts per second (valid if HAS_VELOCITY).
    :param applied_voltage_mv: i16 voltage the device applies to the valve now, mV.
    :param status: u16 :class:`SensorStatus` bits.
    :param last_command_sequence: u32 sequence of the last command applied (0 = none yet).
    """

    sequence: int
    device_time_us: int
    position_raw: int
    pressure_1_raw: int
    pressure_2_raw: int
    velocity_raw: int = 0
    applied_voltage_mv: int = 0
    status: int = 0
    last_command_sequence: int = 0


@dataclass(frozen=True)
class CommandFrame:
    """Contents of a command frame.

    :param sequence: u32, +1 per frame, wraps at 2**32.
    :param sensor_sequence: u32 sequence of the sensor frame this command answers.
    :param voltage_mv: i16 valve voltage, mV.
    :param flags: u16 :class:`CommandFlags` bits.
    """

    sequence: int
    sensor_sequence: int
    voltage_mv: int
    flags: int = CommandFlags.ENABLE

    @property
    def enabled(self) -> bool:
        return bool(self.flags & CommandFlags.ENABLE)


class ProtocolError(ValueError):
    """A datagram is not a valid frame; ``kind`` is one of :data:`ERROR_KINDS`."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


#: Every ``ProtocolError.kind``, in the order the checks run.
ERROR_KINDS = ('magic', 'version', 'type', 'length', 'checksum')


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (bytes): poly 0x1021, init 0xFFFF, no reflection."""
    return binascii.crc_hqx(data, 0xFFFF)


def volts_to_millivolts(volts: float) -> int:
    """Valve voltage (V, finite, |V| <= 32.767) -> i16 millivolts, rounded to nearest."""
    if not math.isfinite(volts) or abs(volts) > MILLIVOLT_FIELD_LIMIT:
        raise ValueError(f'valve voltage {volts!r} V does not fit the i16 millivolt field')
    return int(round(volts * 1000.0))


def millivolts_to_volts(millivolts: int) -> float:
    return millivolts / 1000.0


def _seal(frame_type, body):
    data = _HEADER.pack(MAGIC, VERSION, frame_type) + body
    return data + _CRC.pack(crc16(data))


def _pack_body(layout, name, values):
    try:
        return layout.pack(*values)
    except struct.error as exc:
        raise ValueError(f'{name}: a field is outside its integer type ({exc})') from exc


def pack_sensor(frame: SensorFrame) -> bytes:
    """:class:`SensorFrame` -> 42 bytes."""
    return _seal(FrameType.SENSOR, _pack_body(_SENSOR_BODY, 'sensor frame', (
        frame.sequence, frame.device_time_us, frame.position_raw, frame.pressure_1_raw,
        frame.pressure_2_raw, frame.velocity_raw, frame.applied_voltage_mv, int(frame.status),
        frame.last_command_sequence)))


def pack_command(frame: CommandFrame) -> bytes:
    """:class:`CommandFrame` -> 18 bytes."""
    return _seal(FrameType.COMMAND, _pack_body(_COMMAND_BODY, 'command frame', (
        frame.sequence, frame.sensor_sequence, frame.voltage_mv, int(frame.flags))))


def _check(data, frame_type, size):
    """Validate header, length and CRC of ``data``; raise ProtocolError naming the fault."""
    data = bytes(data)
    if len(data) < 2 or data[:2] != MAGIC:
        raise ProtocolError('magic', f'bad magic {data[:2]!r} (expected {MAGIC!r})')
    if len(data) < 3 or data[2] != VERSION:
        got = data[2] if len(data) >= 3 else 'none'
        raise ProtocolError('version', f'protocol version {got} (expected {VERSION})')
    if len(data) < 4 or data[3] != frame_type:
        got = data[3] if len(data) >= 4 else 'none'
        raise ProtocolError('type', f'frame type {got} (expected {int(frame_type)})')
    if len(data) != size:
        raise ProtocolError('length', f'{len(data)} bytes (a {frame_type.name.lower()} '
                                      f'frame has {size})')
    expected = crc16(data[:-2])
    (received,) = _CRC.unpack_from(data, size - 2)
    if received != expected:
        raise ProtocolError('checksum', f'CRC 0x{received:04x} (computed 0x{expected:04x})')
    return data


def unpack_sensor(data: bytes) -> SensorFrame:
    """bytes -> :class:`SensorFrame`; raises :class:`ProtocolError`."""
    data = _check(data, FrameType.SENSOR, SENSOR_FRAME_SIZE)
    return SensorFrame(*_SENSOR_BODY.unpack_from(data, _HEADER.size))


def unpack_command(data: bytes) -> CommandFrame:
    """bytes -> :class:`CommandFrame`; raises :class:`ProtocolError`."""
    data = _check(data, FrameType.COMMAND, COMMAND_FRAME_SIZE)
    return CommandFrame(*_COMMAND_BODY.unpack_from(data, _HEADER.size))


def sequence_delta(new: int, last: int) -> int:
    """Signed distance from sequence ``last`` to ``new`` in serial-number arithmetic (u32).

    > 0: ``new`` is newer (1 = the next frame; more = frames lost); 0: a repeat;
    < 0: older (reordered or replayed). Correct across the wrap at 2**32.
    """
    delta = (new - last) & 0xFFFFFFFF
    return delta - (1 << 32) if delta >= (1 << 31) else delta
