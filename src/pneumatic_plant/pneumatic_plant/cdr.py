"""Decoding the raw CDR bytes of the contract's messages, without ROS.

ROS 2 serializes a message as a 4-byte encapsulation header (``00 01 00 00`` = plain CDR,
little endian) followed by XCDR1 data in which every primitive is aligned to its own size,
counted from the first byte *after* the header. Strings are a uint32 length (including the
terminating NUL) and the bytes; sequences a uint32 count and the elements. Padding bytes
are not initialized by the serializer and may hold anything; a buffer may also carry a few
bytes past the message's end.

Two ways in:

* one message at a time (:func:`decode_joint_state`, :func:`decode_fluid_pressure`,
  :func:`decode_joint_trajectory`, :func:`decode_clock`, :func:`header_stamp_ns`), with
  :mod:`struct`; used by every node of ours on its raw subscriptions;
* many messages of one topic at once (:func:`joint_state_arrays`,
  :func:`fluid_pressure_arrays`), with numpy: the messages lie anywhere in one byte buffer
  (a decompressed MCAP chunk) and every field is gathered at offsets computed for all
  messages together. A single-joint JointState has a fixed layout once the lengths of its
  frame_id and joint name are known, and FluidPressure once frame_id's is; messages that
  do not fit (several joints) go through the one-message decoder, so every message is
  decoded either way.

The nodes also publish bytes built here (:func:`encode_joint_state`,
:class:`JointStateTemplate`, :func:`encode_joint_trajectory`, ...), tested against rclpy's
own deserializer. Times are integer nanoseconds (``sec * 1e9 + nanosec``).

Bounds: bytes come from anyone on the network, so no decoder allocates more than a small
multiple of the message's own size, and the cheap fields are checked before anything is
allocated for the rest. A count or length is refused (:class:`CdrError`) when its elements
cannot fit in the bytes left. Joint names must be unique (a repeated name, e.g. many empty
ones, makes a joint's value ambiguous). In a JointTrajectory, each field a point fills
holds exactly one value per joint, in the order of ``joint_names``, and every point fills
at least one field (a point without values says nothing): the (points, joints) arrays are
then at most four times the bytes of the values, and the point count is checked against
that before they are allocated.
"""
import functools
import struct
from dataclasses import dataclass

import numpy as np

#: Encapsulation header of little-endian plain CDR (the only one ROS 2 writes on x86/ARM).
CDR_LE_HEADER = b'\x00\x01'
ENCAPSULATION_SIZE = 4

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_F64 = struct.Struct('<d')
_F64_PAIR = struct.Struct('<dd')
_HEAD = struct.Struct('<iII')    # header.stamp (sec, nanosec), frame_id length


class CdrError(ValueError):
    """The bytes are not a valid CDR serialization of the expected message type."""


def _check_encapsulation(data):
    if len(data) < ENCAPSULATION_SIZE:
        raise CdrError(f'{len(data)} bytes is shorter than the CDR encapsulation header')
    if bytes(data[:2]) != CDR_LE_HEADER:
        raise CdrError(f'unsupported CDR encapsulation {bytes(data[:2]).hex()} '
                       '(only little-endian plain CDR, 0001, is read)')


class _Cursor:
    """Reads XCDR1 little-endian primitives from ``data``, aligned relative to byte 4."""

    __slots__ = ('data', 'pos', 'end')

    def __init__(self, data):
        _check_encapsulation(data)
        self.data = data
        self.pos = ENCAPSULATION_SIZE
        self.end = len(data)

    def align(self, size):
        self.pos += (-(self.pos - ENCAPSULATION_SIZE)) % size

    def _take(self, size):
        start = self.pos
        if start + size > self.end:
            raise CdrError(f'message ends at byte {self.end}, needed {start + size}')
        self.pos = start + size
        return start

    def u32(self):
        self.align(4)
        return _U32.unpack_from(self.data, self._take(4))[0]

    def stamp_ns(self):
        self.align(4)
        sec, nanosec = _STAMP.unpack_from(self.data, self._take(8))
        return sec * 1_000_000_000 + nanosec

    def string(self):
        length = self.u32()
        start = self._take(length)
        raw = bytes(self.data[start:start + length])
        return raw[:-1].decode('utf-8', errors='replace') if length else ''

    def string_count(self):
        count = self.u32()
        if count > (self.end - self.pos) // 4:
            raise CdrError(f'{count} strings cannot fit in {self.end} bytes')
        return count

    def strings(self):
        return [self.string() for _ in range(self.string_count())]

    def skip_strings(self):
        """Steps over a sequence of strings without decoding them; returns its count."""
        count = self.string_count()
        for _ in range(count):
            self._take(self.u32())
        return count

    def f64(self):
        self.align(8)
        return _F64.unpack_from(self.data, self._take(8))[0]

    def f64_sequence(self):
        count = self.u32()
        if count == 0:
            return ()
        self.align(8)
        start = self._take(8 * count)
        return struct.unpack_from(f'<{count}d', self.data, start)


