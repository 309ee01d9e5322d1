"""Goal-aware reach, session 4 additions (issue 13): the singular phase's pose demotion
(tasks/joint_path.PathDemotion), the path level's integral term, the continuous Q_e cover
(tasks/pose.PoseTask.sign_hint) and the IK's speed box (core/goal_ik.GoalIK.speed_box)."""
import math

import numpy as np
import pytest

from ptc_controller.core import cases as C
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.goal_ik import SPEED_MARGIN, GoalIK
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM
from ptc_controller.core.tasks.joint_path import (INTEGRAL_LIMIT, JointPathPosture,
                                                  JointTBGReference)
from ptc_controller.core.tasks.singular_phase import (DEMOTED_WEIGHT, DirectionDemotion,
                                                      KinematicDemotion, PathDemotion)
from ptc_controller.core.tasks.pose import PoseTask
from ptc_controller.core.tasks.joint_path import PATH_RATE_PEAK


@pytest.fixture(scope='module')
def model():
    return RobotModel()


class _Active:
    def __init__(self, active):
        self.active = active


class _Pose:
    report = None


def _report(lam):
    return type('R', (), {'min_eigenvalue': lam})()


def test_demotion_weight_follows_the_pose_levels_conditioning():
    pose, ref = _Pose(), _Active(True)
    rule = PathDemotion(ref, pose, 1e-3)
    assert rule.weight() == 1.0                                    # no report yet
    for lam, w in ((5e-4, DEMOTED_WEIGHT), (1e-3, DEMOTED_WEIGHT), (2e-3, 1.0), (1.0, 1.0)):
        pose.report = _report(lam)
        assert rule.weight() == w
    pose.report = _report(1.5e-3)
    assert DEMOTED_WEIGHT < rule.weight() < 1.0                    # C2 blend in between
    ref.active = False                                      # Theorem-1 references: never
    pose.report = _report(1e-6)
    assert rule.weight() == 1.0


def test_path_level_is_held_while_the_pose_references_are_the_path():
    pose, pose_ref = _Pose(), _Active(True)
    ref = JointTBGReference(8, 1.0)
    ref.start(0.0, np.zeros(8), np.zeros(8), np.ones(8))
    task = JointPathPosture(8, ref, released_by=pose, eps=1e-3, held_while=pose_ref)
    pose.report = _report(1e-6)
    assert task.compute(0.1, np.zeros(8), np.zeros(8), None).weight == 1.0
    pose_ref.active = False                                 # disagreeing references: released
    assert task.compute(0.2, np.zeros(8), np.zeros(8), None).weight == 0.0


def test_path_integral_accumulates_clamps_and_resets():
    ref = JointTBGReference(8, 10.0)
    ref.start(0.0, np.zeros(8), np.zeros(8), np.zeros(8))   # q_ref = 0 throughout
    task = JointPathPosture(8, ref, kp=0.0, kd=0.0, ki=100.0)
    q = np.full(8, 0.01)
    task.compute(0.0, q, np.zeros(8), None)                  # first tick: no dt yet
    level = task.compute(0.002, q, np.zeros(8), None)
    np.testing.assert_allclose(task.integral, 0.01 * 0.002)
    np.testing.assert_allclose(level.target, -100.0 * 0.01 * 0.002)
    for k in range(2, 400):
        task.compute(0.002 * k, np.full(8, 10.0), np.zeros(8), None)
    np.testing.assert_allclose(task.integral, INTEGRAL_LIMIT)   # clamped
    task.capture(q)
    assert not task.integral.any()


def _update(model, pose, q, qd):
    return pose.update(model.compute(q, qd), qd)


def test_sign_hint_picks_the_cover_and_negates_the_rotation_rows(model):
    q0 = np.asarray(C.start(1)[0], float)
    qd = np.linspace(-0.3, 0.4, 8)
    a, b = PoseTask(8), PoseTask(8)
    for task in (a, b):
        task.set_goal(*C.goal())
    _update(model, a, q0, qd)
    assert a.relative[0] >= 0.0                              # default: eta >= 0
    b.sign_hint = lambda: tuple(-x for x in a.relative)
    _update(model, b, q0, qd)
    np.testing.assert_allclose(b.relative, -np.asarray(a.relative), atol=1e-15)
    np.testing.assert_allclose(b.e[:3], a.e[:3], atol=1e-15)
    np.testing.assert_allclose(b.e[3:], -a.e[3:], atol=1e-15)
    np.testing.assert_allclose(b.J[3:], -a.J[3:], atol=1e-15)
    np.testing.assert_allclose(b.Jdot_qd[3:], -a.Jdot_qd[3:], atol=1e-14)
    # the negated cover's rate is still J qd: finite difference along qd
    dt = 1e-6
    e0 = b.e.copy()
    _update(model, b, q0 + dt * qd, qd)
    np.testing.assert_allclose((b.e - e0) / dt, b.e_dot, atol=1e-5)


