"""The MCAP file writer in rosbag2's layout (no ROS graph needed): what ``ptc record`` and
tests that write synthetic recordings use.

Profile ``ros2``; one Schema per type (encoding ``ros2msg``, the full definition with its
dependencies, :mod:`ptc_msgs_py.definitions`); one Channel per topic (message encoding
``cdr``, metadata ``offered_qos_profiles`` in rosbag2's YAML and ``topic_type_hash``);
compressed chunks with message indexes and a summary written on close.
"""
from __future__ import annotations

import collections
import os
import struct
from pathlib import Path

import mcap
from mcap.writer import CompressionType, Writer

from ptc_msgs_py import definitions, topics

CHUNK_SIZE = 256 * 1024      # bytes of uncompressed chunk data before a chunk is written
LIBRARY = 'ptc-record'

COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
               'none': CompressionType.NONE}

_STAMP = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')


def header_stamp_ns(data: bytes) -> int | None:
    """Stamp [ns] of a CDR payload that starts with a builtin_interfaces/Time.

    After the 4-byte encapsulation header (byte 1: 0x01 little endian, 0x00 big endian) come
    ``int32 sec`` and ``uint32 nanosec``.
    """
    if len(data) < 12:
        return None
    sec, nsec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


# -- QoS as rosbag2 stores it --------------------------------------------------------------

def _duration_yaml(duration) -> list[str]:
    ns = int(getattr(duration, 'nanoseconds', duration))
    return [f'    sec: {ns // 1_000_000_000}', f'    nsec: {ns % 1_000_000_000}']


def _policy(value) -> str:
    name = getattr(value, 'name', str(value))
    return name.lower()


def qos_profiles_yaml(profiles) -> str:
    """rosbag2's ``offered_qos_profiles`` text (rosbag2_storage::serialize_rclcpp_qos_vector).

    ``profiles`` are rclpy QoSProfile objects (e.g. ``TopicEndpointInfo.qos_profile``). The
    format is yaml-cpp's dump of a sequence of maps, policies as lower-case strings (bag
    format version >= 9, Jazzy), durations as ``{sec, nsec}``.
    """
    profiles = list(profiles)
    if not profiles:
        return '[]'
    lines = []
    for p in profiles:
        lines.append(f'- history: {_policy(p.history)}')
        lines.append(f'  depth: {int(p.depth)}')
        lines.append(f'  reliability: {_policy(p.reliability)}')
        lines.append(f'  durability: {_policy(p.durability)}')
        lines.append('  deadline:')
        lines += _duration_yaml(p.deadline)
        lines.append('  lifespan:')
        lines += _duration_yaml(p.lifespan)
        lines.append(f'  liveliness: {_policy(p.liveliness)}')
        lines.append('  liveliness_lease_duration:')
        lines += _duration_yaml(p.liveliness_lease_duration)
        lines.append(f'  avoid_ros_namespace_conventions: '
                     f'{"true" if p.avoid_ros_namespace_conventions else "false"}')
    return '\n'.join(lines)


class BagWriter:
    """An MCAP file in rosbag2's layout; also used to write synthetic recordings in tests.

    Not thread-safe: one thread writes.
    """

    def __init__(self, path, *, chunk_size: int = CHUNK_SIZE, compression: str = 'zstd'):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, 'wb')
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=COMPRESSION[compression])
        self._writer.start(profile='ros2',
                           library=f'{LIBRARY} mcap-python/{getattr(mcap, "__version__", "?")}')
        self._file.flush()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = collections.Counter()
        self.closed = False
        # mcap 1.6's Writer has no public "end the open chunk now"; its private method does it.
        self._finalize_chunk = getattr(self._writer, '_Writer__finalize_chunk', None)

    def schema(self, type_name: str) -> int:
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, 'ros2msg', definitions.full_definition(type_name).encode())
        return self._schemas[type_name]

    def channel(self, topic: str, type_name: str, offered_qos: str = '',
                type_hash: str = '') -> int:
        """The channel id of ``topic`` (registered on first use with rosbag2's metadata)."""
        if topic not in self._channels:
            metadata = {'offered_qos_profiles': offered_qos}
            if type_hash:
                metadata['topic_type_hash'] = type_hash
            self._channels[topic] = self._writer.register_channel(
                topic, 'cdr', self.schema(type_name), metadata)
        return self._channels[topic]

    def has_channel(self, topic: str) -> bool:
        return topic in self._channels

    def write(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
              sequence: int = 0) -> None:
        self._writer.add_message(channel_id, log_time, data, publish_time, sequence)

    def write_message(self, topic: str, msg, log_time: int, publish_time: int | None = None,
                      type_name: str | None = None) -> None:
        """Serialize an rclpy message and write it (convenience for tests and tools)."""
        # deferred: rclpy only for this convenience; writing raw CDR needs no ROS
        from rclpy.serialization import serialize_message
        if type_name is None:
            type_name = topics.BY_NAME[topic].type if topic in topics.BY_NAME else _type_of(msg)
        data = serialize_message(msg)
        if publish_time is None:
            stamp = header_stamp_ns(data) if definitions.starts_with_stamp(type_name) else None
            publish_time = log_time if stamp is None else stamp
        self.write_cdr(topic, type_name, data, log_time, publish_time)

    def write_cdr(self, topic: str, type_name: str, data: bytes, log_time: int,
                  publish_time: int, offered_qos: str = '') -> None:
        """Write a CDR payload on ``topic`` (its channel registered on first use), numbered
        by the topic's own sequence (``counts``)."""
        self.counts[topic] += 1
        self.write(self.channel(topic, type_name, offered_qos), log_time, data, publish_time,
                   self.counts[topic])

    def add_metadata(self, name: str, data: dict) -> None:
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._file.flush()

    def flush(self) -> None:
        """Write the open chunk (if any) and hand the bytes to the OS."""
        if self._finalize_chunk is not None:
            self._finalize_chunk()
        self._file.flush()

    def close(self) -> None:
        if not self.closed:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _type_of(msg) -> str:
    module = type(msg).__module__.split('.')  # e.g. sensor_msgs.msg._joint_state
    return f'{module[0]}/msg/{type(msg).__name__}'