@dataclass(frozen=True)
class JointState:
    """sensor_msgs/JointState (stamp in ns; arrays as tuples, possibly empty)."""

    stamp_ns: int
    frame_id: str
    name: list
    position: tuple
    velocity: tuple
    effort: tuple

    def index(self, field, joint):
        """Index of ``joint``'s value in ``field`` ('position', 'velocity', 'effort'), or None.

        The one rule every node of ours applies (docs/interfaces.md): the index of
        ``joint`` in ``name``; when ``name`` does not list it, a field holding a single value
        is taken as that joint's (index 0); anything else is missing.
        """
        values = getattr(self, field)
        if joint in self.name:
            index = self.name.index(joint)
        elif len(values) == 1:
            index = 0
        else:
            return None
        return index if index < len(values) else None

    def value(self, field, joint):
        """``field`` of ``joint`` by :meth:`index`; NaN when missing."""
        index = self.index(field, joint)
        return float('nan') if index is None else float(getattr(self, field)[index])


@dataclass(frozen=True)
class FluidPressure:
    """sensor_msgs/FluidPressure: fluid_pressure in Pa, variance in Pa^2."""

    stamp_ns: int
    frame_id: str
    fluid_pressure: float
    variance: float


@dataclass(frozen=True)
class JointTrajectory:
    """trajectory_msgs/JointTrajectory as arrays of shape (points, joints).

    ``times_ns`` is each point's absolute time, header stamp + time_from_start. A field
    a point leaves empty is NaN (the contract sends all four, effort = jerk).
    """

    stamp_ns: int
    frame_id: str
    joint_names: list
    times_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray

    def joint(self, name):
        """(times_ns, y, dy, ddy, dddy) of joint ``name``; KeyError when it is absent."""
        if name not in self.joint_names:
            raise KeyError(name)
        j = self.joint_names.index(name)
        return (self.times_ns, self.positions[:, j], self.velocities[:, j],
                self.accelerations[:, j], self.effort[:, j])


def _check_unique(names):
    """Raise CdrError naming the first joint name that appears twice in ``names``."""
    if len(names) > 1 and len(set(names)) < len(names):
        seen = set()
        for name in names:
            if name in seen:
                raise CdrError(f'joint name "{name}" appears twice')
            seen.add(name)


def header_stamp_ns(data):
    """header.stamp (ns) of any message that starts with a std_msgs/Header."""
    _check_encapsulation(data)
    if len(data) < 12:
        raise CdrError('message too short for a header stamp')
    sec, nanosec = _STAMP.unpack_from(data, ENCAPSULATION_SIZE)
    return sec * 1_000_000_000 + nanosec


# The two sample-rate decoders below are written out field by field (no _Cursor calls):
# they run for every message on the control path, where they cost 10 us (JointState) and
# 4 us (FluidPressure) instead of 15 and 6 us (rclpy's own: 32 and 24 us). Bounds: struct
# raises for a read past the end, strings and arrays are checked.

def _text_at(data, start, length, end):
    """The string of ``length`` bytes (NUL included) at ``start``."""
    if start + length > end:
        raise CdrError(f'message ends at byte {end}, needed {start + length}')
    return bytes(data[start:start + length - 1]).decode('utf-8', errors='replace') \
        if length else ''


