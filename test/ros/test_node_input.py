"""Bad input to the nodes, in-process (README "Safety and bad input"): the controller's
/joint_states and /goal_pose checks, the simulator's command checks, and the per-kind log
throttle. The real ControllerNode / SimNode run on a fake rclpy node (test/support.py), on
both message paths (``messages``: the default CDR path and rclpy messages). The same checks
over DDS with real processes: test_faults.py."""
import math

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ptc_controller.core import cases
from ptc_controller.core import gains as params
from ptc_controller.core.controller import MAX_GOAL_DISTANCE, PredefinedTimeController
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import JOINT_NAMES
from ptc_controller.node import controller_node as ctl_node
from ptc_msgs_py import rosnode
from ptc_msgs_py.conversions import named_vector
from support import (FakeClock, FakeLogger, clock, commands, goal_msg, gravity_command,
                     joint_state, make_controller_node, make_sim, on_state, one_line_per_kind)

from support import DT


# ------------------------------------------------------------------ controller: state input
def test_throttle_one_line_per_kind_per_period(monkeypatch):
    """The throttle itself, on a hand-driven clock: one line per kind per period, kinds
    independent, the next line as soon as the period has passed."""
    wall = FakeClock()
    monkeypatch.setattr(rosnode, 'time', wall)
    log = FakeLogger()
    throttle = rosnode.Throttle(log)
    assert throttle.period == rosnode.LOG_THROTTLE == 2.0
    for _ in range(5):
        throttle.warn('a', 'kind a')
        throttle.warn('b', 'kind b')
    assert log.count('kind a') == 1 and log.count('kind b') == 1
    wall.now += 1.999
    throttle.warn('a', 'kind a')
    assert log.count('kind a') == 1
    wall.now += 0.001
    throttle.warn('a', 'kind a')
    throttle.warn('a', 'kind a')
    assert log.count('kind a') == 2 and log.count('kind b') == 1


def test_state_rejections_publish_nothing_and_log_once_per_kind(messages):
    ctl, fake = make_controller_node(messages=messages)
    one_line_per_kind(ctl)
    q0 = cases.start(1)[0]
    on_state(ctl, joint_state(1.0, q0))
    assert len(commands(fake)) == 1
    bad = {
        'lacks joints': joint_state(1.002, q0, names=list(JOINT_NAMES[:-1]) + ['wheel']),
        'arrays disagree': named_vector(JointState(), 1.002, names=JOINT_NAMES,
                                        position=q0[:7], velocity=np.zeros(8)),
        'non-finite': joint_state(1.002, np.where(np.arange(8) == 4, np.nan, q0)),
        'went backwards': joint_state(0.99, q0),
    }
    for words, msg in bad.items():
        for _ in range(50):
            on_state(ctl, msg)
        assert len(commands(fake)) == 1, words
        assert fake.logger.count(words) == 1, (words, fake.logger.text())  # throttled
    velocity_inf = joint_state(1.002, q0, qd=np.where(np.arange(8) == 0, np.inf, 0.0))
    on_state(ctl, velocity_inf)
    assert len(commands(fake)) == 1 and ctl.rejected_states == 201
    # stale: /clock 50 ms ahead of the last valid state
    ctl.on_clock(clock(1.05))
    assert fake.logger.count('state is stale') == 1
    for _ in range(20):
        on_state(ctl, joint_state(1.004, q0))        # 46 ms behind /clock: not answered
    assert len(commands(fake)) == 1 and fake.logger.count('behind /clock') == 1
    on_state(ctl, joint_state(1.05, q0))             # fresh again
    assert len(commands(fake)) == 2
    assert all(np.isfinite(c).all() for c in commands(fake))


def test_small_backwards_jitter_rejected_restart_resets_and_holds(messages):
    ctl, fake = make_controller_node(messages=messages)
    q0 = cases.start(1)[0]
    p_goal, q_goal = cases.goal()
    for k in range(5):
        on_state(ctl, joint_state(2.0 + k * DT, q0))
    ctl.on_goal(goal_msg(p_goal, q_goal))
    on_state(ctl, joint_state(2.01, q0))
    assert ctl.controller.window
    n = len(commands(fake))
    on_state(ctl, joint_state(1.5, q0))               # 0.51 s back, states flowing: jitter
    assert len(commands(fake)) == n and 'went backwards' in fake.logger.text()
    assert ctl.restarts == 0
    # a new run (stamps from 0), 1 s+ back: restart -> hold the pose found, no window
    q1 = cases.start(2)[0]
    on_state(ctl, joint_state(0.0, q1))
    assert ctl.restarts == 1 and len(commands(fake)) == n + 1
    assert not ctl.controller.window and 'simulator restarted' in fake.logger.text()
    np.testing.assert_allclose(ctl.controller.pose.goal_position, RobotModel().ee_pose(q1)[0],
                               atol=1e-12)                  # holds the pose it found
    # a small step back after >= RESTART_SILENCE without states is a restart too
    on_state(ctl, joint_state(0.1, q1))
    ctl.last_wall -= ctl_node.RESTART_SILENCE + 0.01
    ctl.on_goal(goal_msg(p_goal, q_goal))             # pending when the restart comes
    on_state(ctl, joint_state(0.0, q1))
    assert ctl.restarts == 2 and 'pending goal dropped' in fake.logger.text()
    assert not ctl.controller.window


