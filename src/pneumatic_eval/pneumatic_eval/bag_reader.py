"""Fast reading of the contract topics from an MCAP bag (a bag directory or one .mcap file).

A general reader makes one Python object per message; a 1-hour trial at 1 kHz has 14
million of them. This one works per chunk instead:

1. From the summary at the end of the file (found through the footer) it takes the
   schemas, channels and chunk indexes; each chunk index gives the offsets of that chunk's
   Message Index records, one per channel.
2. For each chunk holding a wanted channel it decompresses the chunk once and reads the
   wanted channels' Message Index records as numpy arrays of (log_time, offset).
3. The messages of one channel are then decoded together by :mod:`pneumatic_plant.cdr`'s
   vectorized decoders, which gather each field at computed offsets.

When the summary or the indexes are missing (a recording killed before it closed the
file) the records are scanned from the start up to the last complete one, and the result
says that the bag was truncated (:attr:`Recording.truncated`, :attr:`Recording.problem`).
Each chunk's CRC is checked when the writer stored one: a damaged chunk is an error in a
complete bag, and where a truncated bag's readable part ends.

Topics are options: names without a leading ``/`` are relative to the axis' namespace,
found from the state topic when not given, so a bag of ``ros2 bag record`` under
``/axis2`` reads too. Everything unusable raises :class:`BagError` with a one-line message.
"""
import mmap
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from pneumatic_plant import cdr, interfaces

from .trial import (CommandSamples, PressureSamples, ReferenceSegment, StateSamples, Trial)

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 7, 8, 11, 15
MAX_OPCODE = 15

#: Bytes before a Message record's data: opcode, length, channel, sequence, 2 times.
MESSAGE_PREFIX = 1 + 8 + 2 + 4 + 8 + 8
FOOTER_SIZE = 1 + 8 + 20

_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_RECORD = struct.Struct('<BQ')
_CHUNK_HEAD = struct.Struct('<QQQI')


class BagError(Exception):
    """A bag is missing, not MCAP, empty, damaged or does not hold the expected topics."""


#: What parsing garbage raises (a record length or offset pointing anywhere).
_DAMAGE = (struct.error, IndexError, ValueError, OverflowError, UnicodeDecodeError, KeyError)


@dataclass(frozen=True)
class Topics:
    """The topic names to read; relative names are resolved in the axis' namespace."""

    state: str = interfaces.STATE_TOPIC
    pressure_1: str = interfaces.PRESSURE_TOPICS[0]
    pressure_2: str = interfaces.PRESSURE_TOPICS[1]
    command: str = interfaces.COMMAND_TOPIC
    reference: str = interfaces.REFERENCE_TOPIC


#: Which role needs which type, and whether a bag without it is usable.
ROLES = (('state', 'sensor_msgs/msg/JointState', True),
         ('pressure_1', 'sensor_msgs/msg/FluidPressure', False),
         ('pressure_2', 'sensor_msgs/msg/FluidPressure', False),
         ('command', 'sensor_msgs/msg/JointState', True),
         ('reference', 'trajectory_msgs/msg/JointTrajectory', True))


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

    @property
    def messages_read(self):
        return sum(self.message_counts.values())

    @property
    def messages_per_second(self):
        return self.messages_read / self.read_seconds if self.read_seconds > 0 else float('nan')


# ---------------------------------------------------------------------------------------
# Finding the files.

