"""Decoding the raw CDR bytes of the contract's messages one at a time, without ROS.

ROS 2 serializes a message as a 4-byte encapsulation header (``00 01 00 00`` = plain CDR,
little endian) followed by XCDR1 data in which every primitive is aligned to its own size,
counted from the first byte *after* the header. Strings are a uint32 length (including the
terminating NUL) and the bytes; sequences a uint32 count and the elements. Padding bytes
are not initialized by the serializer and may hold anything; a buffer may also carry a few
bytes past the message's end.

Here: :func:`decode_joint_state`, :func:`decode_fluid_pressure`,
:func:`decode_joint_trajectory`, :func:`decode_clock`, :func:`header_stamp_ns`,
:func:`command_voltage`, :func:`message_size`, with :mod:`struct`; used by every node of
ours on its raw subscriptions. Many messages of one topic at once (a decompressed MCAP
chunk) are decoded by :mod:`pneumatic_common.cdr_batch`; the bytes the nodes publish are
built by :mod:`pneumatic_common.cdr_encode`. Times are integer nanoseconds
(``sec * 1e9 + nanosec``).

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

import numpy as np

from .cdr_messages import FluidPressure, JointState, JointTrajectory  # what decoders return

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


def _check_unique(names):
    """Raise CdrError naming the first joint name that appears twice in ``names``."""
    if len(names) > 1 and len(set(names)) < len(names):
        seen = set()
        for name in names:
            if name in seen:
                raise CdrError(f'joint name "{name}" appears twice')
            seen.add(name)


def header_stamp_ns(data: bytes) -> int:
    """header.stamp (ns) of any message that starts with a std_msgs/Header."""
    _check_encapsulation(data)
    if len(data) < 12:
        raise CdrError('message too short for a header stamp')
    sec, nanosec = _STAMP.unpack_from(data, ENCAPSULATION_SIZE)
    return sec * 1_000_000_000 + nanosec


# The two sample-rate decoders below are written out field by field (no _Cursor calls):
# they run for every message on the control path, where that costs about a third less
# (docs/performance.md). Bounds: struct raises for a read past the end, strings and arrays
# are checked.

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


def decode_joint_state(data: bytes) -> JointState:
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


def decode_fluid_pressure(data: bytes) -> FluidPressure:
    """sensor_msgs/FluidPressure from CDR bytes."""
    stamp, frame_id, pos, end = _header(data)
    pos += (ENCAPSULATION_SIZE - pos) % 8
    try:
        pressure, variance = _F64_PAIR.unpack_from(data, pos)
    except struct.error:
        raise CdrError(f'message ends at byte {end}, before its last field') from None
    return FluidPressure(stamp, frame_id, pressure, variance)


def decode_clock(data: bytes) -> int:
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


def decode_joint_trajectory(data: bytes) -> JointTrajectory:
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


def message_size(data: bytes, type_name: str) -> int:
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


def command_voltage(data: bytes, joint: str) -> tuple[int, float]:
    """(stamp_ns, volts) of a valve command (sensor_msgs/JointState) in CDR bytes.

    The voltage is ``effort`` of ``joint`` by :meth:`JointState.index`; NaN when the
    message holds none. :raises CdrError: when the bytes do not decode.
    """
    msg = decode_joint_state(data)
    return msg.stamp_ns, msg.value('effort', joint)
