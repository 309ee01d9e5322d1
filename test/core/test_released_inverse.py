"""The goal-aware reach's released inverse (core/hierarchy.py "Near singularities"), on the
reach it was traced on: sweep chain 6 goal 2 (0.8 model + 2 sin(t) N, the 'reaches' gains,
t_s = 4 s) from that row's start state, with a fresh controller. Its planned path runs
arm_joint_3 just above its speed row's on-threshold; the row's locked-joint subset, in which
the pose level is singular, enters Mansard's sum at a few per cent. Damped (sessions 1-8),
that subset's solution ran the arm above its rating and into the 20 N m clamp (measured:
3.89 rad/s, 20 N m); released, the reach stays within pi/2 and 10 N m (1.40 rad/s, 7.9 N m).
Both converge at t_f. Session 10's perturbation estimate of the speed rows
(core/joint_perturbation.py) removes that over-speed on its own as well (damped with the
estimate: 1.42 rad/s), so the contrast is made with the estimate off, as traced. All four
runs plan and run the quintic joint path it was traced on (TBG r = 5, the IK's speed box
for it): with session 12's flatter path (tasks/joint_path.PATH_TBG) the planner picks
another goal configuration, run at 0.92 rad/s below the rows' onset, and no row subset
enters at all (damped and without the estimate: 0.92 rad/s, converged)."""
import math

import pytest

from ptc_controller.core.fast_hierarchy import new_stack
from ptc_controller.core import feasibility, goal_ik
from ptc_controller.core.tbg import H1_RATE_PEAK, TimeBaseGenerator
from ptc_controller.tools.sweep_sim import make_controller, simulate

Q0 = [0.11685623993773232, -0.4360799999386707, -0.7922845702335108, 4.474144397699372,
      1.911604612333683, -0.607931007237534, 1.2102142671176148, 1.6179617784126241]
QD0 = [0.001033852708685987, -0.0007499096078489745, -0.0012115018670446505,
       0.0012172895591774338, -0.004801547322385585, 0.0025032823960011406,
       0.0037312911415955563, -7.351962394085474e-05]
T0 = 10.000000000000009
GOAL = ([-0.03173790692595838, -0.16370585150355474, 0.6690273906266471],
        [0.6504887440065517, -0.3492891598013294, -0.01216592185424742, -0.6743244524051437])


def _reach(monkeypatch, release, estimate=True):
    monkeypatch.setattr(goal_ik, 'PATH_RATE_PEAK', H1_RATE_PEAK)   # the quintic's speed box
    monkeypatch.setattr(feasibility, 'PATH_TBG', {'r': 5, 'criterion': 'jerk'})
    ctl = make_controller('stc', 'reaches', 4.0, 0.8, reach='goal_aware')
    assert ctl.stack.release                     # the goal-aware reach's default
    if not release:                              # the damped inverse, for the contrast
        ctl.stack = new_stack(8, ctl.gains.damping_threshold, release=False)
        ctl.hid = ctl.stack.hid
    if not estimate:                             # the speed rows without it (session 9)
        ctl.perturbation = None
    ctl.joint_path.tbg = TimeBaseGenerator(4.0)  # the quintic path it was traced on
    return simulate(Q0, GOAL, 'stc', 'reaches', 4.0, 0.8, True, 0.5, reach='goal_aware',
                    qd0=QD0, t0=T0, ctl=ctl)


@pytest.mark.parametrize('release, estimate', [(True, True), (True, False), (False, True),
                                               (False, False)])
def test_speed_row_subset_released_keeps_the_rating(monkeypatch, release, estimate):
    r = _reach(monkeypatch, release, estimate)
    assert r['converged_tf'] and not r['hard_limit_crossed']
    if release or estimate:
        assert r['peak_arm_joint_speed_rad_s'] <= math.pi / 2
        assert r['peak_torque_nm'] < 10.0
    else:                                        # what the release removed
        assert r['peak_arm_joint_speed_rad_s'] > 2.0 and r['peak_torque_nm'] >= 19.0
