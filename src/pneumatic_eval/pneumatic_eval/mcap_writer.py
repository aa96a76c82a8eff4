"""A chunked MCAP writer (https://mcap.dev/spec), lean enough for 5000 messages a second.

It mirrors the format, as the ``mcap`` package's writer (python/mcap/mcap/writer.py) does:
one small method per record, and only the state the format needs: schema and channel ids,
the open chunk (its records and one message index per channel), the chunk indexes and the
statistics. The difference is the cost of a message, one ``struct.pack`` and two appends,
about a fifth of the package writer's (which builds each record through a BytesIO).

Layout written: magic, Header; Chunks, each followed by its Message Index records (a
Schema or Channel goes into the open chunk, before the messages that use it); Metadata
records; Data End; the summary (Schema, Channel, Statistics, Chunk Index, Metadata Index
groups, then Summary Offsets), Footer, magic. Every chunk carries the CRC32 of its
uncompressed records; the footer the CRC32 of the summary. Each chunk is handed to the
output whole, so a file cut short holds every chunk written before the cut.
"""
import struct
import zlib
from typing import BinaryIO

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F

_MESSAGE_HEAD = struct.Struct('<BQHIQQ')     # opcode, length, channel, sequence, log, publish
_RECORD_HEAD = struct.Struct('<BQ')


def _string(text):
    data = text.encode()
    return struct.pack('<I', len(data)) + data


def _bytes(data):
    return struct.pack('<I', len(data)) + data


def _string_map(mapping):
    body = b''.join(_string(k) + _string(v) for k, v in sorted(mapping.items()))
    return struct.pack('<I', len(body)) + body


def _record(opcode, body):
    return _RECORD_HEAD.pack(opcode, len(body)) + body


def _compressor(compression):
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdCompressor().compress
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.compress
    if compression == '':
        return None
    raise ValueError(f'unknown chunk compression "{compression}" (zstd, lz4 or "")')


