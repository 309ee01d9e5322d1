"""Figures of merit of one run, computed from its MCAP recording alone.

Everything the demo summary and ``ptc bench paper`` report comes from here, so a number
in the README can be recomputed from the recording it came from.
"""
import math

import numpy as np

from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM, TORQUE_LIMIT_NM
from ptc_controller.core.rotations import quaternion_from_matrix, relative_quaternion
from ptc_msgs_py.bag import read_topics

POSITION_BOUND_M = 1e-3
ORIENTATION_BOUND = 1e-3
AFTER_WINDOW_S = 2.0


def _rated_arm_speed():
    """The arm joints' rated speed the runs are reported against: the URDF's velocity limit
    (youbot-facts.md: about pi/2 rad/s, the same for the five joints), read, not restated."""
    limits = RobotModel().velocity_limit[ARM]
    if not np.allclose(limits, limits[0]):
        raise ValueError(f'the reports assume one rated arm speed, the URDF has {limits}')
    return float(limits[0])


SPEED_LIMIT_RAD_S = _rated_arm_speed()


def vector_series(messages, field):
    """[(log_ns, pub_ns, JointState)] -> (t [s] from header stamps, values (N, k))."""
    if not messages:
        return np.zeros(0), np.zeros((0, 0))
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, _, m in messages])
    values = np.array([list(getattr(m, field)) for _, _, m in messages], dtype=np.float64)
    return t, values


def goal_window(topics):
    """(t_i, t_f) of the last window the controller opened, from /ptc/window."""
    t_i = t_f = math.nan
    for _, _, msg in topics.get('/ptc/window', []):
        a, b = msg.position[0], msg.position[1]
        if math.isfinite(a):
            t_i, t_f = a, b
    return t_i, t_f


def settle_time(t, ok, t_start):
    """Time after t_start from which ``ok`` holds to the end of the record (nan if never)."""
    if not len(ok) or not ok[-1]:
        return math.nan
    bad = np.flatnonzero(~ok)
    if not len(bad):
        return 0.0
    return float(max(t[bad[-1] + 1] - t_start, 0.0)) if bad[-1] + 1 < len(t) else math.nan


def error_metrics(topics, t_i, t_f):
    t, e = vector_series(topics.get('/ptc/task_error', []), 'position')
    if not len(t) or not math.isfinite(t_f):
        return {}
    e_p = np.linalg.norm(e[:, :3], axis=1)
    e_q = np.linalg.norm(e[:, 3:6], axis=1)
    at = int(np.searchsorted(t, t_f - 1e-9))  # first sample at or after t_f
    after = (t >= t_f - 1e-9) & (t <= t_f + AFTER_WINDOW_S + 1e-9)
    ok = (e_p < POSITION_BOUND_M) & (e_q < ORIENTATION_BOUND)
    since = t >= t_i
    has_tf = at < len(t)
    return {
        'e_p_tf_m': float(e_p[at]) if has_tf else math.nan,
        'e_Q_tf': float(e_q[at]) if has_tf else math.nan,
        'e_p_max_after_m': float(e_p[after].max()) if after.any() else math.nan,
        'e_Q_max_after': float(e_q[after].max()) if after.any() else math.nan,
        'e_p_final_m': float(e_p[-1]), 'e_Q_final': float(e_q[-1]),
        'e_p_initial_m': float(e_p[since][0]) if since.any() else math.nan,
        'settle_time_s': settle_time(t[since], ok[since], t_i),
        'recorded_until_s': float(t[-1] - t_i),
    }


def torque_metrics(topics):
    out = {}
    t, applied = vector_series(topics.get('/ptc/applied_torque', []), 'effort')
    _, clamped = vector_series(topics.get('/ptc/applied_torque', []), 'position')
    if len(t):
        peak = np.abs(applied).max(axis=0)
        out['peak_torque_per_actuator_nm'] = peak.tolist()
        out['peak_torque_nm'] = float(peak.max())
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        out['clamped_time_s'] = float((clamped > 0.5).any(axis=1).sum() * dt)
    _, commanded = vector_series(topics.get('/ptc/actuator_torque', []), 'effort')
    if len(commanded):
        peak = np.abs(commanded).max(axis=0)
        out['peak_commanded_torque_per_actuator_nm'] = peak.tolist()
        out['peak_commanded_torque_nm'] = float(peak.max())
    return out


