"""The rig protocol (ROS-free): layout, round trips, every corruption class rejected; and
the UDP transport on loopback."""
import socket
import struct

import pytest

from pneumatic_common.params import ConfigError
from pneumatic_plant import device_protocol as protocol
from pneumatic_plant.device_protocol import (CommandFlags, CommandFrame, ProtocolError,
                                             SensorFrame, SensorStatus)
from pneumatic_plant.transport import UdpTransport

SENSOR = SensorFrame(sequence=0xFFFFFFFE, device_time_us=123_456_789_012, position_raw=-250_000,
                     pressure_1_raw=17_500, pressure_2_raw=2_147_483_647,
                     velocity_raw=-1_013_475, applied_voltage_mv=-9_999,
                     status=int(SensorStatus.ENABLED | SensorStatus.HAS_VELOCITY),
                     last_command_sequence=77)
COMMAND = CommandFrame(sequence=5, sensor_sequence=0xFFFFFFFE, voltage_mv=-3_250,
                       flags=CommandFlags.ENABLE)


def test_crc_is_ccitt_false_with_its_published_check_value():
    assert protocol.crc16(b'123456789') == 0x29B1
    assert protocol.crc16(b'') == 0xFFFF


def test_sensor_frame_layout_is_the_documented_one():
    data = protocol.pack_sensor(SENSOR)
    assert len(data) == protocol.SENSOR_FRAME_SIZE == 42
    assert data[:4] == b'PA\x01\x01'
    assert struct.unpack_from('<I', data, 4)[0] == SENSOR.sequence
    assert struct.unpack_from('<Q', data, 8)[0] == SENSOR.device_time_us
    assert struct.unpack_from('<iiii', data, 16) == (-250_000, 17_500, 2_147_483_647, -1_013_475)
    assert struct.unpack_from('<hHI', data, 32) == (-9_999, 0b1001, 77)
    assert struct.unpack_from('<H', data, 40)[0] == protocol.crc16(data[:40])


def test_command_frame_layout_is_the_documented_one():
    data = protocol.pack_command(COMMAND)
    assert len(data) == protocol.COMMAND_FRAME_SIZE == 18
    assert data[:4] == b'PA\x01\x02'
    assert struct.unpack_from('<IIhH', data, 4) == (5, 0xFFFFFFFE, -3_250, 1)
    assert struct.unpack_from('<H', data, 16)[0] == protocol.crc16(data[:16])


def test_round_trips_return_the_same_frames():
    assert protocol.unpack_sensor(protocol.pack_sensor(SENSOR)) == SENSOR
    assert protocol.unpack_command(protocol.pack_command(COMMAND)) == COMMAND
    disabled = CommandFrame(1, 2, 0, CommandFlags(0))
    assert not protocol.unpack_command(protocol.pack_command(disabled)).enabled


def corrupt(data, offset, value, reseal=True):
    """``data`` with byte ``offset`` replaced; CRC recomputed unless ``reseal`` is False."""
    data = bytearray(data)
    data[offset] = value
    if reseal:
        data[-2:] = struct.pack('<H', protocol.crc16(bytes(data[:-2])))
    return bytes(data)


@pytest.mark.parametrize('kind, make', [
    ('magic', lambda d: corrupt(d, 0, ord('X'))),
    ('magic', lambda d: b''),
    ('magic', lambda d: b'P'),
    ('version', lambda d: corrupt(d, 2, 2)),
    ('version', lambda d: d[:2]),
    ('type', lambda d: corrupt(d, 3, protocol.FrameType.COMMAND)),
    ('type', lambda d: d[:3]),
    ('length', lambda d: d[:-1]),
    ('length', lambda d: d[:20]),
    ('length', lambda d: d + b'\x00'),
    ('checksum', lambda d: corrupt(d, 20, d[20] ^ 0x01, reseal=False)),
    ('checksum', lambda d: corrupt(d, 41, d[41] ^ 0x80, reseal=False)),
])
def test_every_corruption_of_a_sensor_frame_is_rejected_by_kind(kind, make):
    with pytest.raises(ProtocolError) as err:
        protocol.unpack_sensor(make(protocol.pack_sensor(SENSOR)))
    assert err.value.kind == kind
    assert kind in protocol.ERROR_KINDS


