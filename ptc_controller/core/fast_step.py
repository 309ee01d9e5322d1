"""The goal-aware controller's usual tick after Pinocchio as ONE kernel call (issue 18, round 4).

Why. After round 3 (fast_tasks.py, fast_hierarchy.py) the default controller (reach
'goal_aware', the node's default) still made ~10 kernel calls and ~130 Python calls per tick;
profiled over ``ptc bench perf``'s replay states (README "Performance") the Python glue between
them (Level objects, the stack's packing, the per-task bookkeeping) cost as much as the kernels.
Here the tick of the usual case is: the model's Pinocchio calls (model.RobotModel.compute), the
joint path's reference (fast_tasks.joint_ref) and its frame terms (5 Pinocchio calls, as
tasks/joint_path.JointPathPoseReference.fill_refs), then ``fused_tick``: the joint-limit rows,
the rated-speed rows, the pose task (its error and its path references), eq. 6, the path
level's target, the level stack (fast_hierarchy._stack), the pose law's anti-windup input and
the actuator mapping with the torque clamp, in the order and with the formulas of the objects
it stands in for (it calls the same compiled functions, on the same buffers: the objects'
state afterwards is what their own ``compute``/``observe`` would have left).

When. ``FusedTick.applies(ctl)``: a controller of the default structure (stc law, tasks
[JointLimits 'pid', JointSpeedLimits, PoseTask with DirectionDemotion, JointPathPosture], the
fast stack and task kernels). Per tick (``ready``): a goal with its joint path active and no
capture pending; an anchored goal (tasks/pose.py "Anchor", goal_plan step 5: 53 of 90 seeded
sweep plans at t_s = 2 s) included, the kernel subtracting its offset from both e_Q as
PoseTask.update_from does. A tick where the pose level is near-singular (DirectionDemotion
rotates its rows into the eigenbasis of J A^-1 J^T) runs ``tasks_part``, then that matrix
and its eigh by DirectionDemotion.level's numpy/LAPACK routines (its bits), then
``rotated_stack`` (the rows' activations, stack_part): DirectionDemotion.level's Level object,
its per-eigenvalue Python calls and the copies cost more than its LAPACK calls (measured
round 5: a rotated tick 2.0x -> 1.5x a regular fused tick's median in one replay).
Any other tick is the general path (controller.step's task list), so every configuration
keeps working and the paths interleave freely (test/core/test_fast_step.py: fused ticks
equal the general fast path and the reference, PTC_TASKS=reference /
new_stack(impl='reference'), to test_fast_hierarchy.py's bounds).

The stack's whitened rows, drift and solution (``stack.L``/``stack.z``) and the tasks'
LevelReports (one object per level, updated in place) live in this object's buffers: valid
until the next tick (the torque is a new array). Measured in-process (README "Performance",
round 4): the goal-aware step's median 130 -> 78 us in one interleaved run (TSID's 41 us).
"""
import numpy as np
import pinocchio as pin

from ptc_controller.core import fast_tasks as ft
from ptc_controller.core.fast_hierarchy import FastLevelStack, _stack
from ptc_controller.core.fast_linalg import HAVE_NUMBA, band_weight, cholesky, njit
from ptc_controller.core.hierarchy import _lin_solve as lin_solve, sym_eigh
from ptc_controller.core.robot import MAX_DT, PERIOD_S
from ptc_controller.core.saturation import scaled_lower
from ptc_controller.core.super_twisting import SuperTwisting
from ptc_controller.core.tasks.base import LevelReport
from ptc_controller.core.tasks.joint_limits import JointLimits
from ptc_controller.core.tasks.joint_path import INTEGRAL_LIMIT, JointPathPosture
from ptc_controller.core.tasks.joint_speed import JointSpeedLimits
from ptc_controller.core.tasks.pose import PoseTask
from ptc_controller.core.tasks.posture import posture_weight
from ptc_controller.core.tasks.singular_phase import DirectionDemotion