def _header(data):
    """(stamp ns, frame_id, the byte after frame_id, message length) of a message that
    starts with a std_msgs/Header."""
    _check_encapsulation(data)
    end = len(data)
    try:
        sec, nanosec, length = _HEAD.unpack_from(data, ENCAPSULATION_SIZE)
    except struct.error:
        raise CdrError(f'message ends at byte {end}, before its header') from None
    return sec * 1_000_000_000 + nanosec, _text_at(data, 16, length, end), 16 + length, end


def decode_joint_state(data):
    """sensor_msgs/JointState from CDR bytes."""
    stamp, frame_id, pos, end = _header(data)
    try:
        pos = (pos + 3) & ~3
        (count,) = _U32.unpack_from(data, pos)
        pos += 4
        if count > (end - pos) // 4:
            raise CdrError(f'{count} joint names cannot fit in {end} bytes')
        names = []
        for _ in range(count):
            pos = (pos + 3) & ~3
            (length,) = _U32.unpack_from(data, pos)
            names.append(_text_at(data, pos + 4, length, end))
            pos += 4 + length
        _check_unique(names)
        arrays = []
        for _ in range(3):
            pos = (pos + 3) & ~3
            (count,) = _U32.unpack_from(data, pos)
            pos += 4
            if not count:
                arrays.append(())
                continue
            pos += (ENCAPSULATION_SIZE - pos) % 8        # 8-aligned relative to byte 4
            if pos + 8 * count > end:
                raise CdrError(f'message ends at byte {end}, needed {pos + 8 * count}')
            arrays.append(struct.unpack_from(f'<{count}d', data, pos))
            pos += 8 * count
    except struct.error:
        raise CdrError(f'message ends at byte {end}, before its last field') from None
    return JointState(stamp, frame_id, names, *arrays)


def decode_fluid_pressure(data):
    """sensor_msgs/FluidPressure from CDR bytes."""
    stamp, frame_id, pos, end = _header(data)
    pos += (ENCAPSULATION_SIZE - pos) % 8
    try:
        pressure, variance = _F64_PAIR.unpack_from(data, pos)
    except struct.error:
        raise CdrError(f'message ends at byte {end}, before its last field') from None
    return FluidPressure(stamp, frame_id, pressure, variance)


def decode_clock(data):
    """rosgraph_msgs/Clock from CDR bytes: the clock in ns."""
    return _Cursor(data).stamp_ns()


#: Bytes of the smallest JointTrajectoryPoint: four empty sequences and the Duration. A
#: count beyond what the bytes can hold is refused before anything is allocated for it.
MIN_POINT_SIZE = 4 * 4 + 8

TRAJECTORY_FIELDS = ('positions', 'velocities', 'accelerations', 'effort')


def _point_fields(c):
    """One JointTrajectoryPoint at the cursor: (4 sequences, time_from_start ns)."""
    fields = (c.f64_sequence(), c.f64_sequence(), c.f64_sequence(), c.f64_sequence())
    return fields, c.stamp_ns()


def decode_joint_trajectory(data):
    """trajectory_msgs/JointTrajectory from CDR bytes.

    Points after the first usually share one layout (same array lengths, 8-byte aligned
    starts); they are then read with one strided numpy view instead of point by point.

    :raises CdrError: also for repeated joint names, a filled field without one value per
        joint, a point without values, and a point count the bytes cannot hold at one
        value per joint (checked before the arrays are allocated).
    """
    c = _Cursor(data)
    stamp, frame_id = c.stamp_ns(), c.string()
    names_at = c.pos
    n_joints = c.skip_strings()
    count = c.u32()
    # Every point fills at least one field with a value per joint (checked in store()).
    if count > (c.end - c.pos) // (MIN_POINT_SIZE + 8 * n_joints):
        raise CdrError(f'{count} trajectory points of {n_joints} joints cannot fit in '
                       f'{c.end} bytes')
    points_at, c.pos = c.pos, names_at
    joint_names = c.strings()
    _check_unique(joint_names)
    c.pos = points_at
    out = np.full((4, count, n_joints), np.nan)
    times = np.zeros(count, dtype=np.int64)

    def store(k, fields, tfs):
        filled = False
        for f, values in enumerate(fields):
            if values:
                if len(values) != n_joints:
                    raise CdrError(f'point {k}: {TRAJECTORY_FIELDS[f]} holds {len(values)} '
                                   f'values for {n_joints} joints')
                out[f, k] = values
                filled = True
        if not filled and n_joints:
            raise CdrError(f'point {k} holds no values')
        times[k] = tfs

    done = 0
    if count:
        store(0, *_point_fields(c))
        done = 1
    if count > 2:
        done = _uniform_points(c, data, count, n_joints, out, times, store)
    for k in range(done, count):
        store(k, *_point_fields(c))
    return JointTrajectory(stamp, frame_id, joint_names, times + stamp, *out)


