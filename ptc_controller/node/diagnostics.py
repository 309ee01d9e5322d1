"""Per-tick diagnostics of the controller node: the /ptc/* messages filled from a StepResult."""
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from ptc_msgs_py import topics as T
from ptc_msgs_py.fastpath import message_path

TIMING_PARTS = ('total', 'model', 'tasks', 'hierarchy', 'mapping')


class Diagnostics:
    """One writer per diagnostic topic (see topics.py), on the node's message path.

    ``fast``: the CDR templates (ptc_msgs_py.fastpath), patched in place and published as
    bytes -- the same messages without rclpy's message conversion; else rclpy messages.
    ``fill`` builds the tick's messages, ``send`` publishes them (timed apart by --stats).
    """

    def __init__(self, node, joint_names, actuator_names, fast=False):
        path = message_path(fast)
        arm = [j for j in joint_names if j.startswith('arm_')]
        limits = [f'{j}_{side}' for j in arm for side in ('lower', 'upper')]
        # topic -> names, (position, velocity, effort) lengths as fill() writes them
        layout = {
            T.TASK_ERROR: (T.COORDS, (6, 6, 0)), T.TASK_REFERENCE: (T.COORDS, (6, 6, 0)),
            T.SLIDING_SURFACE: (T.COORDS, (6, 6, 0)), T.TASK_INPUT: (T.COORDS, (6, 0, 0)),
            T.JOINT_LIMITS: (limits, (len(limits), 0, 0)),
            T.GENERALIZED_TORQUE: (joint_names, (0, 0, len(joint_names))),
            T.ACTUATOR_TORQUE: (actuator_names, (0, 0, len(actuator_names))),
            T.COMPUTE_TIME: (TIMING_PARTS, (len(TIMING_PARTS), 0, 0)),
            T.WINDOW: (('t_i', 't_f', 'progress', 'active'), (4, 0, 0)),
        }
        self.pubs = {t.name: node.create_publisher(JointState, t.relative, T.qos(t)) for t in layout}
        self.vectors = {t.name: path.vector(self.pubs[t.name], names, *sizes)
                        for t, (names, sizes) in layout.items()}
        self.pub_pose = node.create_publisher(PoseStamped, T.EE_POSE.relative, T.qos(T.EE_POSE))
        self.pose = path.pose(self.pub_pose, 'world')

    def publish(self, t, r, t_s):
        self.send(self.fill(t, r, t_s))

    @staticmethod
    def send(filled):
        for writer, payload in filled:
            writer.publish(payload)

    def fill(self, t, r, t_s):
        """Fill the messages from a StepResult; returns [(writer, payload), ...]."""
        ns = int(round(t * 1e9))
        v = self.vectors
        tm = r.timings
        t_i = r.t_i if r.t_i is not None else float('nan')
        t_f = r.t_f if r.t_f is not None else float('nan')
        progress = min(max((t - t_i) / t_s, 0.0), 1.0) if r.t_i is not None else 0.0
        fields = (
            (T.TASK_ERROR, dict(position=r.task_error, velocity=r.task_error_rate)),
            (T.TASK_REFERENCE, dict(position=r.reference, velocity=r.reference_rate)),
            (T.SLIDING_SURFACE, dict(position=r.sliding_surface, velocity=r.integrator)),
            (T.TASK_INPUT, dict(position=r.task_input)),
            (T.JOINT_LIMITS, dict(position=r.limit_activation)),
            (T.GENERALIZED_TORQUE, dict(effort=r.generalized_torque)),
            (T.ACTUATOR_TORQUE, dict(effort=r.actuator_torque)),
            (T.COMPUTE_TIME, dict(position=[tm.get(k, 0.0) for k in TIMING_PARTS])),
            (T.WINDOW, dict(position=(t_i, t_f, progress, float(r.window_active)))),
        )
        out = [(v[topic.name], v[topic.name].fill(ns, **kw)) for topic, kw in fields]
        out.append((self.pose, self.pose.fill(ns, r.ee_position, r.ee_quaternion)))
        return out