@njit(cache=True)
def fused_tick(A, b, R, p, J, Jdq, q, qd, Rr, pr, Jr, Jdqr, hint, use_hint, anchored,
               offset, dt_track, torque_limit, clamp, scale, pose_buf, goal, path_buf, jbuf, refs,
               initial, aw_rate, st, track_deficit, lim_idx, lim, side, lim_act, lim_target,
               lim_v, lim_flags, lim_par, sp_idx, sp_on, sp_max, sp_par, sp_excess, sp_act,
               sp_target, sp_bias, path_par, integral, Jt, target, drift, act, starts,
               weights, eps, release, L, X, mu, z, mins, damped, tau9):
    """One tick (module docstring) on the objects' buffers: the tick's terms first, then the
    buffers (FusedTick.static). ``hint``: the path's Q_e of the last tick, the sign hint of
    both pose updates (``use_hint``); ``anchored``: both e_Q minus ``offset`` (3,).
    lim_flags = [any_active, pid, sp_zero] (in/out, 0/1); lim_par = [dt, kp, kd, ki, leak,
    v_max]; sp_par = [k_v, k_i, dt]; path_par = [kp, kd, ki, dt, integral limit]. Returns
    (solves, tau): solves 0 when A is not positive definite, and then nothing has been
    changed."""
    tau = np.empty(A.shape[0])
    if not tasks_part(A, L, q, qd, R, p, J, Jdq, Rr, pr, Jr, Jdqr, hint, use_hint, anchored,
                      offset, dt_track, pose_buf, goal, path_buf, jbuf, refs, initial,
                      aw_rate, st, lim_idx, lim, side, lim_act, lim_target, lim_v, lim_flags,
                      lim_par, sp_idx, sp_on, sp_max, sp_par, sp_excess, sp_act, sp_target,
                      sp_bias):
        return 0, tau
    nv = J.shape[1]
    pose_jt = pose_buf[ft.J0:ft.J0 + 6 * nv].reshape(6, nv).T      # J_r^T
    solves = stack_part(A, b, q, pose_jt, st[ft.U], pose_buf[ft.JD0:ft.JD0 + 6],
                        np.ones(6), np.eye(6), False, torque_limit, clamp, scale, jbuf, st,
                        track_deficit, lim_act, lim_target, sp_act, sp_target, path_par,
                        qd, integral, Jt, target, drift, act, starts, weights, eps, release,
                        L, X, mu, z, mins, damped, tau9, tau)
    return solves, tau


@njit(cache=True)
def tasks_part(A, L, q, qd, R, p, J, Jdq, Rr, pr, Jr, Jdqr, hint, use_hint, anchored,
               offset, dt_track, pose_buf, goal, path_buf, jbuf, refs, initial, aw_rate, st,
               lim_idx, lim, side, lim_act, lim_target, lim_v, lim_flags, lim_par, sp_idx,
               sp_on, sp_max, sp_par, sp_excess, sp_act, sp_target, sp_bias):
    """fused_tick's first half: the limit and speed rows, both pose updates, the path's
    references and eq. 6. False (nothing changed) when A is not positive definite."""
    if not cholesky(A, L):          # before any state moves: the caller's general path
        return False
    # joint-limit rows ('pid'), rated-speed rows
    any_active = ft.limits_update(q, qd, lim_idx, lim, side, lim_act, lim_target, lim_v,
                                  lim_flags[0] != 0.0, lim_flags[1] != 0.0, lim_par[0],
                                  lim_par[1], lim_par[2], lim_par[3], lim_par[4], lim_par[5])
    lim_flags[0] = 1.0 if any_active else 0.0
    sp_zero = ft.speed_rows(qd, sp_idx, sp_on, sp_max, sp_par[0], sp_par[1], sp_par[2],
                          sp_excess, sp_act, sp_target, sp_bias, lim_flags[2] != 0.0)
    lim_flags[2] = 1.0 if sp_zero else 0.0
    # the pose task (its hint: the path's Q_e of the last tick), then the path's references
    ft.pose_update(R, p, J, Jdq, qd, goal, hint, use_hint, pose_buf)
    ft.pose_update(Rr, pr, Jr, Jdqr, jbuf[ft.QDR], goal, hint, use_hint, path_buf)
    if anchored:        # PoseTask.update_from's e_Q -= offset (tasks/pose.py "Anchor"),
        for i in range(3):      # both tasks (the path's copies the goal's: copy_goal)
            pose_buf[ft.E0 + 3 + i] -= offset[i]
            path_buf[ft.E0 + 3 + i] -= offset[i]
    ft.path_refs(path_buf, jbuf[ft.QDDR], refs)
    e1 = pose_buf[ft.E0:ft.E0 + 6]
    e2 = pose_buf[ft.ED0:ft.ED0 + 6]
    ft.track_stc(e1, e2, refs, initial, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False, dt_track,
                 aw_rate, st)
    return True


