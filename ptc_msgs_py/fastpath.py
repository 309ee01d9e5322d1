"""The 500 Hz message path of both nodes, chosen once per node: pre-serialized CDR (the default)
or rclpy message objects, behind one writer per message kind and one /joint_states reader.

A node asks :func:`message_path` for ``'cdr'`` or ``'rclpy'`` once, at construction, and gets
writers that all work the same way: ``payload = writer.fill(stamp_ns, ...)`` builds the message
(patches a CDR template in place, or fills a reused rclpy message) and ``writer.publish(payload)``
hands it to DDS (two steps, so ``--stats`` can time them apart); ``writer.send(...)`` does both.
The /joint_states reader validates the message (ptc_msgs_py.conversions.JointStateReader) and
returns ``(t, q, qd, stamp_ns)``; on the CDR path its subscription is raw and the bytes are
parsed without building a message (``JointStateBytesParser``). Both paths put the same messages
on the wire, field for field (test/tools/test_bench_perf.py, test/ros/test_robustness.py).
"""
import struct

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ptc_msgs_py.conversions import STAMP_LABEL, JointStateReader, doubles, fill_arrays

MESSAGE_PATHS = ('cdr', 'rclpy')
_NS = 1_000_000_000


# -- pre-serialized messages for the 500 Hz paths ------------------------------------------
# Building a Python message and letting rclpy convert and serialize it costs ~8-20 us per
# message; the hot-path messages have fixed names and array lengths, so their CDR bytes
# (XCDR1 little endian, what rmw_fastrtps writes) are built once and only the stamp and the
# doubles are patched per message: ``publisher.publish(template.payload())`` (rclpy
# publishes ``bytes`` as a serialized message). Alignment in CDR is relative to the payload
# after the 4-byte encapsulation header; padding bytes are zero. Tests deserialize the
# bytes with rclpy and compare every field (test/tools/test_bench_perf.py).
_CDR_LE = b'\x00\x01\x00\x00'
_STAMP_FMT = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')


class _CdrBuilder:
    def __init__(self):
        self.buf = bytearray(_CDR_LE)

    def align(self, n):
        self.buf += b'\x00' * (-(len(self.buf) - 4) % n)

    def uint32(self, value):
        self.align(4)
        self.buf += _UINT32.pack(value)

    def string(self, text):
        raw = text.encode() + b'\x00'
        self.uint32(len(raw))
        self.buf += raw

    def stamp(self):
        self.align(4)
        offset = len(self.buf)
        self.buf += bytes(8)
        return offset

    def doubles(self, count, sequence=True):
        if sequence:
            self.uint32(count)
        if not count:
            return len(self.buf)
        self.align(8)
        offset = len(self.buf)
        self.buf += bytes(8 * count)
        return offset


class CdrMessage:
    """A serialized message with patchable parts: ``stamp(t)``, float64 views, ``payload()``."""

    def __init__(self, builder, stamp_offset, arrays):
        self.buf = builder.buf
        self._stamp_offset = stamp_offset
        for name, (offset, count) in arrays.items():
            setattr(self, name, np.frombuffer(self.buf, dtype='<f8', count=count, offset=offset))

    def stamp(self, t):
        """Write sim time ``t`` [s] (builtin_interfaces/Time, like sec_to_stamp)."""
        sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
        _STAMP_FMT.pack_into(self.buf, self._stamp_offset, sec, nsec)
        return self

    def stamp_ns(self, ns):
        sec, nsec = divmod(int(ns), 1_000_000_000)
        _STAMP_FMT.pack_into(self.buf, self._stamp_offset, sec, nsec)
        return self

    def payload(self) -> bytes:
        return bytes(self.buf)


