"""``ptc record``: record ptc topics to an MCAP file in rosbag2's layout.

File layout (what ``ros2 bag record -s mcap`` writes, so ``ros2 bag info/play``, Foxglove and
the ``mcap`` CLI read it):
- profile ``ros2``; one Schema per type, encoding ``ros2msg``, name ``pkg/msg/Name``, data = the
  full definition with its dependencies (:mod:`ptc_msgs_py.definitions`);
- one Channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (the QoS the
  discovered publishers offer, rosbag2's YAML) and ``topic_type_hash`` (RIHS01_...);
- messages = the serialized CDR bytes exactly as received (raw subscriptions, no
  deserialization); log time = receive time on the **sim clock** (the node runs with
  ``use_sim_time``, like ``ros2 bag record --use-sim-time``; 0 before the first /clock);
  publish time = the header stamp for types whose payload starts with a stamp
  (std_msgs/Header or builtin_interfaces/Time first), else the log time;
- zstd-compressed chunks of at most ``--chunk-size`` bytes (256 KiB) with message indexes, a
  summary (schemas, channels, statistics, chunk and metadata indexes) written on close;
- a Metadata record ``ptc`` with ``--meta key=value`` settings and ``git_revision``;
- ``/tf`` and ``/tf_static`` (tf2_msgs/msg/TFMessage), which no node publishes: computed here
  from the recorded /joint_states (:mod:`ptc_msgs_py.tf_record`), off with ``--no-tf``.
The file writer is :mod:`ptc_msgs_py.bag_writer`, the DDS queue profile
:mod:`ptc_msgs_py.dds_queues`.

Crash safety: a chunk is written to the file as soon as it is full (at 500 Hz x 13 topics,
~2.3 MB/s, that is every ~0.1 s), and at least every ``--flush-interval`` wall seconds (0.5 s)
the open chunk is closed and the file flushed to the OS, so a SIGKILL loses at most the last
flush interval. After a SIGKILL the file has no summary, but everything up to the last flush reads
back with :func:`ptc_msgs_py.bag.recover`.

Throughput: the ROS callbacks only stamp and queue the raw bytes (one deque append); a writer
thread builds chunks, compresses (zstd releases the GIL) and writes. Subscriptions keep a deep
history (``--depth``, 1000) so that a burst never overwrites samples the writer has not taken.
Its DDS participant gets a deep shared-memory receive queue (16384 messages instead of 512,
see :func:`use_deep_dds_queues`): without it, a recorder starved of CPU for ~100 ms on a loaded
2-core machine lost whole bursts that the publishers' KEEP_LAST 10 history cannot resend.
SIGINT / SIGTERM stop it: the queue is drained, the summary written, the per-topic counts logged,
exit code 0.
"""
from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import threading
import time
from pathlib import Path
from dataclasses import replace

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ptc_controller.core.paths import ensure_ament_prefix
from ptc_msgs_py import definitions, topics
from ptc_msgs_py.bag_writer import (CHUNK_SIZE, COMPRESSION, BagWriter, header_stamp_ns,
                                    qos_profiles_yaml)
from ptc_msgs_py.dds_queues import use_deep_dds_queues
from ptc_msgs_py.rosnode import StopFlag, non_ros_args, ros_context

FLUSH_INTERVAL = 0.5         # wall seconds: the open chunk is written at least this often
SUBSCRIPTION_DEPTH = 1000    # recorder-side history depth for volatile topics
SPIN_TIMEOUT = 0.1          # wall seconds per executor wait (how fast a signal is seen)
WRITER_POLL = 0.005          # wall seconds the writer thread sleeps when the queue is empty


# -- the ROS node ---------------------------------------------------------------------------

class _TopicState:
    __slots__ = ('name', 'type', 'stamped', 'received', 'written', 'channel_id')

    def __init__(self, name, type_name):
        self.name, self.type = name, type_name
        self.stamped = definitions.starts_with_stamp(type_name)
        self.received = 0
        self.written = 0
        self.channel_id = None


