"""Message <-> numpy conversions, with the validation that keeps bad input out.

Every ``*_from_msg`` function either returns clean float64 arrays or raises ``ValueError``
whose text names what is wrong; callers log it (throttled) and change nothing. The
pre-serialized (CDR) forms of the 500 Hz messages are in :mod:`ptc_msgs_py.fastpath`.
"""
import array

import numpy as np

from ptc_controller.core.robot import REJECT_FACTOR

QUATERNION_NORM_TOLERANCE = 0.05  # |‖Q‖ − 1| up to this is normalised; beyond, rejected
WORLD_FRAMES = ('', 'world')


class InvalidMessage(ValueError):
    """A rejected message. ``kind`` names the class of problem ('names', 'lengths',
    'nonfinite', 'stamp', 'stale', 'frame', 'quaternion', 'workspace', 'size', 'huge'), so
    nodes throttle their log lines per kind (one line per kind per period, however many
    messages, and however the details in the text vary)."""

    def __init__(self, kind, text):
        super().__init__(text)
        self.kind = kind


def stamp_to_sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float, stamp) -> None:
    """Write sim time ``t`` [s] into a builtin_interfaces/Time in place."""
    ns = int(round(t * 1e9))
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def doubles(values) -> array.array:
    """A float64 sequence the generated message setters accept without per-element checks."""
    return array.array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


def named_vector(msg, t, names=None, position=None, velocity=None, effort=None):
    """Fill a sensor_msgs/JointState used as a stamped, named vector (see topics.py)."""
    sec_to_stamp(t, msg.header.stamp)
    if names is not None:
        msg.name = list(names)
    return fill_arrays(msg, position, velocity, effort)


def fill_arrays(msg, position=None, velocity=None, effort=None):
    """Set the given position/velocity/effort arrays of a JointState (None: leave as is)."""
    if position is not None:
        msg.position = doubles(position)
    if velocity is not None:
        msg.velocity = doubles(velocity)
    if effort is not None:
        msg.effort = doubles(effort)
    return msg


class JointStateReader:
    """Validates /joint_states and extracts (t, q, q̇) in a fixed joint order.

    The index map is cached for the last name list seen, so the 500 Hz path does no
    dictionary work when the publisher's order does not change.
    """

    def __init__(self, joint_names):
        self.joint_names = tuple(joint_names)
        self._names = None
        self._index = None

    def _indices(self, names):
        if names != self._names:
            missing = [j for j in self.joint_names if j not in names]
            if missing:
                raise InvalidMessage('names', f'joint_states lacks joints {missing}')
            if len(set(names)) != len(names):
                raise InvalidMessage('names', 'joint_states has duplicate joint names')
            self._index = np.array([names.index(j) for j in self.joint_names])
            self._names = list(names)
        return self._index

    def read(self, msg):
        names = list(msg.name)
        n = len(names)
        if len(msg.position) != n or len(msg.velocity) != n:
            raise InvalidMessage('lengths', f'joint_states arrays disagree: {n} names, '
                                 f'{len(msg.position)} positions, {len(msg.velocity)} '
                                 'velocities')
        idx = self._indices(names)
        q = np.asarray(msg.position, dtype=np.float64)[idx]
        qd = np.asarray(msg.velocity, dtype=np.float64)[idx]
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            bad = [self.joint_names[i] for i in np.flatnonzero(~(np.isfinite(q) & np.isfinite(qd)))]
            raise InvalidMessage('nonfinite', f'joint_states has non-finite values for {bad}')
        t = stamp_to_sec(msg.header.stamp)
        return t, q, qd


def goal_from_msg(msg):
    """geometry_msgs/PoseStamped -> (position (3,), unit quaternion wxyz (4,)).

    Frame must be 'world' or empty; a quaternion whose norm is within
    QUATERNION_NORM_TOLERANCE of 1 is normalised, anything else is rejected.
    """
    frame = msg.header.frame_id
    if frame not in WORLD_FRAMES:
        raise InvalidMessage('frame', f"goal frame_id {frame!r} is not 'world' (or empty)")
    p, o = msg.pose.position, msg.pose.orientation
    position = np.array([p.x, p.y, p.z], dtype=np.float64)
    quat = np.array([o.w, o.x, o.y, o.z], dtype=np.float64)
    if not (np.isfinite(position).all() and np.isfinite(quat).all()):
        raise InvalidMessage('nonfinite', 'goal has non-finite position or orientation')
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InvalidMessage('quaternion', f'goal quaternion norm {norm:.4g} is not 1 '
                             f'(tolerance {QUATERNION_NORM_TOLERANCE})')
    return position, quat / norm


def fill_pose(msg, t, position, quat_wxyz, frame='world'):
    """Fill a geometry_msgs/PoseStamped in place."""
    sec_to_stamp(t, msg.header.stamp)
    msg.header.frame_id = frame
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
    return msg


def command_from_msg(msg, limits, count=9):
    """std_msgs/Float64MultiArray -> (torques (count,), clamped mask).

    Whole-command rejection (interface.md): wrong length, a non-finite value, or any value
    beyond REJECT_FACTOR (10x) that actuator's limit. Values between the limit and 10x are
    clamped.
    """
    data = np.asarray(msg.data, dtype=np.float64)
    if data.shape != (count,):
        raise InvalidMessage('size', f'command has {data.size} values, expected {count}')
    if not np.isfinite(data).all():
        raise InvalidMessage('nonfinite', 'command has non-finite values at '
                             f'{np.flatnonzero(~np.isfinite(data)).tolist()}')
    limits = np.broadcast_to(np.asarray(limits, dtype=np.float64), (count,))
    insane = np.abs(data) > REJECT_FACTOR * limits
    if insane.any():
        raise InvalidMessage('huge', f'command values {data[insane].tolist()} exceed 10x the '
                             f'actuator limits at {np.flatnonzero(insane).tolist()}')
    clamped = np.abs(data) > limits
    return np.clip(data, -limits, limits), clamped


STAMP_LABEL = 'stamp='   # MultiArrayDimension.label prefix carrying the answered state's stamp


def answered_stamp_ns(msg):
    """The stamp [ns] a command says it answers (``command_cdr``'s label), else None."""
    dims = msg.layout.dim
    if len(dims) != 1:
        return None
    label = dims[0].label
    if len(label) != len(STAMP_LABEL) + 20 or not label.startswith(STAMP_LABEL):
        return None
    try:
        return int(label[6:16]) * 1_000_000_000 + int(label[17:26])
    except ValueError:
        return None

