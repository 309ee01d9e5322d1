"""The reach of Table 1 done the TSID way: the peer for the project's benchmarks.

TSID (Task Space Inverse Dynamics, stack-of-tasks) solves one QP per tick over the joint
accelerations; the torque follows from the inverse dynamics tau = A(q) qdd + b(q, qd). This
module sets it up as a TSID user would, on the project's one URDF:

- ``tsid.RobotWrapper`` on ``urdf/youbot.urdf`` (fixed base: the planar base rides on its
  base_x / base_y (prismatic) and base_yaw (revolute) joints, so nq = nv = na = 8 and the
  project's qd -- the plain joint-velocity vector -- *is* Pinocchio's v);
- ``InverseDynamicsFormulationAccForce`` (no contacts);
- priority 1 (cost): ``TaskSE3Equality`` on ``end_effector``, weight ``w_ee`` = 1, TSID's
  usual PD gains kp = 100, kd = 2 sqrt(kp) = 20 on all six components, errors in the
  world-aligned frame (``useLocalFrame(False)``, as TSID's UR5 reaching example);
  ``TaskJointPosture``, weight ``w_posture`` = 1e-3, kp_posture = 1 on the five arm joints
  (reference: the posture at the first tick) and 0 on the base, kd_posture = 2 on all eight
  (it settles the self-motions the 6-D task leaves free, and damps the base). As a weighted
  cost beside the SE3 task it biases the end pose by about w_posture kp_posture / kp times the
  posture error: ~1e-5 m / 1e-5 rad in Table 1's cases. ``kp_posture=0`` (damping only)
  removes the bias (measured 3e-15 m in case 1) at the price of an unanchored self-motion;
- priority 0 (hard constraints): ``TaskJointPosVelAccBounds`` -- position bounds at the arm
  joints' URDF limits, velocity bounds at their URDF velocity limits (pi/2 rad/s), with
  del Prete's viability constraint for an assumed braking capacity ``arm_acceleration_limit``
  (10 rad/s^2, used only inside the viability bound, not imposed as an acceleration bound);
  the base coordinates get no position/velocity bound (their URDF limits are placeholders);
  ``TaskActuationBounds`` on the 8 generalized forces (see below);
- ``SolverHQuadProgFast`` (eiquadprog).

Actuation bounds. The robot has 9 actuators (4 mecanum wheels, 5 arm joints) mapped to the 8
generalized forces by paper eq. 26 (:mod:`ptc_controller.core.actuation`); the simulator clamps
each actuator to +-``torque_limit``. TSID's ``TaskActuationBounds`` is a box on the generalized
forces, so:
- arm_joint_1..5: |tau_j| <= torque_limit (exact: those actuators are the coordinates);
- base: the wheel torques are the minimum-norm inverse of eq. 26,
  tau_wheel = (r/4)(fx +- fy +- Mz/L) with (fx, fy) the base force in the *base* frame. For a
  world-frame box |Fx_w|, |Fy_w| <= F and |Mz| <= M, max |fx| + |fy| over yaw is 2F, so every
  wheel stays within the limit iff 2F + M/L <= 4 torque_limit / r. Half the budget each:
  F = torque_limit / r (421 N at 20 N m) on base_x and base_y, M = 2 torque_limit L / r
  (324 N m) on base_yaw. Yaw-independent and conservative (the exact set is a yaw-dependent
  polytope TSID's box cannot express), but the commanded wheel torques never need clamping.
  ``base_force_share`` (0..1, default 0.5) moves the split between translation and rotation.
- All bounds are shrunk by a relative 1e-9 so that QP round-off never reaches the limit.
- ``arm_torque_limits`` (5,) optionally lowers the arm bounds (e.g. the URDF's rated efforts
  9.5, 9.5, 6, 2, 1 N m; the default is the simulator's torque_limit on every actuator).
- ``bound_base_velocity=True`` also imposes the URDF base velocity limits (0.8 m/s per axis,
  2.078 rad/s); off by default, like the arm-only bounds of the paper's controller.

References (``trajectory``):
- ``'constant'`` (default, what TSID users do): the SE3 reference is the goal itself with zero
  velocity and acceleration (the sample ``TrajectorySE3Constant`` gives, set once). No
  convergence time is prescribed; it is set by kp and by the bounds (with kp = 100 the torque
  and arm-velocity bounds are active during the first ~0.5 s of Table 1's reaches).
- ``'minjerk'``: a fair "predefined time" comparison with the paper's TBG: from the end-effector
  pose at the goal's first tick to the goal over ``t_s`` seconds, position
  p0 + h(x) (p_goal - p0) and orientation R0 exp(h(x) log(R0^T R_goal)) with the quintic
  h = 10x^3 - 15x^4 + 6x^5, x = (t - t_goal) / t_s (the paper's TBG with r = 5 is 1 - h); the
  reference velocity and (classic) acceleration are the exact derivatives, in world axes at
  the frame origin (TSID's convention with useLocalFrame(False)). After t_s it is the goal.

Before the first goal the controller holds the end-effector pose of its first tick.
Quaternions are scalar first (w, x, y, z), as everywhere in the project.

Timing: each ``step`` measures its own wall time (``time.perf_counter``): ``last_step_time_s``
from entry to the returned torque (reference update in Python included) and
``last_solve_time_s`` for TSID proper (``computeProblemData`` + HQP solve + torque
extraction); ``step_times_s`` / ``solve_times_s`` keep the last ``timing_window`` ticks and
:meth:`TsidReach.timing` summarises them.

If the QP fails (status != 0) the previous torque is returned again (zero before any success)
and ``failures`` counts it.

Requires the optional ``tsid`` package (``make tsid``); importing this module does not.
"""
from __future__ import annotations  # float | None in signatures

