"""Fast reading of the contract topics from an MCAP bag (a bag directory or one .mcap file).

A general reader makes one Python object per message; a 1-hour trial at 1 kHz has 14
million of them. This one works per chunk: :mod:`pneumatic_eval.mcap_reading` finds,
decompresses and indexes the chunks (and reads truncated and foreign bags); here the
messages of one role are decoded together by the vectorized decoders of
:mod:`pneumatic_common.cdr_batch`, which gather each field at computed offsets, into the
arrays of a :class:`~pneumatic_eval.trial.Trial`.

When the summary or the indexes are missing (a recording killed before it closed the
file) the result says that the bag was truncated (:attr:`Recording.truncated`,
:attr:`Recording.problem`).

``valve/applied`` (optional: driver_node's, plant_node's with ``publish_applied``) is read
on request (``with_applied``) into :attr:`Recording.applied`.

Topics are options: names without a leading ``/`` are relative to the axis' namespace,
found from the state topic when not given, so a bag of ``ros2 bag record`` under
``/axis2`` reads too. Everything unusable raises :class:`BagError` with a one-line message.
"""
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pneumatic_common import cdr, cdr_batch, contract

from . import mcap_reading
from .mcap_reading import _DAMAGE, MESSAGE_PREFIX, OP_MESSAGE, BagError, bag_files
from .trial import (CommandSamples, PressureSamples, ReferenceSegment, StateSamples, Trial)

__all__ = ['BagError', 'EXTRA_ROLES', 'OPTIONAL_ROLES', 'ROLES', 'Recording', 'Topics',
           'bag_files', 'read_bag', 'resolve_topics']

@dataclass(frozen=True)
class Topics:
    """The topic names to read; relative names are resolved in the axis' namespace."""

    state: str = contract.STATE_TOPIC
    pressure_1: str = contract.PRESSURE_TOPICS[0]
    pressure_2: str = contract.PRESSURE_TOPICS[1]
    command: str = contract.COMMAND_TOPIC
    reference: str = contract.REFERENCE_TOPIC
    applied: str = contract.APPLIED_TOPIC


#: The roles a bag may lack and still be read (the figures that need them are then n/a).
OPTIONAL_ROLES = ('pressure_1', 'pressure_2')
#: (role, type, whether a bag without it is usable) of each stream a trial is evaluated
#: from (contract.TRIAL_ROLES).
ROLES = tuple((role, contract.BY_ROLE[role].type_name, role not in OPTIONAL_ROLES)
              for role in contract.TRIAL_ROLES)
#: Streams read besides the trial's on request (``read_bag(..., with_applied=True)``) when
#: the bag has them, silently absent otherwise: ``valve/applied`` (the voltage the device
#: applied; :attr:`Recording.applied`).
EXTRA_ROLES = (('applied', contract.BY_ROLE['applied'].type_name, False),)


@dataclass
class Recording:
    """What :func:`read_bag` returns: the trial's arrays plus how the read went."""

    path: Path
    files: list
    trial: Trial
    topics: dict                      # role -> resolved topic name
    message_counts: dict              # resolved topic name -> messages read
    non_finite: dict                  # 'state.position' etc. -> NaN/inf samples read
    truncated: bool = False
    problem: str = ''                 # why the read stopped early ('' when complete)
    read_seconds: float = 0.0
    namespace: str = '/'
    warnings: list = field(default_factory=list)
    #: ``valve/applied`` (receive time, stamp of the sample that ends the period, V); empty
    #: when the bag has no such topic.
    applied: CommandSamples = field(default_factory=CommandSamples)

    @property
    def messages_read(self):
        return sum(self.message_counts.values())

    @property
    def messages_per_second(self):
        return self.messages_read / self.read_seconds if self.read_seconds > 0 else float('nan')


# ---------------------------------------------------------------------------------------
# Topic resolution.

def _normalize_type(name):
    parts = name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else name


