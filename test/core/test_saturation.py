"""Priority-preserving torque saturation (core/saturation.py): the scale's arithmetic, a
saturated tick that keeps every actuator within the limit and the first levels' rows exact
(where the per-actuator clip does not), the fused kernel equal to the general path and the
reference on saturated ticks, and one seeded reach the clip ran away on."""
import numpy as np
import pytest

from ptc_controller.core import actuation, cases
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.robot import ARM, TORQUE_LIMIT_NM
from ptc_controller.core.saturation import task_scale
from ptc_controller.tools.sweep import make_problems
from ptc_controller.tools.sweep_sim import make_controller, simulate
from test_fast_hierarchy import _pair, gains, model  # noqa: F401 fixtures

LIMIT = TORQUE_LIMIT_NM


def test_scale_is_the_largest_that_fits():
    held = np.array([0.0, 5.0, -5.0, 25.0])
    full = np.array([30.0, 5.0, -45.0, 40.0])          # the last: held beyond, ignored
    a = task_scale(held, full, LIMIT)
    assert a == pytest.approx(min(20.0 / 30.0, 15.0 / 40.0))
    mixed = held + a * (full - held)
    assert np.abs(mixed[:3]).max() == pytest.approx(LIMIT)
    assert task_scale(held[:3], np.array([1.0, 2.0, -3.0]), LIMIT) == 1.0
    assert task_scale(np.array([21.0]), np.array([50.0]), LIMIT) == 1.0   # nothing helps


def _saturating(ctl, model):
    """Table 1's goal from case 1's start with t_s = 0.2 s and the arm moving, a tick at
    t = 0.05 s (the TBG's acceleration near its peak): the pose and path levels ask for far
    more than 20 N m."""
    (gp, gq), q0 = cases.goal(), np.asarray(cases.start(1)[0], float)
    ctl.set_t_s(0.2)
    plan = ctl.plan_goal(gp, gq, q0)
    ctl.set_goal(0.0, gp, gq, goal_configuration=plan)
    qd = np.zeros(model.nv)
    qd[ARM] = [1.7, -1.7, 1.7, 1.7, -1.7]       # beyond pi/2: the rated-speed rows fully on
    ctl.step(0.0, q0, qd)
    return q0, qd, ctl.step(0.05, q0, qd)


def _first_levels_error(ctl, model, q, qd, tau9):
    """max |e''_achieved - e''*| over the fully active speed rows, e'' from the model the
    hierarchy solves with (its bias corrected by the perturbation estimate, the controller's
    ``observer``) under the applied actuator torques (eq. 26, then A qdd + b_hat = tau)."""
    terms = model.compute(q, qd)
    tau8 = actuation.generalized_from_actuators(float(q[2]), tau9)
    b_hat = terms.b - terms.A @ ctl.perturbation.rho
    qdd = np.linalg.solve(terms.A, tau8 - b_hat)
    speed = ctl.speed
    full = speed.activation >= 1.0
    assert full.sum() >= 3, speed.activation
    return float(np.abs(qdd[speed.index][full] - speed.target[full]).max())


@pytest.mark.parametrize('fuse', [True, False], ids=['fused', 'general'])
def test_scaled_tick_keeps_the_first_levels_and_the_limit(model, gains, fuse):
    scaled, clipped = _pair(model, gains, 'goal_aware', 'stc')[0], \
        _pair(model, gains, 'goal_aware', 'stc')[0]         # both the compiled kernels
    clipped.saturation = 'clip'
    for ctl in (scaled, clipped):
        ctl.fuse_ticks = fuse
    q, qd, rs = _saturating(scaled, model)
    _, _, rc = _saturating(clipped, model)
    # the same hierarchy before the saturation: the clip found torques beyond the limit
    assert np.abs(rc.actuator_torque).max() == pytest.approx(LIMIT)
    assert np.abs(rs.actuator_torque).max() <= LIMIT + 1e-9
    assert np.abs(rs.actuator_torque).max() == pytest.approx(LIMIT)   # alpha < 1 fills it
    # the rated-speed rows get the acceleration they ask for only when scaled
    assert _first_levels_error(scaled, model, q, qd, rs.actuator_torque) < 1e-6
    assert _first_levels_error(clipped, model, q, qd, rc.actuator_torque) > 1.0
    # the pose law's anti-windup saw the scaled solution: a deficit on the pose rows
    assert np.abs(scaled.tracking._deficit).max() > 1.0


def test_fused_general_and_reference_agree_when_saturated(model, gains):
    fast, ref = _pair(model, gains, 'goal_aware', 'stc')
    general, _ = _pair(model, gains, 'goal_aware', 'stc')
    fast.fuse_ticks = True
    outs = [_saturating(c, model)[2] for c in (fast, general, ref)]
    for name in ('generalized_torque', 'actuator_torque', 'task_input', 'integrator'):
        a, g, r = (getattr(o, name) for o in outs)
        np.testing.assert_allclose(a, g, rtol=0, atol=1e-9 * max(1.0, np.abs(g).max()),
                                   err_msg=name)
        np.testing.assert_allclose(a, r, rtol=0, atol=1e-6 * max(1.0, np.abs(r).max()),
                                   err_msg=name)
    np.testing.assert_allclose(fast.tracking._deficit, ref.tracking._deficit, rtol=0,
                               atol=1e-6 * max(1.0, np.abs(ref.tracking._deficit).max()))


def test_an_infeasible_reach_no_longer_runs_away():
    """Sweep problem 60 (seed 0) at t_s = 1 s, nominal: infeasible at goal time; with the
    per-actuator clip it ran an arm joint to 56 rad/s and crossed a hard limit by 1.5 rad
    (measured at session 12's git); scaled, the rated-speed rows hold (1.7 rad/s)."""
    p = make_problems(61, seed=0)[60]
    goal = (p['goal_p'], p['goal_q'])
    runs = {}
    for saturation in ('scale', 'clip'):
        ctl = make_controller('stc', 'paper', 1.0, 1.0, reach='goal_aware')
        ctl.saturation = saturation
        runs[saturation] = simulate(p['q0'], goal, t_s=1.0, after_s=1.0, reach='goal_aware',
                                    ctl=ctl)
    assert runs['scale']['goal_plan']['feasible'] is False
    assert not runs['scale']['hard_limit_crossed']
    assert runs['scale']['peak_arm_joint_speed_rad_s'] < 2.5
    assert runs['clip']['hard_limit_crossed']            # what the scale removed
    assert runs['clip']['peak_arm_joint_speed_rad_s'] > 10.0


def test_unknown_saturation_is_refused(model, gains):
    with pytest.raises(ValueError, match='saturation'):
        PredefinedTimeController(model, gains, reach='goal_aware', saturation='wrap')