import collections
import math
import time
from pathlib import Path

import numpy as np

from ptc_controller.core import actuation, paths
from ptc_controller.core.robot import (BASE_JOINT_NAMES, EE_FRAME, JOINT_NAMES,  # noqa: F401
                                       PERIOD_S, TORQUE_LIMIT_NM)

N_BASE = len(BASE_JOINT_NAMES)
TRAJECTORIES = ('constant', 'minjerk')
_UNBOUNDED = 1e10  # TSID's own "no bound" value


def min_jerk(x: float):
    """(h, dh/dx, d2h/dx2) of h = 10x^3 - 15x^4 + 6x^5 on [0, 1], clamped outside."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    x2 = x * x
    return (x2 * x * (10.0 + x * (-15.0 + 6.0 * x)),
            30.0 * x2 * (1.0 - x) ** 2,
            60.0 * x * (1.0 + x * (-3.0 + 2.0 * x)))


def generalized_force_bounds(torque_limit: float, base_force_share: float = 0.5) -> np.ndarray:
    """Upper bounds (8,) on |tau| for TaskActuationBounds (see the module docstring)."""
    if not 0.0 < base_force_share < 1.0:
        raise ValueError('base_force_share must be in (0, 1)')
    budget = 4.0 * torque_limit / actuation.WHEEL_RADIUS     # 2F + M/L <= budget
    f_max = 0.5 * base_force_share * budget
    m_max = (1.0 - base_force_share) * budget * actuation.L
    return np.array([f_max, f_max, m_max] + [float(torque_limit)] * 5)


class TsidReach:
    """End-effector reach with TSID. See the module docstring for the formulation.

    ``step(t, q, qd)`` returns the generalized torque (8,) [N, N, N m, N m x 5] in
    JOINT_NAMES order; map it to the 9 actuators with
    :func:`ptc_controller.core.actuation.actuators_from_generalized`.
    """

    def __init__(self, urdf_path=None, dt: float = PERIOD_S, kp: float = 100.0,
                 kd: float | None = None, torque_limit: float = TORQUE_LIMIT_NM,
                 trajectory: str = 'constant', t_s: float = 4.0, w_ee: float = 1.0,
                 kp_posture: float = 1.0, kd_posture: float | None = None,
                 w_posture: float = 1e-3, arm_acceleration_limit: float = 10.0,
                 base_force_share: float = 0.5, arm_torque_limits=None,
                 bound_base_velocity: bool = False, timing_window: int = 100_000):
        import pinocchio as pin  # deferred: tsid is optional (make tsid); pin comes with it
        import tsid
        self._pin = pin
        self._tsid = tsid
        if trajectory not in TRAJECTORIES:
            raise ValueError(f'trajectory must be one of {TRAJECTORIES}, not {trajectory!r}')
        self.urdf_path = Path(urdf_path) if urdf_path is not None else paths.urdf_path()
        self.dt = float(dt)
        self.kp = float(kp)
        self.kd = 2.0 * math.sqrt(self.kp) if kd is None else float(kd)
        self.torque_limit = float(torque_limit)
        self.trajectory = trajectory
        self.t_s = float(t_s)
        self.kp_posture = float(kp_posture)
        self.kd_posture = 2.0 * math.sqrt(self.kp_posture) if kd_posture is None \
            else float(kd_posture)

        self._load_robot()
        self._add_motion_tasks(w_ee, w_posture)
        self._add_bounds(arm_acceleration_limit, bound_base_velocity)
        self._add_actuation_bounds(base_force_share, arm_torque_limits)
        self.solver = tsid.SolverHQuadProgFast('eiquadprog-fast')
        self.solver.resize(self.formulation.nVar, self.formulation.nEq, self.formulation.nIn)
        self._init_state(timing_window)

    def _init_state(self, timing_window):
        """References, goal and timing state before the first tick."""
        tsid, nv = self._tsid, self.robot.nv
        self._ee_sample = tsid.TrajectorySample(12, 6)
        self._ref_value = np.zeros(12)
        self._ref_vel = np.zeros(6)
        self._ref_acc = np.zeros(6)
        self._posture_sample = tsid.TrajectorySample(nv, nv)
        self._posture_set = False
        self._hold_set = False
        self._goal = None            # (t_goal, p_goal, R_goal)
        # minjerk: (p0, R0, w = log3(R0^T R_goal), p_goal - p0, R0 w)
        self._start = None
        self._goal_applied = False
        self._tau = np.zeros(nv)
        self.last_status = 0
        self.failures = 0
        self.ticks = 0
        self.last_step_time_s = float('nan')
        self.last_solve_time_s = float('nan')
        self.step_times_s = collections.deque(maxlen=int(timing_window))
        self.solve_times_s = collections.deque(maxlen=int(timing_window))
        self.last_qdd = np.zeros(nv)

    def _load_robot(self):
        """tsid.RobotWrapper on the URDF, checked against the project's joint order."""
        tsid = self._tsid
        robot = tsid.RobotWrapper(str(self.urdf_path), [str(self.urdf_path.parent)], False)
        model = robot.model()
        names = tuple(model.names[1:])
        if names != JOINT_NAMES:
            raise ValueError(f'URDF joint order {names} != {JOINT_NAMES}')
        if not (robot.nq == robot.nv == robot.na == 8):
            raise ValueError(f'expected nq = nv = na = 8, got {robot.nq}, {robot.nv}, {robot.na}')
        if not model.existFrame(EE_FRAME):
            raise ValueError(f'no frame {EE_FRAME!r} in {self.urdf_path}')
        self.robot = robot
        self.model = model
        self.ee_frame_id = model.getFrameId(EE_FRAME)

    def _add_motion_tasks(self, w_ee, w_posture):
        """The formulation and its priority-1 tasks: the end effector, the posture."""
        pin, tsid, robot, model, nv = self._pin, self._tsid, self.robot, self.model, self.robot.nv
        self.formulation = formulation = tsid.InverseDynamicsFormulationAccForce(
            'ptc-tsid', robot, False)
        q0 = pin.neutral(model)
        # a neutral configuration inside the arm limits, only to initialise TSID's data
        q0[N_BASE:] = 0.5 * (model.lowerPositionLimit[N_BASE:] + model.upperPositionLimit[N_BASE:])
        formulation.computeProblemData(0.0, q0, np.zeros(nv))

        # priority 1: the end-effector task
        self.ee_task = tsid.TaskSE3Equality('ee', robot, EE_FRAME)
        self.ee_task.setKp(self.kp * np.ones(6))
        self.ee_task.setKd(self.kd * np.ones(6))
        self.ee_task.useLocalFrame(False)
        formulation.addMotionTask(self.ee_task, float(w_ee), 1, 0.0)

        # priority 1, low weight: posture (arm) + damping (all)
        self.posture_task = tsid.TaskJointPosture('posture', robot)
        kp_post = np.full(nv, self.kp_posture)
        kp_post[:N_BASE] = 0.0
        self.posture_task.setKp(kp_post)
        self.posture_task.setKd(np.full(nv, self.kd_posture))
        formulation.addMotionTask(self.posture_task, float(w_posture), 1, 0.0)

    def _add_bounds(self, arm_acceleration_limit, bound_base_velocity):
        """Priority 0: joint position / velocity bounds (the arm at its URDF limits)."""
        tsid, robot, model, nv = self._tsid, self.robot, self.model, self.robot.nv
        formulation = self.formulation
        # priority 0: joint position / velocity bounds (arm at its URDF limits)
        self.bounds_task = tsid.TaskJointPosVelAccBounds('joint-bounds', robot, self.dt, False)
        q_lo = np.full(nv, -_UNBOUNDED)
        q_hi = np.full(nv, _UNBOUNDED)
        q_lo[N_BASE:] = model.lowerPositionLimit[N_BASE:]
        q_hi[N_BASE:] = model.upperPositionLimit[N_BASE:]
        v_max = np.full(nv, _UNBOUNDED)
        v_max[N_BASE:] = model.velocityLimit[N_BASE:]
        if bound_base_velocity:     # URDF: 0.8 m/s per axis, 2.078 rad/s
            v_max[:N_BASE] = model.velocityLimit[:N_BASE]
        a_max = np.full(nv, _UNBOUNDED)
        a_max[N_BASE:] = float(arm_acceleration_limit)
        self.bounds_task.setPositionBounds(q_lo, q_hi)
        self.bounds_task.setVelocityBounds(v_max)
        self.bounds_task.setAccelerationBounds(a_max)
        # position, velocity, viability imposed; a_max only shapes the viability bound
        self.bounds_task.setImposeBounds(True, True, True, False)
        formulation.addMotionTask(self.bounds_task, 1.0, 0, 0.0)
        self.position_lower, self.position_upper = q_lo, q_hi
        self.velocity_max = v_max

    def _add_actuation_bounds(self, base_force_share, arm_torque_limits):
        """Priority 0: the bounds on the generalized forces (module docstring)."""
        tsid, robot, formulation = self._tsid, self.robot, self.formulation
        # priority 0: actuation bounds on the generalized forces
        self.tau_max = generalized_force_bounds(self.torque_limit, base_force_share)
        if arm_torque_limits is not None:
            arm = np.broadcast_to(np.asarray(arm_torque_limits, dtype=float), (5,))
            self.tau_max[N_BASE:] = np.minimum(arm, self.torque_limit)
        # QP round-off (~1e-14 N m) must not trip the simulator's strict clamp counter
        self.tau_max *= 1.0 - 1e-9
        self.actuation_task = tsid.TaskActuationBounds('actuation-bounds', robot)
        self.actuation_task.setBounds(-self.tau_max, self.tau_max)
        formulation.addActuationTask(self.actuation_task, 1.0, 0, 0.0)

    # ------------------------------------------------------------------ references
    def _set_ee_reference(self, p, R, v=None, w=None, a=None, alpha=None):
        val, vel, acc = self._ref_value, self._ref_vel, self._ref_acc
        val[:3] = p
        val[3:] = R.ravel(order='F')        # TSID's SE3ToVector: rotation column-major
        if v is None:
            vel[:] = 0.0
            acc[:] = 0.0
        else:
            vel[:3] = v
            vel[3:] = w
            acc[:3] = a
            acc[3:] = alpha
        s = self._ee_sample
        s.value(val)
        s.derivative(vel)
        s.second_derivative(acc)
        self.ee_task.setReference(s)

    def set_goal(self, t: float, position3, quat_wxyz) -> None:
        """New goal pose (world frame) from time ``t`` on. With ``trajectory='minjerk'`` the
        min-jerk window starts at ``t`` from the end-effector pose of the first tick at or
        after ``t``; with ``'constant'`` the reference jumps to the goal."""
        pin = self._pin
        p = np.asarray(position3, dtype=float).reshape(3)
        qw, qx, qy, qz = (float(c) for c in np.asarray(quat_wxyz, dtype=float).reshape(4))
        quat = pin.Quaternion(qw, qx, qy, qz)
        if not np.all(np.isfinite(p)) or quat.norm() < 1e-9:
            raise ValueError('goal must be finite with a non-zero quaternion')
        quat.normalize()
        self._goal = (float(t), p.copy(), quat.toRotationMatrix())
        self._start = None
        self._goal_applied = False

    def goal_pose(self):
        """(position (3,), R (3x3)) of the current goal, or None."""
        return None if self._goal is None else (self._goal[1].copy(), self._goal[2].copy())

    def reference(self, t: float):
        """(p, R, v, w, a, alpha) of the end-effector reference at ``t`` (world axes), or
        None before the first goal (then the controller holds its first pose)."""
        if self._goal is None:
            return None
        t0, pg, Rg = self._goal
        if self.trajectory == 'constant' or self._start is None:
            z = np.zeros(3)
            return pg, Rg, z, z, z, z
        p0, R0, w_axis, dp, w0 = self._start
        h, dh, ddh = min_jerk((t - t0) / self.t_s)
        dh /= self.t_s
        ddh /= self.t_s * self.t_s
        # R0 exp3(h w) has the fixed world angular-velocity axis w0 = R0 w (exp3(h w) w = w)
        return (p0 + h * dp, R0 @ self._pin.exp3(h * w_axis), dh * dp, dh * w0,
                ddh * dp, ddh * w0)

    def ee_pose(self, q):
        """(p (3,), R (3x3)) of the end_effector for configuration ``q`` (TSID's model)."""
        pin = self._pin
        data = self.formulation.data()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        M = data.oMf[self.ee_frame_id]
        return M.translation.copy(), M.rotation.copy()

    # ------------------------------------------------------------------ control
    def step(self, t: float, q, qd) -> np.ndarray:
        """One tick: generalized torque (8,) for state (q, qd) at time ``t``."""
        t_start = time.perf_counter()
        q = np.asarray(q, dtype=float)
        v = np.asarray(qd, dtype=float)
        formulation = self.formulation
        if not self._posture_set:
            self._posture_sample.value(q.copy())
            self._posture_sample.derivative(np.zeros(8))
            self._posture_sample.second_derivative(np.zeros(8))
            self.posture_task.setReference(self._posture_sample)
            self._posture_set = True
        goal = self._goal
        if goal is None or t < goal[0]:
            if not self._hold_set:
                self._set_ee_reference(*self.ee_pose(q))
                self._hold_set = True
        elif self.trajectory == 'minjerk':
            if not self._goal_applied:
                p0, R0 = self.ee_pose(q)
                w_axis = self._pin.log3(R0.T @ goal[2])
                self._start = (p0, R0, w_axis, goal[1] - p0, R0 @ w_axis)
                self._goal_applied = True
            self._set_ee_reference(*self.reference(t))
        elif not self._goal_applied:    # constant: the goal itself, set once
            self._set_ee_reference(goal[1], goal[2])
            self._goal_applied = True
        t_solve = time.perf_counter()
        hqp = formulation.computeProblemData(t, q, v)
        sol = self.solver.solve(hqp)
        self.last_status = sol.status
        if sol.status == 0:
            self._tau = formulation.getActuatorForces(sol)
            self.last_qdd = formulation.getAccelerations(sol)
        else:                       # keep the last feasible torque (zero at first); counted
            self.failures += 1
        t_end = time.perf_counter()
        self.ticks += 1
        self.last_solve_time_s = t_end - t_solve
        self.last_step_time_s = t_end - t_start
        self.solve_times_s.append(self.last_solve_time_s)
        self.step_times_s.append(self.last_step_time_s)
        return self._tau.copy()

    def timing(self) -> dict:
        """Wall-time statistics [s] over the recorded window: ``step_*`` the whole
        :meth:`step` (Python reference update included), ``solve_*`` TSID proper
        (computeProblemData + HQP solve + torque extraction)."""
        out = {'n': len(self.step_times_s)}
        for key, times in (('step', self.step_times_s), ('solve', self.solve_times_s)):
            x = np.asarray(times, dtype=float)
            if x.size:
                out.update({f'{key}_median_s': float(np.median(x)),
                            f'{key}_p99_s': float(np.percentile(x, 99)),
                            f'{key}_max_s': float(x.max()),
                            f'{key}_mean_s': float(x.mean())})
        return out