def _uniform_points(c, data, count, n_joints, out, times, store):
    """Read points 1..count-1 if they all have point 1's layout; returns the next index.

    Point 1 is decoded normally to learn its layout; the following points then lie at a
    constant stride when every array has the same length and the stride keeps the 8-byte
    alignment, and are read as one numpy structured array. Every count is verified.
    """
    start = c.pos
    fields, tfs = _point_fields(c)
    store(1, fields, tfs)
    stride = c.pos - start
    lengths = tuple(len(f) for f in fields)          # each 0 or n_joints: store() checked
    rest = count - 2
    if (start - ENCAPSULATION_SIZE) % 8 or c.pos + rest * stride > c.end:
        return 2
    dtype = _point_dtype(lengths, stride)
    if dtype is None:
        return 2
    block = np.frombuffer(data, dtype=dtype, count=rest, offset=c.pos)
    for f, n in enumerate(lengths):
        if not np.all(block[f'n{f}'] == n):
            return 2
        if n:
            out[f, 2:, :n] = block[f'v{f}'].reshape(rest, n)
    times[2:] = block['sec'].astype(np.int64) * 1_000_000_000 + block['nsec']
    c.pos += rest * stride
    return count


@functools.lru_cache(maxsize=32)
def _point_dtype(lengths, stride):
    """Structured dtype of a JointTrajectoryPoint starting 8-byte aligned, or None when
    ``stride`` is not its size (the layout is then not the one assumed). Cached for a
    bounded number of layouts: the key comes from the wire."""
    names, formats, offsets, rel = [], [], [], 0
    for f, n in enumerate(lengths):
        names.append(f'n{f}'), formats.append('<u4'), offsets.append(rel)
        rel += 4
        if n:
            rel += (-rel) % 8
            names.append(f'v{f}'), formats.append(('<f8', (n,))), offsets.append(rel)
            rel += 8 * n
    rel += (-rel) % 4
    names += ['sec', 'nsec']
    formats += ['<i4', '<u4']
    offsets += [rel, rel + 4]
    return (np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                      'itemsize': stride})
            if rel + 8 == stride and stride % 8 == 0 else None)


def message_size(data, type_name):
    """Bytes the message really occupies: encapsulation + data up to its last field.

    What a subscription receives is exactly this long; ``rclpy.serialization.
    serialize_message`` may append a few slack bytes after empty float64 sequences, which
    strict readers (rosbags) reject. ``type_name``: one of the types decoded here.
    """
    c = _Cursor(data)
    if type_name == 'rosgraph_msgs/msg/Clock':
        c.stamp_ns()
        return c.pos
    c.stamp_ns()
    c.string()
    if type_name == 'sensor_msgs/msg/FluidPressure':
        c.f64()
        c.f64()
    elif type_name == 'sensor_msgs/msg/JointState':
        c.strings()
        for _ in range(3):
            c.f64_sequence()
    elif type_name == 'trajectory_msgs/msg/JointTrajectory':
        c.strings()
        for _ in range(c.u32()):
            _point_fields(c)
    else:
        raise CdrError(f'message_size does not know {type_name}')
    return c.pos


# ---------------------------------------------------------------------------------------
# Encoding the messages the nodes publish at the sample rate.
#
# ``Publisher.publish(bytes)`` sends serialized bytes as they are; building them here costs
# a few microseconds, where rclpy's conversion of a message object and its serialization
# cost ~25 us per publish (docs/performance.md). Padding is written as zeros.

