"""PredefinedTimeController: results, goals/windows, eq. 18 reduction, perfect model,
posture level, damping in cases 1-3 (gain sets and settings: test_params.py)."""
import numpy as np
import pytest

from ptc_controller.core import cases

from ptc_controller.core.controller import PredefinedTimeController, StepResult
from ptc_controller.core.model import RobotModel
from ptc_controller.core.gains import Gains
from ptc_controller.core.tasks.pose import PoseTask

GOAL_P, GOAL_Q = cases.goal()


@pytest.fixture(scope='module')
def model():
    return RobotModel()


def start(c):
    return np.asarray(cases.start(c)[0], float)


def fresh(model, **kw):
    posture = kw.pop('posture', True)
    kind = kw.pop('kind', 'stc')
    return PredefinedTimeController(model, Gains(**kw), kind=kind, posture=posture)


def test_step_result_fields(model):
    ctl = fresh(model)
    r = ctl.step(0.0, start(1), np.zeros(8))
    assert isinstance(r, StepResult)
    shapes = dict(actuator_torque=9, generalized_torque=8, task_error=6, task_error_rate=6,
                  reference=6, reference_rate=6, sliding_surface=6, integrator=6, task_input=6,
                  limit_activation=10, ee_position=3, ee_quaternion=4)
    for name, n in shapes.items():
        assert getattr(r, name).shape == (n,), name
    assert set(r.timings) == {'model', 'tasks', 'hierarchy', 'mapping', 'total'}
    assert r.window_active is False and r.t_i is None and r.t_f is None
    assert r.ee_quaternion[0] >= 0 and abs(np.linalg.norm(r.ee_quaternion) - 1) < 1e-12


def test_holds_start_pose_before_any_goal(model):
    """First step's pose is the goal, no window: the error is 0 and stays ~0 (perfect model)."""
    ctl = fresh(model)
    q, qd, dt = start(2), np.zeros(8), 0.002
    p0, _ = model.ee_pose(q)
    for k in range(500):
        r = ctl.step(k * dt, q, qd)
        if k == 0:
            assert np.all(r.task_error == 0.0)
        qd = qd + dt * model.forward_dynamics(q, qd, r.generalized_torque)
        q = q + dt * qd
    assert np.linalg.norm(model.ee_pose(q)[0] - p0) < 1e-6
    assert not r.window_active


def test_set_goal_window_and_initial_errors_of_a_moving_robot(model):
    ctl = fresh(model)
    q, qd = start(1), np.linspace(-0.2, 0.2, 8)
    t_f = ctl.set_goal(500.0, GOAL_P, GOAL_Q)
    assert t_f == pytest.approx(504.0)
    r = ctl.step(500.0, q, qd)
    assert r.window_active and r.t_i == 500.0 and r.t_f == 504.0
    # at t_i the references equal the captured errors (e_1i, e_2i): s = 0
    np.testing.assert_allclose(r.reference, r.task_error, atol=1e-15)
    np.testing.assert_allclose(r.reference_rate, r.task_error_rate, atol=1e-15)
    np.testing.assert_allclose(r.sliding_surface, 0.0, atol=1e-12)
    r = ctl.step(504.5, q, qd)
    assert not r.window_active and np.all(r.reference == 0.0)
    # a goal captured one step late is extrapolated back to t_i (first order)
    ctl2 = fresh(model)
    ctl2.set_goal(10.0, GOAL_P, GOAL_Q)
    r2 = ctl2.step(10.002, q, qd)
    np.testing.assert_allclose(ctl2.e1i, r2.task_error - 0.002 * r2.task_error_rate)


def eq18_torque(model, q, qd, u):
    terms = model.compute(q, qd)
    task = PoseTask(8)
    task.set_goal(GOAL_P, GOAL_Q)
    task.update(terms, qd)
    Ai = np.linalg.inv(terms.A)
    mu = -task.J @ Ai @ terms.b + task.Jdot_qd
    return task.J.T @ np.linalg.solve(task.J @ Ai @ task.J.T, u - mu), task, terms


def test_reduces_to_eq18_without_limits_and_posture(model):
    ctl = fresh(model, posture=False)
    q, qd = start(1), np.linspace(-0.1, 0.1, 8)
    ctl.set_goal(0.0, GOAL_P, GOAL_Q)
    r = ctl.step(0.0, q, qd)
    assert r.limit_activation.max() == 0.0
    tau18, _, _ = eq18_torque(model, q, qd, r.task_input)
    np.testing.assert_allclose(r.generalized_torque, tau18, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('posture', [False, True])
@pytest.mark.parametrize('case', [1, 2])
def test_perfect_model_gives_task_acceleration_u(model, case, posture):
    """Eq. 19 with rho = 0: e'' = u exactly when the plant is the controller's model."""
    ctl = fresh(model, posture=posture)
    q, qd = start(case), np.linspace(0.3, -0.3, 8)
    ctl.set_goal(0.0, GOAL_P, GOAL_Q)
    ctl.step(0.0, q, qd)
    r = ctl.step(0.3, q, qd)   # mid-window: non-zero feed-forward and STC terms
    _, task, terms = eq18_torque(model, q, qd, r.task_input)
    qdd = model.forward_dynamics(q, qd, r.generalized_torque)
    np.testing.assert_allclose(task.J @ qdd + task.Jdot_qd, r.task_input, atol=1e-9)


def test_posture_changes_no_task_acceleration(model):
    q, qd = start(1), np.linspace(0.3, -0.3, 8)
    res = []
    for posture in (False, True):
        ctl = fresh(model, posture=posture)
        ctl.set_goal(0.0, GOAL_P, GOAL_Q)
        res.append(ctl.step(0.0, q, qd))
    np.testing.assert_allclose(res[0].task_input, res[1].task_input)
    _, task, terms = eq18_torque(model, q, qd, res[0].task_input)
    dtau = res[1].generalized_torque - res[0].generalized_torque
    assert np.abs(dtau).max() > 1e-3            # the posture level does act...
    dqdd = np.linalg.solve(terms.A, dtau)       # the joint acceleration the posture adds
    # ... and none of it reaches the pose task (relative to rounding of that acceleration)
    assert np.abs(task.J @ dqdd).max() <= 1e-9 * np.linalg.norm(task.J) * np.linalg.norm(dqdd)


@pytest.mark.parametrize('case,singular', [(1, False), (2, False), (3, True)])
def test_damping_only_at_the_singular_start(model, case, singular):
    ctl = fresh(model)
    ctl.set_goal(0.0, GOAL_P, GOAL_Q)
    r = ctl.step(0.0, start(case), np.zeros(8))
    print(f'case {case}: smallest eigenvalue of J A^-1 J^T {r.pose_min_eigenvalue:.3e}')
    assert r.damping_active is singular
    if not singular:
        assert r.pose_min_eigenvalue > 10 * Gains().damping_threshold
    assert np.all(np.isfinite(r.actuator_torque))


def test_pd_kind(model):
    ctl = fresh(model, kind='pd')
    q, qd = start(1), np.zeros(8)
    ctl.set_goal(0.0, GOAL_P, GOAL_Q)
    r = ctl.step(0.0, q, qd)
    np.testing.assert_allclose(r.task_input, -5.0 * r.task_error - 4.5 * r.task_error_rate)
    with pytest.raises(ValueError):
        PredefinedTimeController(model, Gains(), kind='lqr')
