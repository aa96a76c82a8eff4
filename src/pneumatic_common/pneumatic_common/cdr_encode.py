"""Encoding the contract's messages as CDR bytes, as the nodes publish them at the sample
rate (the wire format: :mod:`pneumatic_common.cdr`).

``Publisher.publish(bytes)`` sends serialized bytes as they are; building them here costs
a fraction of rclpy's conversion of a message object and its serialization
(docs/performance.md). Padding is written as zeros. Every encoder
is tested against rclpy's own deserializer. Times are integer nanoseconds.
"""
import struct
from collections.abc import Sequence

import numpy as np

from .cdr import (_F64_PAIR, _STAMP, _U32, CDR_LE_HEADER, ENCAPSULATION_SIZE, CdrError,
                  _point_dtype)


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


def encode_joint_state(stamp_ns: int, name: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = (),
                       frame_id: str = '') -> bytes:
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


def encode_fluid_pressure(stamp_ns: int, fluid_pressure: float, variance: float = 0.0,
                          frame_id: str = '') -> bytes:
    """sensor_msgs/FluidPressure as CDR bytes."""
    e = _Encoder()
    e.stamp_ns(stamp_ns)
    e.string(frame_id)
    e.align(8)
    e.buf += _F64_PAIR.pack(fluid_pressure, variance)
    return bytes(e.buf)


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock as CDR bytes."""
    return CDR_LE_HEADER + b'\x00\x00' + _STAMP.pack(*_split_ns(stamp_ns))


class JointStateTemplate:
    """A JointState of fixed names and array lengths, re-stamped and re-filled per sample.

    :param name: joint names.
    :param lengths: (len(position), len(velocity), len(effort)).
    ``pack(stamp_ns, *values)`` takes the position, velocity and effort values in that order
    and returns the message's bytes.
    """

    def __init__(self, name: Sequence[str], lengths: tuple[int, int, int],
                 frame_id: str = '') -> None:
        placeholder = [(0.0,) * n for n in lengths]
        buf, self._stamp_at, offsets = _joint_state_layout(0, name, *placeholder, frame_id)
        self._buf = buf
        self._fields = [(offset, struct.Struct(f'<{n}d'))
                        for offset, n in zip(offsets, lengths) if n]
        self._sizes = [n for n in lengths if n]

    def pack(self, stamp_ns: int, *values: float) -> bytes:
        buf = self._buf
        _STAMP.pack_into(buf, self._stamp_at, *_split_ns(stamp_ns))
        start = 0
        for (offset, fmt), n in zip(self._fields, self._sizes):
            fmt.pack_into(buf, offset, *values[start:start + n])
            start += n
        return bytes(buf)


class FluidPressureTemplate:
    """A FluidPressure of fixed frame_id; ``pack(stamp_ns, pascal, variance=0.0)`` -> bytes."""

    def __init__(self, frame_id: str = '') -> None:
        self._buf = bytearray(encode_fluid_pressure(0, 0.0, 0.0, frame_id))
        self._value_at = len(self._buf) - 16

    def pack(self, stamp_ns: int, fluid_pressure: float, variance: float = 0.0) -> bytes:
        buf = self._buf
        _STAMP.pack_into(buf, ENCAPSULATION_SIZE, *_split_ns(stamp_ns))
        _F64_PAIR.pack_into(buf, self._value_at, fluid_pressure, variance)
        return bytes(buf)


def encode_joint_trajectory(stamp_ns: int, joint_names: Sequence[str],
                            times_from_start_ns: np.ndarray, positions: np.ndarray,
                            velocities: np.ndarray, accelerations: np.ndarray,
                            effort: np.ndarray, frame_id: str = '') -> bytes:
    """trajectory_msgs/JointTrajectory as CDR bytes.

    :param times_from_start_ns: each point's time_from_start (integer ns, >= 0).
    :param positions: ... ``effort``: arrays of shape (points, joints), every point with all
        joints in every field (what reference_node sends: effort = jerk).

    Once a point starts 8-byte aligned, the points that follow share one layout and are
    written as one numpy structured array (the layout :func:`decode_joint_trajectory`
    reads the same way), a small fraction of what rclpy takes to build and serialize the
    message objects (docs/performance.md).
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
