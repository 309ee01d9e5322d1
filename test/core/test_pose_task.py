"""Pose task (eq. 30-32): zero at the goal, eq. 31 misprint, exact J_r and J_r' qd."""
import numpy as np
import pytest

from ptc_controller.core.model import RobotModel
from ptc_controller.core.tasks.pose import PoseTask, misprinted_eq31, task_drift
from ptc_controller.core.rotations import quaternion_from_matrix, relative_quaternion

GOAL_P = np.array([1.0, 2.0, 0.3])
GOAL_Q = np.array([0.7071, 0.0, 0.7071, 0.0])


@pytest.fixture(scope='module')
def model():
    return RobotModel()


def random_state(model, rng):
    lo = np.where(np.isfinite(model.lower), model.lower, -1.0)
    hi = np.where(np.isfinite(model.upper), model.upper, 1.0)
    q = lo + (hi - lo) * rng.uniform(0.1, 0.9, model.nv)
    qd = rng.uniform(-1.0, 1.0, model.nv)
    return q, qd


def task_at(model, q, qd, goal_p=GOAL_P, goal_q=GOAL_Q):
    task = PoseTask(model.nv)
    task.set_goal(goal_p, goal_q)
    task.update(model.compute(q, qd), qd)
    return task


def test_eq31_as_printed_is_not_zero_at_goal():
    np.testing.assert_allclose(misprinted_eq31(GOAL_Q, GOAL_Q), [0.0, 2 * 0.7071 ** 2, 0.0])
    eta, *eps = relative_quaternion(tuple(GOAL_Q), tuple(GOAL_Q))
    assert eps == [0.0, 0.0, 0.0]


def test_corrected_eq31_is_vector_part_of_relative_quaternion():
    rng = np.random.default_rng(3)
    for _ in range(20):
        Q, Qd = rng.standard_normal(4), rng.standard_normal(4)
        Q /= np.linalg.norm(Q)
        Qd /= np.linalg.norm(Qd)
        w, v = Q[0], Q[1:]
        wd, vd = Qd[0], -Qd[1:]           # conjugate of Q_d
        prod = np.r_[wd * w - vd @ v, wd * v + w * vd + np.cross(vd, v)]
        if prod[0] < 0:
            prod = -prod
        np.testing.assert_allclose(relative_quaternion(tuple(Q), tuple(Qd)), prod, atol=1e-15)


def test_error_zero_at_goal(model):
    rng = np.random.default_rng(0)
    q, qd = random_state(model, rng)
    terms = model.compute(q, qd)
    Q = quaternion_from_matrix(terms.ee_rotation)
    task = task_at(model, q, qd, terms.ee_position, Q)
    assert np.all(task.e == 0.0)
    # and the sign of the goal quaternion does not matter (shortest path)
    task = task_at(model, q, qd, terms.ee_position, -np.asarray(Q))
    assert np.all(task.e == 0.0)


def test_error_small_rotation_is_half_angle(model):
    q = np.zeros(8)
    q[3:] = 0.5 * (model.lower[3:] + model.upper[3:])
    terms = model.compute(q, np.zeros(8))
    Q = np.array(quaternion_from_matrix(terms.ee_rotation))
    ang = 0.01  # rotate the goal by 0.01 rad about world z: e_Q ~ -(R^T z) * ang / 2 in EE axes
    dq = np.array([np.cos(ang / 2), 0, 0, np.sin(ang / 2)])
    w, v = dq[0], dq[1:]
    Qd = np.r_[w * Q[0] - v @ Q[1:], w * Q[1:] + Q[0] * v + np.cross(v, Q[1:])]
    task = task_at(model, q, np.zeros(8), terms.ee_position, Qd)
    expected = -terms.ee_rotation.T @ np.array([0, 0, 1.0]) * np.sin(ang / 2)
    np.testing.assert_allclose(task.e[3:], expected, atol=1e-9)


@pytest.mark.parametrize('seed', range(6))
def test_jacobian_vs_finite_differences(model, seed):
    rng = np.random.default_rng(seed)
    q, qd = random_state(model, rng)
    task = task_at(model, q, qd)
    h = 1e-6
    fd = np.empty((6, model.nv))
    for k in range(model.nv):
        dq = np.zeros(model.nv)
        dq[k] = h
        fd[:, k] = (task_at(model, q + dq, qd).e - task_at(model, q - dq, qd).e) / (2 * h)
    np.testing.assert_allclose(task.J, fd, atol=1e-6)
    np.testing.assert_allclose(task.e_dot, task.J @ qd, atol=1e-14)


@pytest.mark.parametrize('seed', range(6))
def test_jdot_qd_vs_finite_differences(model, seed):
    rng = np.random.default_rng(10 + seed)
    q, qd = random_state(model, rng)
    task = task_at(model, q, qd)
    h = 1e-5
    Jp = task_at(model, q + h * qd, qd).J
    Jm = task_at(model, q - h * qd, qd).J
    fd = (Jp - Jm) @ qd / (2 * h)
    np.testing.assert_allclose(task.Jdot_qd, fd, atol=1e-6)
    # the orientation mapping's own derivative E' w_b matters: without it the check fails
    terms = model.compute(q, qd)
    eta, ex, ey, ez = relative_quaternion(task.quaternion, task.goal_quaternion)
    E = 0.5 * np.array([[eta, -ez, ey], [ez, eta, -ex], [-ey, ex, eta]])
    naive = E @ terms.ee_rotation.T @ terms.Jdot_qd[3:]
    assert np.abs(naive - fd[3:]).max() > 1e-3


def test_drift_matches_dense_formula(model):
    rng = np.random.default_rng(7)
    q, qd = random_state(model, rng)
    terms = model.compute(q, qd)
    task = task_at(model, q, qd)
    mu = task_drift(task.J, task.Jdot_qd, terms.A, terms.b)
    np.testing.assert_allclose(mu, -task.J @ np.linalg.inv(terms.A) @ terms.b + task.Jdot_qd,
                               atol=1e-9)


def test_rejects_bad_goal():
    task = PoseTask(8)
    with pytest.raises(ValueError):
        task.set_goal([0, 0, np.nan], [1, 0, 0, 0])
    with pytest.raises(ValueError):
        task.set_goal([0, 0, 0], [0, 0, 0, 0])
