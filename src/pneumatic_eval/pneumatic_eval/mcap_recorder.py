"""Recording serialized ROS 2 messages into a rosbag2 bag directory of MCAP storage.

A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` and rosbag2's ``metadata.yaml``
(format version 9), so ``ros2 bag info`` and ``ros2 bag play`` read it like one that
``ros2 bag record -s mcap`` wrote. The .mcap file follows the MCAP ``ros2`` profile as
rosbag2_storage_mcap writes it:

* Header: profile ``ros2``.
* One Schema per type: name ``pkg/msg/Type``, encoding ``ros2msg``, data = the .msg text and
  every dependency (:func:`pneumatic_eval.msgdefs.message_definition`).
* One Channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles`` (the
  publishers' QoS as rosbag2 serializes it, a YAML list) and ``topic_type_hash`` (RIHS01).
* Messages: the serialized bytes exactly as received; log_time = receive time,
  publish_time = the sender's header stamp (the receive time for messages without one).
* Chunks of about ``chunk_size`` uncompressed bytes, zstd or lz4 compressed, each followed
  by its Message Index records; right after the header, when given, the Metadata record
  of the recording parameters (:data:`pneumatic_eval.bag_metadata.RECORD_NAME`); at
  :meth:`BagRecorder.close` a Metadata record ``rosbag2``
  (the bag information, as rosbag2 stores it), then the summary: schemas, channels,
  statistics, chunk and metadata indexes, summary offsets, footer.

The file is written by :class:`pneumatic_eval.mcap_writer.McapWriter`, which keeps the open
chunk in memory and writes it out whole, with its indexes, when it is full; every write to
the file is flushed at once. So if the process dies, the file ends after the last complete
chunk and its indexes (or a partial record after it): readers that scan
(``pneumatic_eval.bag_reader``, ``mcap``'s non-seeking reader, ``ros2 bag reindex``) recover
everything up to there. metadata.yaml is written at close, as rosbag2 does.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from . import bag_metadata, msgdefs
from .mcap_writer import McapWriter

if TYPE_CHECKING:
    import rclpy.qos

#: The rosbag2 metadata format this module writes (Jazzy).
METADATA_VERSION = 9
#: compression option -> the MCAP chunk compression name.
COMPRESSIONS = {'zstd': 'zstd', 'lz4': 'lz4', 'none': ''}
LIBRARY = 'pneumatic_eval mcap_recorder'

#: RMW_DURATION_INFINITE as rosbag2 records it, {sec, nsec}.
DURATION_INFINITE = (9223372036, 854775807)


class RecorderError(RuntimeError):
    """The bag cannot be created or written; the message says why."""


@dataclass(frozen=True)
class QosProfile:
    """A publisher's offered QoS in rosbag2's terms (the names of rmw_qos_*_to_str)."""

    history: str = 'keep_last'          # keep_last | keep_all | system_default | unknown
    depth: int = 10
    reliability: str = 'reliable'       # reliable | best_effort | ...
    durability: str = 'volatile'        # volatile | transient_local | ...
    deadline: tuple = DURATION_INFINITE
    lifespan: tuple = DURATION_INFINITE
    liveliness: str = 'automatic'
    liveliness_lease_duration: tuple = DURATION_INFINITE
    avoid_ros_namespace_conventions: bool = False

    @classmethod
    def from_rclpy(cls, qos: rclpy.qos.QoSProfile) -> QosProfile:
        """From an rclpy QoSProfile, as the middleware reports a publisher's offer: an unset
        (zero) duration is infinite and the system-default liveliness is automatic."""
        def duration(d):
            ns = d.nanoseconds
            return DURATION_INFINITE if ns <= 0 else divmod(ns, 1_000_000_000)

        liveliness = qos.liveliness.name.lower()
        return cls(history=qos.history.name.lower(), depth=int(qos.depth),
                   reliability=qos.reliability.name.lower(),
                   durability=qos.durability.name.lower(),
                   deadline=duration(qos.deadline), lifespan=duration(qos.lifespan),
                   liveliness='automatic' if liveliness == 'system_default' else liveliness,
                   liveliness_lease_duration=duration(qos.liveliness_lease_duration),
                   avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))

    def to_yaml_dict(self) -> dict[str, Any]:
        """The mapping rosbag2 (metadata version 9) writes for one profile."""
        def duration(d):
            return {'sec': int(d[0]), 'nsec': int(d[1])}

        return {'history': self.history, 'depth': self.depth,
                'reliability': self.reliability, 'durability': self.durability,
                'deadline': duration(self.deadline), 'lifespan': duration(self.lifespan),
                'liveliness': self.liveliness,
                'liveliness_lease_duration': duration(self.liveliness_lease_duration),
                'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions}


class _IndentedDumper(yaml.SafeDumper):
    """YAML like yaml-cpp's (rosbag2's): sequences indented under their key."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_IndentedDumper, sort_keys=False, default_flow_style=False)


