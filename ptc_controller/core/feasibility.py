"""Goal-time feasibility of a reach (issue 13, item 4; used by core/goal_plan.py): predicted peak joint speed and torque
of the TBG joint path q(t_i) -> q* against the limits, and the shortest feasible t_s.

The predicted path is the posture level's reference (tasks/joint_path.py, the TBG of eq. 2-4
applied to q - q*): q(t) = q* + h1 (q_i - q*) + h2 qd_i. Along it (N samples of the window)

    speed_j(t) = |h1' (q_i - q*)_j + h2' qd_i,j|           (peak 1.531 |dq_j| / t_s, qd_i = 0)
    tau(t)     = A(q) qdd + b(q, qd)                         (eq. 10, RNEA on the model)

mapped to the 9 actuators (inverse of eq. 26, actuation.py). A reach is feasible when the arm
speeds stay <= v_max (pi/2) and every actuator torque <= TORQUE_MARGIN x tau_max (20 N m, the
paper's and the sweep's clamp; the URDF ratings are reported too). Why the margin (session 11):
the path's torque is what the plan needs, the feedback needs room above it; the worst run of
the t_s = 2 s sweep (chain 7 goal 0, nominal, README "Random reaches") was judged feasible at a
predicted 19.69 of 20 N m, had arm_joint_2 at the clamp from mid-path on and ran away (29 rad/s,
a hard limit crossed by 1.5 rad). 10 %, as the IK's speed box keeps (goal_ik.SPEED_MARGIN).
The pose task's own TBG moves the end effector on a different (task-space) path, so this is
a prediction, not a bound; the sweep reports predicted vs measured peaks. The shortest
feasible t_s is found by bisection on t_s (the speed part alone has the closed form
t_s >= PATH_RATE_PEAK max_j |dq_j| / v_max, tasks/joint_path.py's TBG).
"""
import math
from dataclasses import dataclass

import numpy as np

from ptc_controller.core import actuation
from ptc_controller.core.goal_ik import Kinematics
from ptc_controller.core.robot import ARM, TORQUE_LIMIT_NM
from ptc_controller.core.tasks.joint_path import PATH_TBG
from ptc_controller.core.tbg import TimeBaseGenerator

# share of the torque clamp the planned path may use (module docstring)
TORQUE_MARGIN = 0.9


@dataclass
class Feasibility:
    feasible: bool
    t_s: float
    peak_arm_speed: float
    peak_torque: float               # max over the 9 actuators [N m]
    peak_torque_ratio_rated: float   # max |tau| / URDF effort over the arm actuators
    shortest_t_s: float
    reason: str


def path_peaks(model, q_i, qd_i, q_star, t_s, n=81, kin=None):
    """(peak arm speed, peak |actuator torque| of the 9, peak arm |tau| / URDF effort) along
    the TBG joint path sampled at n times (``kin``: a goal_ik.Kinematics of ``model``)."""
    kin = kin or Kinematics(model)
    tbg = TimeBaseGenerator(t_s, **PATH_TBG)     # the joint path's own (tasks/joint_path.py)
    t = np.linspace(0.0, t_s, n)
    h, hd, hdd = tbg.evaluate(t)
    dq = np.asarray(q_i, float) - np.asarray(q_star, float)
    qd_i = np.asarray(qd_i, float)
    q = q_star + h[:, :1] * dq + h[:, 1:] * qd_i
    qd = hd[:, :1] * dq + hd[:, 1:] * qd_i
    qdd = hdd[:, :1] * dq + hdd[:, 1:] * qd_i
    speed = float(np.abs(qd[:, ARM]).max())
    tau9 = np.zeros(9)
    peak, ratio = 0.0, 0.0
    eff = model.effort_limit[ARM]
    for k in range(n):
        tau = kin.rnea(q[k], qd[k], qdd[k])
        actuation.actuators_from_generalized(float(q[k, 2]), tau, out=tau9)
        peak = max(peak, float(np.abs(tau9).max()))
        ratio = max(ratio, float((np.abs(tau9[4:]) / eff).max()))
    return speed, peak, ratio


def check(model, q_i, qd_i, q_star, t_s, v_max=None, tau_max=TORQUE_LIMIT_NM,
          torque_margin=TORQUE_MARGIN):
    """Feasibility of the TBG joint path q_i -> q* in t_s (module docstring); ``v_max``
    defaults to the URDF's arm joint speed rating (pi/2 rad/s, youbot-facts.md); the path may
    use ``torque_margin`` of ``tau_max``."""
    if v_max is None:
        v_max = float(np.min(model.velocity_limit[ARM]))
    kin = Kinematics(model)
    speed, torque, ratio = path_peaks(model, q_i, qd_i, q_star, t_s, kin=kin)
    tau_path = torque_margin * tau_max
    ok = speed <= v_max and torque <= tau_path
    # shortest feasible t_s by bisection (speed and torque both fall with t_s, to gravity)
    lo, hi = 0.05, max(t_s, 0.1)
    while not _ok(kin, model, q_i, qd_i, q_star, hi, v_max, tau_path) and hi < 120.0:
        lo, hi = hi, hi * 2.0
    if hi >= 120.0:
        shortest = math.inf
    else:
        for _ in range(25):
            mid = 0.5 * (lo + hi)
            if _ok(kin, model, q_i, qd_i, q_star, mid, v_max, tau_path):
                hi = mid
            else:
                lo = mid
            if hi - lo < 1e-3:
                break
        shortest = hi
    reason = '' if ok else (
        f'predicted peak arm speed {speed:.2f} rad/s (limit {v_max:.2f}) / torque '
        f'{torque:.1f} N m (limit {tau_path:g}, {torque_margin:.0%} of the {tau_max:g} N m '
        f'clamp) at t_s = {t_s:g} s; shortest feasible t_s {shortest:.2f} s')
    return Feasibility(ok, float(t_s), speed, torque, ratio, shortest, reason)


def _ok(kin, model, q_i, qd_i, q_star, t_s, v_max, tau_max):
    s, tq, _ = path_peaks(model, q_i, qd_i, q_star, t_s, n=41, kin=kin)
    return s <= v_max and tq <= tau_max