def _join(namespace, name):
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def resolve_topics(channel_types, topics, namespace=None, source='', roles=ROLES):
    """{role: topic name} for the roles of ``topics`` present in the bag.

    :param channel_types: {topic: type name} of the bag.
    :param roles: (role, type, required) rows to resolve (:data:`ROLES`, with
        :data:`EXTRA_ROLES` for the optional streams besides the trial's).
    :param namespace: the axis' namespace; None = the one whose state topic is in the bag.
    :raises BagError: when a required topic is missing or has another type.
    """
    state_name = topics.state
    if namespace is None and not state_name.startswith('/'):
        candidates = sorted(t for t in channel_types
                            if t == '/' + state_name or t.endswith('/' + state_name))
        typed = [t for t in candidates
                 if _normalize_type(channel_types[t]) == 'sensor_msgs/msg/JointState']
        if len(typed) > 1:
            raise BagError(f'{source}: several state topics ({", ".join(typed)}); '
                           'choose one with --namespace')
        chosen = (typed or candidates or ['/' + state_name])[0]
        namespace = chosen[:-len(state_name)].rstrip('/') or '/'
    namespace = '/' + (namespace or '').strip('/')
    resolved = {}
    for role, type_name, required in roles:
        topic = _join(namespace, getattr(topics, role))
        if topic not in channel_types:
            if required:
                known = ', '.join(sorted(channel_types)) or 'none'
                raise BagError(f'{source}: no topic {topic} ({type_name}) in the bag '
                               f'(its topics: {known})')
            continue
        if _normalize_type(channel_types[topic]) != type_name:
            raise BagError(f'{source}: topic {topic} is {channel_types[topic]}, '
                           f'expected {type_name}')
        resolved[role] = topic
    return resolved, namespace


# ---------------------------------------------------------------------------------------
# Reading.

class _Collector:
    """Per-role lists of decoded arrays, concatenated at the end."""

    def __init__(self):
        self.parts = {role: [] for role, _, _ in ROLES + EXTRA_ROLES}
        self.trajectory_layouts = {}

    def add(self, role, data, offsets, source):
        """Decode the messages of ``role`` whose records start at ``offsets`` in ``data``."""
        if offsets.size == 0:
            return
        safe = np.minimum(offsets, max(data.size - MESSAGE_PREFIX, 0))
        opcodes = data[safe]
        lengths = cdr_batch.gather(data, safe + 1, '<u8').astype(np.int64)
        starts = offsets + MESSAGE_PREFIX
        bad = (offsets != safe) | (opcodes != OP_MESSAGE) | (offsets + 9 + lengths > data.size)
        if np.any(bad):
            raise BagError(f'{source}: message index points outside its chunk (damaged bag)')
        log_ns = cdr_batch.gather(data, offsets + 15, '<u8').astype(np.int64)
        sizes = lengths - (MESSAGE_PREFIX - 9)
        try:
            if role in ('state', 'command', 'applied'):
                arrays = cdr_batch.joint_state_arrays(
                    data, starts, sizes,
                    joint=contract.JOINT_NAME if role == 'state' else contract.VALVE_NAME)
                self.parts[role].append((log_ns, arrays))
            elif role.startswith('pressure'):
                self.parts[role].append(
                    (log_ns, cdr_batch.fluid_pressure_arrays(data, starts, sizes)))
            else:
                messages = cdr_batch.joint_trajectory_arrays(data, starts, sizes,
                                                       self.trajectory_layouts)
                self.parts[role].extend(zip(log_ns.tolist(), messages))
        except cdr.CdrError as exc:
            raise BagError(f'{source}: a {role} message does not decode ({exc})') from None

    def trial(self):
        def cat(parts, name, dtype=float):
            if not parts:
                return np.zeros(0, dtype=dtype)
            return np.concatenate([getattr(a, name) for _, a in parts]).astype(dtype)

        def logs(parts):
            if not parts:
                return np.zeros(0, dtype=np.int64)
            return np.concatenate([log for log, _ in parts])

        state = self.parts['state']
        command = self.parts['command']
        result = Trial(
            state=StateSamples(logs(state), cat(state, 'stamp_ns', np.int64),
                               cat(state, 'position'), cat(state, 'velocity'),
                               cat(state, 'effort')),
            pressure_1=self._pressure('pressure_1', logs, cat),
            pressure_2=self._pressure('pressure_2', logs, cat),
            command=CommandSamples(logs(command), cat(command, 'stamp_ns', np.int64),
                                   cat(command, 'effort')))
        for log_ns, msg in self.parts['reference']:
            if contract.JOINT_NAME in msg.joint_names:
                result.reference.append(
                    ReferenceSegment(log_ns, *msg.joint(contract.JOINT_NAME)))
        return result

    def applied(self):
        """The ``valve/applied`` messages read (empty arrays when none)."""
        parts = self.parts['applied']
        if not parts:
            return CommandSamples()
        return CommandSamples(np.concatenate([log for log, _ in parts]),
                              np.concatenate([a.stamp_ns for _, a in parts]).astype(np.int64),
                              np.concatenate([a.effort for _, a in parts]).astype(float))

    def _pressure(self, role, logs, cat):
        parts = self.parts[role]
        return PressureSamples(logs(parts), cat(parts, 'stamp_ns', np.int64),
                               cat(parts, 'fluid_pressure'))