def serialize_qos_profiles(profiles: Iterable[QosProfile]) -> str:
    """``offered_qos_profiles`` channel metadata: the YAML list rosbag2 writes there."""
    return dump_yaml([p.to_yaml_dict() for p in profiles])


class _FlushedFile:
    """A file whose every write goes to the OS at once (the Writer writes whole chunks)."""

    def __init__(self, path):
        self._file = open(path, 'xb')

    def write(self, data):
        written = self._file.write(data)
        self._file.flush()
        return written

    def tell(self):
        return self._file.tell()

    def flush(self):
        self._file.flush()

    def close(self):
        self._file.close()


@dataclass
class _Topic:
    name: str
    type_name: str
    channel_id: int
    qos: tuple
    type_hash: str
    message_count: int = 0


class BagRecorder:
    """Writes serialized messages of several topics into a new bag directory.

    :param directory: the bag directory to create (it must not exist, or be empty).
    :param compression: 'zstd', 'lz4' or 'none' (chunk compression).
    :param chunk_size: uncompressed bytes of messages after which a chunk is written.
    :param custom_data: {str: str} stored in metadata.yaml's ``custom_data``.
    :param parameters: {str: str}, the recording parameters (the valve's, ...): written at
        once as the MCAP Metadata record ``bag_metadata.RECORD_NAME`` after the header (a
        killed recorder keeps it) and added to ``custom_data``.
    :param chunk_duration_ns: log time after which a smaller chunk is written too (None:
        by size only); what a killed recorder loses is at most one chunk.
    :raises RecorderError: when the directory cannot be created or is not empty.
    """

    def __init__(self, directory: str | os.PathLike, compression: str = 'zstd',
                 chunk_size: int = 1 << 20, custom_data: dict[str, str] | None = None,
                 chunk_duration_ns: int | None = None,
                 parameters: dict[str, str] | None = None) -> None:
        if compression not in COMPRESSIONS:
            raise RecorderError(f'compression "{compression}" is not one of '
                                f'{", ".join(COMPRESSIONS)}')
        if int(chunk_size) <= 0:
            raise RecorderError(f'chunk_size {chunk_size} must be > 0 bytes')
        self.directory = Path(directory)
        if self.directory.exists() and (not self.directory.is_dir()
                                        or any(self.directory.iterdir())):
            raise RecorderError(f'bag directory {self.directory} already exists and is not empty')
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self.path = self.directory / f'{self.directory.name}_0.mcap'
            self._file = _FlushedFile(self.path)
        except OSError as exc:
            raise RecorderError(f'cannot create bag {self.directory}: {exc.strerror}') from exc
        self.compression = compression
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._writer = McapWriter(self._file, compression=COMPRESSIONS[compression],
                                  chunk_size=int(chunk_size), chunk_duration=chunk_duration_ns)
        self._writer.start(profile='ros2', library=LIBRARY)
        if parameters:
            parameters = {str(k): str(v) for k, v in parameters.items()}
            self._writer.add_metadata(bag_metadata.RECORD_NAME, parameters)
            self.custom_data.update(parameters)
        self._schemas = {}
        self._topics = {}
        self._by_channel = {}
        self.message_count = 0
        self.start_time_ns = None
        self.end_time_ns = None
        self.closed = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def add_topic(self, topic: str, type_name: str,
                  offered_qos: Sequence[QosProfile] = (QosProfile(),)) -> int:
        """Register ``topic`` of ``type_name`` ('pkg/msg/Type'); returns its channel id.

        :param offered_qos: the publishers' QoS profiles (:class:`QosProfile`).
        :raises RecorderError: when the type's definition is not installed, or the topic
            is already registered with another type.
        """
        if topic in self._topics:
            known = self._topics[topic]
            if known.type_name != type_name:
                raise RecorderError(f'topic {topic} is already recorded as {known.type_name}')
            return known.channel_id
        if type_name not in self._schemas:
            try:
                text = msgdefs.message_definition(type_name)
            except msgdefs.DefinitionNotFound as exc:
                raise RecorderError(f'no message definition for {type_name}: {exc}') from exc
            self._schemas[type_name] = self._writer.register_schema(type_name, 'ros2msg',
                                                                    text.encode())
        qos = tuple(offered_qos)
        type_hash = msgdefs.type_hash(type_name)
        channel_id = self._writer.register_channel(
            topic, 'cdr', self._schemas[type_name],
            {'offered_qos_profiles': serialize_qos_profiles(qos), 'topic_type_hash': type_hash})
        info = _Topic(topic, type_name, channel_id, qos, type_hash)
        self._topics[topic] = info
        self._by_channel[channel_id] = info
        return channel_id

    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one message's serialized bytes, unchanged.

        :param log_time_ns: receive time (ns).
        :param publish_time_ns: the sender's header stamp (ns); None = log time.
        """
        if self.closed:
            raise RecorderError(f'bag {self.directory} is closed')
        info = self._by_channel[channel_id]
        publish = (log_time_ns if publish_time_ns is None or publish_time_ns < 0
                   else publish_time_ns)
        self._writer.add_message(channel_id, log_time_ns, data, publish)
        info.message_count += 1
        self.message_count += 1
        if self.start_time_ns is None or log_time_ns < self.start_time_ns:
            self.start_time_ns = log_time_ns
        if self.end_time_ns is None or log_time_ns > self.end_time_ns:
            self.end_time_ns = log_time_ns

    def counts(self) -> dict[str, int]:
        """{topic: messages written so far}."""
        return {t.name: t.message_count for t in self._topics.values()}

    def bag_information(self) -> dict[str, Any]:
        """rosbag2's BagMetadata (version 9) as a mapping, for metadata.yaml."""
        start = self.start_time_ns or 0
        duration = (self.end_time_ns - start) if self.end_time_ns is not None else 0
        file_name = self.path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': t.name, 'type': t.type_name, 'serialization_format': 'cdr',
                    'offered_qos_profiles': [q.to_yaml_dict() for q in t.qos],
                    'type_description_hash': t.type_hash},
                 'message_count': t.message_count}
                for t in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [file_name],
            'files': [{'path': file_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self.message_count}],
            'custom_data': dict(self.custom_data),
            'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
        }

    def close(self) -> None:
        """Write the last chunk, the summary and metadata.yaml. Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        information = self.bag_information()
        try:
            self._writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(information)})
            self._writer.finish()
        finally:
            self._file.close()
        text = dump_yaml({'rosbag2_bagfile_information': information})
        temporary = self.directory / 'metadata.yaml.tmp'
        temporary.write_text(text)
        temporary.replace(self.directory / 'metadata.yaml')
