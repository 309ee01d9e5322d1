"""The task interface (tasks/base.Level) and the level stack: every task hands its level in the
same shape; the stack equals the hierarchy; per-row activations and level weights blend as
documented; a new task type is added as a level without editing the hierarchy or controller."""
from types import SimpleNamespace

import numpy as np
import pytest

from ptc_controller.core import cases
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import Gains
from ptc_controller.core.hierarchy import solve_hierarchy
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import JOINT_NAMES
from ptc_controller.core.level_stack import LevelStack
from ptc_controller.core.tasks.base import Level, LevelReport, Task, unit_rows_t

N = 8
GOAL_P, GOAL_Q = cases.goal()


@pytest.fixture(scope='module')
def model():
    return RobotModel()


def spd(rng, n=N, cond=50.0):
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ np.diag(np.geomspace(1.0, cond, n)) @ Q.T


def random_levels(rng, dims):
    return [Level(np.ascontiguousarray(rng.standard_normal((m, N)).T), rng.standard_normal(m),
                  drift=rng.standard_normal(m)) for m in dims]


def solve(levels, A, b, eps=1e-3):
    tau, reports, solves = LevelStack(N, eps).solve(SimpleNamespace(A=A, b=b), levels)
    return tau, reports, solves


def test_every_task_hands_a_level_of_the_same_shape(model):
    ctl = PredefinedTimeController(model, Gains())
    q, qd = np.asarray(cases.start(1)[0], float), np.full(8, 0.1)
    ctl.set_goal(0.0, GOAL_P, GOAL_Q)
    terms = model.compute(q, qd)
    assert [t.name for t in ctl.tasks] == ['joint_limits', 'pose', 'posture']
    for task in ctl.tasks:
        assert isinstance(task, Task)
        level = task.compute(0.0, q, qd, terms)
        assert isinstance(level, Level)
        nv, m = level.jacobian_t.shape
        assert nv == model.nv and level.target.shape == (m,)
        for extra in (level.drift, level.activation):
            assert extra is None or extra.shape == (m,)
        assert 0.0 <= level.weight <= 1.0
    # the limit and posture levels share one array of unit rows (one whitening solve)
    assert ctl.limits.jacobian_t is ctl.posture.jacobian_t is unit_rows_t(8, range(3, 8))


@pytest.mark.parametrize('seed', range(4))
def test_stack_equals_the_hierarchy(seed):
    rng = np.random.default_rng(seed)
    A, b = spd(rng), rng.standard_normal(N)
    levels = random_levels(rng, (2, 3, 4))
    tau, reports, solves = solve(levels, A, b)
    ref, hid = solve_hierarchy(A, b, [(lv.jacobian_t.T, lv.drift, lv.target) for lv in levels])
    np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-12)
    assert solves == 1
    assert [r.min_eigenvalue for r in reports] == pytest.approx(hid.min_eigenvalue)
    # the report's achieved acceleration is the model's J qdd + J' qd for this tau
    qdd = np.linalg.solve(A, tau - b)
    for level, report in zip(levels, reports):
        np.testing.assert_allclose(report.achieved(), level.jacobian_t.T @ qdd + level.drift,
                                   atol=1e-9)


def test_row_activation_is_mansards_continuous_inverse():
    rng = np.random.default_rng(7)
    A, b = spd(rng), rng.standard_normal(N)
    top, low = random_levels(rng, (3, 4))
    a = np.array([0.0, 1.0, 0.3])          # row 0 absent, row 1 strict, row 2 in transition

    def with_rows(keep):
        return Level(top.jacobian_t[:, keep], top.target[keep], drift=top.drift[keep])

    soft = Level(top.jacobian_t, top.target, drift=top.drift, activation=a)
    tau, _, solves = solve([soft, low], A, b)
    tau_on, _, _ = solve([with_rows([1, 2]), low], A, b)
    tau_off, _, _ = solve([with_rows([1]), low], A, b)
    np.testing.assert_allclose(tau, 0.3 * tau_on + 0.7 * tau_off, rtol=1e-12, atol=1e-12)
    assert solves == 2
    none = Level(top.jacobian_t, top.target, drift=top.drift, activation=np.zeros(3))
    np.testing.assert_allclose(solve([none, low], A, b)[0], solve([low], A, b)[0])


def test_level_weight_blends_with_and_without_the_level():
    rng = np.random.default_rng(8)
    A, b = spd(rng), rng.standard_normal(N)
    top, low = random_levels(rng, (4, 3))
    low.weight = 0.25
    tau, reports, solves = solve([top, low], A, b)
    low.weight = 1.0
    tau_on, _, _ = solve([top, low], A, b)
    tau_off, _, _ = solve([top], A, b)
    np.testing.assert_allclose(tau, 0.25 * tau_on + 0.75 * tau_off, rtol=1e-12, atol=1e-12)
    assert solves == 2 and np.isfinite(reports[1].min_eigenvalue)
    low.weight = 0.0                        # weight 0: the level is absent
    tau0, reports0, _ = solve([top, low], A, b)
    np.testing.assert_allclose(tau0, tau_off)
    assert reports0[1].min_eigenvalue == float('inf')


class BaseHeading(Task):
    """A task the controller does not know: base_yaw'' = -kp (yaw - yaw_ref) - kd yaw'."""

    name = 'base_heading'

    def __init__(self, nv, kp=4.0, kd=4.0):
        self.jacobian_t = unit_rows_t(nv, [JOINT_NAMES.index('base_yaw')])
        self.kp, self.kd, self.ref = kp, kd, 0.0
        self.captured = 0

    def capture(self, q):
        self.ref = float(q[2])
        self.captured += 1

    def compute(self, t, q, qd, terms):
        return Level(self.jacobian_t, np.array([-self.kp * (q[2] - self.ref) - self.kd * qd[2]]))


def test_a_new_task_type_is_added_as_a_level(model):
    """Below the pose level (posture off: 2 free directions) a one-row task is realised
    exactly in the perfect model, and the pose level still gets exactly u."""
    ctl = PredefinedTimeController(model, Gains(), posture=False)
    heading = ctl.add_task(BaseHeading(model.nv))
    assert ctl.tasks[-1] is heading
    q, qd = np.asarray(cases.start(1)[0], float), np.linspace(0.2, -0.2, 8)
    ctl.set_goal(0.0, GOAL_P, GOAL_Q)
    ctl.step(0.0, q, qd)
    q = q.copy()
    q[2] += 0.3                                  # the heading task now has work to do
    r = ctl.step(0.3, q, qd)
    assert heading.captured == 1                 # captured at the goal window's start
    assert heading.report is not None and not heading.report.damped
    qdd = model.forward_dynamics(q, qd, r.generalized_torque)
    assert qdd[2] == pytest.approx(-4.0 * 0.3 - 4.0 * qd[2], abs=1e-9)
    np.testing.assert_allclose(heading.report.achieved(), [qdd[2]], atol=1e-9)
    np.testing.assert_allclose(ctl.pose.J @ qdd + ctl.pose.Jdot_qd, r.task_input, atol=1e-9)
    # the same controller without the task: a different torque (the level does act)
    plain = PredefinedTimeController(model, Gains(), posture=False)
    plain.set_goal(0.0, GOAL_P, GOAL_Q)
    plain.step(0.0, np.asarray(cases.start(1)[0], float), np.linspace(0.2, -0.2, 8))
    assert np.abs(plain.step(0.3, q, qd).generalized_torque - r.generalized_torque).max() > 1e-3


def test_level_report_defaults():
    report = LevelReport()
    assert report.min_eigenvalue == float('inf') and report.damped is False