def test_speed_box_bounds_and_too_fast(model):
    ik = GoalIK(model)
    q_c = np.asarray(C.start(1)[0], float)
    lo, hi = ik.speed_box(q_c, 1.0)
    reach = SPEED_MARGIN * model.velocity_limit[ARM] * 1.0 / PATH_RATE_PEAK
    np.testing.assert_allclose(lo, np.maximum(ik.clo, q_c[ARM] - reach))
    np.testing.assert_allclose(hi, np.minimum(ik.chi, q_c[ARM] + reach))
    assert ik.speed_box(q_c, None) is None
    q = q_c.copy()
    q[5] += math.pi / 2 * 4.0 / PATH_RATE_PEAK * 1.01           # just beyond at t_s = 4
    assert ik.too_fast(q, q_c, 4.0) and not ik.too_fast(q, q_c, 4.2)
    assert not ik.too_fast(q, q_c, None)


def test_plan_prefers_a_configuration_within_the_rated_speed(model):
    """Sweep goal 7 (seed 0): the W-nearest IK candidate's path passes near a pose
    singularity (lambda < LAM_PATH); the next one with a regular path turns arm_joint_5 by
    3.9 rad (1.8 rad/s at t_s = 4 s), which sessions 2-3 chose; the slow one is kept now."""
    from ptc_controller.tools import sweep
    p = sweep.make_problems(8, 0)[7]
    ctl = PredefinedTimeController(model, load_gains('paper', t_s=4.0), reach='goal_aware')
    plan = ctl.plan_goal(p['goal_p'], p['goal_q'], p['q0'])
    assert plan.accepted and plan.feasible
    assert plan.feasibility.peak_arm_speed <= math.pi / 2


class _PoseRows:
    """A pose task stand-in for DirectionDemotion: J, drift, the last report."""
    report = None

    def __init__(self, J):
        self.J, self.Jdot_qd = J, np.zeros(6)


class _Rows:
    def __init__(self, index, activation):
        self.index, self.activation = np.asarray(index), np.asarray(activation, float)


def _jacobian(sigmas, seed=3):
    """A 6 x 8 J with the given singular values (random orthonormal bases)."""
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    V = np.linalg.qr(rng.normal(size=(8, 8)))[0]
    return U @ np.diag(sigmas) @ V[:, :6].T


@pytest.mark.parametrize('weak, expected', [(0.5, None), (0.04, 'partial'), (0.01, 0.0)])
def test_direction_demotion_fades_a_kinematically_weak_direction(weak, expected):
    """The row of J's weakest singular direction fades over SIGMA_BAND (0.02, 0.06): full
    (no rotation) above, partial inside, gone below; A = I keeps lambda_k = sigma_k^2 >= the
    eigenvalue band for every row but the weak one."""
    J = _jacobian([1.2, 1.0, 0.9, 0.7, 0.6, weak])
    rule = KinematicDemotion(_Active(True), _PoseRows(J), 1e-3)
    terms = type('T', (), {'A': np.eye(8)})()
    u = np.arange(1.0, 7.0)
    level = rule.level(rule.pose, u, terms)
    if expected is None:
        assert rule.U is None and level.activation is None
        np.testing.assert_array_equal(level.jacobian_t, J.T)
        return
    U = rule.U
    np.testing.assert_allclose(U.T @ J @ J.T @ U, np.diag(np.diag(U.T @ J @ J.T @ U)),
                               atol=1e-12)                           # J's singular basis
    np.testing.assert_allclose(level.jacobian_t, J.T @ U, atol=1e-15)
    np.testing.assert_allclose(level.target, u @ U, atol=1e-15)
    weakest = int(np.argmin(np.linalg.norm(J.T @ U, axis=0)))
    others = np.delete(level.activation, weakest)
    np.testing.assert_array_equal(others, 1.0)
    if expected == 'partial':
        assert 0.0 < level.activation[weakest] < 1.0
    else:
        assert level.activation[weakest] == 0.0
    np.testing.assert_allclose(rule.to_task(level.target), u, atol=1e-14)   # rotated back


