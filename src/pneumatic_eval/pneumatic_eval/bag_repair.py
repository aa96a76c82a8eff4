"""Make a bag whole again after its recorder was killed (SIGKILL, power loss).

A killed evaluator_node leaves ``<name>_0.mcap`` ending after its last complete chunk (or
inside one), with no summary, no footer and no ``metadata.yaml``: ``rosbags``, ``ros2 bag
info`` and the ``mcap`` package's seeking reader refuse it. ``ros2 bag reindex`` needs a
full ROS 2 install; this does the same for the bags we write, without ROS:

* every complete chunk is read (decompressed, its CRC checked) and its Schema, Channel and
  Message records are written, unchanged and in order, into a new file by
  :class:`pneumatic_eval.mcap_writer.McapWriter`, which adds the chunk and message
  indexes, the rosbag2 Metadata record, the summary, the footer; the recording
  parameters record (:mod:`pneumatic_eval.bag_metadata`), which the recorder writes before
  the first chunk, is copied first;
* the cut file is kept beside it as ``<name>_0.mcap.cut`` (nothing is deleted);
* ``metadata.yaml`` is written from what was recovered (topics, types, offered QoS and
  type hashes from the channels' metadata, counts, times; the recording parameters in
  ``custom_data``), as BagRecorder writes it.

A file that already has its summary is not rewritten; only a missing metadata.yaml is
written. A damaged chunk (CRC mismatch, undecodable) is skipped and counted.

Command line: ``ros2 run pneumatic_eval repair_bag BAG [BAG ...]`` (exit 0: whole or
repaired; 1: a bag could not be read; 2: bad arguments).
"""
import argparse
import os
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from . import bag_metadata, mcap_reading
from .mcap_recorder import LIBRARY, METADATA_VERSION, dump_yaml
from .mcap_writer import MAGIC, OP_CHANNEL, OP_HEADER, OP_MESSAGE, OP_SCHEMA, McapWriter

_RECORD = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQQ')           # channel, sequence, log time, publish time
CUT_SUFFIX = '.cut'


class RepairError(Exception):
    """The bag cannot be repaired; the message says why (one line)."""


@dataclass
class RepairResult:
    """What :func:`repair` found and did."""

    mcap: Path
    repaired: bool                    # the .mcap was rewritten (it had no summary)
    messages: int = 0
    chunks: int = 0
    damaged_chunks: int = 0
    problem: str = ''                 # where and why the original ended, if cut
    counts: dict = field(default_factory=dict)   # topic -> messages
    metadata_written: bool = False


