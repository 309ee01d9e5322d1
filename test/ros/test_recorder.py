"""ptc record: the file layout (no ROS graph needed) and a real recorder process on DDS."""
import os
import signal
import sys
import time
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parents[1]))
import rosutil  # noqa: E402
from support import JOINT_NAMES  # noqa: E402

from ptc_msgs_py import bag, definitions, topics  # noqa: E402
from ptc_msgs_py.bag_writer import BagWriter, header_stamp_ns, qos_profiles_yaml  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
T0_NS = 1_000_000_000_000          # sim time of the first message: 1000 s (far from wall time)
DT_NS = 2_000_000                  # 500 Hz
JOINTS = list(JOINT_NAMES)
DIAGNOSTICS = [topics.TASK_ERROR, topics.TASK_REFERENCE, topics.SLIDING_SURFACE,
               topics.TASK_INPUT, topics.JOINT_LIMITS, topics.GENERALIZED_TORQUE,
               topics.ACTUATOR_TORQUE, topics.COMPUTE_TIME, topics.WINDOW,
               topics.APPLIED_TORQUE]


def joint_state(i):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(T0_NS + i * DT_NS, 1_000_000_000)
    msg.name = list(JOINTS)
    msg.position = [float(i) + 0.125 * j for j in range(8)]
    msg.velocity = [-float(i)] * 8
    msg.effort = [1e-3 * i] * 8
    return msg


def clock(i):
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(T0_NS + i * DT_NS, 1_000_000_000)
    return msg


# -- file layout, no ROS graph --------------------------------------------------------------

def test_header_stamp_from_cdr():
    from rclpy.serialization import serialize_message
    data = serialize_message(joint_state(7))
    assert header_stamp_ns(data) == T0_NS + 7 * DT_NS
    assert header_stamp_ns(serialize_message(clock(3))) == T0_NS + 3 * DT_NS
    assert header_stamp_ns(b'\x00\x01') is None


def test_qos_yaml_matches_rosbag2():
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    profile = QoSProfile(depth=10)
    profile.deadline = Duration(seconds=9223372036, nanoseconds=854775807)
    text = qos_profiles_yaml([profile])
    assert text.splitlines()[:4] == ['- history: keep_last', '  depth: 10',
                                     '  reliability: reliable', '  durability: volatile']
    assert '  deadline:\n    sec: 9223372036\n    nsec: 854775807' in text
    assert text.endswith('  avoid_ros_namespace_conventions: false')
    parsed = yaml.safe_load(text)
    assert parsed[0]['liveliness'] == 'system_default' and parsed[0]['lifespan'] == {'sec': 0,
                                                                                'nsec': 0}
    assert qos_profiles_yaml([]) == '[]'


def _write_synthetic(path, n, flush_every=None):
    with BagWriter(path, chunk_size=4096) as w:
        w.add_metadata('ptc', {'case': 1})
        for i in range(n):
            w.write_message('/clock', clock(i), T0_NS + i * DT_NS)
            w.write_message('/joint_states', joint_state(i), T0_NS + i * DT_NS + 1000)
            if flush_every and i % flush_every == flush_every - 1:
                w.flush()