def test_eigen_demotion_brings_a_weak_row_back_over_fade_in_ticks():
    """DirectionDemotion (the default rule): a weak row whose eigenvalue jumps from below eps
    to far above 2 eps comes back by 1 / FADE_IN_TICKS per tick, the rows stay rotated until
    it is fully back, then the level is e_r's again; it leaves at once."""
    eps, n = 1e-3, DirectionDemotion.FADE_IN_TICKS
    terms = type('T', (), {'A': np.eye(8)})()
    weak = _PoseRows(_jacobian([1.2, 1.0, 0.9, 0.7, 0.6, 0.01]))     # lambda 1e-4 < eps
    rule = DirectionDemotion(_Active(True), weak, eps)
    weak.report = _report(1e-4)
    level = rule.level(weak, np.zeros(6), terms)
    assert rule.U is not None and level.activation[0] == 0.0 and rule.rotating()
    rule.pose = strong = _PoseRows(_jacobian([1.2, 1.0, 0.9, 0.7, 0.6, 0.2]))   # 0.04 = 40 eps
    strong.report = _report(0.04)
    rising = []
    for _ in range(n):
        assert rule.rotating()
        level = rule.level(strong, np.zeros(6), terms)
        assert rule.U is not None
        rising.append(level.activation[0])
    np.testing.assert_allclose(rising, np.arange(1, n + 1) / n, rtol=1e-12)
    assert not rule.rotating()                          # fully back, eigenvalue far above
    level = rule.level(strong, np.zeros(6), terms)
    assert rule.U is None and level.activation is None and rule.faded is None
    rule.lam_min = 1e-4                                 # weak again: gone at once
    level = rule.level(weak, np.zeros(6), terms)
    assert level.activation[0] == 0.0


def test_direction_demotion_sees_the_joints_the_rows_above_hold():
    """A speed or limit row that takes a joint makes the pose level singular where J alone is
    not (sweep chain 2 link 0, 0.8 model, session 5): J's columns of held joints are zeroed."""
    J = _jacobian([1.2, 1.0, 0.9, 0.7, 0.6, 0.5])
    J[:, 0] = 0.0
    J[5, :] = 0.0
    J[5, 0] = 0.5                 # row 6 is served by joint 0 alone
    speed = _Rows([0, 1], [0.0, 0.0])
    rule = KinematicDemotion(_Active(True), _PoseRows(J), 1e-3, above=(speed,))
    terms = type('T', (), {'A': np.eye(8)})()
    rule.level(rule.pose, np.zeros(6), terms)
    assert rule.U is None                                   # joint 0 free: regular
    speed.activation[0] = 0.97                              # its speed row comes on:
    level = rule.level(rule.pose, np.zeros(6), terms)       # column 0 scaled by 0.03
    assert rule.U is not None and level.activation.min() == 0.0
    np.testing.assert_array_equal(level.jacobian_t, J.T @ rule.U)   # the rows keep joint 0
    speed.activation[0] = 0.5                               # 0.25 in sigma: back to full
    level = rule.level(rule.pose, np.zeros(6), terms)
    assert rule.U is None


def test_direction_demotion_off_while_the_references_are_theorem_1s():
    J = _jacobian([1.2, 1.0, 0.9, 0.7, 0.6, 0.001])
    rule = KinematicDemotion(_Active(False), _PoseRows(J), 1e-3)
    level = rule.level(rule.pose, np.zeros(6), type('T', (), {'A': np.eye(8)})())
    assert rule.U is None and level.activation is None


@pytest.mark.parametrize('phase', ['demote_kinematic', 'demote_direction'])
def test_tool_vertical_crossing_and_the_rated_speed(model, phase):
    """Sweep chain 8 link 3 (nominal, t_s = 4 s; session 4's sweep): the joint path crosses
    the tool-vertical singularity at t = 2.37 s, nearly opposite the goal (eta 0.005). Until
    session 8 the plan found no anchor for it (goal_plan.maximin_anchor's search stalled at
    0.111) and the default demotion ran arm_joint_5 to 13-15 rad/s; the anchor it finds now
    (eta 0.216) keeps both demotions within pi/2 (measured 0.98 rad/s). Both converge."""
    from ptc_controller.tools.sweep_sim import simulate
    q0 = [-0.414413954003686, -0.24151996572303416, 6.842644586003136, 1.8926639507304734,
          1.7652597705309976, -4.416125327734595, 3.016955465307974, 5.0787686423925145]
    goal = ([0.104581166963851, 0.17484018712353167, 0.6621873584705202],
            [0.26138483849588146, -0.12098966236007018, 0.024314825881524678,
             0.9573130402584253])
    r = simulate(q0, goal, 'stc', 'paper', 4.0, 1.0, False, after_s=0.2, reach='goal_aware',
                 singular_phase=phase)
    assert r['goal_plan']['feasible']
    assert r['converged_tf'] and not r['hard_limit_crossed']
    assert r['goal_plan']['anchored']
    assert r['peak_arm_joint_speed_rad_s'] <= math.pi / 2
