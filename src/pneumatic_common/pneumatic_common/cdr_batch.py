"""Vectorized decoding of many messages of one topic lying in one byte buffer (a
decompressed MCAP chunk), with numpy, for the bag reader and the recorder.

Every field is gathered at offsets computed for all messages together. A single-joint
JointState has a fixed layout once the lengths of its frame_id and joint name are known,
and FluidPressure once frame_id's is; JointTrajectory messages of one length usually share
one layout, traced once. Messages that do not fit (several joints, another layout) go
through the one-message decoders of :mod:`pneumatic_common.cdr`, so every message is
decoded either way, with the same bounds.
"""
from dataclasses import dataclass

import numpy as np

from .cdr import (ENCAPSULATION_SIZE, CdrError, JointTrajectory, _Cursor,
                  decode_fluid_pressure, decode_joint_state, decode_joint_trajectory)


def gather(buf: np.ndarray, pos: np.ndarray, dtype: str) -> np.ndarray:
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


def joint_state_arrays(buf: np.ndarray, offsets: np.ndarray, lengths: np.ndarray,
                       joint: str | None = None) -> JointStateArrays:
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


def fluid_pressure_arrays(buf: np.ndarray, offsets: np.ndarray,
                          lengths: np.ndarray) -> FluidPressureArrays:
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


def joint_trajectory_arrays(buf: np.ndarray, offsets: np.ndarray, lengths: np.ndarray,
                            layouts: dict | None = None) -> list[JointTrajectory]:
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
