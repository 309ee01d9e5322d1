"""Table 1 start configurations (config/cases.yaml via ptc_controller.core.cases) checked by FK."""
import numpy as np
import pytest

from ptc_controller.core import cases

from ptc_controller.tools import ik
from ptc_controller.core.model import RobotModel
from ptc_controller.core.rotations import quaternion_from_matrix

TABLE1_GOAL = ([1.0, 2.0, 0.3], [0.7071, 0.0, 0.7071, 0.0])


@pytest.fixture(scope='module')
def model():
    return RobotModel()


def quat_distance(a, b):
    a = np.asarray(a) / np.linalg.norm(a)
    b = np.asarray(b) / np.linalg.norm(b)
    return min(np.linalg.norm(a - b), np.linalg.norm(a + b))


def test_goal_is_table1():
    p, quat = cases.goal()
    np.testing.assert_array_equal(p, TABLE1_GOAL[0])
    np.testing.assert_array_equal(quat, TABLE1_GOAL[1])


@pytest.mark.parametrize('case', [1, 2, 3])
def test_start_matches_table1(case):
    q, p, quat = cases.start(case)
    assert q.shape == (8,) and p.shape == (3,) and quat.shape == (4,)
    np.testing.assert_array_equal(p, ik.TABLE1[case][0])
    np.testing.assert_array_equal(quat, ik.TABLE1[case][1])


@pytest.mark.parametrize('case', [1, 2, 3])
def test_start_reaches_its_pose(model, case):
    q, p, quat = cases.start(case)
    p_fk, r_fk = model.ee_pose(q)
    assert np.linalg.norm(p_fk - p) < 1e-3
    assert quat_distance(quaternion_from_matrix(r_fk), quat) < 1e-3
    # in fact to round-off
    assert np.linalg.norm(p_fk - p) < 1e-12
    assert quat_distance(quaternion_from_matrix(r_fk), quat) < 1e-9


@pytest.mark.parametrize('case', [1, 2, 3])
def test_start_inside_limits_and_buffers(model, case):
    q, _, _ = cases.start(case)
    assert np.all(q >= model.lower) and np.all(q <= model.upper)
    lo, hi = ik.buffered_limits(model)
    assert np.all(q[3:] >= lo[3:]) and np.all(q[3:] <= hi[3:])   # outside the 10 % buffers
    assert -np.pi <= q[2] < np.pi


def test_case1_base_at_origin():
    q, _, _ = cases.start(1)
    np.testing.assert_array_equal(q[:2], [0.0, 0.0])


def test_case3_is_singular(model):
    """Q = identity: the tool points straight up, arm_joint_1, arm_joint_5 and base_yaw are
    parallel, so the 6x8 Jacobian loses rank."""
    q, _, _ = cases.start(3)
    _, r = model.ee_pose(q)
    np.testing.assert_allclose(r[:, 2], [0, 0, 1], atol=1e-12)
    s = np.linalg.svd(model.ee_jacobian(q), compute_uv=False)
    assert s[-1] < 1e-9 * s[0]
    for case in (1, 2):
        s = np.linalg.svd(model.ee_jacobian(cases.start(case)[0]), compute_uv=False)
        assert s[-1] > 1e-2


def test_stored_residuals(model):
    data = cases.load_cases()
    for case in (1, 2, 3):
        entry = data['cases'][case]
        assert entry['residual_position_m'] < 1e-9
        assert entry['residual_quaternion'] < 1e-9
        assert len(entry['q']) == 8


def test_ik_reconverges_from_a_perturbed_start(model):
    """ik.solve brings a perturbed case-2 start back onto the pose (round-off residual)."""
    q, p, quat = cases.start(2)
    q0 = q + np.r_[0.05, -0.05, 0.1, 0.1, -0.1, 0.1, -0.1, 0.1]
    sol = ik.solve(model, p, ik.matrix_from_quaternion(quat), q0, iters=100)
    res = ik.evaluate(model, sol, p, quat)
    assert res.position_residual < 1e-10 and res.quaternion_residual < 1e-10
    assert np.all(sol >= model.lower) and np.all(sol <= model.upper)


def test_bad_case_rejected():
    with pytest.raises(ValueError):
        cases.start(4)
