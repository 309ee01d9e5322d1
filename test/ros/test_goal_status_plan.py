"""The goal-aware plan's figures on /ptc/goal_status (issue 13 item 1: q*'s pose residual and
distance to the limits on a diagnostic topic, and so in the recording)."""
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped

from ptc_controller.core import cases
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM
from ptc_msgs_py import goal_status


@pytest.fixture(scope='module')
def plan_and_model():
    model = RobotModel(inertia_scale=0.8)
    ctl = PredefinedTimeController(model, load_gains('derived'), reach='goal_aware')
    return ctl.plan_goal(*cases.goal(), cases.start(3)[0], np.zeros(8)), model


def test_plan_figures_are_q_stars_own(plan_and_model):
    plan, model = plan_and_model
    lo, hi = model.lower[ARM], model.upper[ARM]
    fig = plan.figures(lo, hi, 0.1)
    qa = plan.q_star[ARM]
    margin = np.minimum(qa - lo, hi - qa)
    assert fig['limit_margin_rad'] == pytest.approx(margin.min())
    assert fig['buffer_margin_rad'] == pytest.approx((margin - 0.1 * (hi - lo)).min())
    assert fig['buffer_margin_rad'] > 0.0           # q* outside every buffer (case 3's goal)
    assert fig['position_residual_m'] < 1e-9 and fig['rotation_residual_rad'] < 1e-9
    assert fig['verdict'] == 'ok' and fig['shortest_t_s'] < 4.0


def test_plan_figures_travel_in_the_answer(plan_and_model):
    plan, model = plan_and_model
    fig = plan.figures(model.lower[ARM], model.upper[ARM], 0.1)
    msg = goal_status.build(PoseStamped(), 1.5, 'accepted', 'accepted', goal_status.OK,
                            t_f=5.5, plan=fig)
    back = goal_status.parse(msg)
    assert back['t_i'] == 1.5 and back['t_f'] == 5.5 and back['plan_verdict'] == 'ok'
    for key, value in fig.items():
        if key != 'verdict':
            assert back[f'plan_{key}'] == value       # repr floats: exact
