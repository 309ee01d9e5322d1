"""Joint-space TBG path and its tasks (core/tasks/joint_path.py; issue 13): values and rates
at t_i and t_f, derivatives, the posture target, the 'joint path' pose references."""
import numpy as np
import pytest

from ptc_controller.core import actuation, cases as C
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel
from ptc_controller.core.tasks.joint_path import (PATH_RATE_PEAK, JointPathPosture,
                                                  JointTBGReference, bump)


@pytest.fixture(scope='module')
def model():
    return RobotModel()


@pytest.mark.parametrize('delta', [None, np.linspace(-0.4, 0.8, 8)])
def test_values_and_rates_at_ti_and_tf(delta):
    n, t_i, t_s = 8, 3.0, 2.0
    q_i, qd_i = np.linspace(-1, 1, n), np.linspace(0.3, -0.2, n)
    q_star = np.linspace(0.5, -0.7, n)
    ref = JointTBGReference(n, t_s)
    ref.start(t_i, q_i, qd_i, q_star, delta)
    for t in (t_i, t_i - 1.0):                      # before t_i: the values at t_i
        ref.evaluate(t)
        np.testing.assert_allclose(ref.q, q_i, atol=1e-12)
        np.testing.assert_allclose(ref.qd, qd_i, atol=1e-12)
        np.testing.assert_allclose(ref.qdd, 0.0, atol=1e-12)
    for t in (t_i + t_s, t_i + t_s + 1.0):
        ref.evaluate(t)
        np.testing.assert_allclose(ref.q, q_star, atol=1e-12)
        np.testing.assert_allclose(ref.qd, 0.0, atol=1e-12)
        np.testing.assert_allclose(ref.qdd, 0.0, atol=1e-12)


def test_rates_are_derivatives_and_peak_speed():
    n, t_s = 3, 4.0
    ref = JointTBGReference(n, t_s)
    q_i, q_star = np.array([0.0, 1.0, -2.0]), np.array([1.0, 1.0, 0.0])
    ref.start(0.0, q_i, np.zeros(n), q_star)
    t = np.linspace(0.0, t_s, 401)
    rows = [tuple(a.copy() for a in (ref.evaluate(tk).q, ref.qd, ref.qdd)) for tk in t]
    Q, QD, QDD = (np.array(x) for x in zip(*rows))
    np.testing.assert_allclose(np.gradient(Q, t, axis=0)[5:-5], QD[5:-5], atol=2e-3)
    np.testing.assert_allclose(np.gradient(QD, t, axis=0)[5:-5], QDD[5:-5], atol=2e-3)
    # peak speed 49/32 |dq| / t_s (max of |p1'| for the path's r = 7 least-acceleration
    # TBG, core/tbg.py): the feasibility check's basis
    assert PATH_RATE_PEAK == pytest.approx(49.0 / 32.0, abs=1e-12)
    np.testing.assert_allclose(np.abs(QD).max(axis=0), 1.53125 * np.abs(q_i - q_star) / t_s,
                               rtol=1e-4)


def test_bump_boundary_values():
    for x in (0.0, 1.0):
        np.testing.assert_allclose(bump(x, 2.0), 0.0, atol=1e-15)
    assert bump(0.5, 2.0)[0] == pytest.approx(1.0)


def test_posture_target_and_fallback(model):
    ref = JointTBGReference(8, 1.0)
    ref.hold(np.arange(8.0))
    task = JointPathPosture(8, ref, kp=25.0, kd=10.0)
    assert task.compute(0.0, np.zeros(8), np.zeros(8), None).target.size == 0  # no path
    ref.start(0.0, np.arange(8.0), np.zeros(8), np.arange(8.0))
    q, qd = np.arange(8.0) + 0.1, np.full(8, 0.2)
    level = task.compute(0.5, q, qd, None)
    np.testing.assert_allclose(level.target, -25.0 * 0.1 - 10.0 * 0.2)
    assert level.jacobian_t.shape == (8, 8) and level.weight == 1.0


def test_pose_references_follow_the_path(model):
    """e^d(t_i) = e(q_i) = e_1i and e^d = e^d' = e^d'' = 0 from t_f on (q* exact)."""
    ctl = PredefinedTimeController(model, load_gains('paper', t_s=2.0), reach='goal_aware')
    q0 = np.asarray(C.start(2)[0], float)
    plan = ctl.plan_goal(*C.goal(), q0)
    assert plan.path_ok
    ctl.set_goal(0.0, *C.goal(), goal_configuration=plan)
    r = ctl.step(0.0, q0, np.zeros(8))
    np.testing.assert_allclose(r.reference, r.task_error, atol=1e-12)
    np.testing.assert_allclose(r.reference_rate, 0.0, atol=1e-12)
    ctl.tracking.desired(2.0, np.zeros(6), np.zeros(6))
    for arr in (ctl.tracking.e1d, ctl.tracking.e2d, ctl.tracking.ff):
        np.testing.assert_allclose(arr, 0.0, atol=1e-9)
    # a hold drops the path: the default references (none) and the wrapped posture
    ctl.hold(q0, np.zeros(8))
    assert not ctl.joint_path.active and not ctl.tracking.path.active


def test_path_level_release_option():
    """released_by: weight 0 at or below the damping threshold, 1 from 2 eps (posture rule)."""
    class Pose:
        report = None
    pose = Pose()
    ref = JointTBGReference(8, 1.0)
    ref.start(0.0, np.zeros(8), np.zeros(8), np.ones(8))
    task = JointPathPosture(8, ref, released_by=pose, eps=1e-3)
    assert task.compute(0.1, np.zeros(8), np.zeros(8), None).weight == 1.0  # no report yet
    for lam, w in ((5e-4, 0.0), (1e-3, 0.0), (2e-3, 1.0), (1.0, 1.0)):
        pose.report = type('R', (), {'min_eigenvalue': lam})()
        assert task.compute(0.1, np.zeros(8), np.zeros(8), None).weight == w
    assert JointPathPosture(8, ref).compute(0.1, np.zeros(8), np.zeros(8), None).weight == 1.0


def test_goal_aware_clamps_actuator_torques(model):
    ctl = PredefinedTimeController(model, load_gains('paper', t_s=0.2), reach='goal_aware')
    q0 = np.asarray(C.start(1)[0], float)
    ctl.set_goal(0.0, *C.goal(), goal_configuration=ctl.plan_goal(*C.goal(), q0))
    r = ctl.step(0.0, q0 + 0.3, np.full(8, 20.0))          # far off the path: large torques
    assert np.abs(r.actuator_torque).max() <= 20.0
    unclamped = actuation.actuators_from_generalized(float(q0[2] + 0.3), r.generalized_torque)
    assert np.abs(unclamped).max() > 20.0
