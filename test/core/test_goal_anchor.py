"""The anchored orientation error (tasks/pose.py "Anchor", core/goal_plan.py step 5): zero
exactly at the goal, an exact Jacobian, regular where the paper's e_Q is not (180 deg from the
goal); the plan anchors a path that must pass there, and under the 0.8 model the anchored
reach keeps the arm at its planned speed where the plain one does not."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ptc_controller.core import goal_plan
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.goal_ik import GoalIK
from ptc_controller.core.model import RobotModel
from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.core.tasks.joint_path import PATH_RATE_PEAK
from ptc_controller.core.tasks.pose import ANCHOR_MIN_ETA, PoseTask

sys.path.insert(0, str(Path(__file__).parent))
from test_goal_switch import _run  # noqa: E402  (the Pinocchio closed loop)

J5 = 7


@pytest.fixture(scope='module')
def model():
    return RobotModel()


def _task(model, q, goal, anchor=None):
    task = PoseTask(model.nv)
    task.set_goal(*goal)
    task.set_anchor(anchor)
    task.update(model.compute(q, np.zeros(model.nv)), np.zeros(model.nv))
    return task


def _long_way(model):
    """arm_joint_5 from 12 % to 88 % of its range (254 deg about the tool axis): its limits
    force the long way round, through 180 deg from the goal. (q0, goal)."""
    lo, hi = model.lower, model.upper
    q0 = np.zeros(model.nv)
    q0[3:] = 0.5 * (lo[3:] + hi[3:])
    q0[5] = -1.0
    q0[J5] = lo[J5] + 0.12 * (hi[J5] - lo[J5])
    qg = q0.copy()
    qg[J5] = hi[J5] - 0.12 * (hi[J5] - lo[J5])
    p, R = model.ee_pose(qg)
    return q0, (p, np.array(quaternion_from_matrix(R)))


def _quarter_turn(goal):
    """An anchor 90 deg from the goal's orientation about the tool's z axis."""
    w, x, y, z = goal[1]
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)        # (c, 0, 0, s) on the right
    return (w * c - z * s, x * c + y * s, y * c - x * s, z * c + w * s)


def test_anchored_error_vanishes_exactly_at_the_goal(model):
    q0, goal = _long_way(model)
    q_goal = q0.copy()
    q_goal[J5] = model.upper[J5] - 0.12 * (model.upper[J5] - model.lower[J5])
    anchor = _quarter_turn(goal)
    at_goal = _task(model, q_goal, goal, anchor)
    np.testing.assert_allclose(at_goal.e, 0.0, atol=1e-12)
    assert abs(at_goal.relative[0] - math.cos(math.pi / 4)) < 1e-9    # taken about Q_a
    assert np.linalg.norm(_task(model, q0, goal, anchor).e[3:]) > 0.5


@pytest.mark.parametrize('seed', range(4))
def test_anchored_jacobian_vs_finite_differences(model, seed):
    rng = np.random.default_rng(seed)
    q0, goal = _long_way(model)
    q = q0 + rng.uniform(-0.3, 0.3, model.nv)
    anchor = _quarter_turn(goal)
    task = _task(model, q, goal, anchor)
    h = 1e-6
    fd = np.empty((6, model.nv))
    for k in range(model.nv):
        dq = np.zeros(model.nv)
        dq[k] = h
        fd[:, k] = (_task(model, q + dq, goal, anchor).e - _task(model, q - dq, goal, anchor).e) / (2 * h)
    np.testing.assert_allclose(task.J, fd, atol=1e-6)


def test_anchor_too_far_from_the_goal_is_refused(model):
    _, goal = _long_way(model)
    w, x, y, z = goal[1]
    opposite = (-x, w, z, -y)          # goal (x) (0, 1, 0, 0): 180 deg away, eta = 0
    with pytest.raises(ValueError, match='too far'):
        _task(model, np.zeros(8), goal, opposite)


def test_plan_anchors_the_long_way_path_and_keeps_it_regular(model):
    q0, goal = _long_way(model)
    plan = goal_plan.plan_goal(model, *goal, q0, None, 8.0, ik=GoalIK(model))
    assert plan.verdict == 'ok' and plan.feasible
    assert abs(plan.q_star[J5] - q0[J5]) > 4.0            # the long way round, as built
    info = plan.info
    assert info['path_min_eta'] < 0.1                      # passes ~180 deg from the goal
    assert plan.anchor is not None and info['anchored']
    assert info['path_min_eta_anchor'] >= ANCHOR_MIN_ETA
    path = goal_plan.path_orientations(GoalIK(model).kin, q0, plan.q_star, n=81)
    assert np.abs(path @ np.asarray(plan.anchor)).min() >= ANCHOR_MIN_ETA - 0.02


# a start nearly opposite its goal (172.7 deg; ptc sweep's chain 2, goal 0, seed 0): the sum
# of the path's orientations nearly cancels, and the ascent from it alone stalled at eta 0.056
NEAR_OPPOSITE_Q0 = [-0.178608911139, -0.322981047762, 2.704708423609, 4.850878817489,
                    1.105715057922, -0.618512252209, 1.469079533573, 4.627219385153]
NEAR_OPPOSITE_GOAL = ([-0.5116329355132002, 0.08881925357266265, 0.34080226633615796],
                      [0.6155748039857498, 0.6849181775545906, -0.30231675867337715,
                       -0.24608804964570552])


def test_anchor_search_finds_the_maximin_where_the_sum_cancels():
    """maximin_anchor against a brute-force search (20 000 seeded random unit quaternions) on
    the path of a start nearly opposite its goal: it finds at least as good an anchor, and
    the plan takes it (before: eta 0.056, no anchor, the reach crossed 180 deg under the 0.8
    model with the wrist roll at 20.7 rad/s)."""
    model = RobotModel(inertia_scale=0.8)
    ik = GoalIK(model)
    q0 = np.array(NEAR_OPPOSITE_Q0)
    plan = goal_plan.plan_goal(model, *NEAR_OPPOSITE_GOAL, q0, None, 4.0, ik=ik)
    path = goal_plan.path_orientations(ik.kin, q0, plan.q_star, delta=plan.delta)
    goal = np.asarray(NEAR_OPPOSITE_GOAL[1]) / np.linalg.norm(NEAR_OPPOSITE_GOAL[1])
    pts = np.vstack([path, goal if goal @ path[-1] >= 0.0 else -goal])
    assert np.abs(pts @ goal).min() < 0.1                  # passes near 180 deg from the goal
    samples = np.random.default_rng(0).normal(size=(20000, 4))
    samples /= np.linalg.norm(samples, axis=1)[:, None]
    brute = np.abs(samples @ pts.T).min(axis=1).max()
    a, eta = goal_plan.maximin_anchor(pts)
    assert abs(np.linalg.norm(a) - 1.0) < 1e-12
    assert eta == pytest.approx(np.abs(pts @ a).min()) and eta >= brute - 1e-9
    assert plan.anchor is not None and plan.info['path_min_eta_anchor'] >= ANCHOR_MIN_ETA


def test_anchored_reach_keeps_its_planned_speed_under_model_error():
    """0.8 model, t_s = 8 s: the path's planned peak arm speed is 49/32 x |dq_5| / 8 s
    (the path's TBG, tasks/joint_path.py; with session 11's quintic 1.875 x 4.44 / 8 = 1.04). Measured: anchored 1.042, plain (the paper's e_Q about the goal) 1.225 with
    the damped hierarchy of sessions 1-8, 1.065 with the released one (core/hierarchy.py)."""
    true = RobotModel()
    q0, goal = _long_way(true)
    peaks = {}
    for anchored in (True, False):
        ctl = PredefinedTimeController(RobotModel(inertia_scale=0.8),
                                       load_gains('paper', t_s=8.0), reach='goal_aware')
        if not anchored:
            ctl.plan_goal = _without_anchor(ctl.plan_goal)
        q, _, t, peaks[anchored] = _run(ctl, true, q0.copy(), np.zeros(8), 0.0, 4000, goal)
        assert (ctl.goal_plan.anchor is not None) == anchored
        # both reaches run the fused tick (core/fast_step.py takes the anchor's offset)
        assert ctl._fused_tick(t) is not None
        p, _ = true.ee_pose(q)
        assert np.linalg.norm(p - goal[0]) < 1e-3                  # converged either way
    predicted = PATH_RATE_PEAK * abs(_long_way(true)[0][J5] - ctl.goal_plan.q_star[J5]) / 8.0
    assert peaks[True] <= 1.03 * predicted, (peaks, predicted)
    assert peaks[False] > peaks[True], (peaks, predicted)


def _without_anchor(plan_goal):
    def plan(*args, **kwargs):
        p = plan_goal(*args, **kwargs)
        p.anchor = None
        return p
    return plan