class Recorder:
    """Subscriptions (raw) on ``node`` feeding a writer thread that writes ``writer``."""

    def __init__(self, node, writer: BagWriter, topic_list, *, depth=SUBSCRIPTION_DEPTH,
                 flush_interval=FLUSH_INTERVAL, tf=True):
        self.node, self.writer = node, writer
        self.tf = _tf_channels(node, writer) if tf else None
        self._tf_source = node.resolve_topic_name(topics.JOINT_STATES.relative)
        self.flush_interval = flush_interval
        self.flushes = 0
        self._queue = collections.deque()
        self._stop = threading.Event()
        self.states: dict[str, _TopicState] = {}
        get_now = node.get_clock().handle.get_now   # sim clock (use_sim_time), no Time object
        for topic in topic_list:
            for name in (topic.type,):
                definitions.full_definition(name)  # fail early on a type without definition
            # channels carry the resolved name (/robot1/joint_states under -r __ns:=/robot1),
            # like ros2 bag record; the graph queries below need that name too
            state = _TopicState(node.resolve_topic_name(topic.name), topic.type)
            self.states[state.name] = state
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=1 if topic.transient_local else depth,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=(DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local
                            else DurabilityPolicy.VOLATILE))
            node.create_subscription(topics.message_class(topic.type), topic.name,
                                     self._callback(state, get_now), qos, raw=True)
        self._thread = threading.Thread(target=self._run, name='ptc-record-writer', daemon=True)
        self._thread.start()

    def _callback(self, state, get_now):
        append = self._queue.append

        def on_message(data, state=state):
            state.received += 1
            append((state, get_now().nanoseconds, data))
        return on_message

    # writer thread
    def _register(self, state: _TopicState) -> int:
        offered, type_hash = [], ''
        try:
            infos = self.node.get_publishers_info_by_topic(state.name)
            offered = [info.qos_profile for info in infos]
            hashes = {str(info.topic_type_hash) for info in infos} - {'INVALID'}
            type_hash = sorted(hashes)[0] if hashes else ''
        except Exception as exc:  # graph query failing must not lose data
            self.node.get_logger().warning(f'publisher info of {state.name}: {exc}')
        state.channel_id = self.writer.channel(state.name, state.type,
                                               qos_profiles_yaml(offered), type_hash)
        return state.channel_id

    def _drain(self) -> int:
        queue, writer, n = self._queue, self.writer, 0
        while queue:
            state, log_time, data = queue.popleft()
            channel_id = state.channel_id or self._register(state)
            if data is None:  # registration request only
                continue
            publish_time = log_time
            if state.stamped:
                stamp = header_stamp_ns(data)
                if stamp is not None:
                    publish_time = stamp
            state.written += 1
            writer.write(channel_id, log_time, data, publish_time, state.written)
            if self.tf is not None and state.name == self._tf_source:
                self.tf.on_joint_state(log_time, data)
            n += 1
        return n

    def _run(self):
        next_flush = time.monotonic() + self.flush_interval
        while True:
            stopping = self._stop.is_set()
            self._drain()
            if stopping:
                return
            now = time.monotonic()
            if now >= next_flush:
                self.writer.flush()
                self.flushes += 1
                next_flush = now + self.flush_interval
            if not self._queue:
                time.sleep(WRITER_POLL)

    def finish(self):
        """Stop the writer thread after draining; register silent topics that have publishers."""
        self._stop.set()
        self._thread.join()
        self._drain()
        self.writer.close()

    def register_silent_topics(self):
        """Channels for topics that have publishers but sent nothing (rosbag2 lists them too).

        Called while the node is still up (graph queries), before :meth:`finish`.
        """
        self._silent = [s for s in self.states.values() if s.channel_id is None]
        for state in self._silent:
            try:
                if self.node.count_publishers(state.name):
                    self._queue.append((state, None, None))
            except Exception:
                pass

    def counts(self) -> dict[str, tuple[int, int]]:
        return {name: (s.received, s.written) for name, s in self.states.items()}


def _tf_channels(node, writer):
    """/tf and /tf_static named like the node's other topics (``tf`` resolved in its
    namespace, as robot_state_publisher's are)."""
    # deferred: Pinocchio and the model only when tf is recorded
    from ptc_controller.core.model import RobotModel
    from ptc_msgs_py.link_tf import LinkTree
    from ptc_msgs_py.tf_record import TfChannels
    return TfChannels(writer, LinkTree(RobotModel().model), node.resolve_topic_name('tf'),
                      node.resolve_topic_name('tf_static'))


# -- command line ---------------------------------------------------------------------------

def git_revision() -> str:
    """``git describe --always --dirty`` of the code being run (or of the cwd), '' if none."""
    for where in (Path(__file__).resolve().parent, Path.cwd()):
        try:
            out = subprocess.run(['git', '-C', str(where), 'describe', '--always', '--dirty',
                                  '--abbrev=12'], capture_output=True, text=True, timeout=5)
        except (OSError, subprocess.SubprocessError):
            return ''
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    return ''


def parse_meta(items) -> dict[str, str]:
    meta = {}
    for item in items or ():
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise argparse.ArgumentTypeError(f'--meta expects key=value, got {item!r}')
        meta[key] = value
    return meta