class McapWriter:
    """Writes an MCAP file to ``stream`` (anything with ``write``).

    :param compression: 'zstd', 'lz4' or '' (none), for every chunk.
    :param chunk_size: uncompressed bytes after which the open chunk is written out.
    :param chunk_duration: ns of log time after which the open chunk is written out even
        if smaller (None: size only). It bounds what a killed writer loses in time.
    """

    def __init__(self, stream: BinaryIO, compression: str = 'zstd', chunk_size: int = 1 << 20,
                 chunk_duration: int | None = None) -> None:
        self._stream = stream
        self._compression = compression
        self._compress = _compressor(compression)
        self._chunk_size = int(chunk_size)
        self._chunk_duration = None if chunk_duration is None else int(chunk_duration)
        self._offset = 0                      # bytes written so far
        self._schemas, self._channels = [], []
        self._chunk = bytearray()
        self._chunk_indexes = {}              # channel -> [(log_time, offset in chunk)]
        self._chunk_start = self._chunk_end = None
        self._chunk_index_records = []
        self._metadata_indexes = []
        self._channel_counts = {}
        self.message_count = 0
        self.message_start_time = self.message_end_time = None
        self.chunk_count = 0
        self.finished = False

    def _write(self, data):
        self._stream.write(data)
        self._offset += len(data)

    # -- records ---------------------------------------------------------------------
    def start(self, profile: str, library: str) -> None:
        """Magic and the Header record."""
        self._write(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A Schema record (in the open chunk); returns its id (from 1)."""
        schema_id = len(self._schemas) + 1
        record = _record(OP_SCHEMA, struct.pack('<H', schema_id) + _string(name)
                         + _string(encoding) + _bytes(data))
        self._schemas.append(record)
        self._chunk += record
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        """A Channel record (in the open chunk); returns its id (from 1)."""
        channel_id = len(self._channels) + 1
        record = _record(OP_CHANNEL, struct.pack('<HH', channel_id, schema_id) + _string(topic)
                         + _string(message_encoding) + _string_map(metadata))
        self._channels.append(record)
        self._channel_counts[channel_id] = 0
        self._chunk += record
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """A Message record in the open chunk; the chunk is written out once full."""
        offset = len(self._chunk)
        self._chunk += _MESSAGE_HEAD.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence,
                                          log_time, publish_time)
        self._chunk += data
        index = self._chunk_indexes.get(channel_id)
        if index is None:
            index = self._chunk_indexes[channel_id] = []
        index.append((log_time, offset))
        self._channel_counts[channel_id] += 1
        self.message_count += 1
        if self._chunk_start is None or log_time < self._chunk_start:
            self._chunk_start = log_time
        if self._chunk_end is None or log_time > self._chunk_end:
            self._chunk_end = log_time
        if len(self._chunk) >= self._chunk_size or (
                self._chunk_duration is not None
                and self._chunk_end - self._chunk_start >= self._chunk_duration):
            self.flush_chunk()

    def flush_chunk(self) -> None:
        """Write the open chunk (if it holds messages) and its Message Index records."""
        if not self._chunk_indexes:
            return
        records = bytes(self._chunk)
        compressed = self._compress(records) if self._compress else records
        start, end = self._chunk_start, self._chunk_end
        chunk = _record(OP_CHUNK, struct.pack('<QQQI', start, end, len(records),
                                              zlib.crc32(records))
                        + _string(self._compression)
                        + struct.pack('<Q', len(compressed)) + compressed)
        chunk_offset = self._offset
        indexes, index_offsets = bytearray(), {}
        for channel_id, entries in sorted(self._chunk_indexes.items()):
            index_offsets[channel_id] = chunk_offset + len(chunk) + len(indexes)
            pairs = struct.pack(f'<{2 * len(entries)}Q', *(v for pair in entries for v in pair))
            indexes += _record(OP_MESSAGE_INDEX,
                               struct.pack('<HI', channel_id, len(pairs)) + pairs)
        self._write(chunk + indexes)          # one write: the chunk and its indexes
        offsets = b''.join(struct.pack('<HQ', c, o) for c, o in index_offsets.items())
        self._chunk_index_records.append(_record(OP_CHUNK_INDEX, struct.pack(
            '<QQQQ', start, end, chunk_offset, len(chunk))
            + struct.pack('<I', len(offsets)) + offsets
            + struct.pack('<Q', len(indexes)) + _string(self._compression)
            + struct.pack('<QQ', len(compressed), len(records))))
        self.chunk_count += 1
        if self.message_start_time is None or start < self.message_start_time:
            self.message_start_time = start
        if self.message_end_time is None or end > self.message_end_time:
            self.message_end_time = end
        self._chunk = bytearray()
        self._chunk_indexes = {}
        self._chunk_start = self._chunk_end = None

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record ({str: str}), after the open chunk."""
        self.flush_chunk()
        record = _record(OP_METADATA, _string(name) + _string_map(data))
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, struct.pack(
            '<QQ', self._offset, len(record)) + _string(name)))
        self._write(record)

    def finish(self) -> None:
        """Last chunk, Data End, the summary, Footer and the closing magic."""
        if self.finished:
            return
        self.finished = True
        self.flush_chunk()
        self._write(_record(OP_DATA_END, struct.pack('<I', 0)))
        summary_start = self._offset
        counts = b''.join(struct.pack('<HQ', c, n)
                          for c, n in sorted(self._channel_counts.items()))
        statistics = _record(OP_STATISTICS, struct.pack(
            '<QHIIII', self.message_count, len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), self.chunk_count)
            + struct.pack('<QQ', self.message_start_time or 0, self.message_end_time or 0)
            + struct.pack('<I', len(counts)) + counts)
        summary, offsets = bytearray(), bytearray()
        for opcode, group in ((OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels),
                              (OP_STATISTICS, [statistics]),
                              (OP_CHUNK_INDEX, self._chunk_index_records),
                              (OP_METADATA_INDEX, self._metadata_indexes)):
            if not group:
                continue
            data = b''.join(group)
            offsets += _record(OP_SUMMARY_OFFSET, struct.pack(
                '<BQQ', opcode, summary_start + len(summary), len(data)))
            summary += data
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer_head = struct.pack('<BQQQ', OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(bytes(summary) + footer_head + struct.pack('<I', crc) + MAGIC)