def _str(buf, pos):
    n = struct.unpack_from('<I', buf, pos)[0]
    return bytes(buf[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _bytes(buf, pos):
    n = struct.unpack_from('<I', buf, pos)[0]
    return bytes(buf[pos + 4:pos + 4 + n]), pos + 4 + n


def _str_map(buf, pos):
    size = struct.unpack_from('<I', buf, pos)[0]
    end, pos, out = pos + 4 + size, pos + 4, {}
    while pos < end:
        key, pos = _str(buf, pos)
        out[key], pos = _str(buf, pos)
    return out


def _header(buf):
    """(profile, library) of the Header record after the magic."""
    opcode, _ = _RECORD.unpack_from(buf, len(MAGIC))
    if opcode != OP_HEADER:
        raise RepairError('no Header record after the MCAP magic')
    profile, pos = _str(buf, len(MAGIC) + 9)
    return profile, _str(buf, pos)[0]


def _records(data):
    """(opcode, body start, body end) of each record in a chunk's records."""
    pos, size = 0, len(data)
    while pos + 9 <= size:
        opcode, length = _RECORD.unpack_from(data, pos)
        end = pos + 9 + length
        if end > size:
            return
        yield opcode, pos + 9, end
        pos = end


def mcap_of(path: str | os.PathLike) -> Path:
    """The .mcap file of a bag directory (or the file itself)."""
    path = Path(path)
    if not path.exists():
        raise RepairError(f'{path}: no such file or directory')
    if path.is_file():
        return path
    preferred = path / f'{path.name}_0.mcap'
    if preferred.is_file():
        return preferred
    files = sorted(path.glob('*.mcap'))
    if len(files) != 1:
        raise RepairError(f'{path}: {"no" if not files else len(files)} .mcap files '
                          '(expected the one a recorder writes)')
    return files[0]


class _Copy:
    """Schemas, channels and messages read from the chunks, written to ``writer``."""

    def __init__(self, writer):
        self.writer = writer
        self.schema_ids, self.channel_ids = {}, {}     # old id -> new id
        self.schema_names = {}                          # old schema id -> name
        self.channels = {}                              # new id -> (topic, type, metadata)
        self.counts, self.start, self.end, self.messages = {}, None, None, 0

    def chunk(self, data):
        for opcode, body, end in _records(data):
            if opcode == OP_SCHEMA:
                old = struct.unpack_from('<H', data, body)[0]
                name, pos = _str(data, body + 2)
                encoding, pos = _str(data, pos)
                text, _ = _bytes(data, pos)
                if old not in self.schema_ids:
                    self.schema_ids[old] = self.writer.register_schema(name, encoding, text)
                    self.schema_names[old] = name
            elif opcode == OP_CHANNEL:
                old, schema = struct.unpack_from('<HH', data, body)
                topic, pos = _str(data, body + 4)
                encoding, pos = _str(data, pos)
                metadata = _str_map(data, pos)
                if old not in self.channel_ids:
                    new = self.writer.register_channel(topic, encoding,
                                                       self.schema_ids.get(schema, 0), metadata)
                    self.channel_ids[old] = new
                    self.channels[new] = (topic, self.schema_names.get(schema, ''), metadata)
                    self.counts[new] = 0
            elif opcode == OP_MESSAGE:
                old, sequence, log, publish = _MESSAGE.unpack_from(data, body)
                new = self.channel_ids.get(old)
                if new is None:
                    continue            # a message before its channel: not readable
                self.writer.add_message(new, log, bytes(data[body + 22:end]), publish, sequence)
                self.counts[new] += 1
                self.messages += 1
                self.start = log if self.start is None else min(self.start, log)
                self.end = log if self.end is None else max(self.end, log)


class _Discard:
    """A McapWriter stand-in that only hands out ids (for counting a whole file)."""

    def __init__(self):
        self._schemas = self._channels = 0

    def register_schema(self, *_):
        self._schemas += 1
        return self._schemas

    def register_channel(self, *_):
        self._channels += 1
        return self._channels

    def add_message(self, *_):
        pass


def bag_information(file_name: str, copy: _Copy, custom_data: dict[str, str]) -> dict[str, Any]:
    """rosbag2's BagMetadata (version 9) of the recovered messages, as BagRecorder writes it."""
    start = copy.start or 0
    duration = (copy.end - start) if copy.end is not None else 0
    topics = []
    for channel_id, (topic, type_name, metadata) in copy.channels.items():
        try:
            qos = yaml.safe_load(metadata.get('offered_qos_profiles', '')) or []
        except yaml.YAMLError:
            qos = []
        topics.append({'topic_metadata': {
            'name': topic, 'type': type_name, 'serialization_format': 'cdr',
            'offered_qos_profiles': qos,
            'type_description_hash': metadata.get('topic_type_hash', '')},
            'message_count': copy.counts[channel_id]})
    return {
        'version': METADATA_VERSION, 'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': copy.messages, 'topics_with_message_count': topics,
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': copy.messages}],
        'custom_data': dict(custom_data),
        'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
    }


def _read_chunks(mcap, copy, result):
    for chunk in mcap.chunks:
        data, problem = mcap.chunk_data(chunk)
        if data is None:
            result.damaged_chunks += 1
            result.problem = (result.problem + '; ' if result.problem else '') + problem
            continue
        result.chunks += 1
        copy.chunk(data)


def repair(path: str | os.PathLike) -> RepairResult:
    """Make the bag at ``path`` (directory or .mcap file) whole; see the module docstring.

    :returns: :class:`RepairResult`.
    :raises RepairError: a missing path, not an MCAP file, nothing recoverable.
    """
    target = mcap_of(path)
    directory = target.parent
    try:
        mcap = mcap_reading.McapFile(target)
    except mcap_reading.BagError as exc:
        raise RepairError(str(exc)) from None
    metadata_path = directory / 'metadata.yaml'
    recorded = bag_metadata.metadata_records(target).get(bag_metadata.RECORD_NAME) or {}
    try:
        if not mcap.truncated:
            result = RepairResult(target, repaired=False)
            if metadata_path.is_file():
                return result
            copy = _Copy(_Discard())
            _read_chunks(mcap, copy, result)
        else:
            result = RepairResult(target, repaired=True, problem=mcap.problem)
            profile, _ = _header(mcap.buf)
            compression = _first_compression(mcap)
            temporary = target.with_name(target.name + '.repairing')
            with open(temporary, 'wb') as stream:
                writer = McapWriter(stream, compression=compression)
                writer.start(profile=profile, library=LIBRARY + ' (repaired)')
                if recorded:            # the recording parameters, first as the recorder has them
                    writer.add_metadata(bag_metadata.RECORD_NAME, recorded)
                copy = _Copy(writer)
                _read_chunks(mcap, copy, result)
                if not copy.messages:
                    stream.close()
                    temporary.unlink()
                    raise RepairError(f'{target}: no complete chunk to recover'
                                      + (f' ({result.problem})' if result.problem else ''))
                information = bag_information(target.name, copy, {
                    'repaired_from': target.name + CUT_SUFFIX, **recorded})
                writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(information)})
                writer.finish()
                stream.flush()
                os.fsync(stream.fileno())
    finally:
        mcap.close()
    if result.repaired:
        os.replace(target, target.with_name(target.name + CUT_SUFFIX))
        os.replace(temporary, target)
    else:
        information = bag_information(target.name, copy, recorded)
    result.messages = copy.messages
    result.counts = {copy.channels[c][0]: n for c, n in copy.counts.items()}
    text = dump_yaml({'rosbag2_bagfile_information': information})
    temporary_yaml = directory / 'metadata.yaml.tmp'
    temporary_yaml.write_text(text)
    temporary_yaml.replace(metadata_path)
    result.metadata_written = True
    return result