# ------------------------------------------------------------------ controller: goal input
@pytest.mark.parametrize('position, words', [
    ((100.0, 0.0, 0.3), 'from the base'),
    ((1.0, 2.0, 100.0), 'reach band'),
    ((1.0, 2.0, -1.0), 'reach band'),
])
def test_unreachable_goals_are_rejected(position, words, messages):
    ctl, fake = make_controller_node(messages=messages)
    q0 = cases.start(1)[0]
    on_state(ctl, joint_state(0.0, q0))
    ctl.on_goal(goal_msg(position))
    on_state(ctl, joint_state(DT, q0))
    assert not ctl.controller.window and fake.pubs['/ptc/goal'].count == 0
    assert words in fake.logger.text()
    assert len(commands(fake)) == 2                 # keeps holding


def test_goal_problem_bounds():
    c = PredefinedTimeController(RobotModel(), params.load_gains('paper'))
    q = np.zeros(8)
    q[:2] = [50.0, -20.0]
    assert c.goal_problem(np.array([50.0 + MAX_GOAL_DISTANCE - 0.01, -20.0, 0.3]), q) is None
    assert 'from the base' in c.goal_problem(
        np.array([50.0, -20.0 + MAX_GOAL_DISTANCE + 0.01, 0.3]), q)
    h_s, reach = c._reach
    assert h_s == pytest.approx(0.2425) and 0.45 < reach < 0.55   # URDF: 0.5076 m
    assert c.goal_problem(np.array([50.0, -20.0, h_s + reach - 1e-6]), q) is None
    assert 'reach band' in c.goal_problem(np.array([50.0, -20.0, h_s + reach + 1e-3]), q)


def test_goal_quaternion_normalised_within_tolerance_echoed_unit(messages):
    ctl, fake = make_controller_node(messages=messages)
    q0 = cases.start(1)[0]
    on_state(ctl, joint_state(0.0, q0))
    ctl.on_goal(goal_msg((1.0, 2.0, 0.3), (0.7071 * 1.04, 0.0, 0.7071 * 1.04, 0.0)))
    on_state(ctl, joint_state(DT, q0))
    echo = fake.pubs['/ptc/goal'].data
    assert len(echo) == 1 and np.linalg.norm(echo[0][3:]) == pytest.approx(1.0, abs=1e-12)
    for bad in ((0.0, 0.0, 0.0, 0.0), (0.7071 * 1.06, 0.0, 0.7071 * 1.06, 0.0)):
        ctl.on_goal(goal_msg((1.0, 2.0, 0.3), bad))
    ctl.on_goal(goal_msg((1.0, 2.0, 0.3), frame='base_link'))
    ctl.on_goal(goal_msg((1.0, math.nan, 0.3)))
    on_state(ctl, joint_state(2 * DT, q0))
    assert len(fake.pubs['/ptc/goal'].data) == 1
    text = fake.logger.text()
    assert 'norm' in text and 'frame_id' in text and 'non-finite' in text


# ------------------------------------------------------------------ simulator: command input
def test_sim_rejects_whole_insane_commands_and_clamps_the_rest():
    sim, world, fake = make_sim()
    one_line_per_kind(sim)
    try:
        good = gravity_command(world.state()[0])
        sim.on_command(Float64MultiArray(data=list(good)))
        sim.step()
        np.testing.assert_allclose(world.applied_actuator_torque, good, atol=1e-12)
        insane = {'expected 9': [1.0] * 8, 'non-finite': [math.nan] + [0.0] * 8,
                  '10x': list(good[:8]) + [201.0]}
        for words, data in insane.items():
            for _ in range(10):
                sim.on_command(Float64MultiArray(data=[float(v) for v in data]))
                sim.step()
                np.testing.assert_allclose(world.applied_actuator_torque, good,
                                           atol=1e-12)                           # kept
            assert fake.logger.count(words) == 1, fake.logger.text()           # throttled
        assert sim.rejected == 30
        clamped = good.copy()
        clamped[0], clamped[8] = 25.0, -199.0
        steps = world.clamped_steps
        sim.on_command(Float64MultiArray(data=list(clamped)))
        sim.step()
        assert world.applied_actuator_torque[0] == 20.0
        assert world.applied_actuator_torque[8] == -20.0
        assert world.clamped_steps == steps + 1 and fake.logger.count('clamped') == 1
    finally:
        world.close()
