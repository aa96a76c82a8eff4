"""Received sample messages decoded in blocks into a :class:`pneumatic_eval.trial.TrialBuilder`
(ROS-free): the recorder keeps each stream's serialized messages and their log times, then
decodes them per stream with the vectorized decoders of :mod:`pneumatic_common.cdr_batch`.
"""
from typing import Sequence

import numpy as np

from pneumatic_common import cdr, cdr_batch, contract

from . import trial


def add_block(builder: trial.TrialBuilder, role: str, datas: Sequence[bytes],
              logs_ns: Sequence[int], layouts: dict) -> int:
    """Decode the serialized messages ``datas`` of stream ``role`` (log times ``logs_ns``,
    ns) into ``builder``; returns how many did not decode (each is skipped).

    :param layouts: the cache of JointTrajectory layouts (cdr_batch.joint_trajectory_arrays).
    """
    buf = np.frombuffer(b''.join(datas), dtype=np.uint8)
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
    offsets = np.cumsum(lengths) - lengths
    logs = np.array(logs_ns, dtype=np.int64)
    try:
        _add(builder, role, buf, offsets, lengths, logs, layouts)
        return 0
    except cdr.CdrError:
        bad = 0
        for k in range(len(datas)):           # find the bad ones
            try:
                _add(builder, role, buf, offsets[k:k + 1], lengths[k:k + 1], logs[k:k + 1],
                     layouts)
            except cdr.CdrError:
                bad += 1
        return bad


def _add(builder, role, buf, offsets, lengths, logs, layouts):
    if role == 'reference':
        messages = cdr_batch.joint_trajectory_arrays(buf, offsets, lengths, layouts)
        for log_ns, msg in zip(logs.tolist(), messages):
            if contract.JOINT_NAME in msg.joint_names:
                builder.add_reference(trial.ReferenceSegment(
                    log_ns, *msg.joint(contract.JOINT_NAME)))
        return
    if role in ('pressure_1', 'pressure_2'):
        decoded = cdr_batch.fluid_pressure_arrays(buf, offsets, lengths)
        values = decoded.fluid_pressure
    elif role == 'state':
        decoded = cdr_batch.joint_state_arrays(buf, offsets, lengths, contract.JOINT_NAME)
        values = decoded.position
    else:
        decoded = cdr_batch.joint_state_arrays(buf, offsets, lengths, contract.VALVE_NAME)
        values = decoded.effort
    builder.add(role, logs, decoded.stamp_ns, values)
