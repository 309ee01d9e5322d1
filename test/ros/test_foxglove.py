"""``ptc foxglove`` live: a real WebSocket client (subprotocol ``foxglove.sdk.v1``, the one the
foxglove-sdk server offers) on localhost during a lockstep sim + controller run. It decodes
/joint_states and the transforms with the schemas the server advertises, checks every
transform against Pinocchio, sees channels follow their publishers (and the ROS reads follow
the clients), and bad clients change nothing for the server or the stack. Then ``ptc demo
--live`` until Ctrl-C, its recording read by Foxglove's own decoders (test/js, node) against
the Python reader, and one short segment of ``ptc bench perf``'s section 7."""
import contextlib
import json
import os
import re
import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1]))
from rosutil import PTC, Child, Scenario, Stack, wait_for  # noqa: E402
from ptc_controller.tools.stack import START_TIMEOUT_S  # noqa: E402
from support import JOINT_NAMES  # noqa: E402
from test_tf import as_transforms, assert_matches_pinocchio  # noqa: E402

from ptc_controller.core import cases  # noqa: E402
from ptc_msgs_py import definitions, tf_cdr  # noqa: E402
from ptc_msgs_py import topics as T  # noqa: E402
from ptc_msgs_py.foxglove_bridge import (READY_LINE, exposure_warning, is_loopback,  # noqa: E402
                                         parse_args)

import websockets.sync.client as websockets_sync  # noqa: E402
SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01          # server binary opcode (ws-protocol spec)
TIMEOUT = 60.0