@njit(cache=True)
def stack_part(A, b, q, pose_jt, pose_target, pose_drift, pose_act, U, rotated, torque_limit,
               clamp, scale, jbuf, st, track_deficit, lim_act, lim_target, sp_act, sp_target,
               path_par, qd, integral, Jt, target, drift, act, starts, weights, eps, release,
               L, X, mu, z, mins, damped, tau9, tau):
    """fused_tick's second half: the levels into the stack's rows (the pose level's rows
    pose_jt (nv x 6), targets, drift and activations as given: e_r's, or DirectionDemotion's
    rotated ones with ``rotated`` and its U), the path level's target, the stack, the
    anti-windup input (PoseTask.observe) and the mapping into tau9. Returns the solves."""
    m1, m2, m3 = starts[1], starts[2], starts[3]      # speed, pose, path rows start
    for j in range(m1):
        target[j] = lim_target[j]
        act[j] = lim_act[j]
    for j in range(m2 - m1):
        target[m1 + j] = sp_target[j]
        act[m1 + j] = sp_act[j]
    nv = pose_jt.shape[0]
    for i in range(6):
        target[m2 + i] = pose_target[i]
        drift[m2 + i] = pose_drift[i]
        act[m2 + i] = pose_act[i]
        for c in range(nv):
            Jt[c, m2 + i] = pose_jt[c, i]
    ft.path_target(jbuf, q, qd, path_par[0], path_par[1], path_par[2], path_par[3],
                   path_par[4], integral, target[m3:])
    solves = _stack(A, b, Jt, target, drift, act, starts, weights, eps, release, L, X, mu, z,
                    tau, mins, damped)
    if clamp and scale:         # core/saturation.py: the pose and path levels scaled
        scaled_lower(A, b, q, Jt, target, drift, act, starts, weights, eps, release, L, X,
                     mu, z, tau, mins, damped, torque_limit, tau9)
    ft.realised(z, X[:, 1 + m2:1 + m3], mu[m2:m3], U, rotated, st[ft.U], track_deficit,
                st[ft.DEFICIT])
    ft.actuate(q[2], tau, torque_limit, clamp, tau9)
    return solves


@njit(cache=True)
def rotated_stack(lam, U, eps, faded, rise, jt, target, drift, act, A, b, q, qd,
                  torque_limit, clamp, scale, jbuf, st, track_deficit, lim_act, lim_target, sp_act,
                  sp_target, path_par, integral, Jt, s_target, s_drift, s_act, starts, weights,
                  s_eps, s_release, L, X, mu, z, mins, damped, tau9, tau):
    """DirectionDemotion.level's rotated pose level: rows jt = J_r^T U, target u U, drift
    (J_r' qd) U (numpy's products, as the general path: the same bits), the activations
    posture_weight(lam_k, eps) (tasks/posture.py) of the eigenvalues lam of J A^-1 J^T,
    rise-limited to ``faded`` + ``rise`` (the last rotated tick's; rise inf: none), into
    act; then stack_part. Returns the solves."""
    for k in range(6):
        act[k] = min(band_weight(lam[k], eps), faded[k] + rise)
    return stack_part(A, b, q, jt, target, drift, act, U, True, torque_limit, clamp, scale,
                      jbuf, st,
                      track_deficit, lim_act, lim_target, sp_act, sp_target, path_par, qd,
                      integral, Jt, s_target, s_drift, s_act, starts, weights, s_eps,
                      s_release, L, X, mu, z, mins, damped, tau9, tau)