def limit_metrics(topics, model):
    out = {}
    _, active = vector_series(topics.get('/ptc/joint_limits', []), 'position')
    if len(active):
        on = active > 1e-9
        rises = (on[1:] & ~on[:-1]).sum(axis=0) + on[0]
        out['limit_activations'] = int(rises.sum())
        out['limit_activations_per_side'] = rises.astype(int).tolist()
    t, q = vector_series(topics.get('/joint_states', []), 'position')
    _, qd = vector_series(topics.get('/joint_states', []), 'velocity')
    if len(t):
        arm = slice(3, 8)
        lo, hi = model.lower[arm], model.upper[arm]
        margin_lo = (q[:, arm] - lo).min(axis=0)
        margin_hi = (hi - q[:, arm]).min(axis=0)
        out['closest_to_lower_limit_rad'] = margin_lo.tolist()
        out['closest_to_upper_limit_rad'] = margin_hi.tolist()
        out['hard_limit_crossed'] = bool((margin_lo < 0).any() or (margin_hi < 0).any())
        speed = np.abs(qd).max(axis=0)
        out['peak_joint_speed'] = speed.tolist()
        out['peak_arm_joint_speed_rad_s'] = float(speed[arm].max())
        out['arm_speed_limit_rad_s'] = float(model.velocity_limit[arm].max())
    return out


def extra_metrics(topics, model, t_i=math.nan):
    """Against the published limits: arm torques vs the rated efforts (URDF = youbot-facts.md
    section 3: 9.5, 9.5, 6, 2, 1 N m), time each limit side is active, depth beyond each hard
    limit (over the whole record, and split at t_i), time above the joint speed limit, the
    controller's compute time per tick, and the hold before the goal (sim seconds from the
    first state to t_i, and how far each arm joint moved meanwhile)."""
    out = {}
    arm = slice(3, 8)
    rated = np.asarray(model.effort_limit[arm], float)
    t, applied = vector_series(topics.get('/ptc/applied_torque', []), 'effort')
    if len(t) and applied.shape[1] >= 9:
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        over = np.abs(applied[:, 4:9]) > rated
        out['rated_arm_torque_nm'] = rated.tolist()
        out['peak_arm_torque_over_rated'] = (np.abs(applied[:, 4:9]).max(axis=0)
                                             / rated).tolist()
        out['time_over_rated_arm_torque_s'] = (over.sum(axis=0) * dt).tolist()
    t, active = vector_series(topics.get('/ptc/joint_limits', []), 'position')
    if len(t) > 1:
        dt = float(np.median(np.diff(t)))
        out['limit_active_time_s'] = ((active > 1e-9).sum(axis=0) * dt).tolist()
    t, q = vector_series(topics.get('/joint_states', []), 'position')
    _, qd = vector_series(topics.get('/joint_states', []), 'velocity')
    if len(t) > 1:
        dt = float(np.median(np.diff(t)))
        lo, hi = model.lower[arm], model.upper[arm]
        depth = np.maximum(np.maximum(lo - q[:, arm], q[:, arm] - hi).max(axis=0), 0.0)
        out['hard_limit_crossing_rad'] = depth.tolist()
        fast = np.abs(qd[:, arm]) > model.velocity_limit[arm]
        out['time_over_speed_limit_s'] = (fast.sum(axis=0) * dt).tolist()
        out['peak_joint_speed_at_s'] = t[np.abs(qd).argmax(axis=0)].tolist()  # sim time
        if math.isfinite(t_i):
            before = t < t_i - 1e-9
            beyond = np.maximum(lo - q[:, arm], q[:, arm] - hi)
            for key, sel in (('before', before), ('from', ~before)):
                out[f'hard_limit_crossing_{key}_t_i_rad'] = (
                    np.maximum(beyond[sel].max(axis=0), 0.0).tolist() if sel.any() else [0.0] * 5)
            out['hold_s'] = float(t_i - t[0])
            out['hold_arm_motion_rad'] = (np.abs(q[before][:, arm] - q[0, arm]).max(axis=0)
                                          .tolist() if before.any() else [0.0] * 5)
    _, ct = vector_series(topics.get('/ptc/compute_time', []), 'position')
    if len(ct):
        total = ct[:, 0]
        out['compute_time_median_s'] = float(np.median(total))
        out['compute_time_p99_s'] = float(np.percentile(total, 99))
        out['compute_time_max_s'] = float(total.max())
    return out


