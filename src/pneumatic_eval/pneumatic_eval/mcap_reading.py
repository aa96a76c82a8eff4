"""MCAP reading: the files of a bag, its records, chunks, summary and indexes (ROS-free).

:mod:`pneumatic_eval.bag_reader` reads a trial through this module; it works per chunk:

1. From the summary at the end of the file (found through the footer) it takes the
   schemas, channels and chunk indexes; each chunk index gives the offsets of that chunk's
   Message Index records, one per channel.
2. For each chunk holding a wanted channel it decompresses the chunk once and reads the
   wanted channels' Message Index records as numpy arrays of (log_time, offset)
   (:func:`messages`).

When the summary or the indexes are missing (a recording killed before it closed the
file) the records are scanned from the start up to the last complete one, and the file
says that it was truncated (:attr:`McapFile.truncated`, :attr:`McapFile.problem`).
Each chunk's CRC is checked when the writer stored one: a damaged chunk is an error in a
complete bag, and where a truncated bag's readable part ends. Everything unusable raises
:class:`BagError` with a one-line message.
"""
import mmap
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import yaml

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


class McapFile:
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



def complete_channels_from_chunks(mcap: McapFile) -> None:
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


def channel_types(mcap: McapFile) -> dict:
    """{topic: schema name} of the file's channels (a scanned file's chunks included)."""
    if mcap.scanned:
        complete_channels_from_chunks(mcap)
    types = {}
    for channel in mcap.channels.values():
        if channel.schema_id in mcap.schemas:
            types[channel.topic] = mcap.schemas[channel.schema_id][0]
    return types


def messages(mcap: McapFile, wanted) -> Iterator[tuple]:
    """(channel id, uint8 records array, int64 Message record offsets) of the ``wanted``
    channels, top-level messages first, then chunk by chunk in file order.

    A chunk that cannot be read raises :class:`BagError` in a complete file; in a truncated
    one it ends the iteration and :attr:`McapFile.problem` says where.
    """
    source = str(mcap.path)
    for channel_id, offsets in mcap.top_level_messages.items():
        if channel_id in wanted:
            data = np.frombuffer(mcap.buf, dtype=np.uint8)
            yield channel_id, data, np.array(offsets, dtype=np.int64)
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
            yield channel_id, data, offsets