class FusedTick:
    """The fused tick of controller ``ctl`` (module docstring); ``FusedTick.applies(ctl)``
    first. ``ready(t)`` per tick, then ``run(t, q, qd, terms)`` -> (tau, solves) or None
    (A not positive definite: nothing changed, take the general path)."""

    @staticmethod
    def applies(ctl):
        tasks = ctl.tasks
        return (HAVE_NUMBA and ft.fast() and len(tasks) == 4
                and isinstance(ctl.stack, FastLevelStack)
                and isinstance(ctl.tracking.law, SuperTwisting) and ctl.tracking.fast
                and type(tasks[0]) is JointLimits and tasks[0].fast and tasks[0].mode == 'pid'
                and type(tasks[1]) is JointSpeedLimits
                and type(tasks[2]) is PoseTask and tasks[2].fast
                and type(tasks[2].demotion) is DirectionDemotion
                and type(tasks[3]) is JointPathPosture and tasks[3].fast
                and tasks[3].reference is ctl.joint_path and ctl.joint_path.fast
                and ctl.tracking.path is not None and ctl.tracking.path._pose.fast)

    def __init__(self, ctl):
        warm_up()
        self.ctl = ctl
        self.limits, self.speed, self.pose, self.path = ctl.tasks
        self.ref = ctl.tracking.path              # JointPathPoseReference
        nv = ctl.model.nv
        sizes = [self.limits.index.size, self.speed.index.size, 6, nv]
        self.starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        M = int(self.starts[-1])
        s = self.starts
        self.Jt = np.zeros((nv, M))
        self.Jt[:, s[0]:s[1]] = self.limits.jacobian_t
        self.Jt[:, s[1]:s[2]] = self.speed.jacobian_t
        self.Jt[:, s[3]:s[4]] = self.path.jacobian_t
        self.target, self.drift, self.act = np.zeros(M), np.zeros(M), np.ones(M)
        self.weights = np.ones(4)
        self.L, self.X, self.mu, self.z = np.zeros((nv, nv)), np.zeros((nv, M + 1)), \
            np.zeros(M), np.zeros(nv)
        self.mins, self.damped = np.zeros(4), np.zeros(4, np.bool_)
        Mt = self.X[:, 1:]
        self.reports = [LevelReport(_mt=Mt[:, a:c], _mu=self.mu[a:c], _z=self.z)
                        for a, c in zip(s[:-1].tolist(), s[1:].tolist())]
        self.flags = np.zeros(3)
        lim = self.limits
        self.lim_par = np.array([0.0, lim.kp, lim.kd, lim.ki, lim.leak, lim.v_max])
        self.sp_idx = self.speed.index.astype(np.int64)
        self.sp_par = np.array([self.speed.k_v, self.speed.k_i, 0.0])
        self.path_par = np.array([self.path.kp, self.path.kd, self.path.ki, 0.0,
                                  INTEGRAL_LIMIT])
        # the buffers the kernel works on, gathered once (the objects keep them for life:
        # every task writes its arrays in place)
        track, law, lim, speed, pose = ctl.tracking, ctl.tracking.law, self.limits, \
            self.speed, self.pose
        self.static = (
            pose._buf, pose._goal, self.ref._pose._buf, ctl.joint_path._buf, track._refs,
            track._initial, law._aw_rate, law._state, track._deficit, lim._idx, lim._lim,
            lim.side_activation, lim.activation, lim.target, lim.v, self.flags,
            self.lim_par, self.sp_idx, speed.v_on, speed.v_max, self.sp_par, speed.excess,
            speed.activation, speed.target, speed.bias, self.path_par, self.path.integral,
            self.Jt, self.target, self.drift, self.act, self.starts, self.weights,
            ctl.stack.eps, ctl.stack.release, self.L, self.X, self.mu, self.z, self.mins,
            self.damped, ctl._tau9)
        self.static_tasks = (                      # tasks_part's (a near-singular tick)
            pose._buf, pose._goal, self.ref._pose._buf, ctl.joint_path._buf, track._refs,
            track._initial, law._aw_rate, law._state, lim._idx, lim._lim,
            lim.side_activation, lim.activation, lim.target, lim.v, self.flags,
            self.lim_par, self.sp_idx, speed.v_on, speed.v_max, self.sp_par, speed.excess,
            speed.activation, speed.target, speed.bias)
        self.static_stack = (                     # stack_part's (after its rows and clamp)
            ctl.joint_path._buf, law._state, track._deficit, lim.activation, lim.target,
            speed.activation, speed.target, self.path_par, self.path.integral, self.Jt,
            self.target, self.drift, self.act, self.starts, self.weights, ctl.stack.eps,
            ctl.stack.release, self.L, self.X, self.mu, self.z, self.mins, self.damped,
            ctl._tau9)
        self.rot_buf = (np.zeros((nv, 6)), np.zeros(6), np.zeros(6), np.zeros(6))

    def ready(self, t):
        """This tick can be fused: a goal with its path active, no capture pending (a
        near-singular one runs tasks_part, the rotation and rotated_stack); an
        anchored goal (tasks/pose.py "Anchor") too: the kernel subtracts its offset."""
        ctl, track = self.ctl, self.ctl.tracking
        return ctl.has_goal and not track.capture_pending and track.window and self.ref.active

    def run(self, t, q, qd, terms):
        ctl, track, pose, path, ref = self.ctl, self.ctl.tracking, self.pose, self.path, \
            self.ref
        lim, speed, jp = self.limits, self.speed, ctl.joint_path
        # JointTBGReference.evaluate at max(t, t_i) (PredefinedTimeTracking._desired_fast),
        # the path's frame terms (JointPathPoseReference.fill_refs)
        t_ref = max(t, track.t_i)
        jp.evaluate(t_ref)
        mod, data, fid = ctl.model.model, ref.data, ctl.model.ee_frame_id
        pin.forwardKinematics(mod, data, jp.q, jp.qd, ref._zero)
        pin.computeJointJacobians(mod, data)
        pl = pin.updateFramePlacement(mod, data, fid)
        Jr = pin.getFrameJacobian(mod, data, fid, _LWA)
        Jdqr = pin.getFrameClassicalAcceleration(mod, data, fid, _LWA).vector
        rp = ref._pose
        same_path = ref._t_i == jp.tbg.t_i
        hint = rp.relative if same_path else None            # PoseTask.sign_hint = ref.hint
        if rp.goal_quaternion is not pose.goal_quaternion or rp.anchor is not pose.anchor:
            rp.copy_goal(pose)                               # fill_refs's goal sync
        rp.goal_position[:] = pose.goal_position
        offset = pose.offset
        # the time steps of the tasks' own integrators (each task's rule)
        lim_dt = 0.002 if lim._t_prev is None else min(max(t - lim._t_prev, 0.0), MAX_DT)
        sp_dt = 0.0 if speed._t_prev is None else min(max(t - speed._t_prev, 0.0), MAX_DT)
        tr_dt = PERIOD_S if track._t_prev is None else min(max(t - track._t_prev, 0.0),
                                                               MAX_DT)
        path_dt = 0.0
        if path.ki:
            path_dt = 0.0 if path._t_prev is None else min(max(t - path._t_prev, 0.0), MAX_DT)
        report = path.released_by.report if path.released_by is not None else None
        held = path.held_while is not None and path.held_while.active
        self.weights[3] = (posture_weight(report.min_eigenvalue, path.eps)
                           if report is not None and not held else 1.0)
        flags, lp, sp, pp = self.flags, self.lim_par, self.sp_par, self.path_par
        flags[0], flags[1], flags[2] = lim.any_active, 1.0, speed._zero
        lp[0], sp[2], pp[3] = lim_dt, sp_dt, path_dt
        limit = ctl.torque_limit
        hint_arg = _NO_HINT if hint is None else hint
        limit_arg = 0.0 if limit is None else float(limit)
        if self.pose.demotion.rotating():        # DirectionDemotion.level's own test
            solves, tau = self._rotated(t, q, qd, terms, pl, Jr, Jdqr, hint_arg,
                                        hint is not None, offset, tr_dt, limit_arg,
                                        limit is not None, ctl.saturation == 'scale')
        else:
            solves, tau = fused_tick(
                terms.A, terms.b, terms.ee_rotation, terms.ee_position, terms.J,
                terms.Jdot_qd, q, qd, pl.rotation, pl.translation, Jr, Jdqr, hint_arg,
                hint is not None, offset is not None, _NO_OFFSET if offset is None else offset,
                tr_dt, limit_arg, limit is not None, ctl.saturation == 'scale', *self.static)
            if solves:
                self.pose.demotion.regular()
        if not solves:
            return None
        self._bookkeeping(t, solves)
        return tau, solves

    def _rotated(self, t, q, qd, terms, pl, Jr, Jdqr, hint, use_hint, offset, tr_dt, limit,
                 clamp, scale):
        """A near-singular tick: tasks_part, then DirectionDemotion.level's G = J A^-1 J^T and
        its eigh by the same numpy/LAPACK routines (hierarchy's gufuncs: the general path's
        lam, U bitwise), then ``rotated_stack`` (the rotation, the activations and
        stack_part in one call)."""
        nv = q.shape[0]
        A = terms.A
        if not tasks_part(A, self.L, q, qd, terms.ee_rotation, terms.ee_position,
                          terms.J, terms.Jdot_qd, pl.rotation, pl.translation, Jr, Jdqr, hint,
                          use_hint, offset is not None,
                          _NO_OFFSET if offset is None else offset, tr_dt, *self.static_tasks):
            return 0, None
        pose, ctl = self.pose, self.ctl
        demotion = pose.demotion
        Jt = pose.J.T
        lam, U = sym_eigh(Jt.T @ lin_solve(A, Jt))
        demotion.lam_min, demotion.U = float(lam[0]), U
        jt, target, drift, act = self.rot_buf
        np.matmul(Jt, U, out=jt)
        np.matmul(ctl.tracking.law.u, U, out=target)
        np.matmul(pose.Jdot_qd, U, out=drift)
        tau = np.empty(nv)
        faded = demotion.faded                 # DirectionDemotion's rise limit
        rise = np.inf if faded is None else 1.0 / demotion.FADE_IN_TICKS
        solves = rotated_stack(lam, U, demotion.eps, _ZERO6 if faded is None else faded, rise,
                               jt, target, drift, act, A, terms.b, q, qd, limit, clamp, scale,
                               *self.static_stack, tau)
        if solves:
            demotion.faded = act.copy()
        return solves, tau

    def _bookkeeping(self, t, solves):
        """The Python state the objects' own compute/observe would have set."""
        ctl, track, pose, ref = self.ctl, self.ctl.tracking, self.pose, self.ref
        lim, speed, path = self.limits, self.speed, self.path
        lim._t_prev = speed._t_prev = track._t_prev = t
        if path.ki:
            path._t_prev = t
        lim.any_active = bool(self.flags[0])
        speed._zero = bool(self.flags[2])
        b = pose._buf[ft.QC0:ft.J0].tolist()
        pose.quaternion, pose.relative = tuple(b[:4]), tuple(b[4:])
        b = ref._pose._buf[ft.QC0:ft.J0].tolist()
        ref._pose.quaternion, ref._pose.relative = tuple(b[:4]), tuple(b[4:])
        ref._t_i = ctl.joint_path.tbg.t_i
        track.u = track.law.u
        stack = ctl.stack
        stack.L, stack.z, stack.solves = self.L, self.z, solves
        # the tasks' reports (their observe): one object per level, views of the buffers
        for task, report, lam, bad in zip(ctl.tasks, self.reports, self.mins.tolist(),
                                          self.damped.tolist()):
            report.min_eigenvalue, report.damped = lam, bad
            task.report = report
        if path.fallback is not None:              # JointPathPosture.observe
            path.fallback.report = path.report


