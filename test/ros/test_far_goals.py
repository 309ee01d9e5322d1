"""README "Safety and bad input": "goals up to 10 m away are reached within every limit"
(the node rejects farther ones). In-process: the controller core in the PyBullet closed loop
(ptc_controller.tools.closed_loop, the loop of the sweep and the gain derivation), case 1's
start, paper gains, perfect model; judged by node_support.UrdfJudge (FK of the simulated
joint states against the goal given, hard limits from the URDF text).
"""
import math

import numpy as np
import pytest

from node_support import judge
from ptc_controller.core import cases
from ptc_controller.core.controller import MAX_GOAL_DISTANCE, PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import JOINT_NAMES, TORQUE_LIMIT_NM
from ptc_controller.tools import closed_loop

STEPS = 3000           # 6 s: t_s = 4 s and 2 s after t_f
# measured e_p(t_f) 0.0090-0.0095 mm, e_Q 3.9e-07 at 10 m: allowed ~5x (the README's target
# is 1 mm / 1e-3; "reached" is held much tighter than that)
REACHED = dict(e_p=0.05e-3, e_q=2e-6)
# the base is asked for ~4.6 m/s at 10 m in 4 s (the URDF's base velocity limit is 0.8 m/s):
# documented, not a limit the controller keeps (see the README change in issue 19's note)
BASE_SPEED_BAND = (4.0, 5.5)


@pytest.fixture(scope='module')
def far_reaches():
    q0 = cases.start(1)[0]
    _, quat = cases.goal()
    runs = {}
    for name, angle in (('+x', 0.0), ('+y', math.pi / 2), ('-x+y', 3 * math.pi / 4)):
        goal = np.array([q0[0] + MAX_GOAL_DISTANCE * math.cos(angle),
                         q0[1] + MAX_GOAL_DISTANCE * math.sin(angle), 0.3])
        ctl = PredefinedTimeController(RobotModel(), load_gains('paper'))
        assert ctl.goal_problem(goal, q0) is None          # 10 m is accepted ...
        beyond = goal + 0.01 * (goal - np.append(q0[:2], 0.3)) / MAX_GOAL_DISTANCE
        assert 'from the base' in ctl.goal_problem(beyond, q0)   # ... 10.01 m is not
        runs[name] = (goal, quat, closed_loop.run(ctl, q0, (goal, quat), STEPS))
    return runs


@pytest.mark.parametrize('name', ['+x', '+y', '-x+y'])
def test_goal_10_m_away_is_reached_within_torque_and_joint_limits(far_reaches, name):
    goal, quat, r = far_reaches[name]
    e_p, e_q = judge().errors(JOINT_NAMES, r['q'], goal, quat)
    k = int(np.searchsorted(r['t'], 4.0 - 1e-9))          # t_f = t_i + 4 s, t_i = 0
    margins = judge().margins(JOINT_NAMES, r['q']).min(axis=0)
    base_speed = float(np.hypot(r['qd'][:, 0], r['qd'][:, 1]).max())
    print(f'\n10 m goal {name}: e_p(t_f) {e_p[k] * 1e3:.4f} mm, e_Q {e_q[k]:.1e}, max after '
          f'{e_p[k:].max() * 1e3:.4f} mm; peak commanded {np.abs(r["tau9"]).max():.2f} N m; '
          f'arm margins {margins.round(3)} rad; base speed {base_speed:.2f} m/s')
    assert e_p[0] > 9.0                                    # it really starts 10 m away
    assert e_p[k] < REACHED['e_p'] and e_q[k] < REACHED['e_q']
    assert e_p[k:].max() < REACHED['e_p'] and e_q[k:].max() < REACHED['e_q']
    # every limit: no torque beyond the actuator limit (nothing clamped, nothing rejected),
    # every arm joint inside its URDF hard limits at every step
    assert np.abs(r['tau9']).max() <= TORQUE_LIMIT_NM and not r['clamped'].any()
    assert r['rejected_commands'] == 0
    assert (margins > 0.0).all()
    assert BASE_SPEED_BAND[0] <= base_speed <= BASE_SPEED_BAND[1]