def bag_files(path):
    """The .mcap files of a bag directory (per metadata.yaml, else all *.mcap) or a file."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if not path.is_dir():
        return [path]
    metadata = path / 'metadata.yaml'
    if metadata.is_file():
        try:
            loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
            info = yaml.load(metadata.read_text(), Loader=loader)['rosbag2_bagfile_information']
            storage = info.get('storage_identifier', '')
            names = list(info.get('relative_file_paths') or [])
        except (OSError, yaml.YAMLError, TypeError, KeyError, AttributeError) as exc:
            raise BagError(f'{metadata}: not a rosbag2 metadata file ({type(exc).__name__})'
                           ) from None
        if storage != 'mcap':
            raise BagError(f'{path}: storage "{storage}" is not MCAP; convert it first '
                           '(ros2 bag convert)')
        files = [path / Path(name).name for name in names]
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            raise BagError(f'{path}: metadata.yaml lists {", ".join(missing)}, which is missing')
        if files:
            return files
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagError(f'{path}: a directory without .mcap files (not an MCAP bag)')
    return files


# ---------------------------------------------------------------------------------------
# MCAP records.

def _string(buf, pos):
    n = _U32.unpack_from(buf, pos)[0]
    return bytes(buf[pos + 4:pos + 4 + n]).decode('utf-8', errors='replace'), pos + 4 + n


def _string_map(buf, pos):
    size = _U32.unpack_from(buf, pos)[0]
    end, pos, out = pos + 4 + size, pos + 4, {}
    while pos < end:
        key, pos = _string(buf, pos)
        out[key], pos = _string(buf, pos)
    return out, end


@dataclass
class _Channel:
    id: int
    schema_id: int
    topic: str
    encoding: str


@dataclass
class _Chunk:
    """A chunk record: where it is and where its message indexes are (channel -> offset)."""

    offset: int
    length: int
    indexes: dict
    indexes_complete: bool


def _parse_schema(buf, pos):
    schema_id = _U16.unpack_from(buf, pos)[0]
    name, pos = _string(buf, pos + 2)
    encoding, _ = _string(buf, pos)
    return schema_id, (name, encoding)


def _parse_channel(buf, pos):
    channel_id, schema_id = struct.unpack_from('<HH', buf, pos)
    topic, pos = _string(buf, pos + 4)
    encoding, _ = _string(buf, pos)
    return _Channel(channel_id, schema_id, topic, encoding)


def _take_definition(opcode, buf, pos, schemas, channels):
    """Store the Schema or Channel record at ``pos`` in ``schemas`` or ``channels``."""
    if opcode == OP_SCHEMA:
        schema_id, schema = _parse_schema(buf, pos)
        schemas[schema_id] = schema
    else:
        channel = _parse_channel(buf, pos)
        channels[channel.id] = channel


def _parse_chunk_index(buf, pos):
    start, _, offset, length = struct.unpack_from('<QQQQ', buf, pos)
    size = _U32.unpack_from(buf, pos + 32)[0]
    entries = np.frombuffer(buf, dtype=np.uint8, count=size, offset=pos + 36)
    indexes = {}
    for k in range(0, size, 10):
        channel_id, index_offset = struct.unpack_from('<HQ', entries, k)
        indexes[channel_id] = index_offset
    return _Chunk(offset, length, indexes, True)


class _McapFile:
    """Records of one MCAP file, memory-mapped; schemas, channels and chunk list."""

    def __init__(self, path):
        self.path = path
        self.schemas, self.channels, self.chunks = {}, {}, []
        self.top_level_messages = {}       # channel -> [record offsets] (unchunked files)
        self.truncated, self.problem, self.scanned = False, '', False
        try:
            self._file = open(path, 'rb')
            size = self._file.seek(0, 2)
        except OSError as exc:
            raise BagError(f'{path}: cannot read ({exc.strerror})') from None
        if size == 0:
            self._file.close()
            raise BagError(f'{path}: empty file (0 bytes), not an MCAP bag')
        self.buf = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)
        self.size = size
        head = bytes(self.buf[:16])
        if not head.startswith(MAGIC):
            self.close()
            if head.startswith(b'SQLite format 3'):
                raise BagError(f'{path}: a sqlite3 bag; only MCAP is read (ros2 bag convert)')
            raise BagError(f'{path}: not an MCAP file (no MCAP magic at its start)')
        if not self._read_summary():
            self._scan()

    def close(self):
        try:
            self.buf.close()
        except BufferError:
            pass        # a numpy view of an uncompressed chunk is still alive; GC closes it
        self._file.close()

    def _read_summary(self):
        """Schemas, channels and chunks from the summary; False when it is unusable."""
        buf, size = self.buf, self.size
        footer = size - len(MAGIC) - FOOTER_SIZE
        if footer < len(MAGIC) or bytes(buf[size - len(MAGIC):]) != MAGIC:
            return False
        opcode, length = _RECORD.unpack_from(buf, footer)
        if opcode != OP_FOOTER or length != 20:
            return False
        summary_start = _U64.unpack_from(buf, footer + 9)[0]
        if summary_start == 0 or summary_start > footer:
            return False
        pos, chunk_indexes = summary_start, 0
        while pos < footer:
            opcode, length = _RECORD.unpack_from(buf, pos)
            body = pos + 9
            if body + length > footer:
                return False
            if opcode in (OP_SCHEMA, OP_CHANNEL):
                _take_definition(opcode, buf, body, self.schemas, self.channels)
            elif opcode == OP_CHUNK_INDEX:
                chunk = _parse_chunk_index(buf, body)
                chunk_indexes += 1
                if chunk.indexes:
                    self.chunks.append(chunk)
                else:
                    return self._reset()   # chunks without message indexes: scan
            pos = body + length
        if chunk_indexes == 0 or not self.channels:
            return self._reset()
        self.chunks.sort(key=lambda c: c.offset)
        return True

    def _reset(self):
        self.schemas, self.channels, self.chunks = {}, {}, []
        return False

    def _scan(self):
        """Walk the records from the start: the fallback without summary or indexes.

        A file that does not end with its summary and footer counts as truncated, even
        when its data section is complete (the recorder died while closing it).
        """
        self.scanned = True
        buf, size, pos = self.buf, self.size, len(MAGIC)
        data_end, chunk = None, None
        while pos + 9 <= size:
            opcode, length = _RECORD.unpack_from(buf, pos)
            body, end = pos + 9, pos + 9 + length
            if opcode == 0 or opcode > MAX_OPCODE and opcode < 0x80:
                self.problem = f'invalid record (opcode {opcode:#04x}) at byte {pos}'
                break
            if end > size:
                self.problem = f'record at byte {pos} is cut off at the end of the file'
                break
            if opcode != OP_MESSAGE_INDEX and chunk is not None:
                chunk.indexes_complete = bool(chunk.indexes)
                chunk = None
            if opcode in (OP_SCHEMA, OP_CHANNEL):
                _take_definition(opcode, buf, body, self.schemas, self.channels)
            elif opcode == OP_MESSAGE:
                channel_id = _U16.unpack_from(buf, body)[0]
                self.top_level_messages.setdefault(channel_id, []).append(pos)
            elif opcode == OP_CHUNK:
                chunk = _Chunk(pos, end - pos, {}, False)
                self.chunks.append(chunk)
            elif opcode == OP_MESSAGE_INDEX and chunk is not None:
                chunk.indexes[_U16.unpack_from(buf, body)[0]] = pos
            elif opcode in (OP_DATA_END, OP_FOOTER):
                data_end = pos
                break
            pos = end
        if chunk is not None:
            chunk.indexes_complete = False     # its index group may be cut short
        footer = size - len(MAGIC) - FOOTER_SIZE
        if data_end is not None and footer > data_end and bytes(buf[size - len(MAGIC):]) == MAGIC:
            return                             # complete, only without a usable summary
        self.truncated = True
        if data_end is not None:
            self.problem = (f'the summary after byte {data_end} is cut off '
                            '(all data before it is complete)')
        elif not self.problem:
            self.problem = f'the file ends at byte {size} without a summary'

    # -- chunk contents -----------------------------------------------------------------

    def chunk_data(self, chunk):
        """(uint8 array of the chunk's records, problem text or '')."""
        buf, pos = self.buf, chunk.offset + 9
        _, _, uncompressed_size, crc = _CHUNK_HEAD.unpack_from(buf, pos)
        compression, pos = _string(buf, pos + 28)
        records_size = _U64.unpack_from(buf, pos)[0]
        start = pos + 8
        if compression == '':
            data = np.frombuffer(buf, dtype=np.uint8, count=records_size, offset=start)
        else:
            raw = buf[start:start + records_size]
            try:
                if compression == 'zstd':
                    import zstandard
                    data = zstandard.ZstdDecompressor().decompress(
                        raw, max_output_size=uncompressed_size)
                elif compression == 'lz4':
                    import lz4.frame
                    data = lz4.frame.decompress(raw)
                else:
                    return None, (f'chunk at byte {chunk.offset}: unknown compression '
                                  f'"{compression}"')
            except Exception as exc:  # noqa: BLE001 - any codec error means a bad chunk
                return None, f'chunk at byte {chunk.offset}: cannot decompress ({exc})'
            data = np.frombuffer(data, dtype=np.uint8)
        if data.size != uncompressed_size:
            return None, (f'chunk at byte {chunk.offset}: {data.size} bytes, expected '
                          f'{uncompressed_size}')
        if crc and zlib.crc32(data) != crc:
            return None, f'chunk at byte {chunk.offset}: CRC mismatch (damaged data)'
        return data, ''

    def index_offsets(self, chunk, channel_id):
        """Offsets (in the chunk's records) of channel's messages, from its Message Index."""
        pos = chunk.indexes[channel_id]
        size = _U32.unpack_from(self.buf, pos + 9 + 2)[0]
        pairs = np.frombuffer(self.buf, dtype='<u8', count=size // 8, offset=pos + 15)
        return pairs[1::2].astype(np.int64)


def _scan_records(data, wanted=None):
    """Walk the records inside a chunk: ({channel: [offsets]}, schemas, channels)."""
    messages, schemas, channels = {}, {}, {}
    raw = data.data if isinstance(data, np.ndarray) else data
    pos, size = 0, len(raw)
    while pos + 9 <= size:
        opcode, length = _RECORD.unpack_from(raw, pos)
        if pos + 9 + length > size:
            break
        if opcode == OP_MESSAGE:
            channel_id = _U16.unpack_from(raw, pos + 9)[0]
            if wanted is None or channel_id in wanted:
                messages.setdefault(channel_id, []).append(pos)
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            _take_definition(opcode, raw, pos + 9, schemas, channels)
        pos += 9 + length
    return messages, schemas, channels


# ---------------------------------------------------------------------------------------
# Topic resolution.

def _normalize_type(name):
    parts = name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else name


def _join(namespace, name):
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def resolve_topics(channel_types, topics, namespace=None, source=''):
    """{role: topic name} for the roles of ``topics`` present in the bag.

    :param channel_types: {topic: type name} of the bag.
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
    for role, type_name, required in ROLES:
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
        self.parts = {role: [] for role, _, _ in ROLES}
        self.trajectory_layouts = {}

    def add(self, role, data, offsets, source):
        """Decode the messages of ``role`` whose records start at ``offsets`` in ``data``."""
        if offsets.size == 0:
            return
        safe = np.minimum(offsets, max(data.size - MESSAGE_PREFIX, 0))
        opcodes = data[safe]
        lengths = cdr.gather(data, safe + 1, '<u8').astype(np.int64)
        starts = offsets + MESSAGE_PREFIX
        bad = (offsets != safe) | (opcodes != OP_MESSAGE) | (offsets + 9 + lengths > data.size)
        if np.any(bad):
            raise BagError(f'{source}: message index points outside its chunk (damaged bag)')
        log_ns = cdr.gather(data, offsets + 15, '<u8').astype(np.int64)
        sizes = lengths - (MESSAGE_PREFIX - 9)
        try:
            if role in ('state', 'command'):
                arrays = cdr.joint_state_arrays(
                    data, starts, sizes,
                    joint=interfaces.JOINT_NAME if role == 'state' else interfaces.VALVE_NAME)
                self.parts[role].append((log_ns, arrays))
            elif role.startswith('pressure'):
                self.parts[role].append((log_ns, cdr.fluid_pressure_arrays(data, starts, sizes)))
            else:
                messages = cdr.joint_trajectory_arrays(data, starts, sizes,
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
            if interfaces.JOINT_NAME in msg.joint_names:
                result.reference.append(
                    ReferenceSegment(log_ns, *msg.joint(interfaces.JOINT_NAME)))
        return result

    def _pressure(self, role, logs, cat):
        parts = self.parts[role]
        return PressureSamples(logs(parts), cat(parts, 'stamp_ns', np.int64),
                               cat(parts, 'fluid_pressure'))


def _read_file(mcap, topics, namespace, collector, counts):
    """Decode one file's wanted channels into ``collector``; returns (resolved, namespace)."""
    source = str(mcap.path)
    if mcap.scanned:
        _complete_channels_from_chunks(mcap)
    channel_types = {}
    for channel in mcap.channels.values():
        if channel.schema_id in mcap.schemas:
            channel_types[channel.topic] = mcap.schemas[channel.schema_id][0]
    if not channel_types:
        raise BagError(f'{source}: no channels in the bag'
                       + (f' ({mcap.problem})' if mcap.problem else ''))
    resolved, namespace = resolve_topics(channel_types, topics, namespace, source)
    wanted = {}
    for role, topic in resolved.items():
        for channel in mcap.channels.values():
            if channel.topic == topic:
                if channel.encoding != 'cdr':
                    raise BagError(f'{source}: topic {topic} is encoded "{channel.encoding}", '
                                   'expected cdr')
                wanted[channel.id] = role
    for channel_id, offsets in mcap.top_level_messages.items():
        if channel_id in wanted:
            data = np.frombuffer(mcap.buf, dtype=np.uint8)
            collector.add(wanted[channel_id], data, np.array(offsets, dtype=np.int64), source)
            counts[channel_id] = counts.get(channel_id, 0) + len(offsets)
    for chunk in mcap.chunks:
        use_index = chunk.indexes_complete
        if use_index and not any(c in wanted for c in chunk.indexes):
            continue
        data, problem = mcap.chunk_data(chunk)
        if data is None:
            if not mcap.truncated:
                raise BagError(f'{source}: {problem}')
            mcap.problem = f'{problem}; read up to there'
            break
        if use_index:
            per_channel = {c: mcap.index_offsets(chunk, c) for c in chunk.indexes if c in wanted}
        else:
            found, _, _ = _scan_records(data, wanted)
            per_channel = {c: np.array(v, dtype=np.int64) for c, v in found.items()}
        for channel_id, offsets in per_channel.items():
            collector.add(wanted[channel_id], data, offsets, source)
            counts[channel_id] = counts.get(channel_id, 0) + offsets.size
    return resolved, namespace


def _complete_channels_from_chunks(mcap):
    """Schemas and channels written inside chunks (the python writer puts them there)."""
    for chunk in mcap.chunks:
        known = set(mcap.channels)
        if chunk.indexes_complete and set(chunk.indexes) <= known:
            continue
        data, _ = mcap.chunk_data(chunk)
        if data is None:
            break
        _, schemas, channels = _scan_records(data, wanted=set())
        mcap.schemas.update(schemas)
        mcap.channels.update(channels)


def read_bag(path, topics=Topics(), namespace=None):
    """Read a trial from the bag at ``path`` (directory or .mcap file).

    :param topics: :class:`Topics`, the names to read (defaults: the contract's).
    :param namespace: the axis' namespace (e.g. '/axis2'); None = found from the state topic.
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
            mcap = _McapFile(file)
        except _DAMAGE as exc:
            raise BagError(f'{file}: damaged MCAP data ({type(exc).__name__}: {exc})') from None
        try:
            counts = {}
            resolved, namespace = _read_file(mcap, topics, namespace, collector, counts)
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
                     warnings=warnings)