class _Encoder:
    """Appends XCDR1 little-endian fields, aligned relative to byte 4."""

    def __init__(self):
        self.buf = bytearray(CDR_LE_HEADER + b'\x00\x00')

    def align(self, size):
        self.buf += bytes((-(len(self.buf) - ENCAPSULATION_SIZE)) % size)

    def u32(self, value):
        self.align(4)
        self.buf += _U32.pack(value)

    def stamp_ns(self, ns):
        """Writes a builtin_interfaces/Time; returns its offset."""
        self.align(4)
        offset = len(self.buf)
        self.buf += _STAMP.pack(*_split_ns(ns))
        return offset

    def string(self, text):
        raw = text.encode('utf-8') + b'\x00'
        self.u32(len(raw))
        self.buf += raw

    def f64_sequence(self, values):
        """Writes a float64 sequence; returns the offset of its first value (None if empty)."""
        self.u32(len(values))
        if not values:
            return None
        self.align(8)
        offset = len(self.buf)
        self.buf += struct.pack(f'<{len(values)}d', *values)
        return offset


def _split_ns(ns):
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    if not -2**31 <= sec < 2**31:
        raise CdrError(f'stamp {ns} ns does not fit builtin_interfaces/Time')
    return sec, nanosec


def encode_joint_state(stamp_ns, name, position=(), velocity=(), effort=(), frame_id=''):
    """sensor_msgs/JointState as CDR bytes (what a subscriber receives)."""
    return bytes(_joint_state_layout(stamp_ns, name, position, velocity, effort, frame_id)[0])


def _joint_state_layout(stamp_ns, name, position, velocity, effort, frame_id):
    e = _Encoder()
    stamp_at = e.stamp_ns(stamp_ns)
    e.string(frame_id)
    e.u32(len(name))
    for joint in name:
        e.string(joint)
    offsets = [e.f64_sequence(tuple(values)) for values in (position, velocity, effort)]
    return e.buf, stamp_at, offsets


def encode_fluid_pressure(stamp_ns, fluid_pressure, variance=0.0, frame_id=''):
    """sensor_msgs/FluidPressure as CDR bytes."""
    e = _Encoder()
    e.stamp_ns(stamp_ns)
    e.string(frame_id)
    e.align(8)
    e.buf += _F64_PAIR.pack(fluid_pressure, variance)
    return bytes(e.buf)


def encode_clock(stamp_ns):
    """rosgraph_msgs/Clock as CDR bytes."""
    return CDR_LE_HEADER + b'\x00\x00' + _STAMP.pack(*_split_ns(stamp_ns))


class JointStateTemplate:
    """A JointState of fixed names and array lengths, re-stamped and re-filled per sample.

    :param name: joint names.
    :param lengths: (len(position), len(velocity), len(effort)).
    ``pack(stamp_ns, *values)`` takes the position, velocity and effort values in that order
    and returns the message's bytes (~2 us).
    """

    def __init__(self, name, lengths, frame_id=''):
        placeholder = [(0.0,) * n for n in lengths]
        buf, self._stamp_at, offsets = _joint_state_layout(0, name, *placeholder, frame_id)
        self._buf = buf
        self._fields = [(offset, struct.Struct(f'<{n}d'))
                        for offset, n in zip(offsets, lengths) if n]
        self._sizes = [n for n in lengths if n]

    def pack(self, stamp_ns, *values):
        buf = self._buf
        _STAMP.pack_into(buf, self._stamp_at, *_split_ns(stamp_ns))
        start = 0
        for (offset, fmt), n in zip(self._fields, self._sizes):
            fmt.pack_into(buf, offset, *values[start:start + n])
            start += n
        return bytes(buf)


class FluidPressureTemplate:
    """A FluidPressure of fixed frame_id; ``pack(stamp_ns, pascal, variance=0.0)`` -> bytes."""

    def __init__(self, frame_id=''):
        self._buf = bytearray(encode_fluid_pressure(0, 0.0, 0.0, frame_id))
        self._value_at = len(self._buf) - 16

    def pack(self, stamp_ns, fluid_pressure, variance=0.0):
        buf = self._buf
        _STAMP.pack_into(buf, ENCAPSULATION_SIZE, *_split_ns(stamp_ns))
        _F64_PAIR.pack_into(buf, self._value_at, fluid_pressure, variance)
        return bytes(buf)