def joint_state_cdr(names, n_position=0, n_velocity=0, n_effort=0, frame_id=''):
    """sensor_msgs/JointState with fixed ``names`` and array lengths; views ``position``,
    ``velocity``, ``effort``."""
    b = _CdrBuilder()
    stamp = b.stamp()
    b.string(frame_id)
    b.uint32(len(names))
    for name in names:
        b.string(name)
    arrays = {}
    for key, n in (('position', n_position), ('velocity', n_velocity), ('effort', n_effort)):
        arrays[key] = (b.doubles(n), n)
    return CdrMessage(b, stamp, arrays)


def pose_stamped_cdr(frame_id='world'):
    """geometry_msgs/PoseStamped; views ``position`` (x, y, z), ``orientation`` (x, y, z, w
    -- the message's field order)."""
    b = _CdrBuilder()
    stamp = b.stamp()
    b.string(frame_id)
    pos = b.doubles(3, sequence=False)
    ori = b.doubles(4, sequence=False)
    return CdrMessage(b, stamp, {'position': (pos, 3), 'orientation': (ori, 4)})


def clock_cdr():
    """rosgraph_msgs/Clock (no arrays)."""
    b = _CdrBuilder()
    return CdrMessage(b, b.stamp(), {})


def command_cdr(count=9, echo_stamp=True):
    """std_msgs/Float64MultiArray with ``count`` doubles (view ``data``). With
    ``echo_stamp`` its layout is one dimension (size = stride = count, the standard 1-D
    layout) whose label ``stamp=SSSSSSSSSS.NNNNNNNNN`` names the /joint_states stamp the
    command answers (``set_answered(ns)``); consumers that ignore the layout (ros2_control's
    JointGroupEffortController) are unaffected."""
    b = _CdrBuilder()
    b.uint32(1 if echo_stamp else 0)
    label = None
    if echo_stamp:
        b.uint32(len(STAMP_LABEL) + 21)               # 10 + 1 + 9 digits + NUL
        label = len(b.buf) + len(STAMP_LABEL)
        b.buf += (STAMP_LABEL + '0' * 10 + '.' + '0' * 9).encode() + b'\x00'
        b.uint32(count)                               # size
        b.uint32(count)                               # stride
    b.uint32(0)                                       # data_offset
    msg = CdrMessage(b, None, {'data': (b.doubles(count), count)})
    msg._label = label

    def set_answered(ns, msg=msg):
        sec, nsec = divmod(int(ns), 1_000_000_000)
        msg.buf[msg._label:msg._label + 20] = b'%010d.%09d' % (sec, nsec)
        return msg
    msg.set_answered = set_answered
    return msg


class JointStateView:
    """What JointStateReader.read needs from a JointState, parsed from its CDR bytes."""
    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')


class _Header:
    __slots__ = ('stamp', 'frame_id')


class _Stamp:
    __slots__ = ('sec', 'nanosec')


class JointStateBytesParser:
    """Raw /joint_states CDR -> JointStateView without building a Python message.

    The layout (frame id, names, array lengths) of the last message is cached: a message
    whose frame id and name block are byte-identical is read with three ``np.frombuffer``
    views; any other one goes through rclpy's deserializer (``None`` is never returned)."""

    def __init__(self):
        self._key = None
        self._layout = None

    def parse(self, data):
        if data[:4] == _CDR_LE and len(data) >= 16:
            (flen,) = _UINT32.unpack_from(data, 12)
            end = 16 + flen
            key = self._key
            if key is not None and data[12:key[0]] == key[1] and len(data) == key[2]:
                return self._view(data)
            if self._learn(data, end):
                return self._view(data)
        return deserialize_message(bytes(data), JointState)

    def _learn(self, data, pos):
        """Walk the names and the three sequences once; cache the layout."""
        try:
            frame_id = bytes(data[16:pos - 1]).decode()
            pos += -(pos - 4) % 4
            (n,) = _UINT32.unpack_from(data, pos)
            pos += 4
            names = []
            for _ in range(n):
                pos += -(pos - 4) % 4
                (length,) = _UINT32.unpack_from(data, pos)
                names.append(bytes(data[pos + 4:pos + 3 + length]).decode())
                pos += 4 + length
            names_end = pos
            arrays = []
            for _ in range(3):
                pos += -(pos - 4) % 4
                (count,) = _UINT32.unpack_from(data, pos)
                pos += 4
                if count:
                    pos += -(pos - 4) % 8
                arrays.append((pos, count))
                pos += 8 * count
            if pos > len(data):   # (rclpy's own serializer may leave a few bytes after)
                return False
        except (struct.error, UnicodeDecodeError):
            return False
        self._key = (names_end, bytes(data[12:names_end]), len(data))
        self._layout = (frame_id, names, arrays)
        return True

    def _view(self, data):
        frame_id, names, arrays = self._layout
        v = JointStateView()
        h = _Header()
        s = _Stamp()
        s.sec, s.nanosec = _STAMP_FMT.unpack_from(data, 4)
        h.stamp, h.frame_id = s, frame_id
        v.header, v.name = h, names
        v.position, v.velocity, v.effort = (
            np.frombuffer(data, dtype='<f8', count=c, offset=o) for o, c in arrays)
        return v