class Client:
    """A minimal Foxglove WebSocket protocol client (ws-protocol spec: JSON text ops,
    binary messageData = opcode u8, subscription id u32, timestamp u64, payload; LE)."""

    def __init__(self, ws):
        self.ws = ws
        self.channels, self.by_topic = {}, {}
        self.wanted = {}             # topic -> the channel id subscribed to
        self.unadvertised, self.status = [], []
        self.subscriptions, self.received = {}, {}
        self.server_info = json.loads(self.ws.recv(timeout=TIMEOUT))

    def pump(self, until, timeout=TIMEOUT, what='the server'):
        """Handle incoming frames until ``until()`` is true."""
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f'timed out waiting for {what}')
            try:
                frame = self.ws.recv(timeout=min(left, 1.0))
            except TimeoutError:
                continue
            self._handle(frame)

    def _handle(self, frame):
        if isinstance(frame, bytes):
            if frame[0] == MESSAGE_DATA:
                sub, stamp = struct.unpack_from('<IQ', frame, 1)
                self.received[self.subscriptions[sub]].append((stamp, frame[13:]))
            return
        op = json.loads(frame)
        if op['op'] == 'advertise':
            for c in op['channels']:
                self.channels[c['id']] = c
                self.by_topic[c['topic']] = c
                if self.wanted.get(c['topic'], c['id']) != c['id']:
                    # re-advertised under a new id (its publisher was missed by one graph
                    # poll): subscribe again, as Foxglove's app does; seen once in CI
                    self._send_subscriptions([c['topic']])
        elif op['op'] == 'unadvertise':
            for cid in op['channelIds']:
                self.unadvertised.append(self.channels.pop(cid)['topic'])
                self.by_topic = {c['topic']: c for c in self.channels.values()}
        elif op['op'] == 'status':
            self.status.append(op)

    def subscribe(self, *topic_names):
        self.pump(lambda: all(t in self.by_topic for t in topic_names), what=str(topic_names))
        self._send_subscriptions(topic_names)

    def _send_subscriptions(self, topic_names):
        subs = []
        for name in topic_names:
            sub = len(self.subscriptions) + 1
            self.subscriptions[sub] = name
            self.received.setdefault(name, [])
            self.wanted[name] = self.by_topic[name]['id']
            subs.append({'id': sub, 'channelId': self.by_topic[name]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def decoder(self, topic):
        """mcap_ros2's dynamic decoder built from the advertised schema text alone."""
        from mcap_ros2._dynamic import generate_dynamic  # deferred: only where decoding
        c = self.by_topic[topic]
        assert (c['encoding'], c['schemaEncoding']) == ('cdr', 'ros2msg')
        return generate_dynamic(c['schemaName'], c['schema'])[c['schemaName']]



@contextlib.contextmanager
def connected(port):
    """A :class:`Client` on ``ws://127.0.0.1:port``, closed on exit."""
    with websockets_sync.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                 max_size=None, open_timeout=TIMEOUT) as ws:
        yield Client(ws)


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """sim + controller (lockstep, no recorder) reaching Table 1's goal, and ptc foxglove on
    a free localhost port; yields (stack, port, server child)."""
    out = tmp_path_factory.mktemp('foxglove') / 'live.mcap'
    with pytest.MonkeyPatch.context() as mp:
        # the stack isolates itself on a fresh domain; the rest of the session keeps its own
        mp.setenv('ROS_DOMAIN_ID', os.environ['ROS_DOMAIN_ID'])
        yield from _live_stack(out)


def _live_stack(out):
    stack = Stack(Scenario(out=out, recorder=False), watch=(T.JOINT_STATES, T.COMMANDS),
                  probe_name='ptc_foxglove_test')
    server = None
    try:
        stack.start()
        server = Child([PTC, 'foxglove', '--port', '0'], stack.logs / 'foxglove.log',
                       name='foxglove')
        pattern = re.escape(READY_LINE).replace(r'\{host\}', '127.0.0.1').replace(
            r'\{port\}', r'(\d+)')
        port = wait_for(lambda: (m := re.search(pattern, server.log())) and int(m.group(1)),
                        TIMEOUT, 'ptc foxglove to listen', alive=[server, *stack.alive()])
        stack.send_goal(*cases.goal(), timeout=START_TIMEOUT_S)   # the planner, loaded host
        yield stack, port, server
    finally:
        codes = {'foxglove': server.stop()} if server else {}
        codes.update(stack.stop())
    assert codes == {'foxglove': 0, 'sim': 0, 'controller': 0}, codes


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def test_live_joint_states_and_transforms_match_pinocchio(live):
    from ptc_controller.core.model import RobotModel
    _, port, _ = live
    with connected(port) as client:
        client.subscribe(T.JOINT_STATES.name, '/tf', '/tf_static', T.ROBOT_DESCRIPTION.name)
        client.pump(lambda: len(client.received['/tf']) >= 20
                    and client.received['/tf_static'] and client.received['/robot_description'],
                    what='20 /tf, /tf_static and /robot_description')
    for topic, type_name in ((T.JOINT_STATES.name, T.JOINT_STATES.type),
                             ('/tf', tf_cdr.TYPE), ('/tf_static', tf_cdr.TYPE)):
        c = client.by_topic[topic]
        assert c['schemaName'] == type_name
        assert c['schema'] == definitions.full_definition(type_name)
    urdf = client.decoder('/robot_description')(client.received['/robot_description'][0][1])
    assert urdf.data.startswith('<?xml') and '<robot' in urdf.data
    decode_state, decode_tf = client.decoder('/joint_states'), client.decoder('/tf')
    states = {}
    for log_time, data in client.received['/joint_states']:
        msg = decode_state(data)
        # timestamps on the sim clock (the latest /clock), like a recording's log times
        assert abs(log_time - stamp_ns(msg.header)) < 500_000_000
        assert list(msg.name[:8]) == list(JOINT_NAMES)
        assert np.all(np.isfinite(msg.position)) and len(msg.position) >= 8
        states.setdefault(stamp_ns(msg.header), msg)
    qs = np.array([s.position[:8] for s in states.values()])
    assert np.ptp(qs[:, 3:], axis=0).max() > 1e-4        # the arm moves during the reach
    static = as_transforms(decode_tf(client.received['/tf_static'][0][1]))
    model = RobotModel()
    checked = 0
    for log_time, data in client.received['/tf']:
        msg = decode_tf(data)
        stamp = stamp_ns(msg.transforms[0].header)
        if stamp not in states:          # its state came before this client subscribed
            continue
        q = np.array(states[stamp].position[:8])
        assert_matches_pinocchio(model, as_transforms(msg) + static, q)
        checked += 1
    assert checked >= 15


def test_channels_appear_and_disappear_with_their_publishers(live):
    from std_msgs.msg import String
    stack, port, _ = live
    topic = '/ptc_foxglove_test/appearing'
    with connected(port) as client:
        pub = stack.probe.node.create_publisher(String, topic, 10)
        client.pump(lambda: topic in client.by_topic, what=f'{topic} advertised')
        assert client.by_topic[topic]['schemaName'] == 'std_msgs/msg/String'
        stack.probe.node.destroy_publisher(pub)
        client.pump(lambda: topic in client.unadvertised, what=f'{topic} unadvertised')


def test_the_server_reads_a_topic_only_while_a_client_wants_it(live):
    """No client: no reader of the bridge on /joint_states; a client on /tf: one (the
    transforms are computed from it); gone again with the client."""
    stack, port, _ = live
    node = stack.probe.node

    def bridge_readers():
        return [i for i in node.get_subscriptions_info_by_topic(T.JOINT_STATES.name)
                if i.node_name == 'ptc_foxglove']
    wait_for(lambda: not bridge_readers(), TIMEOUT, 'no reader of the idle server')
    with connected(port) as client:
        client.subscribe('/tf')
        client.pump(lambda: len(client.received['/tf']) >= 3, what='/tf')
        assert len(bridge_readers()) == 1
    wait_for(lambda: not bridge_readers(), TIMEOUT, 'the reader gone with the client')


def commands_answered(stack):
    return stack.probe.count(T.COMMANDS.name)


def raw_handshake(port):
    """A TCP socket that has done the WebSocket opening handshake by hand."""
    s = socket.create_connection(('127.0.0.1', port), timeout=TIMEOUT)
    s.sendall(('GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n'
               'Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
               f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n')
              .encode())
    reply = s.recv(4096)
    assert reply.startswith(b'HTTP/1.1 101'), reply[:200]
    return s


def bad_clients(port):
    """Unknown channels, garbage frames, a frame cut off mid-way, a non-WebSocket peer, a
    subscriber that vanishes while data flows."""
    with connected(port) as c:
        c.ws.send(json.dumps({'op': 'subscribe',
                              'subscriptions': [{'id': 1, 'channelId': 987654}]}))
        c.ws.send(json.dumps({'op': 'unsubscribe', 'subscriptionIds': [424242]}))
        c.ws.send(json.dumps({'op': 'no-such-op'}))
        c.ws.send('{not json')
        c.ws.send(b'\xff\x00garbage')
        c.pump(lambda: len(c.status) >= 3, what='status answers to bad requests')
        statuses = c.status
    s = raw_handshake(port)           # masked binary frame announcing 1000 bytes, 10 sent
    s.sendall(bytes([0x82, 0x80 | 126]) + struct.pack('>H', 1000) + b'\x01\x02\x03\x04'
              + b'0123456789')
    s.close()
    s = socket.create_connection(('127.0.0.1', port), timeout=TIMEOUT)
    s.sendall(b'\x16\x03\x01 not http at all\r\n\r\n')
    s.close()
    with connected(port) as c:        # subscribes to everything, then drops the TCP link
        c.pump(lambda: T.JOINT_STATES.name in c.by_topic, what='the channels')
        c.subscribe(*c.by_topic)
        c.pump(lambda: sum(map(len, c.received.values())) > 50, what='data to the dropped client')
        c.ws.socket.shutdown(socket.SHUT_RDWR)
        c.ws.socket.close()
    return statuses


def test_bad_clients_change_nothing(live):
    stack, port, server = live
    before = commands_answered(stack)
    statuses = bad_clients(port)
    assert any('987654' in s['message'] for s in statuses), statuses
    assert server.alive()
    with connected(port) as good:    # the server still serves, the stack still runs
        good.subscribe(T.JOINT_STATES.name)
        good.pump(lambda: len(good.received[T.JOINT_STATES.name]) >= 10,
                  what='joint states after the bad clients')
    wait_for(lambda: commands_answered(stack) > before + 100, TIMEOUT,
             'the controller to keep answering states', alive=stack.alive())
    stack.check_alive()


def test_a_taken_port_is_a_clear_error(live):
    import subprocess
    _, port, server = live
    proc = subprocess.run([PTC, 'foxglove', '--port', str(port)], capture_output=True,
                          text=True, timeout=TIMEOUT)
    assert proc.returncode == 1
    assert f'cannot serve on 127.0.0.1:{port}' in proc.stderr and 'in use' in proc.stderr
    assert server.alive()


def test_loopback_only_by_default_and_a_warning_beyond():
    args = parse_args([])
    assert (args.host, args.port) == ('127.0.0.1', 8765)
    for host in ('127.0.0.1', 'localhost', '::1', '127.0.0.2'):
        assert is_loopback(host) and exposure_warning(host) is None
    for host in ('0.0.0.0', '192.168.1.5', '::', 'robot.example.org'):
        assert 'anyone who can reach' in exposure_warning(host)
    with pytest.raises(SystemExit):
        parse_args(['--port', '70000'])



@pytest.fixture(scope='module')
def live_demo(tmp_path_factory):
    """``ptc demo --live`` (lockstep here: quick) watched by a client, then Ctrl-C; yields
    (recording, demo child, the client's /tf messages)."""
    tmp = tmp_path_factory.mktemp('foxglove_demo')
    out = tmp / 'live.mcap'
    demo = Child([PTC, 'demo', '--live', '--lockstep', '--port', '0', '--out', out],
                 tmp / 'demo.log', name='demo')
    try:
        port = wait_for(lambda: 'until Ctrl-C' in demo.log() and int(
            re.search(r'serving ws://127\.0\.0\.1:(\d+)', demo.log()).group(1)),
            3 * START_TIMEOUT_S, 'ptc demo --live to run', alive=[demo])
        with connected(port) as client:
            client.subscribe(T.JOINT_STATES.name, '/tf')
            client.pump(lambda: len(client.received['/tf']) >= 5, what='/tf from the demo')
    finally:
        demo.stop(timeout=3 * START_TIMEOUT_S)   # SIGINT = Ctrl-C; then figures, summary
    yield out, demo, client.received['/tf']


def test_demo_live_serves_until_ctrl_c_then_writes_the_recording(live_demo):
    """The server is up beside the stack, the stack keeps running after the goal, and Ctrl-C
    ends it normally (exit 0, recording written)."""
    from mcap_ros2.reader import read_ros2_messages
    out, demo, live_tf = live_demo
    assert demo.proc.returncode == 0, demo.tail(30)
    assert 'recording:' in demo.log() and len(live_tf) >= 5
    topics = {m.channel.topic for m in read_ros2_messages(str(out), topics=['/tf', '/clock'])}
    assert topics == {'/tf', '/clock'}


JS = Path(__file__).parents[1] / 'js'


def foxglove_decode(path):
    """test/js/decode_recording.mjs on ``path``: Foxglove's own decoders, counts and /tf."""
    import shutil
    import subprocess
    if not shutil.which('node') or not (JS / 'node_modules').is_dir():
        pytest.skip('node or test/js/node_modules missing (make test runs npm ci --prefix '
                    'test/js)')
    proc = subprocess.run(['node', str(JS / 'decode_recording.mjs'), str(path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def python_decode(path):
    """The same with the project's Python reader (mcap_ros2): counts per topic, /tf rows."""
    from mcap_ros2.reader import read_ros2_messages
    counts, tf = {}, {'/tf': [], '/tf_static': []}
    for m in read_ros2_messages(str(path)):
        counts[m.channel.topic] = counts.get(m.channel.topic, 0) + 1
        if m.channel.topic in tf:
            tf[m.channel.topic].append([str(m.log_time_ns), [
                [t.header.frame_id, t.child_frame_id, t.transform.translation.x,
                 t.transform.translation.y, t.transform.translation.z, t.transform.rotation.x,
                 t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w]
                for t in m.ros_msg.transforms]])
    return counts, tf


def test_foxglove_decoders_read_every_message_of_the_recording(live_demo):
    out = live_demo[0]
    js = foxglove_decode(out)
    counts, tf = python_decode(out)
    assert {t: c['count'] for t, c in js['channels'].items()} == counts
    assert len(counts) >= 20 and counts['/tf'] >= 5 and counts['/tf_static'] == 1
    for topic in ('/tf', '/tf_static'):
        assert js['channels'][topic]['schema'] == tf_cdr.TYPE
        assert js[topic[1:]] == tf[topic]      # every number, bit for bit (float64 -> JSON)


def test_bench_perf_foxglove_segment(tmp_path, monkeypatch):
    """ptc bench perf's section 7, one short client_all segment: the server ran beside the
    loop, the client got every channel, the figures and the report row are there."""
    from ptc_controller.tools.bench_perf.foxglove_runs import foxglove_table, run_segment
    monkeypatch.setenv('ROS_DOMAIN_ID', os.environ['ROS_DOMAIN_ID'])
    seg = run_segment(tmp_path, 'client_all', 3.0, 1.0, progress=lambda *a: None)
    assert seg['exit_codes'] == {'controller': 0, 'sim': 0, 'foxglove': 0}
    assert seg['client_error'] is None and seg['client_channels'] >= 20
    assert seg['client_messages'] > 1000 and seg['states'] > 100
    assert seg['cpu_percent']['foxglove'] is not None
    lat = seg['latency_ms']
    assert 0 < lat['p50'] <= lat['p99'] <= lat['max']
    table = foxglove_table({'client_all': [seg]})
    assert any(line.startswith('| client_all | 1 |') for line in table)


def test_demo_live_options():
    """--live defaults to realtime and ptc foxglove's address; plain ptc demo is unchanged;
    --host / --port without --live are refused."""
    from ptc_controller.tools.demo import parse_args as demo_args
    plain = demo_args([])
    assert (plain.mode, plain.live, plain.host, plain.port) == ('lockstep', False, None, None)
    live = demo_args(['--live'])
    assert (live.mode, live.host, live.port) == ('realtime', '127.0.0.1', 8765)
    assert demo_args(['--live', '--lockstep']).mode == 'lockstep'
    with pytest.raises(SystemExit):
        demo_args(['--port', '9000'])
