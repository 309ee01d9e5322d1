"""Joint-space TBG path q(t_i) -> q* and the posture task that tracks it (issue 13, item 1;
the controller's ``reach='goal_aware'``, the node's default; the paper reach's posture is
tasks/posture.py).

Reference. The same TBG of eq. 2-4 that shapes the task error (Theorem 1: e^d = h1 e_1i +
h2 e_2i) is applied to the *joint* error q - q* (q* from core/goal_ik.py):

    q_ref(t)   = q* + h1(t) (q_i - q*) + h2(t) qd_i (+ b(x) delta)
    qd_ref(t)  =      h1'(t) (q_i - q*) + h2'(t) qd_i (+ b'(x) delta)
    qdd_ref(t) =      h1''(t)(q_i - q*) + h2''(t) qd_i (+ b''(x) delta)

so q_ref(t_i) = q_i, qd_ref(t_i) = qd_i (no jump at goal time, eq. 3) and q_ref = q*,
qd_ref = qdd_ref = 0 from t_f on (eq. 2-3). The TBG here is eq. 2-4's polynomial of degree
r = 7 with its extra freedom spent on the least squared acceleration (``PATH_TBG``; core/tbg.py,
where the r = 5 quintic is also every least-jerk profile): its speed h1'(q_i - q*) + ...
peaks at 49/32 = 1.531 |q_i - q*| / t_s per joint instead of the quintic's 15/8 = 1.875
(``PATH_RATE_PEAK``; core/feasibility.py, goal_ik's speed box), for a peak acceleration 7 %
higher. Why (session 12): at t_s = 2 s a quarter of the sweep's goals were infeasible at the
arm's rated speed on the quintic path (README "Random reaches"), most of them by less than
25 %.
Optional via bump (beyond the paper): b(x) = 64 x^3 (1 - x)^3, x = (t - t_i)/t_s; b = b' = b''
= 0 at both ends and b(1/2) = 1, so every boundary condition above still holds. The goal
planner (core/goal_plan.py) picks delta when the straight path passes near a pose singularity.

Posture task (``JointPathPosture``, lowest level). With a path started it asks, for all 8
joints (base AND arm), in the null space of the limit and pose levels,

    qdd* = qdd_ref - K_p (q - q_ref) - K_d (qd - qd_ref) - K_i int (q - q_ref) dt.

Deviation from tasks/posture.py (which holds the start arm shape and leaves the base free):
the base rows are needed because the A-weighted inverse (eq. 15) otherwise leaves the heavy
base behind and the light arm carries the motion into a limit or a singularity (issue 13).

Singular phase (the controller's ``singular_phase``; default 'demote_direction'). Where the pose
level is near-singular (its smallest eigenvalue lambda below 2 eps, eps the damping threshold)
the 6 task rows no longer fix the motion, and the damped (or released) pose level leaves
its weak directions free. Since the pose references are this path's image (below), the path
level alone then describes the same motion without any singularity (joint space has none):
  - 'demote_direction' (default, tasks/singular_phase.DirectionDemotion): only the pose level's weak
    directions give way: its rows are taken in the eigenbasis of J A^-1 J^T and the row of
    eigenvalue lambda_k gets the activation posture_weight(lambda_k, eps), so the STC keeps
    the regular directions and the path level below fills the weak ones. Known defect
    (session 5): at the tool-vertical singularity the weak eigenvalue (~170 sigma^2, the
    light wrist) crosses [eps, 2 eps] within one 2 ms tick, and arm_joint_5 can take 13-100
    rad/s for a few ticks (sweep chain 8 link 3, nominal, t_s = 4 s: 13.3 rad/s);
  - 'demote_kinematic' (``KinematicDemotion``, session 5, selectable): the same hand-over,
    with the rows in J's singular basis faded by their singular value over (0.02, 0.06)
    (see the class). It fixes that crossing (0.98 rad/s) but not as the default: in the full
    sweep it lowered the nominal cells (t_s = 2 s 73 -> 67 %, t_s = 4 s above pi/2 0 -> 3 %:
    near-singular starts, where rows that are not J A^-1 J^T-orthogonal leave a damped
    remainder) while under model error it removed the crossings (chained, t_s >= 2 s: 1-3 %
    -> 0 %); README "Random reaches" has both sweeps;
  - 'demote' (``PathDemotion``): the whole *pose* level's weight is posture_weight(lambda,
    eps): 1 above 2 eps, 0 (floored at DEMOTED_WEIGHT) at eps, C2 in between; the torque is the
    blend of the solutions with and without the pose level (level_stack.py), so in the
    singular phase the path level under the limit rows carries the robot and the pose level
    takes over again once regular. The pose law's anti-windup sees the achieved e'' of the
    blend, so the STC integrator does not wind up meanwhile.
  - 'release': the *path* level's weight is that function (sessions 2-3's default; kept for
    comparison): the damped pose level alone moves the robot through the singular phase.
Measured (40 seeded sweep reaches, t_s = 4 s, in-process, /tmp scripts of the session that
chose it; the sweep in ``ptc bench paper`` measures the default): nominal, release ->
demote: converged without crossing 38 -> 39 of 40, above pi/2 rad/s 8 -> 3 (the pose
level's weak-direction transients of up to 47 rad/s are gone); 0.8 model + force with the
'reaches' gains: whole-level demotion with the PD 100/20 -> with the path PID below: 36 -> 37
of 40, above pi/2 rad/s 15 -> 4, crossings 2 -> 0. Per direction ('demote_direction') instead
of the whole level, with the rated-speed rows, on 9 reaches that exceeded pi/2 with the
whole-level demotion: 9 -> 1 above pi/2 (max 1.61 rad/s), all converged.
Path gains (gains.path_kp/kd/ki = 1200/60/8000, a triple pole at -20 rad/s): under the 0.8
model the path level alone holds the 2-D self-motion, and a PD leaves a deviation ~ deficit
/ (0.8 K_p) that grows into the singular phases (measured: 0.35 rad within 0.4 s with
100/20); the integral term (clamped at INTEGRAL_LIMIT per joint, reset at each path start unless
the goal switch is bumpless, core/goal_switch.py)
removes the steady part, which the demoted pose level cannot correct at a singular q*
(40 reaches, 0.8 model: PD 1200/60 -> PID: pose error at t_f of a singular q* 8.2 -> 2.4 mm,
of a buffer q* 5.1 -> 0.46 mm).
Without a path (no q* given, a hold, or an unreachable goal) the task is the default posture
task it wraps (``fallback``).

Pose reference "joint path" (``JointPathPoseReference``, an option of core/tracking.py).
Deviation from Theorem 1's e^d = h1 e_1i + h2 e_2i: e^d(t) = e(q_ref(t)), the task error of
the joint path, with e^d' = J_r(q_ref) qd_ref and e^d'' = J_r qdd_ref + J_r' qd_ref. It is still
a TBG-shaped reference: e^d(t_i) = e_1i, e^d'(t_i) = e_2i (q_ref(t_i) = q_i, qd_ref(t_i) = qd_i)
and e^d = e^d' = e^d'' = 0 from t_f on (q_ref = q*, an exact IK solution, at rest), so eq. 6
keeps its predefined-time argument (s = 0 => e = e^d, which vanishes at t_f). Reason: the
straight task-space path of the paper's reference forces the 2-D self-motion through
configurations nobody chose (limits, singularities, 7-73 rad/s arm speeds, issue 13); the
image of a joint path is consistent with the posture level (both are satisfied at q = q_ref)
and its joint speeds are known at goal time. A path whose orientation passes 180 deg from
the goal keeps its Q_e continuous (tasks/pose.py "Cover"), so every accepted plan uses it
(sessions 2-3 fell back to Theorem 1's references for such a path, which then disagreed
with the path level: measured 5 of 100 sweep goals at t_s = 4 s, all converged with the
continuous cover, nominal).
"""
import numpy as np
import pinocchio as pin

