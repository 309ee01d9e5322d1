"""The bumpless goal switch (core/goal_switch.py): the super-twisting integrator's estimate
carried to the next goal in the new goal's task coordinates; in closed loop under the 0.8
model a new goal no longer drops the gravity estimate (the arm does not sag)."""
import numpy as np
import pinocchio as pin
import pytest

from ptc_controller.core import actuation, cases, goal_switch
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM, PERIOD_S
from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.core.tasks.pose import PoseTask


@pytest.fixture(scope='module')
def model():
    return RobotModel()


def _unit_quaternion(rng):
    v = rng.normal(size=4)
    v /= np.linalg.norm(v)
    return v if v[0] >= 0 else -v


def _pose_task(model, q, goal_q):
    task = PoseTask(model.nv)
    task.set_goal(np.zeros(3), goal_q)
    task.update(model.compute(q, np.zeros(model.nv)), np.zeros(model.nv))
    return task


@pytest.mark.parametrize('seed', range(5))
def test_carried_estimate_is_the_same_perturbation_in_the_new_goals_coordinates(model, seed):
    """A generalized-acceleration perturbation d enters goal A's e_r'' as J_A d and goal B's
    as J_B d: the switch maps the first onto the second."""
    rng = np.random.default_rng(seed)
    q = np.zeros(model.nv)
    q[ARM] = rng.uniform(model.lower[ARM], model.upper[ARM])
    q[:3] = rng.uniform(-1, 1, 3)
    a = _pose_task(model, q, _unit_quaternion(rng))
    while abs(a.relative[0]) < goal_switch.ETA_MIN:     # the old goal within 120 deg
        a = _pose_task(model, q, _unit_quaternion(rng))
    b = _pose_task(model, q, _unit_quaternion(rng))
    d = rng.normal(size=model.nv)
    carried = goal_switch.to_task(goal_switch.to_body(a.J @ d, a.relative), b.relative)
    np.testing.assert_allclose(carried, b.J @ d, atol=1e-12)


def test_no_orientation_carried_beyond_120_degrees():
    est = goal_switch.to_body(np.arange(6.0), (0.45, 0.893, 0.0, 0.0))
    assert est[1] is None
    np.testing.assert_array_equal(goal_switch.to_task(est, (1.0, 0, 0, 0)), [0, 1, 2, 0, 0, 0])


def _run(ctl, true, q, qd, t, steps, goal):
    """Closed loop on the true model (Pinocchio ABA, semi-implicit Euler at 2 ms) from
    (q, qd) at t with ``goal`` set at t; returns (q, qd, t, peak arm speed)."""
    plan = ctl.plan_goal(*goal, q, qd)
    ctl.set_goal(t, *goal, goal_configuration=plan)
    peak = 0.0
    for _ in range(steps):
        r = ctl.step(t, q, qd)
        tau = actuation.generalized_from_actuators(float(q[2]), r.actuator_torque)
        qd = qd + PERIOD_S * pin.aba(true.model, true.data, q, qd, tau)
        q = q + PERIOD_S * qd
        t += PERIOD_S
        peak = max(peak, float(np.abs(qd[ARM]).max()))
    return q, qd, t, peak


def _switch_peak(goal_switch_mode, observer='speed_rows'):
    """Table 1 case 1 reached in 1 s and held under the 0.8 model; then the goal is sent
    again (the same pose): the peak arm speed in the 0.3 s after that second goal. The
    contrast is made with the perturbation estimate correcting the speed rows only (sessions
    10-11): correcting every level's bias (the default since session 12) keeps the arm still
    with a reset integrator too (measured: 1.3e-4 rad/s either way)."""
    true = RobotModel()
    ctl = PredefinedTimeController(RobotModel(inertia_scale=0.8), load_gains('paper', t_s=1.0),
                                   reach='goal_aware', goal_switch=goal_switch_mode,
                                   observer=observer)
    goal = cases.goal()
    q, qd = np.asarray(cases.start(1)[0], float), np.zeros(8)
    q, qd, t, _ = _run(ctl, true, q, qd, 0.0, 1000, goal)          # reach + 1 s hold
    p, R = true.ee_pose(q)
    assert np.linalg.norm(p - np.asarray(goal[0])) < 1e-3            # it did converge
    held = (p, quaternion_from_matrix(R))
    q, qd, t, peak = _run(ctl, true, q, qd, t, 150, held)
    return peak, ctl


def test_bumpless_switch_keeps_the_arm_still_reset_lets_it_sag():
    bumpless, ctl = _switch_peak('bumpless')
    reset, _ = _switch_peak('reset')
    assert ctl.bumpless and ctl.posture.carry_integral   # the hold was sliding
    assert bumpless < 0.05, bumpless
    assert reset > 5.0 * bumpless, (reset, bumpless)
    observed, _ = _switch_peak('reset', observer='all_levels')
    assert observed < 0.05, observed


def test_defaults_paper_reset_goal_aware_bumpless(model):
    gains = load_gains('paper')
    assert not PredefinedTimeController(model, gains).bumpless
    assert PredefinedTimeController(model, gains, reach='goal_aware').bumpless
    with pytest.raises(ValueError, match='goal_switch'):
        PredefinedTimeController(model, gains, goal_switch='keep')


def test_carried_only_while_sliding(model):
    """v estimates -rho only in sliding mode: a goal arriving while |s| > S_CARRY (e.g. an
    infeasible reach still under way, its integrator wound up) restarts v and the path
    integral from zero."""
    ctl = PredefinedTimeController(model, load_gains('paper'), reach='goal_aware')
    q = np.asarray(cases.start(1)[0], float)
    qd = np.zeros(8)
    p, R = model.ee_pose(q)
    goal = (p + np.array([0.05, 0.0, 0.0]), quaternion_from_matrix(R))
    ctl.set_goal(0.0, *goal, q=q, qd=qd, goal_configuration=ctl.plan_goal(*goal, q))
    law = ctl.tracking.law
    for s, carried in ((0.0, True), (0.5 * goal_switch.S_CARRY, True),
                       (2.0 * goal_switch.S_CARRY, False)):
        law.v[:] = np.arange(1.0, 7.0)
        law.s[:] = s
        ctl.posture.integral[:] = 0.01
        ctl.set_goal(1.0, *goal, q=q, qd=qd, goal_configuration=ctl.plan_goal(*goal, q))
        assert bool(np.any(law.v != 0.0)) == carried, s
        assert ctl.posture.carry_integral == carried
        assert bool(np.all(ctl.posture.integral == 0.01)) == carried