# -- one writer per message kind, in two implementations ------------------------------------

def _set_stamp(stamp, ns):
    stamp.sec, stamp.nanosec = divmod(ns, _NS)


class _Writer:
    """``fill(...)`` builds the payload, ``publish(payload)`` sends it, ``send`` does both."""

    def __init__(self, publisher):
        self.publisher = publisher

    def publish(self, payload):
        self.publisher.publish(payload)

    def send(self, *args, **kwargs):
        self.publisher.publish(self.fill(*args, **kwargs))


class _CdrVector(_Writer):
    """sensor_msgs/JointState as a stamped, named vector with fixed array lengths."""

    def __init__(self, publisher, names, n_position, n_velocity, n_effort):
        super().__init__(publisher)
        self.msg = joint_state_cdr(list(names), n_position, n_velocity, n_effort)

    def fill(self, ns, position=None, velocity=None, effort=None):
        msg = self.msg.stamp_ns(ns)
        if position is not None:
            msg.position[:] = position
        if velocity is not None:
            msg.velocity[:] = velocity
        if effort is not None:
            msg.effort[:] = effort
        return msg.payload()


class _MsgVector(_Writer):
    """The same JointState as a reused rclpy message (arrays not given stay empty)."""

    def __init__(self, publisher, names, n_position, n_velocity, n_effort):
        super().__init__(publisher)
        self.msg = JointState()
        self.msg.name = list(names)

    def fill(self, ns, position=None, velocity=None, effort=None):
        _set_stamp(self.msg.header.stamp, ns)
        return fill_arrays(self.msg, position, velocity, effort)


class _CdrClock(_Writer):
    def __init__(self, publisher):
        super().__init__(publisher)
        self.msg = clock_cdr()

    def fill(self, ns):
        return self.msg.stamp_ns(ns).payload()


class _MsgClock(_Writer):
    def __init__(self, publisher):
        super().__init__(publisher)
        self.msg = Clock()

    def fill(self, ns):
        _set_stamp(self.msg.clock, ns)
        return self.msg


class _CdrPose(_Writer):
    """geometry_msgs/PoseStamped from a position and a wxyz quaternion."""

    def __init__(self, publisher, frame_id):
        super().__init__(publisher)
        self.msg = pose_stamped_cdr(frame_id)

    def fill(self, ns, position, quat_wxyz):
        msg = self.msg.stamp_ns(ns)
        msg.position[:] = position
        w, x, y, z = quat_wxyz
        msg.orientation[:] = (x, y, z, w)
        return msg.payload()


class _MsgPose(_Writer):
    def __init__(self, publisher, frame_id):
        super().__init__(publisher)
        self.msg = PoseStamped()
        self.msg.header.frame_id = frame_id

    def fill(self, ns, position, quat_wxyz):
        msg = self.msg
        _set_stamp(msg.header.stamp, ns)
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = (float(v) for v in position)
        o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
        return msg


