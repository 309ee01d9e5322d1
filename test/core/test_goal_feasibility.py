"""Goal-time feasibility (core/feasibility.py; issue 13): the TBG joint path's predicted peak
arm speed and torque, and the shortest feasible t_s, on Table 1's goal from case 3's start."""
import math

import numpy as np
import pytest

from ptc_controller.core import cases as C
from ptc_controller.core.feasibility import check, path_peaks
from ptc_controller.core.goal_ik import GoalIK
from ptc_controller.core.goal_plan import plan_goal
from ptc_controller.core.model import RobotModel
from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.core.tasks.joint_path import PATH_RATE_PEAK


@pytest.fixture(scope='module')
def case3():
    m = RobotModel()
    q0 = np.asarray(C.start(3)[0], float)
    return m, q0, GoalIK(m).solve(*C.goal(), q0).q


def test_predicted_peak_speed_formula(case3):
    m, q0, q_star = case3
    speed, _, _ = path_peaks(m, q0, np.zeros(8), q_star, 4.0, n=801)
    assert speed == pytest.approx(PATH_RATE_PEAK * np.abs(q0 - q_star)[3:].max() / 4.0, rel=1e-4)


def test_goal_infeasible_at_1s(case3):
    """Feasible at the paper's t_s = 4 s; at 1 s the predicted arm speed is 49/32 max |dq|
    / 1 s = 1.63 rad/s (> pi/2) and the shortest feasible t_s the closed form's 1.035 s
    (the speed binds, not the torque; with session 11's quintic path: 2.0 rad/s, 1.27 s)."""
    m, q0, q_star = case3
    f4 = check(m, q0, np.zeros(8), q_star, 4.0)
    f1 = check(m, q0, np.zeros(8), q_star, 1.0)
    assert f4.feasible and not f1.feasible
    closed = PATH_RATE_PEAK * np.abs(q0 - q_star)[3:].max()
    assert f1.peak_arm_speed == pytest.approx(closed, rel=1e-4) and f1.peak_arm_speed > math.pi / 2
    assert f1.peak_torque <= 20.0                    # the speed, not the torque, is the bound
    assert f1.shortest_t_s == pytest.approx(closed / (math.pi / 2), abs=2e-3)
    assert check(m, q0, np.zeros(8), q_star, f1.shortest_t_s + 1e-3).feasible
    assert not check(m, q0, np.zeros(8), q_star, f1.shortest_t_s - 0.02).feasible
    assert f'shortest feasible t_s {f1.shortest_t_s:.2f} s' in f1.reason


def test_plan_says_so_at_goal_time(case3):
    m, q0, _ = case3
    plan = plan_goal(m, *C.goal(), q0, None, 1.0)
    assert plan.accepted and not plan.feasible
    assert 'infeasible within t_s' in plan.message and '1.04' in plan.message
    assert plan_goal(m, *C.goal(), q0, None, 4.0).feasible


def test_stretch_policy_lengthens_the_window_of_an_infeasible_goal(case3):
    """infeasible='stretch': the goal infeasible within t_s = 1 s gets the window of its
    shortest feasible t_s / 0.9 (the IK's speed margin; pose TBG and joint path alike);
    'keep' keeps t_s; a feasible goal keeps t_s under either; the next goal gets t_s back."""
    from ptc_controller.core.controller import PredefinedTimeController
    from ptc_controller.core.gains import load_gains
    m, q0, _ = case3
    gains = load_gains('paper', t_s=1.0)
    windows = {}
    for policy in ('keep', 'stretch'):
        ctl = PredefinedTimeController(m, gains, reach='goal_aware', infeasible=policy)
        plan = ctl.plan_goal(*C.goal(), q0)
        assert not plan.feasible
        t_f = ctl.set_goal(10.0, *C.goal(), q=q0, qd=np.zeros(8), goal_configuration=plan)
        assert ctl.joint_path.tbg.t_f == pytest.approx(t_f)      # one window for both
        windows[policy] = t_f - 10.0
        p, R = m.ee_pose(q0)
        near = (p + np.array([0.02, 0.0, 0.0]), quaternion_from_matrix(R))   # 2 cm: feasible
        easy = ctl.plan_goal(*near, q0)
        assert easy.feasible
        assert ctl.set_goal(20.0, *near, goal_configuration=easy) == 21.0
    assert windows['keep'] == 1.0
    assert windows['stretch'] == pytest.approx(plan.feasibility.shortest_t_s / 0.9)
    assert 1.1 < windows['stretch'] < 1.2       # 1.035 / 0.9 (session 11's quintic: 1.41)
    with pytest.raises(ValueError, match='infeasible'):
        PredefinedTimeController(m, gains, reach='goal_aware', infeasible='drop')


def test_the_path_keeps_a_torque_margin_for_the_feedback(case3):
    """A path whose predicted peak torque is between 90 % and 100 % of the 20 N m clamp is
    infeasible (the feedback needs room above the plan; core/feasibility.py), with the limit
    named, and its shortest feasible t_s brings the torque under 18 N m. The speed is left
    out (v_max = inf) so that the torque alone decides."""
    m, q0, q_star = case3
    zero = np.zeros(8)

    def torque(t_s):
        return path_peaks(m, q0, zero, q_star, t_s, n=41)[1]
    lo, hi = 0.05, 4.0                      # bisect t_s to a predicted peak of ~19 N m
    assert torque(lo) > 19.0 > torque(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if torque(mid) > 19.0 else (lo, mid)
    t_s = hi
    f = check(m, q0, zero, q_star, t_s, v_max=math.inf)
    assert 18.0 < f.peak_torque < 20.0
    assert not f.feasible and 'limit 18, 90% of the 20 N m clamp' in f.reason
    assert f.shortest_t_s > t_s
    assert path_peaks(m, q0, zero, q_star, f.shortest_t_s, n=41)[1] <= 18.0
    assert check(m, q0, zero, q_star, t_s, v_max=math.inf, torque_margin=1.0).feasible