from ptc_controller.core import fast_tasks
from ptc_controller.core.model import ModelTerms
from ptc_controller.core.robot import MAX_DT
from ptc_controller.core.tasks.base import Level, Task, unit_rows_t
from ptc_controller.core.tasks.pose import PoseTask
from ptc_controller.core.tasks.posture import posture_weight
from ptc_controller.core.tbg import TimeBaseGenerator, rate_peak

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
SINGULAR_PHASES = ('demote', 'demote_direction', 'demote_kinematic', 'release', 'none')
INTEGRAL_LIMIT = 0.05    # rad s, per joint: the path level's integral term's clamp
PATH_TBG = {'r': 7, 'criterion': 'acceleration'}   # the joint path's TBG (module docstring)
PATH_RATE_PEAK = rate_peak(**PATH_TBG)              # 49/32: peak speed x t_s / distance


def bump(x, t_s):
    """(b, b', b'') of b(x) = 64 x^3 (1 - x)^3 in time, x = (t - t_i)/t_s clipped to [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    u, v = x * (1.0 - x), 1.0 - 2.0 * x
    return 64.0 * u ** 3, 192.0 * u * u * v / t_s, 192.0 * (2.0 * u * v * v - 2.0 * u * u) / t_s ** 2


class JointTBGReference:
    """q_ref, qd_ref, qdd_ref (n,) on one TBG window; ``evaluate(t)`` fills them."""

    def __init__(self, n, t_s, r=PATH_TBG['r'], criterion=PATH_TBG['criterion']):
        self.tbg = TimeBaseGenerator(t_s, r=r, criterion=criterion)
        self.n = n
        # rows of one buffer (fast_tasks.joint_ref's layout); PTC_TASKS=reference: numpy
        self._buf = np.zeros((7, n))
        self.q_star, self.dq, self.qd_i, self.delta, self.q, self.qd, self.qdd = self._buf
        self.fast = fast_tasks.fast()
        self.active = False
        self._t = None               # time of the last evaluate (cache)

    def start(self, t_i, q_i, qd_i, q_star, delta=None, t_s=None):
        """A path from (q_i, qd_i) at t_i to q* at t_i + t_s (``t_s``: default the last)."""
        self.tbg.restart(t_i, t_s)
        self.q_star[:] = q_star
        self.dq[:] = np.asarray(q_i, float) - self.q_star
        self.qd_i[:] = qd_i
        self.delta[:] = 0.0 if delta is None else delta
        self.active, self._t = True, None

    def hold(self, q=None):
        """No path: q_ref = q (or the last q*), rates zero; ``active`` False."""
        self.active, self._t = False, None
        if q is not None:
            self.q_star[:] = q
        self.dq.fill(0.0)
        self.qd_i.fill(0.0)
        self.delta.fill(0.0)

    def evaluate(self, t):
        """Fill q, qd, qdd at time t (before t_i: the values at t_i); returns self."""
        if t == self._t:
            return self
        self._t = t
        if not self.active:
            self.q[:] = self.q_star
            self.qd.fill(0.0)
            self.qdd.fill(0.0)
            return self
        if self.fast:
            tbg = self.tbg
            t = max(t, tbg.t_i)
            fast_tasks.joint_ref(self._buf, *tbg.evaluate_scalar(t), (t - tbg.t_i) / tbg.t_s,
                                 tbg.t_s)
            return self
        h1, h2, h1d, h2d, h1dd, h2dd = self.tbg.evaluate_scalar(max(t, self.tbg.t_i))
        np.multiply(h1, self.dq, out=self.q)
        self.q += h2 * self.qd_i
        self.q += self.q_star
        np.multiply(h1d, self.dq, out=self.qd)
        self.qd += h2d * self.qd_i
        np.multiply(h1dd, self.dq, out=self.qdd)
        self.qdd += h2dd * self.qd_i
        if self.delta.any():
            b, bd, bdd = bump((max(t, self.tbg.t_i) - self.tbg.t_i) / self.tbg.t_s, self.tbg.t_s)
            self.q += b * self.delta
            self.qd += bd * self.delta
            self.qdd += bdd * self.delta
        return self

    def target(self, q, qd, kp, kd):
        """qdd* = qdd_ref - K_p (q - q_ref) - K_d (qd - qd_ref) (call after evaluate)."""
        return self.qdd - kp * (q - self.q) - kd * (qd - self.qd)


class JointPathPosture(Task):
    """The lowest level: the joint TBG path for all nv joints while ``reference.active``,
    else the wrapped default posture task ``fallback`` (tasks/posture.Posture or None).
    ``released_by``: the task (the pose task) whose conditioning releases the path level
    (posture_weight with threshold ``eps``); None: never released; ``held_while``: an
    object whose ``active`` True keeps the level unreleased (the singular phase 'demote')."""

    name = 'posture'

    def __init__(self, nv, reference, kp=25.0, kd=10.0, fallback=None, released_by=None,
                 eps=0.0, held_while=None, ki=0.0):
        self.reference, self.fallback = reference, fallback
        self.ki = float(ki)
        self.integral = np.zeros(nv)     # int (q - q_ref) dt over the current path
        self.carry_integral = False      # keep it from one path to the next (capture)
        self._t_prev = None
        self.held_while = held_while     # e.g. the pose's JointPathPoseReference: never
        #                                  released while it is active (the pose level is
        #                                  demoted instead, PathDemotion)
        self.released_by, self.eps = released_by, float(eps)
        self.kp, self.kd = float(kp), float(kd)
        self.jacobian_t = unit_rows_t(nv, range(nv))
        self._empty = Level(unit_rows_t(nv, ()), np.zeros(0))
        self.fast = fast_tasks.fast()    # the target by fast_tasks.path_target

    def capture(self, q):
        """A new motion starts at q: the integral restarts, unless ``carry_integral`` (the
        bumpless goal switch, core/goal_switch.py: int (q - q_ref) dt is a joint-space
        estimate of the null-space part of the perturbation, the same for the next path)."""
        if not self.carry_integral:
            self.integral.fill(0.0)
        self._t_prev = None
        if self.fallback is not None:
            self.fallback.capture(q)

    def _integrate(self, t, q):
        """integral += (q - q_ref) dt, each joint clamped to +-INTEGRAL_LIMIT (anti-windup)."""
        dt = 0.0 if self._t_prev is None else min(max(t - self._t_prev, 0.0), MAX_DT)
        self._t_prev = t
        self.integral += (q - self.reference.q) * dt
        np.clip(self.integral, -INTEGRAL_LIMIT, INTEGRAL_LIMIT, out=self.integral)

    def compute(self, t, q, qd, terms):
        ref = self.reference
        if not ref.active:
            if self.fallback is None:
                return self._empty
            return self.fallback.compute(t, q, qd, terms)
        ref.evaluate(t)
        weight = 1.0
        report = None if self.released_by is None else self.released_by.report
        held = self.held_while is not None and self.held_while.active
        if report is not None and not held:
            weight = posture_weight(report.min_eigenvalue, self.eps)
        if self.fast and ref.fast:
            dt = 0.0
            if self.ki:
                dt = 0.0 if self._t_prev is None else min(max(t - self._t_prev, 0.0), MAX_DT)
                self._t_prev = t
            target = np.empty(self.integral.shape[0])   # a Level may be kept: a new array
            fast_tasks.path_target(ref._buf, np.asarray(q, dtype=float),
                                   np.asarray(qd, dtype=float), self.kp, self.kd, self.ki, dt,
                                   INTEGRAL_LIMIT, self.integral, target)
            return Level(self.jacobian_t, target, weight=weight)
        target = ref.target(q, qd, self.kp, self.kd)
        if self.ki:
            self._integrate(t, q)
            target = target - self.ki * self.integral
        return Level(self.jacobian_t, target, weight=weight)

    def observe(self, report):
        self.report = report
        if self.fallback is not None:
            self.fallback.observe(report)


class JointPathPoseReference:
    """e^d, e^d', e^d'' = the pose task's error of the joint path (module docstring).

    ``pose``: the controller's PoseTask (for the goal); the model terms at q_ref are computed
    on a Pinocchio data of its own.
    """

    def __init__(self, model, reference, pose):
        self.model, self.reference, self.pose = model, reference, pose
        self.data = model.model.createData()
        self._pose = PoseTask(model.nv)
        self._pose.sign_hint = self._own_hint
        self._zero = np.zeros(model.nv)
        self.enabled = False         # the controller enables it for every accepted plan
        self._t_i = None             # the path whose Q_e the hint follows (None: none yet)

    def _own_hint(self):
        """The path's Q_e stays continuous in time (PoseTask "Cover"): its previous value,
        or None at a path's first evaluation (eta >= 0, as the captured e_1i)."""
        t_i = self.reference.tbg.t_i
        if self._t_i != t_i:
            self._t_i = None
            return None
        return self._pose.relative

    def hint(self):
        """For the controller's pose task (its ``sign_hint``): the path's Q_e of the last
        evaluation while active on the current path, else None (eta >= 0)."""
        if not self.active or self._t_i != self.reference.tbg.t_i:
            return None
        return self._pose.relative

    @property
    def active(self):
        return self.enabled and self.reference.active

    def fill_refs(self, t, refs):
        """``fill`` into the rows of refs (3 x 6): one forward kinematics (placements,
        velocities, qdd = 0 accelerations), the joint Jacobians from its placements, and the
        pose task's kernel (fast_tasks.pose_update) on the frame's terms."""
        if not self._pose.fast:
            return self.fill(t, *refs)
        ref = self.reference.evaluate(t)
        mod, data, fid = self.model.model, self.data, self.model.ee_frame_id
        pin.forwardKinematics(mod, data, ref.q, ref.qd, self._zero)
        pin.computeJointJacobians(mod, data)
        pl = pin.updateFramePlacement(mod, data, fid)
        rp = self._pose
        if rp.goal_quaternion is not self.pose.goal_quaternion or rp.anchor is not self.pose.anchor:
            rp.copy_goal(self.pose)
        rp.goal_position[:] = self.pose.goal_position
        rp.update_from(pl.rotation, pl.translation, pin.getFrameJacobian(mod, data, fid, _LWA),
                       pin.getFrameClassicalAcceleration(mod, data, fid, _LWA).vector, ref.qd)
        self._t_i = self.reference.tbg.t_i
        fast_tasks.path_refs(rp._buf, ref.qdd, refs)

    def fill(self, t, e1d, e2d, ff):
        """Write e(q_ref(t)), its rate and acceleration into e1d, e2d, ff."""
        ref = self.reference.evaluate(t)
        mod, data, fid = self.model.model, self.data, self.model.ee_frame_id
        pin.forwardKinematics(mod, data, ref.q, ref.qd, self._zero)
        pin.computeJointJacobians(mod, data, ref.q)
        pl = pin.updateFramePlacement(mod, data, fid)
        terms = ModelTerms(None, None, pl.translation.copy(), pl.rotation.copy(),
                           pin.getFrameJacobian(mod, data, fid, _LWA),
                           pin.getFrameClassicalAcceleration(mod, data, fid, _LWA).vector)
        rp = self._pose
        rp.copy_goal(self.pose)
        rp.update(terms, ref.qd)
        self._t_i = self.reference.tbg.t_i
        e1d[:] = rp.e
        e2d[:] = rp.e_dot
        ff[:] = rp.J @ ref.qdd + rp.Jdot_qd
