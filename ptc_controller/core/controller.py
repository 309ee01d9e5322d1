"""The predefined-time hierarchical controller: one ``step(t, q, qd)`` per control tick.

Pipeline per tick (paper eq. 33 plus a posture level):
  model     A, b, EE pose, J, J' qd                                  (model.RobotModel)
  tasks     pose error e_r, J_r, J_r' qd (eq. 30-32); TBG references (eq. 2-4) and the
            task input u_r (eq. 6, or the PD-like law); joint-limit activations and targets
            (eq. 27-29, smooth); posture target
  hierarchy tau (8,) by eq. 16/33 with the A-weighted inverses and the smooth
            active-set combination of the limit rows (tasks/joint_limits.py)
  mapping   9 actuator torques, inverse of eq. 26                     (actuation.py)

Goals and windows. ``set_goal(t, p, Q)`` starts a TBG window at t_i = t (t_f = t + t_s). The
initial errors e_1i, e_2i are captured from the state at the next ``step`` (the robot may be
moving); if that step's time t_k is later than t_i the captured error is extrapolated back to
t_i, e_1i = e(t_k) - (t_k - t_i) e'(t_k), e_2i = e'(t_k) (first order: exact for the usual
case t_k = t_i, and the node calls set_goal with the state's own stamp). Passing q, qd to
set_goal captures them immediately. A step with t < t_i evaluates the TBG at t_i.

Before any goal the controller holds the pose of its first step: that pose becomes the goal
with *no* TBG window (references identically zero), so eq. 6 regulates the error, which is
zero at that instant, and the STC rejects disturbances. ``hold()`` does the same at any time.

Beyond the paper (each documented where it lives):
  - the lowest posture level (tasks/posture.py), released smoothly while the pose level is
    near-singular (``posture_weight``, from the previous tick's smallest eigenvalue);
  - the damped inverse near singularities (hierarchy.py);
  - back-calculation anti-windup of the STC integrator for the part of u_r the hierarchy
    cannot realise (super_twisting.py); zero whenever the hierarchy realises u_r.
"""
import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from ptc_controller.core import actuation
from ptc_controller.core.hierarchy import HierarchicalInverseDynamics
from ptc_controller.core.super_twisting import PDLike, SuperTwisting
from ptc_controller.core.tasks.joint_limits import JointLimits, smoothstep5_scalar
from ptc_controller.core.tasks.pose import PoseTask
from ptc_controller.core.tasks.posture import Posture
from ptc_controller.core.tbg import TimeBaseGenerator

ARM = slice(3, 8)          # arm joints in q (model.JOINT_NAMES)
NOMINAL_DT = 0.002         # first integrator step before any period has been measured
MAX_DT = 0.05              # a longer gap (paused sim) does not wind the integrator up
# Goal plausibility (``goal_problem``; the node rejects such goals, README "Safety and bad
# input"): the end-effector height is set by the arm alone (planar base), so a goal whose
# height is out of the arm's reach band can never be reached; a goal farther than this
# horizontally from the base is taken for a unit or frame mistake (measured: up to 10 m in
# one 4 s window stays within every limit; 100 m does not: arm joints cross their limits).
MAX_GOAL_DISTANCE = 10.0   # m, horizontal, from the base's current position
REACH_CHAIN = ('arm_joint_2', 'arm_joint_3', 'arm_joint_4', 'arm_joint_5', 'end_effector')


def _fast_model_terms(model):
    """``model.compute`` in fewer, cheaper Pinocchio calls for a model.RobotModel (None for
    any other model object): CRBA, RNEA at qdd = 0, forward kinematics with qdd = 0 (for the
    classical drift J' qd), the end-effector placement and Jacobian. computeAllTerms also
    computes terms the controller never uses (centre of mass, its Jacobian, energies, all
    joint Jacobians); the results agree to rounding (~1e-15)."""
    from ptc_controller.core.model import ModelTerms, RobotModel
    if not isinstance(model, RobotModel):
        return None
    import pinocchio as pin
    mod, data, fid = model.model, model.data, model.ee_frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    crba, nle, fk = pin.crba, pin.nonLinearEffects, pin.forwardKinematics
    place, jacs, jac = pin.updateFramePlacement, pin.computeJointJacobians, pin.getFrameJacobian
    drift = pin.getFrameClassicalAcceleration
    full = model._full if model._symmetrize else None
    zero = np.zeros(model.nv)

    def terms(q, qd):
        fk(mod, data, q, qd, zero)       # placements, velocities, accelerations at qdd = 0
        A = crba(mod, data, q)
        if full is not None:
            A = full(A)
        b = nle(mod, data, q, qd)
        jacs(mod, data, q)
        placement = place(mod, data, fid)
        return ModelTerms(A, b, placement.translation.copy(), placement.rotation,
                          jac(mod, data, fid, lwa), drift(mod, data, fid, lwa).vector)
    return terms