def _first_compression(mcap):
    """The compression of the file's first chunk ('' when none or no chunk)."""
    if not mcap.chunks:
        return ''
    pos = mcap.chunks[0].offset + 9 + 28
    return _str(mcap.buf, pos)[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='repair_bag', description='Make bags cut by a killed recorder whole again: '
        'summary, footer and metadata.yaml (the cut file is kept as *.mcap.cut).')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directory or .mcap file')
    args = parser.parse_args(argv)
    status = 0
    for bag in args.bags:
        try:
            result = repair(bag)
        except (RepairError, OSError) as exc:
            print(f'repair_bag: {exc}', file=sys.stderr)
            status = 1
            continue
        if result.repaired:
            print(f'{bag}: repaired: {result.messages} messages in {result.chunks} chunks '
                  f'recovered ({result.problem}); the cut file is {result.mcap.name}{CUT_SUFFIX}')
        elif result.metadata_written:
            print(f'{bag}: the .mcap was whole; metadata.yaml written ({result.messages} '
                  'messages)')
        else:
            print(f'{bag}: already whole, nothing to do')
        if result.damaged_chunks:
            print(f'{bag}: {result.damaged_chunks} damaged chunks skipped', file=sys.stderr)
    return status


if __name__ == '__main__':
    sys.exit(main())