def test_every_single_bit_flip_is_caught():
    """CRC-16 detects every 1-bit error; each flipped frame raises, none decodes."""
    frames = (protocol.pack_sensor(SENSOR), protocol.pack_command(COMMAND))
    unpack = (protocol.unpack_sensor, protocol.unpack_command)
    for data, parse in zip(frames, unpack):
        for bit in range(len(data) * 8):
            flipped = bytearray(data)
            flipped[bit // 8] ^= 1 << (bit % 8)
            with pytest.raises(ProtocolError):
                parse(bytes(flipped))


def test_a_sensor_frame_is_not_a_command_frame_and_vice_versa():
    with pytest.raises(ProtocolError) as err:
        protocol.unpack_command(protocol.pack_sensor(SENSOR))
    assert err.value.kind == 'type'
    with pytest.raises(ProtocolError) as err:
        protocol.unpack_sensor(protocol.pack_command(COMMAND))
    assert err.value.kind == 'type'


def test_packing_a_field_outside_its_type_names_the_frame():
    with pytest.raises(ValueError, match='sensor frame'):
        protocol.pack_sensor(SensorFrame(1 << 32, 0, 0, 0, 0))
    with pytest.raises(ValueError, match='command frame'):
        protocol.pack_command(CommandFrame(1, 1, 40_000))


def test_millivolts_round_and_refuse_what_does_not_fit():
    assert protocol.volts_to_millivolts(-3.2496) == -3250
    assert protocol.volts_to_millivolts(10.0) == 10_000
    assert protocol.millivolts_to_volts(-3250) == -3.25
    for bad in (float('nan'), float('inf'), 40.0):
        with pytest.raises(ValueError):
            protocol.volts_to_millivolts(bad)


def test_sequence_delta_orders_across_the_wrap():
    assert protocol.sequence_delta(5, 4) == 1
    assert protocol.sequence_delta(4, 4) == 0
    assert protocol.sequence_delta(3, 4) == -1
    assert protocol.sequence_delta(0, 0xFFFFFFFF) == 1
    assert protocol.sequence_delta(0xFFFFFFFF, 2) == -3
    assert protocol.sequence_delta(10, 2) == 8


# -- the UDP transport (loopback only) ---------------------------------------------------
def test_udp_transport_exchanges_datagrams_with_its_peer_only():
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(('127.0.0.1', 0))
    stranger.bind(('127.0.0.1', 0))
    link = UdpTransport(('127.0.0.1', 0), peer.getsockname())
    try:
        assert link.receive(0.0) is None
        link.send(b'to the peer')
        assert peer.recvfrom(100) == (b'to the peer', link.local_address)
        stranger.sendto(b'not from the peer', link.local_address)
        peer.sendto(b'from the peer', link.local_address)
        assert link.receive(2.0) == b'from the peer'
        assert link.foreign_datagrams == 1
        assert link.last_foreign == stranger.getsockname()
        assert link.receive(0.01) is None
    finally:
        link.close()
        peer.close()
        stranger.close()


@pytest.mark.parametrize('local, remote, name', [
    (('127.0.0.1', 0), ('127.0.0.300', 47300), 'device_address'),
    (('127.0.0.1', 0), ('', 47300), 'device_address'),
    (('127.0.0.1', 0), ('127.0.0.1', 0), 'device_port'),
    (('127.0.0.1', 70000), ('127.0.0.1', 47300), 'local_port'),
    (('192.0.2.1', 0), ('127.0.0.1', 47300), 'local_address'),   # not an address of ours
    (('127.0.0.1', 0), ('192.0.2.1', 47300), 'device_address'),  # no route from loopback
])
def test_unusable_addresses_are_a_config_error_naming_the_parameter(local, remote, name):
    with pytest.raises(ConfigError, match=f'"{name}"'):
        UdpTransport(local, remote)


def test_a_port_in_use_is_a_config_error():
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(('127.0.0.1', 0))
    try:
        with pytest.raises(ConfigError, match='cannot bind'):
            UdpTransport(holder.getsockname(), ('127.0.0.1', 47300))
    finally:
        holder.close()