class _CdrCommand(_Writer):
    """std_msgs/Float64MultiArray of ``count`` torques naming the state stamp it answers."""

    def __init__(self, publisher, count):
        super().__init__(publisher)
        self.msg = command_cdr(count)

    def fill(self, torque, answered_ns):
        msg = self.msg
        msg.data[:] = torque
        return msg.set_answered(answered_ns).payload()


class _MsgCommand(_Writer):
    def __init__(self, publisher, count):
        super().__init__(publisher)
        self.msg = Float64MultiArray()
        self._dim = MultiArrayDimension(size=count, stride=count)
        self.msg.layout.dim = [self._dim]

    def fill(self, torque, answered_ns):
        sec, nsec = divmod(answered_ns, _NS)
        self._dim.label = f'{STAMP_LABEL}{sec:010d}.{nsec:09d}'
        self.msg.data = doubles(torque)
        return self.msg


class _MsgStateReader:
    """/joint_states message -> validated ``(t, q, qd, stamp_ns)`` (ValueError if bad)."""
    raw = False

    def __init__(self, joint_names):
        self.reader = JointStateReader(joint_names)

    def read(self, msg):
        t, q, qd = self.reader.read(msg)
        stamp = msg.header.stamp
        return t, q, qd, stamp.sec * _NS + stamp.nanosec


class _CdrStateReader(_MsgStateReader):
    """The same from the raw CDR bytes of a raw subscription."""
    raw = True

    def __init__(self, joint_names):
        super().__init__(joint_names)
        self.parser = JointStateBytesParser()

    def read(self, data):
        return super().read(self.parser.parse(data))


_IMPLEMENTATIONS = {
    'cdr': (_CdrVector, _CdrClock, _CdrPose, _CdrCommand, _CdrStateReader),
    'rclpy': (_MsgVector, _MsgClock, _MsgPose, _MsgCommand, _MsgStateReader),
}


class MessagePath:
    """The writers and the /joint_states reader of one message path (``MESSAGE_PATHS``)."""

    def __init__(self, kind):
        if kind not in _IMPLEMENTATIONS:
            raise ValueError(f'message path {kind!r} is not one of {MESSAGE_PATHS}')
        self.kind = kind
        (self._vector, self._clock, self._pose, self._command,
         self._state_reader) = _IMPLEMENTATIONS[kind]

    def vector(self, publisher, names, n_position=0, n_velocity=0, n_effort=0):
        """A JointState-as-vector writer: ``fill(ns, position=, velocity=, effort=)``; the
        lengths are fixed on the CDR path and must be what ``fill`` writes."""
        return self._vector(publisher, names, n_position, n_velocity, n_effort)

    def clock(self, publisher):
        """A /clock writer: ``fill(ns)``."""
        return self._clock(publisher)

    def pose(self, publisher, frame_id='world'):
        """A PoseStamped writer: ``fill(ns, position, quat_wxyz)``."""
        return self._pose(publisher, frame_id)

    def command(self, publisher, count):
        """A command writer: ``fill(torque, answered_ns)``."""
        return self._command(publisher, count)

    def subscribe_states(self, node, topic, callback, qos, joint_names):
        """Subscribe ``callback`` to /joint_states (raw on the CDR path); returns the reader
        whose ``read(what the callback got)`` gives ``(t, q, qd, stamp_ns)``."""
        reader = self._state_reader(joint_names)
        node.create_subscription(JointState, topic, callback, qos, raw=reader.raw)
        return reader


def message_path(kind):
    """``'cdr'`` / ``'rclpy'`` (or a bool, the nodes' ``fast_io``: True = cdr) -> MessagePath."""
    if isinstance(kind, bool):
        kind = 'cdr' if kind else 'rclpy'
    return MessagePath(kind)