def test_bag_writer_layout(tmp_path):
    from mcap.reader import make_reader
    path = tmp_path / 'w.mcap'
    _write_synthetic(path, 200)
    with open(path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
    names = {s.name: s for s in summary.schemas.values()}
    assert names['sensor_msgs/msg/JointState'].encoding == 'ros2msg'
    assert names['sensor_msgs/msg/JointState'].data.decode() == \
        definitions.full_definition('sensor_msgs/msg/JointState')
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
    assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
    assert {ci.compression for ci in summary.chunk_indexes} == {'zstd'}
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    data = bag.read_topics(path)
    js = data['/joint_states']
    assert len(js) == 200
    assert js[5][1] == T0_NS + 5 * DT_NS            # publish time = header stamp
    assert js[5][0] == T0_NS + 5 * DT_NS + 1000     # log time as given
    series = bag.joint_series(js)
    assert series.names == JOINTS
    assert series.position[9, 1] == 9.125 and series.t[1] == pytest.approx(1000.002)
    assert bag.read_metadata(path)['ptc'] == {'case': '1'}
    assert bag.message_counts(path) == {'/clock': 200, '/joint_states': 200}


def test_recover_truncated_file(tmp_path):
    path = tmp_path / 'full.mcap'
    _write_synthetic(path, 300, flush_every=50)
    raw = path.read_bytes()
    previous = -1
    for cut in range(len(raw) // 10, len(raw), len(raw) // 10):
        cut_path = tmp_path / f'cut{cut}.mcap'
        cut_path.write_bytes(raw[:cut])
        assert not bag.has_summary(cut_path)
        with pytest.raises(ValueError):
            bag.read_topics(cut_path)
        got = bag.recover(cut_path).get('/joint_states', [])
        assert [m.position[0] for _, _, m in got] == [float(i) for i in range(len(got))]
        assert len(got) >= previous
        previous = len(got)
        assert bag.read_metadata(cut_path)['ptc'] == {'case': '1'}
    assert previous >= 250
    assert len(bag.read_topics_any(path)['/joint_states']) == 300


# -- a real recorder process ----------------------------------------------------------------

def start_recorder(tmp_path, out, *extra, ignore_sigint=False, name='recorder'):
    args = [sys.executable, '-m', 'ptc_controller.tools.cli', 'record', '-o', str(out),
            '--meta', 'case=3', '--meta', 'controller=stc', *extra]
    if ignore_sigint:  # as a shell script's background job starts it
        args = ['/bin/sh', '-c', 'trap "" INT; exec "$@"', 'sh', *args]
    env = os.environ.copy()
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')]).rstrip(os.pathsep)
    return rosutil.Child(args, tmp_path / f'{name}.log', name=name, env=env, cwd=str(REPO))


def log_of(child):
    return child.log_path.read_text(errors='replace')


@pytest.fixture
def recorder_children():
    started = []
    yield started
    for child in started:
        child.stop()


def wait_recorder_ready(publishers, child):
    rosutil.wait_for(lambda: all(p.get_subscription_count() >= 1 for p in publishers), 30,
                     'the recorder to subscribe', alive=(child,))


WARMUP = -1  # index of warm-up messages: stamp T0 - 2 ms, values -1


def warm_up(out, child, publish_set, names):
    """Publish warm-up messages until the recorder has written one of each topic.

    A publisher sees the recorder's reader (get_subscription_count) before the recorder's
    side has matched the writer; samples sent in that gap are lost for a volatile reader. So
    the counted run starts only once every topic has demonstrably reached the file.
    """
    tries = [0]

    def seen_all():
        publish_set(WARMUP)
        tries[0] += 1
        if tries[0] % 10:
            time.sleep(0.01)
            return False
        got = bag.recover(out) if out.exists() else {}
        return all(got.get(name) for name in names)
    rosutil.wait_for(seen_all, 30, 'warm-up messages on every topic in the file',
                     interval=0.01, alive=(child,))


def counted(entries):
    """Entries of the counted run (warm-up messages have negative values)."""
    return [e for e in entries if e[2].position[0] >= 0]


def pace(start, i, rate=500.0):
    """Sleep until message ``i`` is due (no busy wait: the machine may have 2 cores)."""
    delay = start + i / rate - time.perf_counter()
    if delay > 0:
        time.sleep(delay)


def proc_cpu_seconds(pid):
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


PUBLISHER = r"""
# The 500 Hz publisher of test_record_500hz_all_topics, as its own process (its own DDS
# participant, with the same deep shared-memory profile the recorder uses).
import sys, time
from pathlib import Path
sys.path[:0] = [sys.argv[1], str(Path(sys.argv[1]).parent)]
import test_recorder as tr
import rclpy
from std_msgs.msg import Float64MultiArray
from ptc_msgs_py import topics
signals, n = Path(sys.argv[2]), int(sys.argv[3])
rclpy.init()
node = rclpy.create_node('ptc_test_publisher')
pub = {t.name: node.create_publisher(topics.message_class(t.type), t.name, topics.qos(t))
       for t in [topics.JOINT_STATES, topics.CLOCK, topics.COMMANDS] + tr.DIAGNOSTICS}
def publish_set(i):
    pub['/clock'].publish(tr.clock(i))
    msg = tr.joint_state(i)
    pub['/joint_states'].publish(msg)
    pub['/effort_controller/commands'].publish(Float64MultiArray(data=[float(i)] * 9))
    for t in tr.DIAGNOSTICS:
        pub[t.name].publish(msg)
while not (signals / 'go').exists():       # warm-up until the test has seen every topic
    if all(p.get_subscription_count() for p in pub.values()):
        publish_set(tr.WARMUP)
    time.sleep(0.02)
start = time.perf_counter()
for i in range(n):
    publish_set(i)
    tr.pace(start, i + 1)
rate = n / (time.perf_counter() - start)
(signals / 'done').write_text(f'{rate:.1f}')
while not (signals / 'exit').exists():
    time.sleep(0.02)
node.destroy_node()
rclpy.shutdown()
"""


def test_record_500hz_all_topics(tmp_path, recorder_children):
    """13 topics at 500 Hz (state, clock, command, 10 diagnostics) from another process:
    nothing dropped."""
    n = 1500
    out = tmp_path / 'run.mcap'
    rec = start_recorder(tmp_path, out)
    recorder_children.append(rec)
    script = tmp_path / 'publisher.py'
    script.write_text(PUBLISHER)
    signals = tmp_path / 'signals'
    signals.mkdir()
    env = os.environ.copy()
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')]).rstrip(os.pathsep)
    from ptc_msgs_py import dds_queues as recorder_module
    for var in recorder_module.PROFILE_VARS:
        env.pop(var, None)
    saved = {var: os.environ.pop(var, None) for var in recorder_module.PROFILE_VARS}
    try:   # the deep SHM profile for the publisher's process too (its segment holds the bursts)
        profile = recorder_module.use_deep_dds_queues()
    finally:
        for var, value in saved.items():
            os.environ.pop(var, None)
            if value is not None:
                os.environ[var] = value
    if profile:
        for var in recorder_module.PROFILE_VARS:
            env[var] = profile
    pub = rosutil.Child([sys.executable, str(script), str(Path(__file__).parent), str(signals),
                         str(n)], tmp_path / 'publisher.log', name='publisher', env=env,
                        cwd=str(REPO))
    recorder_children.append(pub)
    names = [t.name for t in [topics.JOINT_STATES, topics.CLOCK, topics.COMMANDS] + DIAGNOSTICS]
    rosutil.wait_for(lambda: out.exists() and all(bag.recover(out).get(name) for name in names),
                     60,
                     'warm-up messages on every topic in the file', interval=0.25,
                     alive=(rec, pub))
    cpu0, wall0 = proc_cpu_seconds(rec.pid), time.perf_counter()
    (signals / 'go').touch()
    rosutil.wait_for(lambda: (signals / 'done').exists(), 60, 'the publisher to finish',
                     interval=0.05, alive=(rec, pub))
    rate = float((signals / 'done').read_text())
    rosutil.wait_for(lambda: len(counted(bag.recover(out, '/joint_states').get(
        '/joint_states', []))) >= n, 10, f'{n} /joint_states flushed to {out}', interval=0.2,
        alive=(rec,))
    cpu = (proc_cpu_seconds(rec.pid) - cpu0) / (time.perf_counter() - wall0)
    print(f'published {n} x 13 topics at {rate:.0f} Hz; recorder CPU {100 * cpu:.0f} %')
    assert rec.stop(signal.SIGINT) == 0, log_of(rec)
    (signals / 'exit').touch()
    rosutil.wait_for(lambda: not pub.alive(), 20, 'the publisher to exit')
    assert pub.stop() == 0, log_of(pub)
    log = log_of(rec)
    assert 'stopped (SIGINT)' in log and '/joint_states: ' in log, log

    from mcap.reader import make_reader
    with open(out, 'rb') as f:
        reader = make_reader(f)
        header, summary = reader.get_header(), reader.get_summary()
    assert header.profile == 'ros2'
    assert summary is not None and summary.statistics is not None
    by_topic = {c.topic: c for c in summary.channels.values()}
    js_channel = by_topic['/joint_states']
    schema = summary.schemas[js_channel.schema_id]
    assert schema.name == 'sensor_msgs/msg/JointState' and schema.encoding == 'ros2msg'
    assert schema.data.decode() == definitions.full_definition('sensor_msgs/msg/JointState')
    assert summary.schemas[by_topic['/effort_controller/commands'].schema_id].name == \
        'std_msgs/msg/Float64MultiArray'
    assert summary.schemas[by_topic['/clock'].schema_id].name == 'rosgraph_msgs/msg/Clock'
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
    offered = yaml.safe_load(js_channel.metadata['offered_qos_profiles'])
    assert offered[0]['reliability'] == 'reliable' and offered[0]['durability'] == 'volatile'
    assert js_channel.metadata['topic_type_hash'].startswith('RIHS01_')
    assert summary.chunk_indexes and all(ci.compression == 'zstd'
                                         for ci in summary.chunk_indexes)
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    stats = summary.statistics.channel_message_counts
    assert sum(stats.values()) == summary.statistics.message_count

    data = bag.read_topics(out)
    for t in [topics.JOINT_STATES] + DIAGNOSTICS:          # every counted message, in order
        got = counted(data[t.name])
        assert [int(m.position[0]) for _, _, m in got] == list(range(n)), t.name
        assert stats[by_topic[t.name].id] == len(data[t.name])
    commands = [m for _, _, m in data['/effort_controller/commands'] if m.data[0] >= 0]
    assert [int(m.data[0]) for m in commands] == list(range(n))
    assert [len(m.data) for m in commands] == [9] * n
    clocks = [pub for _, pub, _ in data['/clock'] if pub >= T0_NS]
    assert clocks == [T0_NS + i * DT_NS for i in range(n)]   # Clock: publish time = its value
    for i, (log_ns, pub_ns, msg) in enumerate(counted(data['/joint_states'])):
        expected = joint_state(i)
        assert list(msg.name) == JOINTS
        assert list(msg.position) == expected.position.tolist()
        assert list(msg.velocity) == expected.velocity.tolist()
        assert list(msg.effort) == expected.effort.tolist()
        stamp = T0_NS + i * DT_NS
        assert pub_ns == stamp                                  # publish time = header stamp
        assert abs(log_ns - stamp) < 200_000_000, (i, log_ns, stamp)  # log time: sim clock
    meta = bag.read_metadata(out)['ptc']
    assert meta['case'] == '3' and meta['controller'] == 'stc' and 'git_revision' in meta


FLUSH_S = 0.25        # --flush-interval of the SIGKILL test [wall s]
DELIVERY_S = 0.05     # allowance for a message still in DDS / the recorder's queue at the kill


def test_sigkill_loses_at_most_the_last_flush_interval(tmp_path, probe, recorder_children):
    """README / recorder.py: a SIGKILL loses at most the last flush interval. Messages at
    500 Hz; SIGKILL mid-run: everything the file had before stays, and every message
    published more than one flush interval (+ the writer's poll + a delivery allowance)
    before the kill is recovered: the loss is bounded by the messages of one flush interval
    at the measured rate, not by a fixed count."""
    from ptc_msgs_py.recorder import WRITER_POLL
    out = tmp_path / 'killed.mcap'
    rec = start_recorder(tmp_path, out, '--topics', '/joint_states', '/clock',
                         '--flush-interval', str(FLUSH_S))
    recorder_children.append(rec)
    pub_js, pub_clock = probe.publisher(topics.JOINT_STATES), probe.publisher(topics.CLOCK)
    wait_recorder_ready([pub_js, pub_clock], rec)

    def publish_set(i):
        pub_clock.publish(clock(i))
        pub_js.publish(joint_state(i))
    warm_up(out, rec, publish_set, ['/joint_states', '/clock'])

    def indices():
        got = counted(bag.recover(out, '/joint_states').get('/joint_states', []))
        return [int(m.position[0]) for _, _, m in got]
    first = 600
    start = time.perf_counter()
    for i in range(first):
        publish_set(i)
        pace(start, i + 1)
    # the first batch reaches the file within a few flush intervals
    rosutil.wait_for(lambda: (indices() or [-1])[-1] >= first - 1, 20,
                     'the first messages flushed', interval=0.1, alive=(rec,))
    flushed = indices()
    assert flushed == list(range(first))                     # nothing dropped at 500 Hz
    published_at = {}
    start = time.perf_counter()
    kill = first + 250                            # 0.5 s (two flush intervals) into the batch
    for i in range(first, first + 350):
        publish_set(i)
        published_at[i] = time.perf_counter()
        if i == kill:
            os.kill(rec.pid, signal.SIGKILL)      # mid-run, by its pid
            killed_at = time.perf_counter()
        pace(start, i - first + 1)
    rec.proc.wait(10)
    assert rec.proc.returncode == -signal.SIGKILL
    assert not bag.has_summary(out)
    recovered = indices()
    assert recovered[:len(flushed)] == flushed               # everything flushed survives
    assert recovered == sorted(recovered) and recovered[-1] <= kill
    assert bag.read_metadata(out)['ptc']['case'] == '3'
    # the bound: one flush interval (+ poll + delivery) of messages before the kill
    rate = (kill - first) / (published_at[kill] - published_at[first])
    window = FLUSH_S + WRITER_POLL + DELIVERY_S
    due = [i for i, t in published_at.items() if t < killed_at - window]
    lost = kill - recovered[-1]
    print(f'SIGKILL at {rate:.0f} Hz: lost the last {lost} messages '
          f'({lost / rate * 1e3:.0f} ms; bound {window * 1e3:.0f} ms = '
          f'{rate * window:.0f} messages); first batch: {len(flushed)} of {first} on disk')
    assert due and recovered[-1] >= max(due), (lost, rate)
    assert set(range(recovered[0], recovered[-1] + 1)) <= set(recovered)   # no gaps either


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_background_start_stops_cleanly(tmp_path, probe, recorder_children, sig):
    """Started with SIGINT ignored (a script's background job), still closes on SIGINT/TERM."""
    out = tmp_path / 'bg.mcap'
    rec = start_recorder(tmp_path, out, '--topics', '/joint_states', ignore_sigint=True)
    recorder_children.append(rec)
    pub = probe.publisher(topics.JOINT_STATES)
    wait_recorder_ready([pub], rec)
    warm_up(out, rec, lambda i: pub.publish(joint_state(i)), ['/joint_states'])
    for i in range(50):
        pub.publish(joint_state(i))
    rosutil.wait_for(lambda: len(counted(bag.recover(out).get('/joint_states', []))) >= 50, 20,
                     '50 messages flushed', interval=0.1, alive=(rec,))
    assert rec.stop(sig) == 0, log_of(rec)
    assert bag.has_summary(out)
    assert len(counted(bag.read_topics(out)['/joint_states'])) == 50
    assert f'stopped ({signal.Signals(sig).name})' in log_of(rec)


def test_deep_dds_queue_profile(monkeypatch, tmp_path):
    from ptc_msgs_py import dds_queues
    monkeypatch.setattr('tempfile.gettempdir', lambda: str(tmp_path))
    for var in dds_queues.PROFILE_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    path = dds_queues.use_deep_dds_queues()
    assert path and Path(path).parent == tmp_path
    text = Path(path).read_text()
    assert f'<port_queue_capacity>{dds_queues.SHM_PORT_QUEUE}</port_queue_capacity>' in text
    import xml.etree.ElementTree as ET
    ET.fromstring(text)  # well-formed
    assert all(os.environ[var] == path for var in dds_queues.PROFILE_VARS)
    # a user's own profile, or another RMW, is left alone
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/elsewhere.xml')
    assert dds_queues.use_deep_dds_queues() is None
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE')
    monkeypatch.delenv('FASTDDS_DEFAULT_PROFILES_FILE')
    monkeypatch.setenv('RMW_IMPLEMENTATION', 'rmw_cyclonedds_cpp')
    assert dds_queues.use_deep_dds_queues() is None