def _read_file(mcap, topics, namespace, collector, counts, roles=ROLES):
    """Decode one file's wanted channels into ``collector``; returns (resolved, namespace)."""
    source = str(mcap.path)
    channel_types = mcap_reading.channel_types(mcap)
    if not channel_types:
        raise BagError(f'{source}: no channels in the bag'
                       + (f' ({mcap.problem})' if mcap.problem else ''))
    resolved, namespace = resolve_topics(channel_types, topics, namespace, source, roles)
    wanted = {}
    for role, topic in resolved.items():
        for channel in mcap.channels.values():
            if channel.topic == topic:
                if channel.encoding != 'cdr':
                    raise BagError(f'{source}: topic {topic} is encoded "{channel.encoding}", '
                                   'expected cdr')
                wanted[channel.id] = role
    for channel_id, data, offsets in mcap_reading.messages(mcap, wanted):
        collector.add(wanted[channel_id], data, offsets, source)
        counts[channel_id] = counts.get(channel_id, 0) + offsets.size
    return resolved, namespace


def read_bag(path, topics=Topics(), namespace=None, with_applied=False):
    """Read a trial from the bag at ``path`` (directory or .mcap file).

    :param topics: :class:`Topics`, the names to read (defaults: the contract's).
    :param namespace: the axis' namespace (e.g. '/axis2'); None = found from the state topic.
    :param with_applied: also read ``valve/applied`` into :attr:`Recording.applied` when
        the bag has it (optional: no warning when it does not).
    :returns: :class:`Recording`.
    :raises BagError: the bag is missing, empty, not MCAP, damaged before any complete
        chunk, or lacks the state, command or reference topic (or has another type there).
    """
    started = time.perf_counter()
    files = bag_files(path)
    collector, counts_by_topic = _Collector(), {}
    resolved, truncated, problems = {}, False, []
    for file in files:
        try:
            mcap = mcap_reading.McapFile(file)
        except _DAMAGE as exc:
            raise BagError(f'{file}: damaged MCAP data ({type(exc).__name__}: {exc})') from None
        try:
            counts = {}
            resolved, namespace = _read_file(mcap, topics, namespace, collector, counts,
                                             ROLES + EXTRA_ROLES if with_applied else ROLES)
            for channel_id, n in counts.items():
                topic = mcap.channels[channel_id].topic
                counts_by_topic[topic] = counts_by_topic.get(topic, 0) + n
            if mcap.truncated:
                truncated = True
                problems.append(f'{file.name}: {mcap.problem}')
        except _DAMAGE as exc:
            raise BagError(f'{file}: damaged MCAP data ({type(exc).__name__}: {exc})') from None
        finally:
            mcap.close()
    trial = collector.trial()
    for topic in resolved.values():
        counts_by_topic.setdefault(topic, 0)
    if trial.state.stamp_ns.size == 0:
        detail = f' (truncated: {"; ".join(problems)})' if truncated else ''
        raise BagError(f'{path}: no messages on {resolved["state"]}{detail}')
    non_finite = {
        'state.position': int(np.sum(~np.isfinite(trial.state.position))),
        'command.voltage': int(np.sum(~np.isfinite(trial.command.voltage))),
        'pressure_1.pressure': int(np.sum(~np.isfinite(trial.pressure_1.pressure))),
        'pressure_2.pressure': int(np.sum(~np.isfinite(trial.pressure_2.pressure))),
    }
    warnings = [f'no {role} topic in the bag ({t})' for role, t, required in ROLES
                if not required and role not in resolved]
    return Recording(path=Path(path), files=files, trial=trial, topics=resolved,
                     message_counts=counts_by_topic, non_finite=non_finite,
                     truncated=truncated, problem='; '.join(problems),
                     read_seconds=time.perf_counter() - started, namespace=namespace,
                     warnings=warnings, applied=collector.applied())