def posture_weight(min_eig, eps):
    """Posture-level weight: 1 when the pose level is regular (smallest eigenvalue of
    J A^-1 N J^T >= 2 eps), 0 at or below the damping threshold eps, quintic in between."""
    if eps <= 0.0:
        return 1.0
    return smoothstep5_scalar(min_eig / eps - 1.0)


@dataclass
class StepResult:
    actuator_torque: np.ndarray      # (9,) ACTUATOR_NAMES order [N m]
    generalized_torque: np.ndarray   # (8,) JOINT_NAMES order
    task_error: np.ndarray           # (6,) e_r = [e_p; e_Q]
    task_error_rate: np.ndarray      # (6,) e_r'
    reference: np.ndarray            # (6,) e^d (TBG)
    reference_rate: np.ndarray       # (6,) e^d'
    sliding_surface: np.ndarray      # (6,) s (eq. 6)
    integrator: np.ndarray           # (6,) v (eq. 6), the value used in this step's u
    task_input: np.ndarray           # (6,) u_r
    limit_activation: np.ndarray     # (10,) [arm_joint_1_lower, arm_joint_1_upper, ...]
    ee_position: np.ndarray          # (3,)
    ee_quaternion: np.ndarray        # (4,) w, x, y, z (w >= 0)
    window_active: bool
    t_i: float                       # None before the first goal
    t_f: float
    timings: dict                    # seconds: model, tasks, hierarchy, mapping, total
    reference_accel: np.ndarray = None  # (6,) e^d'' (feed-forward of eq. 6)
    damping_active: bool = False     # the pose level's inverse was damped (near-singular)
    pose_min_eigenvalue: float = float('nan')
    hierarchy_solves: int = 1        # 2^(joints in activation transition)
    extra: dict = field(default_factory=dict)


