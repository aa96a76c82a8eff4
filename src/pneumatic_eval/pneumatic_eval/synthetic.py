"""A synthetic trial written through the recorder: test and benchmark data.

The messages are the bytes ``rclpy.serialization.serialize_message`` produces for the
contract's types, made fast: each type is serialized once with marker values, the byte
offsets of the markers are found, and every message is that template with its stamp and
values written in place (same layout, same bytes as serializing it anew).

The trial is the paper's: y_d = 0.25 + 0.15 sin(2 pi t) m, a reference message of 200
points every 50 ms, state and pressures at ``rate_hz`` with y = y_d - 1 mm sin(2 pi t), a
command of 2 V cos(2 pi t) answering each sample, and ``/clock`` before each sample.
"""
import math
import os
import struct
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pneumatic_common import cdr, contract

from .mcap_recorder import BagRecorder, QosProfile

AMPLITUDE, BIAS, FREQUENCY = 0.15, 0.25, 1.0      # m, m, Hz (the paper's sine)
ERROR_AMPLITUDE = 1e-3                             # m
VOLTAGE_AMPLITUDE = 2.0                            # V
REFERENCE_PERIOD_NS, REFERENCE_POINTS, POINT_SPACING_NS = 50_000_000, 200, 1_000_000
_STAMP, _F64 = struct.Struct('<iI'), struct.Struct('<d')


def desired(t: ArrayLike) -> tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike]:
    """(y, dy, ddy, dddy) of the synthetic reference at t (s; float or array)."""
    w = 2.0 * math.pi * FREQUENCY
    return (BIAS + AMPLITUDE * np.sin(w * t), AMPLITUDE * w * np.cos(w * t),
            -AMPLITUDE * w * w * np.sin(w * t), -AMPLITUDE * w ** 3 * np.cos(w * t))


def position(t: ArrayLike) -> ArrayLike:
    return desired(t)[0] - ERROR_AMPLITUDE * np.sin(2.0 * math.pi * FREQUENCY * t)


def voltage(t: ArrayLike) -> ArrayLike:
    return VOLTAGE_AMPLITUDE * np.cos(2.0 * math.pi * FREQUENCY * t)


def pressures(t: ArrayLike) -> tuple[ArrayLike, ArrayLike]:
    return 3.5e5 + 1e5 * np.sin(2.0 * math.pi * t), 3.5e5 - 1e5 * np.sin(2.0 * math.pi * t)


class Template:
    """Serialized bytes of one message whose marked float fields can be rewritten.

    :param msg: a message whose float fields to rewrite hold distinct marker values.
    :param markers: {name: [marker values]}; each marker must occur once in the bytes.
    :param type_name: the message type; the bytes are cut to the size a subscriber
        receives (:func:`pneumatic_common.cdr.message_size`).
    """

    def __init__(self, msg: Any, markers: dict[str, list[float]], type_name: str) -> None:
        from rclpy.serialization import serialize_message
        data = serialize_message(msg)
        self.data = bytearray(data[:cdr.message_size(data, type_name)])
        self.offsets = {}
        for name, values in markers.items():
            found = []
            for value in values:
                packed = struct.pack('<d', value)
                at = self.data.find(packed)
                if at < 0 or self.data.find(packed, at + 1) >= 0:
                    raise ValueError(f'marker {value!r} of {name} not unique in the template')
                found.append(at)
            self.offsets[name] = np.array(found, dtype=np.int64)
        self._bytes = np.arange(8, dtype=np.int64)

    def fill(self, stamp_ns: int, **values: ArrayLike) -> bytes:
        """Bytes with header.stamp = ``stamp_ns`` and the named fields set."""
        out = bytearray(self.data)
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        _STAMP.pack_into(out, 4, sec, nanosec)
        for name, value in values.items():
            offsets = self.offsets[name]
            if offsets.size == 1:
                _F64.pack_into(out, int(offsets[0]), float(value))
                continue
            view = np.frombuffer(out, dtype=np.uint8)
            idx = offsets[:, None] + self._bytes
            view[idx] = np.asarray(value, dtype='<f8').reshape(-1).view(np.uint8).reshape(-1, 8)
        return bytes(out)


