"""Goal IK and goal planning (core/goal_ik.py, core/goal_plan.py; issue 13): residual, limits,
seeds, determinism, verdicts, cost, and that ``step`` never runs the IK."""
import math

import numpy as np
import pytest

from ptc_controller.core import cases as C
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.goal_ik import GoalIK
from ptc_controller.core.goal_plan import plan_goal
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM
from ptc_controller.core.rotations import quaternion_from_matrix

DOWN = (0.0, 1.0, 0.0, 0.0)                    # tool approach axis pointing down
UNREACHABLE_GOAL = ((0.5, 0.0, 0.70), DOWN)    # inside the reach band, outside the limits
BUFFER_ONLY_GOAL = ((0.5, 0.0, -0.10), DOWN)   # reachable only with an arm joint in a buffer


@pytest.fixture(scope='module')
def model():
    return RobotModel()


@pytest.fixture(scope='module')
def ik(model):
    return GoalIK(model)


def _mid(model):
    q = np.zeros(8)
    q[ARM] = 0.5 * (model.lower[ARM] + model.upper[ARM])
    return q


def _problems(model, n, seed):
    """(start q, goal configuration, goal p, goal Q) like tools/sweep.make_problems."""
    rng = np.random.default_rng(seed)
    lo, hi = model.lower[ARM], model.upper[ARM]
    beta = 0.1 * (hi - lo)
    out = []
    for _ in range(n):
        qs = []
        for _ in range(2):
            q = np.zeros(8)
            q[:2] = rng.uniform(-0.5, 0.5, 2)
            q[2] = rng.uniform(-math.pi, math.pi)
            q[ARM] = rng.uniform(lo + beta, hi - beta)
            qs.append(q)
        p, R = model.ee_pose(qs[1])
        out.append((qs[0], qs[1], p, quaternion_from_matrix(R)))
    return out


@pytest.mark.parametrize('case', [1, 2, 3])
def test_table1_goal_exact_outside_buffers_regular(ik, case):
    r = ik.solve(*C.goal(), C.start(case)[0])
    assert r.verdict == 'ok' and r.accepted and not r.warning
    assert r.position_residual <= 1e-9 and r.rotation_residual <= 1e-9
    assert r.buffer_margin >= 0.0                  # every arm joint outside its 10 % buffer
    assert np.all(r.q[ARM] >= ik.blo) and np.all(r.q[ARM] <= ik.bhi)
    assert r.min_eigenvalue >= ik.lambda_bound
    assert r.seeds_tried >= 5 and r.seeds_converged >= 1


def test_residual_checked_against_the_model(model, ik):
    p_d, Q_d = C.goal()
    r = ik.solve(p_d, Q_d, C.start(1)[0])
    p, R = model.ee_pose(r.q)
    assert np.linalg.norm(p - np.asarray(p_d)) <= 1e-9
    Q = np.array(quaternion_from_matrix(R))
    Qd = np.asarray(Q_d) / np.linalg.norm(Q_d)
    assert 1.0 - abs(float(Q @ Qd)) <= 1e-12


def test_random_reachable_goals_ok_and_near_current(model, ik):
    for q0, qg, p, Q in _problems(model, 4, 0):
        r = ik.solve(p, Q, q0)
        assert r.accepted
        assert r.position_residual <= 1e-9 and r.rotation_residual <= 1e-9
        if r.verdict == 'ok':       # at least as close (W metric) as the sampled goal config
            assert r.distance <= ik.distance(qg, q0) + 1e-6


def test_seeds_deterministic(model, ik):
    q0 = C.start(2)[0]
    s1, s2 = ik.seeds(q0, C.goal()[0]), GoalIK(model).seeds(q0, C.goal()[0])
    assert len(s1) == 11
    for a, b in zip(s1, s2):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ik.solve(*C.goal(), q0).q, GoalIK(model).solve(*C.goal(), q0).q)


def test_known_unreachable_goal_rejected(model, ik):
    ctl = PredefinedTimeController(model, load_gains('paper'))
    p, Q = UNREACHABLE_GOAL
    assert ctl.goal_problem(np.array(p), _mid(model)) is None   # the reach band accepts it
    r = ik.solve(np.array(p), Q, _mid(model))
    assert r.verdict == 'unreachable' and not r.accepted
    plan = plan_goal(model, p, Q, _mid(model), None, 4.0, ik=ik)
    assert not plan.accepted and plan.q_star is None
    assert plan.message.startswith('goal rejected')


def test_buffer_only_goal_flagged(model, ik):
    p, Q = BUFFER_ONLY_GOAL
    r = ik.solve(np.array(p), Q, _mid(model))
    assert r.verdict == 'buffer' and r.accepted and r.warning
    assert r.buffer_depth > 0.0 and r.position_residual <= 1e-9
    plan = plan_goal(model, p, Q, _mid(model), None, 4.0, ik=ik)
    assert plan.accepted and 'inside its limit buffer' in plan.message


def test_cost_bounded(model, ik):
    """Bounded by construction (seeds x iterations); measured well under 1 s per goal."""
    walls = [ik.solve(p, Q, q0).wall_s for q0, _, p, Q in _problems(model, 3, 1)]
    assert max(walls) < 1.0
    assert len(ik.seeds(np.zeros(8), np.zeros(3))) * (ik.iters + 2 * ik.polish) <= 11 * 120


def test_step_never_runs_the_ik(model, monkeypatch):
    """The goal-aware controller takes q* from the caller: no IK (nor planning) in step."""
    ctl = PredefinedTimeController(model, load_gains('paper'), reach='goal_aware')
    q0 = np.asarray(C.start(1)[0], float)
    plan = ctl.plan_goal(*C.goal(), q0)
    assert plan.verdict == 'ok' and plan.feasible

    def boom(*a, **k):
        raise AssertionError('IK called on the control path')
    monkeypatch.setattr(GoalIK, 'solve', boom)
    monkeypatch.setattr('ptc_controller.core.goal_plan.plan_goal', boom)
    ctl.set_goal(0.0, *C.goal(), goal_configuration=plan)
    for k in range(5):
        ctl.step(k * 0.002, q0, np.zeros(8))
    assert ctl.joint_path.active and ctl.tracking.path.active