_NO_HINT = (0.0, 0.0, 0.0, 0.0)
_NO_OFFSET = np.zeros(3)
_ZERO6 = np.zeros(6)         # rotated_stack's ``faded`` without a rise limit (rise inf)
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

_WARM = []


def warm_up():
    """Compile or load ``fused_tick`` for the argument types of the controller's ticks (the
    youBot model's own Pinocchio arrays); fast_hierarchy.warm_up calls it."""
    if _WARM or not HAVE_NUMBA:
        return
    from ptc_controller.core.model import RobotModel      # deferred: loads the URDF
    model = RobotModel()
    nv = model.nv
    q, qd = np.zeros(nv), np.zeros(nv)
    terms = model.compute(q, qd)
    data = model.model.createData()
    pin.forwardKinematics(model.model, data, q, qd, qd)
    pin.computeJointJacobians(model.model, data)
    fid = model.ee_frame_id
    pl = pin.updateFramePlacement(model.model, data, fid)
    Jr = pin.getFrameJacobian(model.model, data, fid, _LWA)
    Jdqr = pin.getFrameClassicalAcceleration(model.model, data, fid, _LWA).vector
    M = 5 + 5 + 6 + nv
    starts = np.array([0, 5, 10, 16, M], np.int64)
    idx = np.arange(3, 8, dtype=np.int64)
    lim = np.array([[-1.0] * 5, [1.0] * 5, [0.1] * 5])
    five = [np.zeros(5) for _ in range(9)]
    fused_tick(terms.A, terms.b, terms.ee_rotation, terms.ee_position, terms.J,
               terms.Jdot_qd, q, qd, pl.rotation, pl.translation, Jr, Jdqr, _NO_HINT, False,
               False, _NO_OFFSET, 0.002, 20.0, True, True, np.zeros(ft.J0 + 6 * nv),
               np.array([0, 0, 0, 1.0, 0, 0, 0]), np.zeros(ft.J0 + 6 * nv),
               np.zeros((7, nv)), np.zeros((3, 6)), np.zeros((2, 6)), 0.0, np.zeros((9, 6)),
               np.zeros(6), idx, lim, np.zeros(10), five[0], five[1], five[2], np.zeros(3),
               np.zeros(6), idx, np.ones(5), np.ones(5) * 2.0, np.zeros(3), five[3], five[4],
               five[5], five[6], np.zeros(5), np.zeros(nv), np.zeros((nv, M)), np.zeros(M),
               np.zeros(M), np.ones(M), starts, np.ones(4), 1e-3, True, np.zeros((nv, nv)),
               np.zeros((nv, M + 1)), np.zeros(M), np.zeros(nv), np.zeros(4),
               np.zeros(4, np.bool_), np.zeros(9))
    args = (np.zeros(ft.J0 + 6 * nv), np.array([0, 0, 0, 1.0, 0, 0, 0]),
            np.zeros(ft.J0 + 6 * nv), np.zeros((7, nv)), np.zeros((3, 6)), np.zeros((2, 6)),
            0.0, np.zeros((9, 6)), idx, lim, np.zeros(10), five[0], five[1], five[2],
            np.zeros(3), np.zeros(6), idx, np.ones(5), np.ones(5) * 2.0, np.zeros(3),
            five[3], five[4], five[5], five[6])
    L = np.zeros((nv, nv))
    tasks_part(terms.A, L, q, qd, terms.ee_rotation, terms.ee_position, terms.J,
               terms.Jdot_qd, pl.rotation, pl.translation, Jr, Jdqr, _NO_HINT, False, False,
               _NO_OFFSET, 0.002, *args)
    lam, U = sym_eigh(np.eye(6))            # the types of a near-singular tick's (F order)
    rotated_stack(lam, U, 1e-3, np.zeros(6), np.inf, np.zeros((nv, 6)), np.zeros(6),
                  np.zeros(6), np.zeros(6), terms.A, terms.b, q, qd, 20.0, True, True,
                  np.zeros((7, nv)), np.zeros((9, 6)), np.zeros(6),
                  five[0], five[1], five[3], five[4], np.zeros(5), np.zeros(nv),
                  np.zeros((nv, M)), np.zeros(M), np.zeros(M), np.ones(M), starts, np.ones(4),
                  1e-3, True, L, np.zeros((nv, M + 1)), np.zeros(M), np.zeros(nv), np.zeros(4),
                  np.zeros(4, np.bool_), np.zeros(9), np.zeros(nv))
    _WARM.append(True)