def goal_metrics(topics, model, t_i, t_f):
    """The error to the goal that was *sent* (last /goal_pose), from the recorded joint states
    and the URDF's forward kinematics: independent of the controller's own /ptc/task_error,
    which is relative to the controller's current goal (after a safety stop it holds a new
    pose, and its error is zero by definition). Keys goal_e_p_tf_m, goal_e_Q_tf,
    goal_e_p_max_after_m, goal_e_Q_max_after, goal_settle_time_s."""
    goals = topics.get('/goal_pose', [])
    t, q = vector_series(topics.get('/joint_states', []), 'position')
    if not goals or not len(t) or not (math.isfinite(t_f) and math.isfinite(t_i)):
        return {}
    pose = goals[-1][2].pose
    goal_p = np.array([pose.position.x, pose.position.y, pose.position.z])
    o = pose.orientation
    goal_q = np.array([o.w, o.x, o.y, o.z]) / math.sqrt(o.w ** 2 + o.x ** 2 + o.y ** 2 + o.z ** 2)
    e_p = np.empty(len(t))
    e_q = np.empty(len(t))
    for k in range(len(t)):
        p, R = model.ee_pose(q[k, :8])
        e_p[k] = np.linalg.norm(p - goal_p)
        _, ex, ey, ez = relative_quaternion(quaternion_from_matrix(R), tuple(goal_q))
        e_q[k] = math.sqrt(ex * ex + ey * ey + ez * ez)
    at = int(np.searchsorted(t, t_f - 1e-9))
    after = (t >= t_f - 1e-9) & (t <= t_f + AFTER_WINDOW_S + 1e-9)
    ok = (e_p < POSITION_BOUND_M) & (e_q < ORIENTATION_BOUND)
    since = t >= t_i
    has_tf = at < len(t)
    return {'goal_e_p_tf_m': float(e_p[at]) if has_tf else math.nan,
            'goal_e_Q_tf': float(e_q[at]) if has_tf else math.nan,
            'goal_e_p_max_after_m': float(e_p[after].max()) if after.any() else math.nan,
            'goal_e_Q_max_after': float(e_q[after].max()) if after.any() else math.nan,
            'goal_settle_time_s': settle_time(t[since], ok[since], t_i)}


def run_metrics(path, model=None):
    """All metrics of the recording at ``path`` (a dict of plain floats/lists)."""
    if model is None:
        model = RobotModel()
    topics = read_topics(path)
    t_i, t_f = goal_window(topics)
    out = {'t_i_s': t_i, 't_f_s': t_f}
    out.update(error_metrics(topics, t_i, t_f))
    out.update(torque_metrics(topics))
    out.update(limit_metrics(topics, model))
    out.update(extra_metrics(topics, model, t_i))
    out.update(goal_metrics(topics, model, t_i, t_f))
    out['messages'] = {name: len(msgs) for name, msgs in topics.items()}
    return out


def summary_lines(m):
    """A few human lines for a terminal."""
    fmt = lambda k, scale=1.0, unit='': (f'{m[k] * scale:.3g}{unit}' if k in m and  # noqa: E731
                                         m[k] is not None and math.isfinite(m[k]) else 'n/a')
    ok_tf = (m.get('e_p_tf_m', math.inf) < POSITION_BOUND_M
             and m.get('e_Q_tf', math.inf) < ORIENTATION_BOUND)
    lines = [
        f"goal window: t_i = {fmt('t_i_s', unit=' s')}, t_f = {fmt('t_f_s', unit=' s')}",
        f"error at t_f: position {fmt('e_p_tf_m', 1e3, ' mm')}, orientation {fmt('e_Q_tf')}"
        f"  -> {'within' if ok_tf else 'NOT within'} 1 mm / 1e-3",
        f"max error over [t_f, t_f + {AFTER_WINDOW_S:g} s]: position "
        f"{fmt('e_p_max_after_m', 1e3, ' mm')}, orientation {fmt('e_Q_max_after')}",
        f"settled (1 mm / 1e-3) {fmt('settle_time_s', unit=' s')} after t_i",
        f"peak applied actuator torque {fmt('peak_torque_nm', unit=' Nm')} "
        f"(paper limit {TORQUE_LIMIT_NM:g} Nm), clamped {fmt('clamped_time_s', unit=' s')}",
        f"peak arm joint speed {fmt('peak_arm_joint_speed_rad_s', unit=' rad/s')} "
        f"(limit {fmt('arm_speed_limit_rad_s', unit=' rad/s')}); joint-limit activations "
        f"{m.get('limit_activations', 'n/a')}; hard limit crossed: {m.get('hard_limit_crossed', 'n/a')}",
    ]
    return lines
