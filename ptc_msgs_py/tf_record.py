"""The recorder's ``/tf`` and ``/tf_static`` channels, computed from the recorded /joint_states.

No node publishes TFMessage (tf2_msgs has no PyPI wheel, so rclpy cannot); the recorder writes
what robot_state_publisher would publish (tree: :mod:`ptc_msgs_py.link_tf`, bytes:
:mod:`ptc_msgs_py.tf_cdr`):
- ``/tf_static`` once, at the first joint state (log time = its log time), offered QoS
  transient local like tf2's static broadcaster, so ``ros2 bag play`` latches it;
- ``/tf`` from a joint state whenever its stamp is at least ``TF_PERIOD_NS`` (10 ms) after the
  last one sent: 100 Hz from the 500 Hz /joint_states. Measured on the loaded 2-core test
  machine, one /tf costs ~0.2 ms of the writer thread's CPU (deserialize the state, FK, 8
  transforms, CDR, write + compress): 9.5 % of a core if every 500 Hz state made one, 2 % at
  100 Hz, plus ~0.2 s once at start (Pinocchio and the model). 100 Hz is above any display
  rate and keeps the recorder well ahead of the 500 Hz stream (test_recorder's 500 Hz run:
  recorder CPU 33 % with tf, 28 % without). Stamp and publish time = the state's stamp.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from ptc_msgs_py import tf_cdr
from ptc_msgs_py.bag_writer import BagWriter, header_stamp_ns, qos_profiles_yaml
from ptc_msgs_py.link_tf import LinkTree

TF_PERIOD_NS = 10_000_000       # at most one /tf per 10 ms of joint-state stamps (100 Hz)
_TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
_STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class TfChannels:
    """Writes /tf (decimated) and /tf_static from raw /joint_states CDR payloads."""

    def __init__(self, writer: BagWriter, tree: LinkTree, tf_topic='/tf',
                 static_topic='/tf_static', period_ns=TF_PERIOD_NS):
        self.writer, self.tree, self.period_ns = writer, tree, period_ns
        self.tf_topic, self.static_topic = tf_topic, static_topic
        self._last_stamp = None
        self.written = 0
        self.errors = 0

    def on_joint_state(self, log_time: int, data: bytes) -> None:
        stamp = header_stamp_ns(data)
        if stamp is None:
            return
        if self._last_stamp is not None and 0 <= stamp - self._last_stamp < self.period_ns:
            return              # decimated (a stamp going back, e.g. a sim reset, sends)
        msg = deserialize_message(data, JointState)
        try:
            q = self.tree.q_from(msg.name, msg.position)
        except KeyError:        # a partial joint state cannot place the tree
            self.errors += 1
            return
        if self._last_stamp is None:
            self._write(self.static_topic, _STATIC_QOS, log_time, stamp, self.tree.static)
        self._last_stamp = stamp
        self._write(self.tf_topic, _TF_QOS, log_time, stamp, self.tree.moving(q))
        self.written += 1

    def _write(self, topic, qos, log_time, stamp, transforms) -> None:
        self.writer.write_cdr(topic, tf_cdr.TYPE, tf_cdr.encode(stamp, transforms), log_time,
                              stamp, qos_profiles_yaml([qos]))