def resolve_topics(names) -> list[topics.Topic]:
    """Topic names (or ``name:pkg/msg/Type`` for topics outside the table) -> Topic list,
    each named as it is to be subscribed: the table's topics by default relative (the
    recorder's namespace applies, as for the nodes), a given name as given (absolute stays
    absolute; ``joint_states`` and ``/joint_states`` both find the table's type)."""
    if not names:
        return [replace(t, name=t.relative) for t in topics.ALL]
    out = []
    for name in names:
        if ':' in name:
            topic_name, type_name = name.split(':', 1)
            out.append(topics.Topic(topic_name, type_name))
        elif '/' + name.lstrip('/') in topics.BY_NAME:
            out.append(replace(topics.BY_NAME['/' + name.lstrip('/')], name=name))
        else:
            raise SystemExit(f'ptc record: unknown topic {name!r}; known: '
                             f'{", ".join(topics.BY_NAME)} (or give NAME:pkg/msg/Type)')
    return out


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='ptc record', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('-o', '--output', required=True, help='the .mcap file to write')
    ap.add_argument('--topics', nargs='+', metavar='TOPIC',
                    help='topics to record (default: every ptc topic); NAME:pkg/msg/Type '
                         'for a topic outside the ptc table')
    ap.add_argument('--meta', action='append', default=[], metavar='KEY=VALUE',
                    help="a run setting stored in the 'ptc' metadata record (repeatable)")
    ap.add_argument('--chunk-size', type=int, default=CHUNK_SIZE,
                    help=f'uncompressed bytes per chunk (default {CHUNK_SIZE})')
    ap.add_argument('--flush-interval', type=float, default=FLUSH_INTERVAL,
                    help=f'wall seconds between forced chunk writes (default {FLUSH_INTERVAL})')
    ap.add_argument('--compression', choices=sorted(COMPRESSION), default='zstd')
    ap.add_argument('--depth', type=int, default=SUBSCRIPTION_DEPTH,
                    help='subscription history depth (default %(default)s)')
    ap.add_argument('--executor', choices=('events', 'single'), default='events',
                    help="rclpy executor: the C++ events executor (fast) or the "
                         "SingleThreadedExecutor")
    ap.add_argument('--no-tf', dest='tf', action='store_false',
                    help='do not write /tf and /tf_static (computed from /joint_states)')
    ap.add_argument('--no-sim-time', dest='sim_time', action='store_false',
                    help='log times on the system clock instead of /clock')
    ap.add_argument('--default-dds-queues', dest='deep_queues', action='store_false',
                    help="keep Fast DDS's default shared-memory receive queue (512 messages) "
                         'instead of a 16384-message one')
    return ap.parse_args(non_ros_args(argv))


def _make_executor(kind, context):
    if kind == 'events':
        try:
            # deferred: rclpy.experimental may be missing; then the single-threaded one
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:
            pass
    return SingleThreadedExecutor(context=context)


def main(argv=None) -> int:
    ensure_ament_prefix()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    meta = parse_meta(args.meta)
    topic_list = resolve_topics(args.topics)

    profile = use_deep_dds_queues() if args.deep_queues else None
    stop = StopFlag().install()

    wall_start, cpu_start = time.monotonic(), time.process_time()
    writer = BagWriter(args.output, chunk_size=args.chunk_size, compression=args.compression)
    settings = dict(meta)
    settings.setdefault('git_revision', git_revision())
    settings.setdefault('recorder_flush_interval_s', str(args.flush_interval))
    settings.setdefault('recorder_chunk_size', str(args.chunk_size))
    writer.add_metadata('ptc', settings)

    overrides = [Parameter('use_sim_time', Parameter.Type.BOOL, bool(args.sim_time))]
    with ros_context('ptc_record', args=['ptc_record'] + argv,
                     parameter_overrides=overrides) as node:
        log = node.get_logger()
        recorder = Recorder(node, writer, topic_list, depth=args.depth,
                            flush_interval=args.flush_interval, tf=args.tf)
        executor = _make_executor(args.executor, node.context)
        executor.add_node(node)
        log.info(f'ptc record: {len(topic_list)} topics -> {args.output} '
                 f'({type(executor).__name__}, {"sim" if args.sim_time else "system"} time, '
                 f'chunk {args.chunk_size} B, flush every {args.flush_interval} s'
                 + (f', DDS profile {profile}' if profile else '') + ')')
        # Spin in the main thread, one bounded wait at a time: the signal handler runs here,
        # and shutting the executor down from another thread while it spins is not reliable
        # (the events executor hangs in shutdown()).
        try:
            while not stop:
                executor.spin_once(timeout_sec=SPIN_TIMEOUT)
        except ExternalShutdownException:
            pass
        recorder.register_silent_topics()
        executor.shutdown(timeout_sec=2.0)
        recorder.finish()
        wall, cpu = time.monotonic() - wall_start, time.process_time() - cpu_start
        counts = recorder.counts()
        total = sum(w for _, w in counts.values())
        log.info(f'ptc record: stopped ({stop.signal_name or "executor"}); wrote {total} '
                 f'messages to {args.output} in {wall:.1f} s, {recorder.flushes} flushes, '
                 f'CPU {cpu:.2f} s ({100 * cpu / max(wall, 1e-9):.0f} %)')
        for name, (received, written) in counts.items():
            if received:
                log.info(f'  {name}: {written} recorded'
                         + ('' if received == written else f' of {received} received'))
        if recorder.tf is not None:
            log.info(f'  tf: {recorder.tf.written} /tf messages from /joint_states'
                     + (f', {recorder.tf.errors} joint states without every joint'
                        if recorder.tf.errors else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
