"""Shared test helpers (issue 19): one place for the message builders, the arm's hard-limit
margins, the gravity-holding command and the fake rclpy node the in-process node tests use.

Importable from every test file (test/conftest.py puts test/ on sys.path). rclpy message
classes are imported lazily, so test/core can use the numeric helpers without ROS.
"""
import functools

import numpy as np

from ptc_controller.core.robot import (ACTUATOR_NAMES, ARM, ARM_JOINT_NAMES,  # noqa: F401
                                       BASE_JOINT_NAMES, JOINT_NAMES)


# ---------------------------------------------------------------------- the robot's numbers
@functools.lru_cache(maxsize=None)
def robot_model():
    """The controller's nominal model (URDF limits, gravity); loaded once per session."""
    from ptc_controller.core.model import RobotModel
    return RobotModel()


def arm_margins(q):
    """Distance of each arm joint to its nearer URDF hard limit [rad] (negative: crossed);
    works on one configuration (8,) or a trajectory (n, 8)."""
    m = robot_model()
    q = np.asarray(q, float)
    return np.minimum(q[..., ARM] - m.lower[ARM], m.upper[ARM] - q[..., ARM])


def gravity_command(q):
    """The 9 actuator torques that hold configuration ``q`` against gravity (nominal model)."""
    from ptc_controller.core import actuation
    return actuation.actuators_from_generalized(float(q[2]), robot_model().gravity(q))


# ---------------------------------------------------------------------- message builders
def joint_state(t, q, qd=None, names=JOINT_NAMES, effort=None):
    """sensor_msgs/JointState at sim time ``t`` [s]; velocity and effort default to zeros."""
    from sensor_msgs.msg import JointState

    from ptc_msgs_py.conversions import named_vector
    n = len(q)
    return named_vector(JointState(), t, names=names, position=q,
                        velocity=np.zeros(n) if qd is None else qd,
                        effort=np.zeros(n) if effort is None else effort)


def clock(t):
    """rosgraph_msgs/Clock at sim time ``t`` [s]."""
    from rosgraph_msgs.msg import Clock

    from ptc_msgs_py.conversions import sec_to_stamp
    msg = Clock()
    sec_to_stamp(t, msg.clock)
    return msg


def goal_msg(p, q=(0.7071, 0.0, 0.7071, 0.0), frame='world', t=0.0):
    """geometry_msgs/PoseStamped goal: position ``p``, quaternion ``q`` (w, x, y, z)."""
    from geometry_msgs.msg import PoseStamped

    from ptc_msgs_py.conversions import fill_pose
    return fill_pose(PoseStamped(), t, p, q, frame=frame)


# ---------------------------------------------------------------------- a ROS node without ROS
class FakeLogger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(('warning', str(text)))

    def info(self, text):
        self.lines.append(('info', str(text)))

    warn = warning
    error = warning
    debug = info

    def count(self, words, level='warning'):
        return sum(1 for lv, text in self.lines if lv == level and words in text)

    def text(self):
        return '\n'.join(t for _, t in self.lines)


class FakePublisher:
    """Records every message as an rclpy message (CDR payloads deserialized, reused message
    objects copied) in ``msgs``, and commands / poses as arrays in ``data``."""

    def __init__(self, topic, cls):
        self.topic, self.cls, self.count, self.data, self.msgs = topic, cls, 0, [], []

    def publish(self, msg):
        from geometry_msgs.msg import PoseStamped
        from rclpy.serialization import deserialize_message, serialize_message
        from std_msgs.msg import Float64MultiArray
        self.count += 1
        raw = msg if isinstance(msg, bytes) else serialize_message(msg)
        msg = deserialize_message(raw, self.cls)
        self.msgs.append(msg)
        if isinstance(msg, Float64MultiArray):
            self.data.append(np.array(msg.data, dtype=float))
        elif isinstance(msg, PoseStamped):
            p, o = msg.pose.position, msg.pose.orientation
            self.data.append(np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z]))

    def get_subscription_count(self):
        return 1


class FakeNode:
    """Just what ControllerNode and SimNode use of an rclpy node: publishers record, a
    subscription is its callback (``deliver`` hands it what rclpy would)."""

    def __init__(self):
        self.logger = FakeLogger()
        self.pubs, self.subs, self.raw = {}, {}, {}

    def create_publisher(self, cls, topic, qos):
        self.pubs[topic] = FakePublisher(topic, cls)
        return self.pubs[topic]

    def create_subscription(self, cls, topic, callback, qos, raw=False):
        self.subs[topic], self.raw[topic] = callback, raw

    def deliver(self, topic, msg):
        """What rclpy hands the subscription: the CDR bytes if it is raw, else the message."""
        from rclpy.serialization import serialize_message
        self.subs[topic](serialize_message(msg) if self.raw[topic] else msg)

    def get_logger(self):
        return self.logger


class FakeClock:
    """A wall clock the test advances by hand (for ptc_msgs_py.rosnode.Throttle)."""

    def __init__(self, now=1000.0):
        self.now = now

    def monotonic(self):
        return self.now
