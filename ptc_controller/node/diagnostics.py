"""Per-tick diagnostics of the controller node: /ptc/* messages filled from a StepResult."""
import numpy as np


class Diagnostics:
    """Pre-allocated diagnostic messages, filled from a StepResult (see topics.py).

    ``fast``: the messages are CDR templates (ptc_msgs_py.conversions.joint_state_cdr)
    patched in place and published as bytes -- the same messages, without rclpy's message
    conversion.
    """

    def __init__(self, node, joint_names, actuator_names, fast=False):
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState

        from ptc_msgs_py import topics as T
        self.T = T
        vec = [T.TASK_ERROR, T.TASK_REFERENCE, T.SLIDING_SURFACE, T.TASK_INPUT,
               T.JOINT_LIMITS, T.GENERALIZED_TORQUE, T.ACTUATOR_TORQUE, T.COMPUTE_TIME,
               T.WINDOW]
        self.pubs = {t.name: node.create_publisher(JointState, t.name, T.qos(t)) for t in vec}
        self.pub_pose = node.create_publisher(PoseStamped, T.EE_POSE.name, T.qos(T.EE_POSE))
        self.pose = PoseStamped()
        arm = [j for j in joint_names if j.startswith('arm_')]
        names = {
            T.TASK_ERROR.name: T.COORDS, T.TASK_REFERENCE.name: T.COORDS,
            T.SLIDING_SURFACE.name: T.COORDS, T.TASK_INPUT.name: T.COORDS,
            T.JOINT_LIMITS.name: [f'{j}_{side}' for j in arm for side in ('lower', 'upper')],
            T.GENERALIZED_TORQUE.name: joint_names, T.ACTUATOR_TORQUE.name: actuator_names,
            T.COMPUTE_TIME.name: ['total', 'model', 'tasks', 'hierarchy', 'mapping'],
            T.WINDOW.name: ['t_i', 't_f', 'progress', 'active'],
        }
        self.msgs = {}
        for name, labels in names.items():
            msg = JointState()
            msg.name = list(labels)
            self.msgs[name] = msg
        self.fast = bool(fast)
        if self.fast:
            from ptc_msgs_py.conversions import joint_state_cdr, pose_stamped_cdr
            sizes = {  # (position, velocity, effort) lengths, as fill() writes them
                T.TASK_ERROR.name: (6, 6, 0), T.TASK_REFERENCE.name: (6, 6, 0),
                T.SLIDING_SURFACE.name: (6, 6, 0), T.TASK_INPUT.name: (6, 0, 0),
                T.JOINT_LIMITS.name: (len(names[T.JOINT_LIMITS.name]), 0, 0),
                T.GENERALIZED_TORQUE.name: (0, 0, len(joint_names)),
                T.ACTUATOR_TORQUE.name: (0, 0, len(actuator_names)),
                T.COMPUTE_TIME.name: (5, 0, 0), T.WINDOW.name: (4, 0, 0)}
            self.cdr = {name: joint_state_cdr(names[name], *sizes[name]) for name in names}
            self.cdr_pose = pose_stamped_cdr('world')

    def publish(self, t, r, t_s):
        self.send(self.fill(t, r, t_s))

    def send(self, filled):
        for pub, msg in filled:
            pub.publish(msg)

    def _fill_cdr(self, t, r, t_s):
        T, c, p = self.T, self.cdr, self.pubs
        ns = int(round(t * 1e9))
        out = []

        def put(topic, position=None, velocity=None, effort=None):
            msg = c[topic.name].stamp_ns(ns)
            if position is not None:
                msg.position[:] = position
            if velocity is not None:
                msg.velocity[:] = velocity
            if effort is not None:
                msg.effort[:] = effort
            out.append((p[topic.name], msg.payload()))
        put(T.TASK_ERROR, r.task_error, r.task_error_rate)
        put(T.TASK_REFERENCE, r.reference, r.reference_rate)
        put(T.SLIDING_SURFACE, r.sliding_surface, r.integrator)
        put(T.TASK_INPUT, r.task_input)
        put(T.JOINT_LIMITS, r.limit_activation)
        put(T.GENERALIZED_TORQUE, effort=r.generalized_torque)
        put(T.ACTUATOR_TORQUE, effort=r.actuator_torque)
        tm = r.timings
        put(T.COMPUTE_TIME, (tm.get('total', 0.0), tm.get('model', 0.0), tm.get('tasks', 0.0),
                             tm.get('hierarchy', 0.0), tm.get('mapping', 0.0)))
        t_i = r.t_i if r.t_i is not None else float('nan')
        t_f = r.t_f if r.t_f is not None else float('nan')
        progress = min(max((t - t_i) / t_s, 0.0), 1.0) if r.t_i is not None else 0.0
        put(T.WINDOW, (t_i, t_f, progress, float(r.window_active)))
        pose = self.cdr_pose.stamp_ns(ns)
        pose.position[:] = r.ee_position
        w, x, y, z = r.ee_quaternion
        pose.orientation[:] = (x, y, z, w)
        out.append((self.pub_pose, pose.payload()))
        return out

    def fill(self, t, r, t_s):
        """Fill the messages from a StepResult; returns [(publisher, message), ...]."""
        if self.fast:
            return self._fill_cdr(t, r, t_s)
        from ptc_msgs_py.conversions import fill_pose, named_vector
        T, m, p = self.T, self.msgs, self.pubs
        out = [
            (T.TASK_ERROR, dict(position=r.task_error, velocity=r.task_error_rate)),
            (T.TASK_REFERENCE, dict(position=r.reference, velocity=r.reference_rate)),
            (T.SLIDING_SURFACE, dict(position=r.sliding_surface, velocity=r.integrator)),
            (T.TASK_INPUT, dict(position=r.task_input)),
            (T.JOINT_LIMITS, dict(position=r.limit_activation)),
            (T.GENERALIZED_TORQUE, dict(effort=r.generalized_torque)),
            (T.ACTUATOR_TORQUE, dict(effort=r.actuator_torque)),
            (T.COMPUTE_TIME, dict(position=[r.timings.get(k, 0.0) for k in
                                            ('total', 'model', 'tasks', 'hierarchy', 'mapping')])),
        ]
        t_i = r.t_i if r.t_i is not None else float('nan')
        t_f = r.t_f if r.t_f is not None else float('nan')
        progress = min(max((t - t_i) / t_s, 0.0), 1.0) if np.isfinite(t_i) else 0.0
        out.append((T.WINDOW, dict(position=[t_i, t_f, progress, float(r.window_active)])))
        filled = [(p[topic.name], named_vector(m[topic.name], t, **fields))
                  for topic, fields in out]
        filled.append((self.pub_pose, fill_pose(self.pose, t, r.ee_position, r.ee_quaternion)))
        return filled