def _templates():
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import FluidPressure, JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from builtin_interfaces.msg import Duration

    state = JointState(name=[contract.JOINT_NAME], position=[1.0e-300],
                       velocity=[2.0e-300], effort=[3.0e-300])
    pressure = FluidPressure(fluid_pressure=4.0e-300, variance=0.0)
    command = JointState(name=[contract.VALVE_NAME], effort=[5.0e-300])
    trajectory = JointTrajectory(joint_names=[contract.JOINT_NAME])
    markers = {f: [] for f in ('y', 'dy', 'ddy', 'dddy')}
    for k in range(REFERENCE_POINTS):
        values = [(10 * k + f + 1) * 1e-290 for f in range(4)]
        for f, v in zip(markers, values):
            markers[f].append(v)
        sec, nanosec = divmod(k * POINT_SPACING_NS, 1_000_000_000)
        trajectory.points.append(JointTrajectoryPoint(
            positions=[values[0]], velocities=[values[1]], accelerations=[values[2]],
            effort=[values[3]], time_from_start=Duration(sec=sec, nanosec=nanosec)))
    types = contract.TOPIC_TYPES
    return {
        'state': Template(state, {'y': [1.0e-300], 'dy': [2.0e-300], 'effort': [3.0e-300]},
                          types[contract.STATE_TOPIC]),
        'pressure': Template(pressure, {'p': [4.0e-300]}, types[contract.PRESSURE_TOPICS[0]]),
        'command': Template(command, {'v': [5.0e-300]}, types[contract.COMMAND_TOPIC]),
        'reference': Template(trajectory, markers, types[contract.REFERENCE_TOPIC]),
        'clock': Template(Clock(), {}, types[contract.CLOCK_TOPIC]),
    }


def write_synthetic_bag(directory: str | os.PathLike, duration_s: float = 10.0,
                        rate_hz: float = 1000.0, compression: str = 'zstd',
                        chunk_size: int = 1 << 20, with_clock: bool = True, close: bool = True,
                        parameters: dict[str, str] | None = None) -> BagRecorder:
    """Write the synthetic trial into a new bag directory; returns the BagRecorder.

    Stamps are k / rate_hz from 0 (lockstep); log times equal the stamps plus 0.1 ms.
    ``close=False`` leaves the bag open (its file then ends after the last full chunk).
    ``parameters``: the recording parameters to store, as the evaluator does
    (:mod:`pneumatic_eval.bag_metadata`); None: none, as ``ros2 bag record`` or an older
    evaluator.
    """
    templates = _templates()
    sample_qos = QosProfile.from_rclpy(contract.sample_publisher_qos())
    recorder = BagRecorder(directory, compression=compression, chunk_size=chunk_size,
                           parameters=parameters)
    channel = {}
    for topic in (contract.STATE_TOPIC, *contract.PRESSURE_TOPICS, contract.COMMAND_TOPIC):
        channel[topic] = recorder.add_topic('/' + topic, contract.TOPIC_TYPES[topic],
                                            [sample_qos])
    channel['reference'] = recorder.add_topic(
        '/reference', contract.TOPIC_TYPES['reference'],
        [QosProfile.from_rclpy(contract.reference_publisher_qos())])
    if with_clock:
        channel['clock'] = recorder.add_topic(
            '/clock', contract.TOPIC_TYPES['/clock'],
            [QosProfile.from_rclpy(contract.clock_publisher_qos())])
    period_ns = round(1e9 / rate_hz)
    n = int(round(duration_s * rate_hz))
    stamps = np.arange(n, dtype=np.int64) * period_ns
    t = stamps * 1e-9
    y, dy, volts = position(t).tolist(), desired(t)[1].tolist(), voltage(t).tolist()
    p1, p2 = (p.tolist() for p in pressures(t))
    offsets = np.arange(REFERENCE_POINTS, dtype=np.int64) * POINT_SPACING_NS
    next_reference = 0
    write = recorder.write
    state_t, pressure_t, command_t = (templates[k] for k in ('state', 'pressure', 'command'))
    for k in range(n):
        stamp = int(stamps[k])
        log = stamp + 100_000
        if stamp >= next_reference:
            ref_stamp = next_reference
            points = desired((ref_stamp + offsets) * 1e-9)
            data = templates['reference'].fill(ref_stamp, y=points[0], dy=points[1],
                                               ddy=points[2], dddy=points[3])
            write(channel['reference'], data, log, ref_stamp)
            next_reference += REFERENCE_PERIOD_NS
        if with_clock:
            write(channel['clock'], templates['clock'].fill(stamp), log)
        write(channel[contract.STATE_TOPIC],
              state_t.fill(stamp, y=y[k], dy=dy[k], effort=0.0), log, stamp)
        write(channel[contract.PRESSURE_TOPICS[0]], pressure_t.fill(stamp, p=p1[k]), log, stamp)
        write(channel[contract.PRESSURE_TOPICS[1]], pressure_t.fill(stamp, p=p2[k]), log, stamp)
        write(channel[contract.COMMAND_TOPIC],
              command_t.fill(stamp, v=volts[k]), log + 200_000, stamp)
    if close:
        recorder.close()
    return recorder
