"""The predefined-time hierarchical controller: one ``step(t, q, qd)`` per control tick.

The controller walks an ordered list of tasks (``tasks``, highest priority first; tasks/base.py
is the interface): each hands its level to the stack solver (level_stack.py) in the same shape.

Pipeline per tick (paper eq. 33 plus a posture level):
  model     A, b, EE pose, J, J' qd                                  (model.RobotModel)
  tasks     joint-limit activations and targets (eq. 27-29, smooth; tasks/joint_limits.py);
            pose error e_r, J_r, J_r' qd (eq. 30-32) with the TBG references (eq. 2-4) and
            the task input u_r (eq. 6, or the PD-like law; tracking.py); posture target
  hierarchy tau (8,) by eq. 16/33 with the A-weighted inverses and the smooth
            active-set combination of rows in transition (level_stack.py)
  mapping   9 actuator torques, inverse of eq. 26                     (actuation.py)
Implementations: compiled kernels by default (fast_tasks.py, fast_hierarchy.py; the usual
goal-aware tick after the model as ONE kernel, fast_step.py, ``fuse_ticks``), the numpy
reference with PTC_TASKS=reference / fast_hierarchy.new_stack(impl='reference').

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
    near-singular (its level weight ``posture_weight``, from the previous tick's smallest
    eigenvalue);
  - the inverse near singularities (hierarchy.py): damped in the paper's reach; in the
    goal-aware reach released, a weak direction handed to the joint path below;
  - back-calculation anti-windup of the STC integrator for the part of u_r the hierarchy
    cannot realise (super_twisting.py; the pose task's ``observe``); zero whenever the
    hierarchy realises u_r.

Goal-aware reaches (issue 13; ``reach='goal_aware'``, the node's default via controller.yaml;
this class's default ``'paper'`` is the pipeline above unchanged). At goal time the caller supplies a goal configuration q*
(``set_goal(..., goal_configuration=plan)``, plan = core/goal_plan.plan_goal(...), or the
``plan_goal`` method here; the IK costs tens to hundreds of ms, so it never runs inside
``step``: the node runs it off the control path, in-process runs call it before the first
step). Then, from the state captured at t_i:
  - the lowest level tracks the joint TBG path q* + h1 (q_i - q*) + h2 qd_i for all 8 joints
    (tasks/joint_path.JointPathPosture);
  - the pose references are the pose error of that path, e^d = e(q_ref(t)) (the tracking's
    ``path`` option, tasks/joint_path.JointPathPoseReference; a documented deviation);
  - the joint-limit rows have integral action (tasks/joint_limits.py, ``mode='pid'``);
  - the arm joints' rated-speed rows sit between the limit and pose levels
    (tasks/joint_speed.py, ``speed_rows``); a joint-space estimate of the model's
    perturbation corrects the model's bias b of every level (``observer``, core/
    joint_perturbation.py; 'speed_rows': only their targets, sessions 10-11), their onsets
    following the path's planned joint speeds (``JointSpeedLimits.follow``);
  - in a singular phase the pose level's weak directions give way to the path level
    (tasks/joint_path.py "Singular phase", ``singular_phase``), and a path past 180 deg keeps
    a continuous Q_e (tasks/pose.py "Cover");
  - the goal switch is bumpless (``goal_switch``, core/goal_switch.py): a new goal starts
    the STC integrator and the path level's integral from the previous goal's estimates of
    the perturbation instead of zero ('reset', the paper's reach, stays selectable);
  - the actuator torques stay within TORQUE_LIMIT_NM (a command beyond 10x is *rejected* by
    the simulator and a driver, which keep the previous one: a runaway, 1e6 rad/s measured):
    the path, then the pose level scaled (``saturation``, core/saturation.py), then clamped.
Without a goal configuration (or with an unreachable plan) a goal-aware controller reaches
like the paper's (posture 'start' level, Theorem 1 references), with the robust limit rows
and the torque clamp. ``goal_plan`` keeps the last plan (q*, residuals, verdicts, feasibility:
the node's diagnostics).
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ptc_controller.core import actuation, fast_tasks, goal_plan, goal_switch
from ptc_controller.core.gains import with_gains
from ptc_controller.core.robot import ARM, TORQUE_LIMIT_NM
from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.core.saturation import SATURATIONS, scaled_levels
from ptc_controller.core.fast_hierarchy import new_stack
from ptc_controller.core.fast_step import FusedTick
from ptc_controller.core.tasks.joint_limits import JointLimits
from ptc_controller.core.joint_perturbation import OBSERVER_USES, make_estimate, observed_terms
from ptc_controller.core.tasks.joint_speed import JointSpeedLimits
from ptc_controller.core.tasks.joint_path import (SINGULAR_PHASES, JointPathPoseReference,
                                                  JointPathPosture, JointTBGReference)
from ptc_controller.core.tasks.singular_phase import (DirectionDemotion, KinematicDemotion,
                                                      PathDemotion)
from ptc_controller.core.super_twisting import SuperTwisting
from ptc_controller.core.tasks.pose import PoseTask
from ptc_controller.core.tasks.posture import Posture
from ptc_controller.core.tracking import PredefinedTimeTracking

# Goal plausibility (``goal_problem``; the node rejects such goals, README "Safety and bad
# input"): the end-effector height is set by the arm alone (planar base), so a goal whose
# height is out of the arm's reach band can never be reached; a goal farther than this
# horizontally from the base is taken for a unit or frame mistake (measured: up to 10 m in
# one 4 s window stays within every limit; 100 m does not: arm joints cross their limits).
MAX_GOAL_DISTANCE = 10.0   # m, horizontal, from the base's current position
REACH_CHAIN = ('arm_joint_2', 'arm_joint_3', 'arm_joint_4', 'arm_joint_5', 'end_effector')
REACH_MODES = ('paper', 'goal_aware')
GOAL_SWITCHES = ('reset', 'bumpless')    # the integrators at a new goal (core/goal_switch.py)


def _choice(name, value, allowed):    # value, or a ValueError naming the option
    if value not in allowed:
        raise ValueError(f'{name} must be one of {allowed}, got {value!r}')
    return value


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
    #                                  (a fused tick, core/fast_step.py: the tasks and the
    #                                  mapping run inside 'hierarchy'; they read 0)
    reference_accel: np.ndarray = None  # (6,) e^d'' (feed-forward of eq. 6)
    damping_active: bool = False     # the pose level's inverse was damped (near-singular)
    pose_min_eigenvalue: float = float('nan')
    hierarchy_solves: int = 1        # 2^(joints in activation transition)
    extra: dict = field(default_factory=dict)


class PredefinedTimeController:
    """``PredefinedTimeController(model, gains, kind='stc'|'pd', posture=True, reach='paper')``.

    ``model``: a model.RobotModel (the controller's possibly scaled model); ``gains``: a
    gains.Gains. Limits are taken from the model for the 5 arm joints. ``tasks`` is the
    priority order (eq. 33: joint limits, pose; then the posture level); ``add_task`` inserts
    another task (tasks/base.Task) without touching the solve. ``reach='goal_aware'``: the
    issue-13 reach (module docstring); ``limit_mode`` overrides its limit law ('pd'|'pid');
    ``singular_phase`` (goal-aware only): what gives way while the pose level is
    near-singular and the joint path is active: 'demote_direction' (default) the pose level's
    weak directions by J A^-1 J^T's eigenvalues, 'demote_kinematic' the same by J's singular
    values, 'demote' the whole pose level, 'release' the path level (sessions 2-3's
    default), 'none' neither (tasks/joint_path.py, "Singular phase"). ``speed_rows`` (default:
    on for the goal-aware reach, off for the paper's): the arm joints' rated-speed rows
    between the limit and pose levels (tasks/joint_speed.py). ``goal_switch`` (default:
    'bumpless' for the goal-aware reach, 'reset' for the paper's): the integrators at a new
    goal (core/goal_switch.py). ``infeasible``: 'keep' (default) = every window lasts t_s,
    a plan infeasible within it is said at goal time; 'stretch' = such a goal's window is
    lengthened to the plan's shortest feasible t_s (core/goal_plan.window_s).
    ``saturation`` (goal-aware, 20 N m): 'scale' (default) the path, then the pose level
    within the limit (core/saturation.py), 'clip' each actuator after the hierarchy.
    ``observer`` (with the speed rows): the perturbation estimate's use, 'all_levels'
    (default) or 'speed_rows' (core/joint_perturbation.observed_terms).
    """

    def __init__(self, model, gains, kind='stc', posture=True, reach='paper', limit_mode=None,
                 singular_phase='demote_direction', speed_rows=None, goal_switch=None,
                 infeasible='keep', saturation='scale', observer='all_levels'):
        _choice('kind', kind, ('stc', 'pd'))
        _choice('reach', reach, REACH_MODES)
        if goal_switch is None:
            goal_switch = 'bumpless' if reach == 'goal_aware' else 'reset'
        self.bumpless = _choice('goal_switch', goal_switch, GOAL_SWITCHES) == 'bumpless'
        self.infeasible = _choice('infeasible', infeasible, goal_plan.INFEASIBLE_POLICIES)
        self.saturation = _choice('saturation', saturation, SATURATIONS)
        self.observer = _choice('observer', observer, OBSERVER_USES)
        self.model, self.gains, self.kind, self.reach = model, gains, kind, reach
        goal_aware = reach == 'goal_aware'
        if limit_mode is None:
            limit_mode = 'pid' if goal_aware else 'pd'
        nv = model.nv
        arm_idx = np.arange(nv)[ARM]
        self.tracking = PredefinedTimeTracking(gains, kind, bounded=goal_aware)
        self.pose = PoseTask(nv, law=self.tracking)
        self.limits = JointLimits(arm_idx, model.lower[ARM], model.upper[ARM],
                                  gains.buffer_fraction, gains.ramp_fraction,
                                  gains.kp_limit, gains.kd_limit, nv=nv, mode=limit_mode)
        self.posture = (Posture(model, arm_idx, gains.posture_kp, gains.posture_kd,
                                gains.posture_reference, released_by=self.pose,
                                eps=gains.damping_threshold) if posture else None)
        self.joint_path = self._ik = self.goal_plan = self._plan = None
        self.torque_limit = TORQUE_LIMIT_NM if goal_aware else None
        if goal_aware:
            self._goal_aware(model, gains, singular_phase)
        self.tasks = [self.limits, self.pose] + ([self.posture] if posture else [])
        self.speed = self.perturbation = None
        if goal_aware if speed_rows is None else speed_rows:
            self.speed = self.add_task(JointSpeedLimits(arm_idx, nv, model.velocity_limit[ARM]),
                                       priority=1)
            self.perturbation = make_estimate(nv)       # core/joint_perturbation.py
        if isinstance(self.pose.demotion, KinematicDemotion):
            # the rows above the pose level that take joints away from it
            self.pose.demotion.above = tuple(t for t in (self.limits, self.speed) if t)
        # fast_hierarchy.py; the goal-aware reach releases weak directions to its joint path,
        # the paper's reach damps them (hierarchy.py "Near singularities")
        self.stack = new_stack(nv, gains.damping_threshold, release=goal_aware)
        self.hid = self.stack.hid
        self._tau9 = np.zeros(9)
        self._fast_mapping = fast_tasks.fast()   # PTC_TASKS=reference: actuation.py + np.clip
        # the usual goal-aware tick as one kernel (core/fast_step.py); False: never
        self.fuse_ticks = True
        self._fused_key = self._fused = None
        self.has_goal = False        # False until the first step (then: hold start pose)
        self.window_s = gains.t_s    # the last goal's window length (t_s, or stretched)
        self._reach = None           # (arm_joint_2 height, reach bound), see goal_problem

    def _goal_aware(self, model, gains, singular_phase):
        """The joint path, its posture task (wrapping the default one) and pose references."""
        _choice('singular_phase', singular_phase, SINGULAR_PHASES)
        self.joint_path = JointTBGReference(model.nv, gains.t_s)     # its PATH_TBG
        self.tracking.path = pose_ref = JointPathPoseReference(model, self.joint_path, self.pose)
        self.pose.sign_hint = pose_ref.hint
        # 'demote': the pose level gives way while its references are the path's image,
        # the path level otherwise (a Theorem-1 reference disagrees with the path)
        demote = singular_phase.startswith('demote')
        self.posture = JointPathPosture(model.nv, self.joint_path, gains.path_kp,
                                        gains.path_kd, fallback=self.posture,
                                        released_by=None if singular_phase == 'none'
                                        else self.pose, eps=gains.damping_threshold,
                                        held_while=pose_ref if demote else None,
                                        ki=gains.path_ki)
        if demote:
            rule = {'demote': PathDemotion, 'demote_direction': DirectionDemotion,
                    'demote_kinematic': KinematicDemotion}[singular_phase]
            self.pose.demotion = rule(pose_ref, self.pose, gains.damping_threshold)

    def set_t_s(self, t_s):
        """A new t_s from the next goal on (the running window keeps its own); the
        controller's state -- integrators, the bumpless switch's estimates -- is kept."""
        self.gains = with_gains(self.gains, t_s=t_s)

    def add_task(self, task, priority=None):
        """Insert ``task`` at index ``priority`` of ``tasks`` (None: the lowest priority)."""
        self.tasks.insert(len(self.tasks) if priority is None else priority, task)
        return task

    # the TBG window and the law live in self.tracking
    law = property(lambda self: self.tracking.law)
    tbg = property(lambda self: self.tracking.tbg)
    window = property(lambda self: self.tracking.window)
    t_i = property(lambda self: self.tracking.t_i)
    t_f = property(lambda self: self.tracking.t_f)
    e1i = property(lambda self: self.tracking.e1i)
    e2i = property(lambda self: self.tracking.e2i)
    # the part of the last u_r the hierarchy could not realise (anti-windup input)
    deficit = property(lambda self: self.tracking._deficit)

    # ------------------------------------------------------------------ goals
    def set_goal(self, t, position, quat_wxyz, q=None, qd=None, goal_configuration=None):
        """New goal: TBG window [t, t + t_s]; returns t_f. Restarts the STC integrator (from
        zero, or bumpless: from the previous goal's estimate, core/goal_switch.py). With
        ``infeasible='stretch'`` a plan infeasible within t_s gets the window of its shortest
        feasible t_s instead (``window_s``; core/goal_plan.window_s).

        ``goal_configuration`` (``reach='goal_aware'`` only): a goal_plan.GoalPlan or a q*
        (8,) array, computed off the control path (``plan_goal``); None: the paper's reach.
        """
        self._set_plan(goal_configuration)
        carried = self._carried_integrator()
        if self.joint_path is not None:    # the path integral carries when v does
            self.posture.carry_integral = carried is not None
        self.pose.set_goal(position, quat_wxyz)
        if self._plan is not None:     # tasks/pose.py "Anchor" (None: about the goal)
            self.pose.set_anchor(self._plan.anchor)
        self.window_s = goal_plan.window_s(self._plan, self.gains.t_s, self.infeasible)
        t_f = self.tracking.start(t, carried, self.window_s)
        self.has_goal = True
        if q is not None:
            q, qd = np.asarray(q, float), np.asarray(qd, float)
            self.pose.update(self.model.compute(q, qd), qd)
            self.tracking.capture(self.tracking.t_i, self.pose.e, self.pose.e_dot)
            self._capture(q)
            self._start_path(self.tracking.t_i, q, qd)
        return t_f

    def _carried_integrator(self):
        """The bumpless switch's initial integrator for the next goal (a callable, evaluated
        with the new goal's Q_e at its capture), or None: restart from zero (the paper's
        reach, or the law not sliding: core/goal_switch.py "When")."""
        law = self.tracking.law
        if not (self.bumpless and self.has_goal and isinstance(law, SuperTwisting)
                and goal_switch.sliding(law.s)):
            return None
        estimate = goal_switch.to_body(law.v, self.pose.relative)
        return lambda: goal_switch.to_task(estimate, self.pose.relative)

    def plan_goal(self, position, quat_wxyz, q, qd=None):
        """goal_plan.plan_goal in this controller's model and t_s: tens to hundreds of ms, NOT
        for the control path (the node: a worker; in-process runs: before the first step)."""
        if self._ik is None:
            self._ik = goal_plan.GoalIK(self.model, self.gains.buffer_fraction)
        return goal_plan.plan_goal(self.model, position, quat_wxyz, q, qd, self.gains.t_s,
                                   ik=self._ik)

    def _set_plan(self, plan):
        """Keep the goal's plan (goal-aware); the path starts at the capture of t_i."""
        if plan is not None and self.reach != 'goal_aware':
            raise ValueError("goal_configuration needs reach='goal_aware'")
        if plan is not None and not isinstance(plan, goal_plan.GoalPlan):
            q_star = np.asarray(plan, float).reshape(self.model.nv)
            plan = goal_plan.GoalPlan('given', q_star.copy(), path_ok=True)
        self.goal_plan = plan
        self._plan = plan if plan is not None and plan.accepted else None
        if self.joint_path is not None:
            self.joint_path.hold()

    def _start_path(self, t, q, qd):
        """Start the joint path from the state at t >= t_i, first order back to t_i."""
        plan = self._plan
        if plan is None:
            return
        t_i = self.tracking.t_i
        q_i = q - max(t - t_i, 0.0) * qd
        self.joint_path.start(t_i, q_i, qd, plan.q_star, plan.delta, self.window_s)
        # every accepted plan: a path past 180 deg keeps a continuous Q_e (PoseTask "Cover")
        self.tracking.path.enabled = True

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
        self.tracking.stop()
        self._set_plan(None)
        if q is None:
            self.has_goal = False    # the next step takes its own pose as the goal
        else:
            q = np.asarray(q, float)
            self._hold_pose(*self.model.ee_pose(q), q)

    def _hold_pose(self, p, R, q):
        self.pose.set_goal(p, quaternion_from_matrix(R))
        self.has_goal = True
        self._capture(q)

    def _capture(self, q):
        """A new motion starts at q: every task captures it (e.g. the posture reference)."""
        for task in self.tasks:
            task.capture(q)

    # ------------------------------------------------------------------ one tick
    def step(self, t, q, qd):
        c0 = time.perf_counter()
        # own, writable, aligned copies: the node's zero-copy state views (np.frombuffer on a
        # CDR payload) are read-only and may be unaligned, a numba type of their own that
        # would compile new kernel specializations inside the loop (test_kernels_warm.py)
        q, qd = np.array(q, dtype=float), np.array(qd, dtype=float)
        terms = model_terms = self.model.compute(q, qd)
        if self.perturbation is not None:     # b corrected, or the speed rows' bias set
            terms = observed_terms(self.perturbation, self.observer, t, qd, terms, self.speed)
        c1 = time.perf_counter()
        if not self.has_goal:  # first step: hold the start pose (no window)
            self._hold_pose(terms.ee_position, terms.ee_rotation, q)
        if self.tracking.capture_pending:
            self._capture(q)
            self._start_path(t, q, qd)
        if self.speed is not None and self.joint_path is not None:
            # the speed rows' onsets follow the joint path's speeds (tasks/joint_speed.py)
            jp = self.joint_path
            self.speed.follow(jp.evaluate(max(t, jp.tbg.t_i)).qd if jp.active else None)
        fused = self._fused_tick(t)
        done = fused is not None and fused.run(t, q, qd, terms)
        if done:        # core/fast_step.py: tasks, stack and mapping in one kernel
            tau, solves = done
            self._commanded(t, q, qd, model_terms)
            c2 = c3 = time.perf_counter()
            timings = {'model': c1 - c0, 'tasks': 0.0, 'hierarchy': c3 - c1, 'mapping': 0.0,
                       'total': c3 - c0}
            return self._result(t, terms, tau, solves, timings)
        levels = [task.compute(t, q, qd, terms) for task in self.tasks]
        c2 = time.perf_counter()
        tau, reports, solves = self.stack.solve(terms, levels)
        if self.torque_limit is not None and self.saturation == 'scale':
            tau = scaled_levels(self.stack, terms, levels, tau, reports, float(q[2]),
                                self.tasks.index(self.pose), self.torque_limit)
        for task, report in zip(self.tasks, reports):
            task.observe(report)      # the pose task: anti-windup from its achieved e''
        c3 = time.perf_counter()
        limit = self.torque_limit
        if self._fast_mapping:              # fast_tasks.actuate: the same two steps
            fast_tasks.actuate(float(q[2]), tau, 0.0 if limit is None else float(limit),
                               limit is not None, self._tau9)
        else:
            actuation.actuators_from_generalized(float(q[2]), tau, out=self._tau9)
            if limit is not None:   # goal-aware only (module docstring)
                np.clip(self._tau9, -limit, limit, out=self._tau9)
        self._commanded(t, q, qd, model_terms)
        c4 = time.perf_counter()
        timings = {'model': c1 - c0, 'tasks': c2 - c1, 'hierarchy': c3 - c2,
                   'mapping': c4 - c3, 'total': c4 - c0}
        return self._result(t, terms, tau, solves, timings)

    def _commanded(self, t, q, qd, terms):
        """The perturbation estimate's record of this tick: the generalized forces of the
        actuator torques sent (after the clamp, eq. 26), so a clamp is not a perturbation."""
        if self.perturbation is not None:
            self.perturbation.command(t, qd, terms.A, terms.b, q[2], self._tau9)

    def _fused_tick(self, t):
        """The fast_step.FusedTick of this tick, or None (the general path): built for the
        current stack and task list (a test or ``add_task`` may change either)."""
        if not self.fuse_ticks:
            return None
        key = (self.stack, *self.tasks)
        if key != self._fused_key:
            self._fused_key = key
            self._fused = FusedTick(self) if FusedTick.applies(self) else None
        fused = self._fused
        return fused if fused is not None and fused.ready(t) else None

    def _result(self, t, terms, tau, solves, timings):
        pose, track, law = self.pose, self.tracking, self.tracking.law
        return StepResult(
            actuator_torque=self._tau9.copy(), generalized_torque=tau,
            task_error=pose.e.copy(), task_error_rate=pose.e_dot.copy(),
            reference=track.e1d.copy(), reference_rate=track.e2d.copy(),
            sliding_surface=law.s.copy(), integrator=law.v.copy(), task_input=track.u.copy(),
            limit_activation=self.limits.side_activation.copy(),
            ee_position=terms.ee_position, ee_quaternion=np.array(pose.quaternion),
            window_active=bool(track.window and track.t_i <= t <= track.t_f),
            t_i=track.t_i, t_f=track.t_f, timings=timings,
            reference_accel=track.ff.copy(), damping_active=pose.report.damped,
            pose_min_eigenvalue=pose.report.min_eigenvalue, hierarchy_solves=solves)
