"""Reading ptc recordings (MCAP, rosbag2 layout) without a ROS graph.

- :func:`read_topics` — the indexed reader (needs the summary a clean close writes);
- :func:`recover` — a sequential, non-indexed reader for files cut short (recorder killed): it
  returns every message in the chunks that reached the file and stops quietly at the cut;
- :func:`read_topics_any` — the indexed reader, falling back to :func:`recover`;
- :func:`joint_series` — a JointState topic (the ptc named-vector diagnostics too) as numpy
  arrays ``t, names, position, velocity, effort``.

Messages are decoded with mcap_ros2's dynamic decoder from the schema text in the file, so no
ROS message packages are needed to read a recording.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

Entry = tuple  # (log_time_ns, publish_time_ns, decoded message)


def _wanted(topics):
    return None if topics is None else set([topics] if isinstance(topics, str) else topics)


def read_topics(path, topics: Iterable[str] | str | None = None) -> dict[str, list[Entry]]:
    """topic -> [(log_time_ns, publish_time_ns, decoded msg)] in log-time order (indexed read)."""
    # deferred: mcap only when a file is read (pure tools import this module)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    wanted = _wanted(topics)
    out: dict[str, list[Entry]] = {}
    if not has_summary(path):
        raise ValueError(f'{path}: no summary (recording not closed?) - use bag.recover()')
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=None if wanted is None else sorted(wanted), log_time_order=True):
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, decoded))
    return out


def recover(path, topics: Iterable[str] | str | None = None) -> dict[str, list[Entry]]:
    """Like :func:`read_topics`, for files without summary/footer (e.g. after SIGKILL).

    Reads records sequentially (chunks decompressed as they come) and stops at the first
    record that is cut off or corrupt; messages are returned in file order.
    """
    # deferred: mcap only when a file is read (pure tools import this module)
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory
    wanted = _wanted(topics)
    factory = DecoderFactory()
    schemas, channels, decoders = {}, {}, {}
    out: dict[str, list[Entry]] = {}
    with open(path, 'rb') as f:
        records = StreamReader(f, skip_magic=False).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception:  # EndOfFile, struct.error, zstd/lz4 errors at the cut
                break
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None or (wanted is not None and channel.topic not in wanted):
                    continue
                decoder = decoders.get(channel.id)
                if decoder is None:
                    decoder = factory.decoder_for(channel.message_encoding,
                                                  schemas.get(channel.schema_id))
                    decoders[channel.id] = decoder
                out.setdefault(channel.topic, []).append(
                    (record.log_time, record.publish_time, decoder(record.data)))
    return out


def has_summary(path) -> bool:
    """True when the file ends with a footer pointing at a summary (closed cleanly)."""
    path = Path(path)
    size = path.stat().st_size
    if size < 8 + 29:
        return False
    with open(path, 'rb') as f:
        f.seek(size - 8 - 29)
        tail = f.read()
    if tail[-8:] != b'\x89MCAP0\r\n' or tail[0] != 0x02:  # footer opcode
        return False
    summary_start = struct.unpack_from('<Q', tail, 9)[0]
    return summary_start != 0


def read_topics_any(path, topics=None) -> dict[str, list[Entry]]:
    """Indexed read of a clean file, sequential recovery of a cut one."""
    return read_topics(path, topics) if has_summary(path) else recover(path, topics)


def read_metadata(path) -> dict[str, dict[str, str]]:
    """Metadata records by name (e.g. ``read_metadata(p)['ptc']['git_revision']``)."""
    out = {}
    if has_summary(path):
        # deferred: mcap only when a file is read (pure tools import this module)
        from mcap.reader import make_reader
        with open(path, 'rb') as f:
            for record in make_reader(f).iter_metadata():
                out[record.name] = dict(record.metadata)
        return out
    # deferred: mcap only when a file is read (pure tools import this module)
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader
    with open(path, 'rb') as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Metadata):
                    out[record.name] = dict(record.metadata)
        except Exception:
            pass
    return out


def message_counts(path) -> dict[str, int]:
    """Messages per topic from the summary statistics (clean files only)."""
    # deferred: mcap only when a file is read (pure tools import this module)
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError(f'{path}: no summary statistics')
    return {summary.channels[cid].topic: n
            for cid, n in summary.statistics.channel_message_counts.items()}


# -- JointState-shaped topics as arrays ---------------------------------------------------

@dataclass
class JointSeries:
    """One JointState topic as arrays; rows = messages, columns = ``names``.

    ``t`` is the header stamp [s] (sim time); ``log_t`` the receive time [s] on the recorder's
    clock. Missing entries (a message with an empty or short array, or without a name) are NaN.
    """
    t: np.ndarray
    log_t: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def __len__(self):
        return len(self.t)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def column(self, name: str, field: str = 'position') -> np.ndarray:
        return getattr(self, field)[:, self.index(name)]

    def value_at(self, name: str, field: str = 'position', default=np.nan):
        """Last finite value of a column (e.g. the latest t_i of /ptc/window)."""
        if name not in self.names or not len(self):
            return default
        col = self.column(name, field)
        finite = col[np.isfinite(col)]
        return finite[-1] if len(finite) else default


def _stamp_s(msg) -> float:
    stamp = msg.header.stamp
    return stamp.sec + stamp.nanosec * 1e-9


def joint_series(entries: list[Entry] | None, names: list[str] | None = None) -> JointSeries:
    """``entries`` of a JointState topic (from :func:`read_topics`) -> :class:`JointSeries`.

    ``names`` fixes the columns (default: the names of the first message, then any new ones in
    order of appearance). Columns are matched by name, so messages may order names differently.
    """
    entries = entries or []
    if names is None:
        names, seen = [], set()
        for _, _, msg in entries:
            for n in msg.name:
                if n not in seen:
                    seen.add(n)
                    names.append(n)
    names = list(names)
    column = {n: i for i, n in enumerate(names)}
    k, m = len(entries), len(names)
    arrays = {f: np.full((k, m), np.nan) for f in ('position', 'velocity', 'effort')}
    t, log_t = np.empty(k), np.empty(k)
    for row, (log_ns, _pub_ns, msg) in enumerate(entries):
        t[row] = _stamp_s(msg)
        log_t[row] = log_ns * 1e-9
        msg_names = list(msg.name)
        if msg_names == names:
            for f, arr in arrays.items():
                vals = getattr(msg, f)
                if len(vals) == m:
                    arr[row] = vals
                elif len(vals):
                    arr[row, :len(vals)] = vals[:m]
            continue
        cols = [column.get(n, -1) for n in msg_names]
        for f, arr in arrays.items():
            vals = getattr(msg, f)
            for j, c in enumerate(cols[:len(vals)]):
                if c >= 0:
                    arr[row, c] = vals[j]
    return JointSeries(t, log_t, names, arrays['position'], arrays['velocity'], arrays['effort'])


def topic_series(data: dict[str, list[Entry]], topic: str, names=None) -> JointSeries:
    """``joint_series`` of ``data[topic]`` (empty series when the topic is absent)."""
    return joint_series(data.get(topic, []), names)


def read_joint_series(path, topic: str, names=None) -> JointSeries:
    return joint_series(read_topics_any(path, [topic]).get(topic, []), names)


def decoded_to_dict(msg) -> Any:
    """A decoded mcap_ros2 message as plain dicts/lists (for printing and JSON)."""
    slots = getattr(msg, '__slots__', None)
    if slots:
        return {s: decoded_to_dict(getattr(msg, s)) for s in slots}
    if isinstance(msg, (list, tuple)):
        return [decoded_to_dict(v) for v in msg]
    return msg