def encode_joint_trajectory(stamp_ns, joint_names, times_from_start_ns, positions,
                            velocities, accelerations, effort, frame_id=''):
    """trajectory_msgs/JointTrajectory as CDR bytes.

    :param times_from_start_ns: each point's time_from_start (integer ns, >= 0).
    :param positions: ... ``effort``: arrays of shape (points, joints), every point with all
        joints in every field (what reference_node sends: effort = jerk).

    Once a point starts 8-byte aligned, the points that follow share one layout and are
    written as one numpy structured array (the layout :func:`decode_joint_trajectory`
    reads the same way): ~0.1 ms for 100 points, where rclpy takes ~2 ms to build and
    serialize the message objects.
    """
    n_joints = len(joint_names)
    times = np.asarray(times_from_start_ns, dtype=np.int64)
    count = len(times)
    fields = [np.asarray(a, dtype=float).reshape(count, n_joints)
              for a in (positions, velocities, accelerations, effort)]
    e = _Encoder()
    e.stamp_ns(stamp_ns)
    e.string(frame_id)
    e.u32(n_joints)
    for joint in joint_names:
        e.string(joint)
    e.u32(count)

    def point(k):
        for values in fields:
            e.f64_sequence(values[k].tolist())
        e.stamp_ns(int(times[k]))          # builtin_interfaces/Duration: Time's layout

    k = 0
    while k < count and (len(e.buf) - ENCAPSULATION_SIZE) % 8:
        point(k)
        k += 1
    if count - k >= 2:
        start = len(e.buf)
        point(k)
        k += 1
        dtype = _point_dtype((n_joints,) * 4, len(e.buf) - start)
        if dtype is not None:
            block = np.zeros(count - k, dtype=dtype)
            for f, values in enumerate(fields):
                block[f'n{f}'] = n_joints
                if n_joints:
                    block[f'v{f}'] = values[k:]
            sec, nanosec = np.divmod(times[k:], 1_000_000_000)
            block['sec'], block['nsec'] = sec, nanosec
            e.buf += block.tobytes()
            k = count
    while k < count:
        point(k)
        k += 1
    return bytes(e.buf)


def command_voltage(data, joint):
    """(stamp_ns, volts) of a valve command (sensor_msgs/JointState) in CDR bytes.

    The voltage is ``effort`` of ``joint`` by :meth:`JointState.index`; NaN when the
    message holds none. :raises CdrError: when the bytes do not decode.
    """
    msg = decode_joint_state(data)
    return msg.stamp_ns, msg.value('effort', joint)


# ---------------------------------------------------------------------------------------
# Vectorized decoding of many messages in one buffer.

def gather(buf, pos, dtype):
    """Values of ``dtype`` at byte positions ``pos`` (int64 array) of uint8 array ``buf``.

    Reads through a view of ``buf`` as ``dtype`` with a stride of one byte (element k is
    the value starting at byte k), so one fancy index fetches every value.
    """
    dtype = np.dtype(dtype)
    every_byte = np.ndarray(shape=(max(buf.size - dtype.itemsize + 1, 0),), dtype=dtype,
                            buffer=buf, strides=(1,))
    return every_byte[pos]


def _align(pos, origin, size):
    return pos + ((-(pos - origin)) % size)


@dataclass
class JointStateArrays:
    """One joint's fields of many JointState messages (NaN where a message has none)."""

    stamp_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass
class FluidPressureArrays:
    stamp_ns: np.ndarray
    fluid_pressure: np.ndarray
    variance: np.ndarray


def _stamps_and_frame(buf, offsets, ends):
    """(stamp_ns, position after frame_id, ok) of messages starting with a Header."""
    origin = offsets + ENCAPSULATION_SIZE
    ok = (ends - offsets) >= 16
    safe = np.where(ok, offsets, 0)
    ok &= (buf[safe] == 0) & (buf[safe + 1] == 1)
    sec = gather(buf, np.where(ok, origin, 0), '<i4').astype(np.int64)
    nsec = gather(buf, np.where(ok, origin + 4, 0), '<u4').astype(np.int64)
    frame_len = gather(buf, np.where(ok, origin + 8, 0), '<u4').astype(np.int64)
    pos = origin + 12 + frame_len
    ok &= pos <= ends
    return sec * 1_000_000_000 + nsec, pos, ok, origin