class PredefinedTimeController:
    """``PredefinedTimeController(model, gains, kind='stc'|'pd', posture=True)``.

    ``model``: a model.RobotModel (the controller's possibly scaled model); ``gains``: a
    params.Gains. Limits are taken from the model for the 5 arm joints.
    """

    def __init__(self, model, gains, kind='stc', posture=True):
        if kind not in ('stc', 'pd'):
            raise ValueError(f"kind must be 'stc' or 'pd', got {kind!r}")
        self.model, self.gains, self.kind = model, gains, kind
        nv = model.nv
        self.pose = PoseTask(nv)
        arm_idx = np.arange(nv)[ARM]
        self.limits = JointLimits(arm_idx, model.lower[ARM], model.upper[ARM],
                                  gains.buffer_fraction, gains.ramp_fraction,
                                  gains.kp_limit, gains.kd_limit)
        self.posture = (Posture(model, arm_idx, gains.posture_kp, gains.posture_kd,
                                gains.posture_reference) if posture else None)
        self.hid = HierarchicalInverseDynamics(nv, gains.damping_threshold)
        self.tbg = TimeBaseGenerator(gains.t_s, r=gains.tbg_degree)
        if kind == 'stc':
            self.law = SuperTwisting(6, gains.k_fr, gains.k1, gains.k2, gains.antiwindup_time)
        else:
            self.law = PDLike(6, gains.pd_kp, gains.pd_kd)
        self._eye_arm = np.eye(nv)[:, arm_idx]      # unit columns e_j of the arm joints
        self._tau9 = np.zeros(9)
        self._deficit = np.zeros(6)
        self._post_weight = 1.0
        # [e_1i; e_2i] and the references [e^d; e^d'; e^d''] as rows of two buffers, so the
        # TBG references are one (3 x 2) @ (2 x 6) product per tick
        self._initial = np.zeros((2, 6))
        self.e1i, self.e2i = self._initial
        self._refs = np.zeros((3, 6))
        self._e1d, self._e2d, self._ff = self._refs
        self._h = np.zeros((3, 2))                 # [[h1, h2], [h1', h2'], [h1'', h2'']]
        self._h_flat = self._h.ravel()
        self._fast_model = _fast_model_terms(model)
        self.has_goal = False        # False until the first step (then: hold start pose)
        self.window = False          # a TBG window has been started (t_i, t_f valid)
        self._capture = False        # e_1i, e_2i still to be captured at the next step
        self.t_i = self.t_f = None
        self._t_prev = None
        self._reach = None           # (arm_joint_2 height, reach bound), see goal_problem

    # ------------------------------------------------------------------ goals
    def set_goal(self, t, position, quat_wxyz, q=None, qd=None):
        """New goal: TBG window [t, t + t_s]; returns t_f. Restarts the STC integrator."""
        self.pose.set_goal(position, quat_wxyz)
        self.t_i = float(t)
        self.tbg.restart(self.t_i)
        self.t_f = self.tbg.t_f
        self.has_goal, self.window, self._capture = True, True, True
        self.law.reset()
        if q is not None:
            self._capture_initial_errors(self.t_i, np.asarray(q, float), np.asarray(qd, float))
        return self.t_f

    def goal_problem(self, position, q):
        """None if ``position`` is plausible from configuration ``q``, else the reason.

        Rejected: a height outside [h_s - R, h_s + R] (h_s = height of the arm_joint_2 axis,
        constant on the planar base; R = the sum of the link offsets from there to the end
        effector, an upper bound on its reach), or a horizontal distance from the base
        above MAX_GOAL_DISTANCE.
        """
        if self._reach is None:
            pts = [self.model.frame_pose(np.zeros(self.model.nv), f)[0] for f in REACH_CHAIN]
            reach = float(sum(np.linalg.norm(b - a) for a, b in zip(pts, pts[1:])))
            self._reach = (float(pts[0][2]), reach)
        h_s, reach = self._reach
        z = float(position[2])
        if not h_s - reach <= z <= h_s + reach:
            return (f'goal height z={z:.3f} m is outside the arm\'s reach band '
                    f'[{h_s - reach:.3f}, {h_s + reach:.3f}] m')
        dist = float(np.hypot(position[0] - q[0], position[1] - q[1]))
        if dist > MAX_GOAL_DISTANCE:
            return (f'goal is {dist:.1f} m from the base horizontally (more than '
                    f'{MAX_GOAL_DISTANCE:g} m: unit or frame mistake?)')
        return None

    def hold(self, q=None, qd=None):
        """Hold the current EE pose (at the next step, or of q if given) with no TBG window."""
        self.window, self._capture = False, False
        self.t_i = self.t_f = None
        for arr in (self.e1i, self.e2i, self._e1d, self._e2d, self._ff):
            arr.fill(0.0)                # no window: references identically zero
        self.law.reset()
        if q is None:
            self.has_goal = False    # the next step takes its own pose as the goal
        else:
            p, R = self.model.ee_pose(np.asarray(q, float))
            from ptc_controller.core.rotations import quaternion_from_matrix
            self.pose.set_goal(p, quaternion_from_matrix(R))
            self.has_goal = True
            if self.posture is not None:
                self.posture.capture(np.asarray(q, float))

    def _capture_initial_errors(self, t, q, qd):
        terms = self.model.compute(q, qd)
        self.pose.update(terms, qd)
        self._set_initial(t, q)

    def _set_initial(self, t, q):
        if self.posture is not None:
            self.posture.capture(q)
        lag = max(t - self.t_i, 0.0)
        np.multiply(self.pose.e_dot, -lag, out=self.e1i)
        self.e1i += self.pose.e                    # back to t_i (first order)
        self.e2i[:] = self.pose.e_dot
        self._capture = False

    # ------------------------------------------------------------------ one tick
    def step(self, t, q, qd):
        c0 = time.perf_counter()
        fast = self._fast_model
        terms = self.model.compute(q, qd) if fast is None else fast(q, qd)
        c1 = time.perf_counter()

        if not self.has_goal:  # first step: hold the start pose (no window)
            from ptc_controller.core.rotations import quaternion_from_matrix
            self.pose.set_goal(terms.ee_position, quaternion_from_matrix(terms.ee_rotation))
            self.has_goal = True
            if self.posture is not None:
                self.posture.capture(q)
        pose = self.pose.update(terms, qd)
        if self._capture:
            self._set_initial(t, q)
        u = self._task_input(t)
        lim = self.limits.update(q, qd)
        qdd_post = self.posture.update(q, qd) if self.posture is not None else None
        c2 = time.perf_counter()

        tau, solves, achieved = self._hierarchy(terms, pose, u, lim, qdd_post)
        # anti-windup (back-calculation): the part of u the hierarchy could not realise
        np.subtract(u, achieved, out=self._deficit)
        self.law.back_calculate(self._deficit)
        c3 = time.perf_counter()
        actuation.actuators_from_generalized(float(q[2]), tau, out=self._tau9)
        c4 = time.perf_counter()

        law = self.law
        return StepResult(
            actuator_torque=self._tau9.copy(), generalized_torque=tau,
            task_error=pose.e.copy(), task_error_rate=pose.e_dot.copy(),
            reference=self._e1d.copy(), reference_rate=self._e2d.copy(),
            sliding_surface=law.s.copy(), integrator=law.v.copy(), task_input=u.copy(),
            limit_activation=lim.side_activation.copy(),
            ee_position=terms.ee_position, ee_quaternion=np.array(pose.quaternion),
            window_active=bool(self.window and self.t_i <= t <= self.t_f),
            t_i=self.t_i, t_f=self.t_f,
            timings={'model': c1 - c0, 'tasks': c2 - c1, 'hierarchy': c3 - c2,
                     'mapping': c4 - c3, 'total': c4 - c0},
            reference_accel=self._ff.copy(), damping_active=self._pose_damped,
            pose_min_eigenvalue=self._pose_min_eig, hierarchy_solves=solves)

    def _task_input(self, t):
        """TBG references (Theorem 1) and u_r (eq. 6 or the PD-like law)."""
        if self.window:
            # [e^d; e^d'; e^d''] = [[h1, h2], [h1', h2'], [h1'', h2'']] @ [e_1i; e_2i]
            self._h_flat[:] = self.tbg.evaluate_scalar(max(t, self.t_i))
            np.matmul(self._h, self._initial, out=self._refs)
        dt = NOMINAL_DT if self._t_prev is None else min(max(t - self._t_prev, 0.0), MAX_DT)
        self._t_prev = t
        return self.law.update(self.pose.e, self.pose.e_dot, self._e1d, self._e2d, self._ff, dt)

    def _hierarchy(self, terms, pose, u, lim, qdd_post):
        """tau of eq. 33 (+ posture level), blended over the limit rows in transition.

        Also returns the pose-task acceleration the controller's own model predicts for that
        tau (equal to u whenever the hierarchy can realise u, whatever the plant's error).
        """
        hid = self.hid
        self._pose_min_eig, self._pose_damped = float('inf'), False
        # one solve: L^-1 [b, J_r^T, e_j (arm)]; limit and posture rows are arm unit rows
        Mt_r, Mt_arm = hid.factor(terms.A, terms.b, pose.J.T, self._eye_arm)
        mu_r = hid.drift(Mt_r, pose.Jdot_qd)
        mu_arm = hid.Lb @ Mt_arm              # unit rows: J' = 0, mu_j = -(A^-1 b)_j
        pose_level = (Mt_r, u - mu_r)
        post_level = None if qdd_post is None else (Mt_arm, qdd_post + mu_arm)
        act = lim.activation
        on = np.flatnonzero(act > 0.0) if lim.any_active else ()
        self._solves = 0
        if not len(on):
            z = self._solve_below([], pose_level, post_level)
        else:
            mu_arm = -mu_arm
            Mt_l = Mt_arm[:, on]
            r_l = lim.target[on] - mu_arm[on]
            a = act[on]
            full = a >= 1.0
            trans = np.flatnonzero(~full)
            if not trans.size:
                z = self._solve_below([(Mt_l, r_l)], pose_level, post_level)
            else:
                z = np.zeros(self.model.nv)
                for chosen in itertools.product((False, True), repeat=trans.size):
                    chosen = np.array(chosen)
                    w = np.prod(np.where(chosen, a[trans], 1.0 - a[trans]))
                    rows = full.copy()
                    rows[trans[chosen]] = True
                    head = [(Mt_l[:, rows], r_l[rows])] if rows.any() else []
                    z += w * self._solve_below(head, pose_level, post_level)
        # the posture level is released near pose singularities (see tasks/posture.py);
        # its weight for the next tick follows this tick's smallest pose eigenvalue
        self._post_weight = posture_weight(self._pose_min_eig, self.gains.damping_threshold)
        return hid.L @ z, self._solves, hid.achieved(Mt_r, z, mu_r)

    def _solve_below(self, head, pose_level, post_level):
        """z for [limits..., pose, (posture)], the posture blended in by its weight."""
        hid, w = self.hid, self._post_weight
        k = len(head)
        if post_level is None or w <= 0.0:
            hid.solve(head + [pose_level])
            self._note_pose_level(k)
            self._solves += 1
            return hid.z
        hid.solve(head + [pose_level, post_level])
        self._note_pose_level(k)
        self._solves += 1
        if w >= 1.0:
            return hid.z
        z1 = hid.z.copy()
        hid.solve(head + [pose_level])
        self._solves += 1
        return w * z1 + (1.0 - w) * hid.z

    def _note_pose_level(self, k):
        """Pose-level damping diagnostics, worst over this tick's solves (k = level index)."""
        self._pose_min_eig = min(self._pose_min_eig, self.hid.min_eigenvalue[k])
        self._pose_damped = self._pose_damped or self.hid.damped[k]
