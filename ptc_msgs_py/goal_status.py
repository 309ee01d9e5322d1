"""The controller's answer to each goal on ``/ptc/goal_status`` (``diagnostic_msgs/DiagnosticArray``).

One message per goal received on /goal_pose, sent when its outcome is known: *accepted* (the
window starts: header stamp = t_i) or *rejected* (header stamp = the sim time of the
decision, the reason in ``message``). The goal it answers is echoed (its header stamp and
frame, and its pose as received) so a sender -- ``ptc goal`` -- picks the answer to *its*
goal out of the topic's history (reliable, transient-local, depth 10: a sender whose reader
matches after the answer was sent still gets it). One status in ``status[0]``:

- ``level``: OK (accepted), WARN (accepted with a warning, e.g. a near-singular plan), ERROR
  (rejected); ``name``: ``ptc_controller/goal``; ``message``: the log line's reason;
- ``values`` (KeyValue, decimal text): ``outcome`` (accepted | rejected), ``goal_stamp``
  (``SEC.NANOSEC`` of the goal's header, nanoseconds zero-padded to 9 digits),
  ``goal_frame``, ``goal`` (``x y z qw qx qy qz`` as received, repr floats), ``t_i`` and
  ``t_f`` [s] (accepted only); for a goal-aware plan also ``plan_*`` figures (``plan``
  argument: the goal configuration's verdict, pose residuals [m, rad], distance of the
  nearest arm joint to its buffer edge [rad] and to its hard limit [rad], the pose level's
  smallest eigenvalue at q*, the predicted peak arm speed [rad/s] and torque [N m] of the
  path, the shortest feasible t_s [s], the planning time [s]).
"""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ptc_msgs_py.conversions import sec_to_stamp

NAME = 'ptc_controller/goal'
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def stamp_text(stamp) -> str:
    """A builtin_interfaces/Time as exact text: 'SEC.NANOSEC' (9 digits)."""
    return f'{int(stamp.sec)}.{int(stamp.nanosec):09d}'


def pose_text(msg) -> str:
    """The pose of a PoseStamped as exact text: 'x y z qw qx qy qz' (repr floats)."""
    p, o = msg.pose.position, msg.pose.orientation
    return ' '.join(repr(float(v)) for v in (p.x, p.y, p.z, o.w, o.x, o.y, o.z))


def goal_key(msg):
    """What identifies a goal message in an answer: (stamp text, frame, pose text)."""
    return stamp_text(msg.header.stamp), msg.header.frame_id, pose_text(msg)


def unstamped(key):
    """A goal_key whose stamp is zero (sent while a lockstep sim holds t = 0, or by a sender
    without a clock): such goals cannot be told apart from a resend of the same goal."""
    return key[0] == '0.000000000'


def build(goal_msg, t, outcome, message, level, t_f=None, plan=None):
    """The DiagnosticArray answering ``goal_msg`` (a PoseStamped) at sim time ``t``."""
    stamp, frame, pose = goal_key(goal_msg)
    values = [('outcome', outcome), ('goal_stamp', stamp), ('goal_frame', frame),
              ('goal', pose)]
    if t_f is not None:
        values += [('t_i', repr(float(t))), ('t_f', repr(float(t_f)))]
    values += [(f'plan_{k}', v if isinstance(v, str) else repr(float(v)))
               for k, v in (plan or {}).items()]
    out = DiagnosticArray()
    sec_to_stamp(t, out.header.stamp)
    out.header.frame_id = 'world'
    out.status = [DiagnosticStatus(level=level, name=NAME, message=message,
                                   values=[KeyValue(key=k, value=v) for k, v in values])]
    return out


def parse(msg):
    """An answer as a dict (outcome, goal_stamp, goal_frame, goal, message, level, t_i, t_f),
    or None when ``msg`` is not a goal answer."""
    if not msg.status or msg.status[0].name != NAME:
        return None
    status = msg.status[0]
    out = {kv.key: kv.value for kv in status.values}
    out['message'], out['level'] = status.message, int.from_bytes(status.level, 'little') \
        if isinstance(status.level, bytes) else int(status.level)
    for key in [k for k in out if k in ('t_i', 't_f') or k.startswith('plan_')]:
        if key != 'plan_verdict':
            out[key] = float(out[key])
    return out


class GoalStatus:
    """The controller node's publisher of answers (``node``: an rclpy node)."""

    def __init__(self, node):
        from ptc_msgs_py import topics as T   # deferred: topics imports no ROS at module level
        self.pub = node.create_publisher(DiagnosticArray, T.GOAL_STATUS.relative,
                                         T.qos(T.GOAL_STATUS))

    def accepted(self, goal_msg, t_i, t_f, message, warning=False, plan=None):
        self.pub.publish(build(goal_msg, t_i, 'accepted', message, WARN if warning else OK,
                               t_f=t_f, plan=plan))

    def rejected(self, goal_msg, t, message):
        self.pub.publish(build(goal_msg, t, 'rejected', message, ERROR))