def joint_state_arrays(buf, offsets, lengths, joint=None):
    """Decode many JointState messages lying in ``buf`` (uint8 array).

    :param offsets: int64 array, start of each message (its encapsulation header) in buf.
    :param lengths: int64 array, byte length of each message.
    :param joint: the joint to extract in multi-joint messages (single-joint ones are read
        whatever their name).
    :returns: :class:`JointStateArrays`; raises CdrError naming the first bad message.
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    ends = offsets + np.asarray(lengths, dtype=np.int64)
    n = len(offsets)
    stamp, pos, ok, origin = _stamps_and_frame(buf, offsets, ends)
    pos = _align(pos, origin, 4)
    ok &= pos + 4 <= ends
    names = gather(buf, np.where(ok, pos, 0), '<u4')
    single = ok & (names == 1)
    pos = pos + 4
    single &= pos + 4 <= ends
    name_len = gather(buf, np.where(single, pos, 0), '<u4').astype(np.int64)
    pos = _align(pos + 4 + name_len, origin, 4)
    single &= pos <= ends
    values = []
    for _ in range(3):
        in_range = single & (pos + 4 <= ends)
        cnt = gather(buf, np.where(in_range, pos, 0), '<u4')
        single &= in_range & (cnt <= 1)
        pos = pos + 4
        has = single & (cnt == 1)
        data_at = _align(pos, origin, 8)
        has_ok = has & (data_at + 8 <= ends)
        single &= has_ok | ~has
        value = gather(buf, np.where(has_ok, data_at, 0), '<f8')
        values.append(np.where(has_ok, value, np.nan))
        pos = np.where(has, data_at + 8, pos)
    result = JointStateArrays(stamp, *values)
    for i in np.flatnonzero(~single):
        start, end = int(offsets[i]), int(ends[i])
        try:
            msg = decode_joint_state(memoryview(buf)[start:end])
        except CdrError as exc:
            raise CdrError(f'JointState message {i} of {n}: {exc}') from None
        result.stamp_ns[i] = msg.stamp_ns
        result.position[i] = msg.value('position', joint)
        result.velocity[i] = msg.value('velocity', joint)
        result.effort[i] = msg.value('effort', joint)
    return result


def fluid_pressure_arrays(buf, offsets, lengths):
    """Decode many FluidPressure messages lying in ``buf`` (see :func:`joint_state_arrays`)."""
    offsets = np.asarray(offsets, dtype=np.int64)
    ends = offsets + np.asarray(lengths, dtype=np.int64)
    stamp, pos, ok, origin = _stamps_and_frame(buf, offsets, ends)
    pos = _align(pos, origin, 8)
    ok &= pos + 16 <= ends
    if not np.all(ok):
        i = int(np.flatnonzero(~ok)[0])
        start, end = int(offsets[i]), int(ends[i])
        try:
            decode_fluid_pressure(memoryview(buf)[start:end])
        except CdrError as exc:
            raise CdrError(f'FluidPressure message {i} of {len(offsets)}: {exc}') from None
    safe = np.where(ok, pos, 0)
    return FluidPressureArrays(stamp, gather(buf, safe, '<f8'), gather(buf, safe + 8, '<f8'))


class _TracingCursor(_Cursor):
    """A cursor that notes where it read each count/length and each float."""

    __slots__ = ('counts', 'floats')

    def __init__(self, data):
        super().__init__(data)
        self.counts, self.floats = [], []

    def u32(self):
        value = super().u32()
        self.counts.append((self.pos - 4, value))
        return value

    def f64_sequence(self):
        values = super().f64_sequence()
        self.floats.append(self.pos - 8 * len(values))
        return values


@dataclass
class _TrajectoryLayout:
    """Where the fields of a JointTrajectory lie, for every message of the same shape."""

    identity: np.ndarray        # bytes 12.. (frame_id, joint names) of the template
    frame_id: str
    joint_names: list
    count_at: np.ndarray        # positions of every count and length ...
    count_values: np.ndarray    # ... and their values
    time_at: np.ndarray         # (P,) position of each point's time_from_start
    float_at: np.ndarray        # (4, P, J) position of each float, -1 where empty


def _trajectory_layout(data):
    """The :class:`_TrajectoryLayout` of one JointTrajectory (decoded with a tracing cursor)."""
    c = _TracingCursor(data)
    c.stamp_ns()
    frame_id = c.string()
    names = c.strings()
    identity = np.frombuffer(bytes(data[12:c.pos]), dtype=np.uint8)
    n_joints, count = len(names), c.u32()
    times, floats = [], np.full((4, count, n_joints), -1, dtype=np.int64)
    for k in range(count):
        for f in range(4):
            values = c.f64_sequence()
            n = min(len(values), n_joints)
            if n:
                floats[f, k, :n] = c.floats[-1] + 8 * np.arange(n)
        c.align(4)
        times.append(c.pos)
        c._take(8)
    return _TrajectoryLayout(identity, frame_id, names,
                             np.array([p for p, _ in c.counts], dtype=np.int64),
                             np.array([v for _, v in c.counts], dtype=np.uint32),
                             np.array(times, dtype=np.int64), floats)


def _fits(buf, starts, layout):
    """Which messages at ``starts`` have exactly ``layout``'s counts, frame_id and joints."""
    same = np.ones(starts.size, dtype=bool)
    if layout.count_at.size:
        got = gather(buf, (starts[:, None] + layout.count_at).reshape(-1), '<u4')
        same &= np.all(got.reshape(starts.size, -1) == layout.count_values, axis=1)
    if layout.identity.size:
        got = buf[starts[:, None] + 12 + np.arange(layout.identity.size)]
        same &= np.all(got == layout.identity, axis=1)
    return same


def joint_trajectory_arrays(buf, offsets, lengths, layouts=None):
    """Decode many JointTrajectory messages lying in ``buf`` (see :func:`joint_state_arrays`).

    Messages of one length usually share one layout (same frame_id, joints, points and
    array lengths): the layout is traced once on the first such message and serves every
    message of that length that has exactly its counts, lengths, frame_id and joint
    names (all checked); the others are decoded one by one.

    :param layouts: a dict kept across calls (per bag) to trace each layout only once.
    :returns: list of :class:`JointTrajectory`, in the order of ``offsets``.
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    layouts = {} if layouts is None else layouts
    out = [None] * len(offsets)
    view = memoryview(buf)

    def single(i):
        start = int(offsets[i])
        try:
            out[i] = decode_joint_trajectory(view[start:start + int(lengths[i])])
        except CdrError as exc:
            raise CdrError(f'JointTrajectory message {i} of {len(offsets)}: {exc}') from None

    for length in np.unique(lengths).tolist():
        group = np.flatnonzero(lengths == length)
        if length not in layouts:
            first = int(group[0])
            single(first)                      # a message that does not decode raises here
            start = int(offsets[first])
            layouts[length] = _trajectory_layout(view[start:start + length])
        layout = layouts[length]
        same = _fits(buf, offsets[group], layout)
        for i in group[~same].tolist():
            single(i)
        rows, ok = group[same], offsets[group[same]]
        if ok.size == 0:
            continue
        stamps = (gather(buf, ok + 4, '<i4').astype(np.int64) * 1_000_000_000
                  + gather(buf, ok + 8, '<u4').astype(np.int64))
        points = layout.time_at.size
        tfs = np.zeros((ok.size, points), dtype=np.int64)
        if points:
            t_idx = (ok[:, None] + layout.time_at[None, :]).reshape(-1)
            tfs = (gather(buf, t_idx, '<i4').astype(np.int64) * 1_000_000_000
                   + gather(buf, t_idx + 4, '<u4').astype(np.int64)).reshape(ok.size, points)
        fields = []
        for pos in layout.float_at:
            block = np.full((ok.size,) + pos.shape, np.nan)
            have = pos >= 0
            if have.any():
                idx = (ok[:, None] + pos[have][None, :]).reshape(-1)
                block[:, have] = gather(buf, idx, '<f8').reshape(ok.size, -1)
            fields.append(block)
        for row, i in enumerate(rows.tolist()):
            out[i] = JointTrajectory(int(stamps[row]), layout.frame_id, layout.joint_names,
                                     tfs[row] + stamps[row], *(block[row] for block in fields))
    return out
