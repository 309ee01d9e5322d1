"""Bad input, faults and safety without a ROS graph (issue 9).

The node classes are driven through a fake rclpy node (``FakeNode``: publishers record what
they publish, subscriptions are plain callbacks), so the real ``ControllerNode`` /
``SimNode`` code runs in-process, against PyBullet where the physics matters. The controller
tests run on both message paths (``messages`` fixture): the default CDR path (raw
/joint_states bytes parsed, pre-serialized command and diagnostics) and rclpy messages. The
same behaviours over DDS with real processes are in test_faults.py.
"""
import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ptc_controller.core import cases

from ptc_controller.node import controller_node as ctl_node

from ptc_controller.core import gains as params
from ptc_controller.node import settings as node_settings
from ptc_controller.core.controller import MAX_GOAL_DISTANCE, PredefinedTimeController
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import JOINT_NAMES, PERIOD_S, REJECT_FACTOR, TORQUE_LIMIT_NM
from ptc_msgs_py import rosnode
from ptc_msgs_py.conversions import command_from_msg, named_vector
from ptc_msgs_py.fastpath import MESSAGE_PATHS
from ptc_sim import node as sim_node
from ptc_sim.brake import HoldingBrake
from ptc_sim.world import PaperDisturbance, World
from support import (FakeClock, FakeLogger, FakeNode, arm_margins, clock, goal_msg,
                     gravity_command, joint_state)

LIMIT = TORQUE_LIMIT_NM       # N m, actuator limit of the sim (default) and the paper
CEILING = REJECT_FACTOR * LIMIT   # beyond this the sim rejects a command: never published
DT = PERIOD_S


@pytest.fixture(params=MESSAGE_PATHS)
def messages(request):
    """The node's message path: 'cdr' (the default of ptc controller / ptc sim) or 'rclpy'."""
    return request.param


def make_controller_node(gains='paper', model_scale=1.0, kind='stc', messages='cdr'):
    settings = node_settings.load_settings(controller=kind, gains=gains, model_scale=model_scale)
    controller = PredefinedTimeController(RobotModel(inertia_scale=model_scale),
                                          settings.gains, kind=kind)
    fake = FakeNode()
    return ctl_node.ControllerNode(fake, controller, settings, fast_io=messages), fake


def one_line_per_kind(node):
    """Stretch the node's log throttle period to a day: then "logged once per kind" is a
    condition, not a count that depends on how long the loop took in wall time (2 s).
    (Throttle logs a kind's first line at any period; its timing is test_throttle_...)"""
    node.log.period = 86400.0
    return node


def on_state(ctl, msg):
    """Hand ``msg`` to the node's /joint_states subscription as rclpy would."""
    ctl.node.deliver('/joint_states', msg)


def commands(fake):
    return fake.pubs['/effort_controller/commands'].data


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


# ------------------------------------------------------------------ closed loops in PyBullet
def closed_loop(ctl, world, duration, on_tick=None):
    """Node logic + World: the node's published command (if any) goes through the sim's
    validation (command_from_msg: reject / clamp), else the sim keeps its last command."""
    fake_cmds = commands(ctl.node)
    out = {k: [] for k in ('t', 'q', 'qd', 'applied', 'commanded')}
    rejected = 0
    n = int(round(duration / world.dt))
    for k in range(n):
        t = world.time
        q, qd = world.state()
        if on_tick is not None:
            on_tick(k, t, q)
        before = len(fake_cmds)
        on_state(ctl, joint_state(t, q, qd))
        if len(fake_cmds) > before:
            out['commanded'].append(fake_cmds[-1])
            try:
                tau, _ = command_from_msg(Float64MultiArray(data=list(fake_cmds[-1])),
                                          world.torque_limit)
                world.command_actuators(tau)
            except ValueError:
                rejected += 1
        world.step()
        for key, val in (('t', world.time), ('q', world.state()[0]),
                         ('qd', world.state()[1]),
                         ('applied', world.applied_actuator_torque.copy())):
            out[key].append(val)
    res = {k: np.asarray(v) for k, v in out.items()}
    res['rejected'] = rejected
    return res


def test_far_goal_rejected_robot_keeps_holding_in_pybullet(messages):
    ctl, fake = make_controller_node(messages=messages)
    world = World(torque_limit=LIMIT)
    q0 = cases.start(1)[0]
    world.reset(q0)
    p0 = RobotModel().ee_pose(q0)[0]
    try:
        r = closed_loop(ctl, world, 2.0, on_tick=lambda k, t, q: k == 10 and ctl.on_goal(
            goal_msg((100.0, 0.0, 0.3))))
    finally:
        world.close()
    p_end = RobotModel().ee_pose(r['q'][-1])[0]
    print(f'\n100 m goal (rejected): peak commanded {np.abs(r["commanded"]).max():.2f} N m, '
          f'applied {np.abs(r["applied"]).max():.2f} N m, min arm margin '
          f'{arm_margins(r["q"]).min():.3f} rad, EE drift {np.linalg.norm(p_end - p0):.1e} m')
    assert 'from the base' in fake.logger.text() and not ctl.controller.window
    assert np.isfinite(r['commanded']).all() and np.abs(r['commanded']).max() <= LIMIT
    assert r['rejected'] == 0 and np.abs(r['applied']).max() <= LIMIT
    assert arm_margins(r['q']).min() > 0.0
    assert np.linalg.norm(p_end - p0) < 1e-3


def test_far_goal_forced_into_the_core_keeps_torques_bounded(messages):
    """If a 100 m goal reached the controller core anyway (the node rejects it), torques
    stay finite and below the sim's rejection ceiling, and the sim's clamp bounds what is
    applied; the joint margins are reported (the base is asked for ~47 m/s)."""
    ctl, fake = make_controller_node(messages=messages)
    world = World(torque_limit=LIMIT)
    q0 = cases.start(1)[0]
    world.reset(q0)
    _, q_goal = cases.goal()
    try:
        r = closed_loop(ctl, world, 6.0, on_tick=lambda k, t, q: k == 0 and
                        ctl.controller.set_goal(t, np.array([100.0, 0.0, 0.3]), q_goal))
    finally:
        world.close()
    margins = arm_margins(r['q']).min(axis=0)
    print(f'\n100 m goal forced into the core: peak commanded {np.abs(r["commanded"]).max():.1f}'
          f' N m, applied {np.abs(r["applied"]).max():.1f} N m, sim rejections {r["rejected"]},'
          f' withheld {ctl.withheld}, peak |qd| {np.abs(r["qd"]).max():.1f}, arm margins '
          f'{margins.round(3)} rad, base x at 6 s {r["q"][-1, 0]:.1f} m')
    assert np.isfinite(r['commanded']).all() and np.abs(r['commanded']).max() <= CEILING
    assert np.abs(r['applied']).max() <= LIMIT + 1e-12
    assert np.isfinite(r['q']).all()


def test_goals_at_100_hz_restart_the_window_without_instability(messages):
    """Case 1 in PyBullet; for 1 s a goal every 10 ms, alternating between Table 1's goal
    and one 5 cm away; then the last goal's window runs out and is met at its t_f."""
    ctl, fake = make_controller_node(messages=messages)
    world = World(torque_limit=LIMIT)
    world.reset(cases.start(1)[0])
    p_goal, q_goal = cases.goal()
    other = p_goal + np.array([0.05, 0.0, 0.0])
    sent = []

    def spam(k, t, q):
        if k < 500 and k % 5 == 0:
            sent.append(t)
            ctl.on_goal(goal_msg(p_goal if (k // 5) % 2 else other, q_goal))
    try:
        r = closed_loop(ctl, world, 1.0 + 4.0 + 0.2, on_tick=spam)
    finally:
        world.close()
    windows = fake.pubs['/ptc/goal'].count
    t_f = ctl.controller.t_f
    p_end, _ = RobotModel().ee_pose(r['q'][-1])
    e_p = np.linalg.norm(p_end - p_goal)
    arm_speed = np.abs(r['qd'][:, 3:]).max()
    print(f'\n100 Hz goals: {windows} windows, last t_f {t_f:.3f} s, peak commanded '
          f'{np.abs(r["commanded"]).max():.2f} N m, peak arm speed {arm_speed:.2f} rad/s, '
          f'min arm margin {arm_margins(r["q"]).min():.3f} rad, |e_p| after t_f {e_p:.1e} m')
    assert windows == len(sent) == 100                  # every goal restarted the window
    assert t_f == pytest.approx(sent[-1] + 4.0, abs=DT + 1e-9)
    assert np.isfinite(r['commanded']).all() and np.abs(r['commanded']).max() <= LIMIT
    assert r['rejected'] == 0 and ctl.withheld == 0
    assert arm_margins(r['q']).min() > 0.0 and arm_speed < math.pi / 2
    assert e_p < 1e-3


# ------------------------------------------------------------------ controller: output guard
def test_torque_beyond_the_sim_ceiling_is_withheld_and_controller_recovers(messages):
    ctl, fake = make_controller_node(messages=messages)
    q0 = cases.start(1)[0]
    on_state(ctl, joint_state(0.0, q0))
    on_state(ctl, joint_state(DT, q0, qd=np.full(8, 1e4)))      # absurd but finite speeds
    assert len(commands(fake)) == 1 and ctl.withheld == 1
    assert 'beyond' in fake.logger.text() and 'holding' in fake.logger.text()

    def broken_step(*a, **k):
        raise np.linalg.LinAlgError('not positive definite')
    step, ctl.controller.step = ctl.controller.step, broken_step
    on_state(ctl, joint_state(2 * DT, q0))                      # must not raise
    assert ctl.withheld == 2 and 'controller step failed' in fake.logger.text()
    ctl.controller.step = step
    on_state(ctl, joint_state(3 * DT, q0))                      # recovered: holding again
    assert len(commands(fake)) == 2 and np.abs(commands(fake)[-1]).max() <= LIMIT


# ------------------------------------------------------------------ simulator: command input
def make_sim(*argv, messages='rclpy'):
    config = sim_node.parse_args(['--lockstep', *argv])
    world = World(torque_limit=config.torque_limit)
    world.reset(cases.start(1)[0])
    fake = FakeNode()
    return sim_node.SimNode(fake, world, config, fast_io=messages), world, fake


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


def test_sim_command_timeout_holding_brake_and_recovery():
    sim, world, fake = make_sim('--command-timeout', '0.05')
    try:
        q0 = world.state()[0]
        good = gravity_command(q0)
        sim.on_command(Float64MultiArray(data=list(good)))
        t_last = world.time
        while not sim.braking and world.time < 1.0:
            t_brake = world.time                       # the step that engages the brake
            sim.step()
        assert sim.braking and sim.timeouts == 1
        assert 0.05 - 1e-9 <= t_brake - t_last <= 0.05 + DT + 1e-9
        assert 'braking' in fake.logger.text()
        for _ in range(500):                                       # 1 s of braking
            sim.step()
        q, qd = world.state()
        assert np.abs(qd).max() < 1e-3 and np.abs(q - q0).max() < 1e-3
        sim.on_command(Float64MultiArray(data=list(good)))        # commands return
        sim.step()
        assert not sim.braking and 'commands resumed' in fake.logger.text()
        np.testing.assert_allclose(world.applied_actuator_torque, good, atol=1e-12)
    finally:
        world.close()


@pytest.mark.parametrize('case, cut', [(1, 2.0), (2, 2.0), (3, 1.0)])
def test_holding_brake_stops_a_moving_robot_inside_its_limits(case, cut):
    """The controller stops mid-motion; the sim's brake (HoldingBrake) takes over."""
    ctl = PredefinedTimeController(RobotModel(), params.load_gains('derived'))
    world = World(torque_limit=LIMIT, disturbance=PaperDisturbance() if case == 3 else None)
    world.reset(cases.start(case)[0])
    ctl.set_goal(0.0, *cases.goal())
    try:
        while world.time < cut:
            q, qd = world.state()
            world.command_actuators(ctl.step(world.time, q, qd).actuator_torque)
            world.step()
        q_cut, qd_cut = world.state()
        brake = HoldingBrake(world)
        brake.engage()
        qs, taus = [], []
        for _ in range(750):                                       # 1.5 s
            brake.apply()
            world.step()
            qs.append(world.state()[0])
            taus.append(world.applied_actuator_torque.copy())
        q_end, qd_end = world.state()
    finally:
        world.close()
    margin = arm_margins(np.array(qs)).min()
    print(f'\ncase {case} cut at {cut} s (|qd| {np.abs(qd_cut).max():.2f}): min arm margin '
          f'{margin:.3f} rad, |qd| after 1.5 s {np.abs(qd_end).max():.1e}, drift '
          f'{np.abs(q_end - q_cut).max():.3f}, peak brake torque {np.abs(taus).max():.1f} N m')
    assert margin > 0.0 and np.abs(taus).max() <= LIMIT
    assert np.abs(q_end - q_cut).max() < 0.15
    assert np.abs(qd_end).max() < (0.3 if case == 3 else 1e-3)   # case 3: 2 sin t N pushes


# ------------------------------------------------------------------ controller restarted
def test_restarted_controller_first_command_matches_the_brake(messages):
    """A fresh controller finds the robot at rest in the sim's brake: its first command
    (hold of the pose found) is within 0.5 N m of the brake torque, and it holds."""
    world = World(torque_limit=LIMIT)
    world.reset(cases.start(2)[0])
    try:
        brake = HoldingBrake(world)
        for _ in range(100):
            brake.apply()
            world.step()
        tau_brake = world.applied_actuator_torque.copy()
        ctl, fake = make_controller_node(messages=messages)
        r = closed_loop(ctl, world, 1.0)
    finally:
        world.close()
    first = r['commanded'][0]
    jump = np.abs(first - tau_brake).max()
    steps = np.abs(np.diff(r['commanded'], axis=0)).max()
    print(f'\nrestart: |first command - brake| = {jump:.3f} N m, max step-to-step change '
          f'{steps:.3f} N m, pose drift {np.abs(r["q"][-1] - r["q"][0]).max():.1e}')
    assert jump < 0.5 and steps < 0.5
    assert np.abs(r['q'][-1] - r['q'][0]).max() < 1e-3


# ------------------------------------------------------------------ both message paths
def state_stream(n=60, goal_at=5):
    """(state message, goal message or None) per tick: case 1's start with a small drift."""
    q0, qd = cases.start(1)[0], np.linspace(-0.02, 0.03, 8)
    goal = goal_msg(*cases.goal())
    return [(joint_state(1.0 + k * DT, q0 + k * DT * qd, qd), goal if k == goal_at else None)
            for k in range(n)]


def test_published_command_is_the_core_step_torque_bit_for_bit(messages):
    """The command on the wire is PredefinedTimeController.step's actuator torque for the same
    state, to the bit, and names the stamp of the state it answers."""
    from ptc_msgs_py.conversions import answered_stamp_ns, goal_from_msg, stamp_to_sec
    ctl, fake = make_controller_node(messages=messages)
    twin = PredefinedTimeController(RobotModel(), ctl.settings.gains, kind='stc')
    expected, stamps = [], []
    for state, goal in state_stream():
        t = stamp_to_sec(state.header.stamp)
        if goal is not None:
            ctl.on_goal(goal)
            twin.set_goal(t, *goal_from_msg(goal))
        on_state(ctl, state)
        expected.append(twin.step(t, np.asarray(state.position), np.asarray(state.velocity))
                        .actuator_torque.copy())
        stamps.append(state.header.stamp.sec * 10**9 + state.header.stamp.nanosec)
    sent = fake.pubs['/effort_controller/commands'].msgs
    assert ctl.controller.window and len(sent) == len(expected)
    for msg, tau, ns in zip(sent, expected, stamps):
        assert np.array_equal(np.asarray(msg.data), tau) and answered_stamp_ns(msg) == ns


def test_both_controller_message_paths_publish_the_same_messages():
    """The CDR path's command and diagnostics deserialize to the rclpy path's messages."""
    runs = {}
    for messages in MESSAGE_PATHS:
        ctl, fake = make_controller_node(messages=messages)
        for state, goal in state_stream(30):
            if goal is not None:
                ctl.on_goal(goal)
            on_state(ctl, state)
        runs[messages] = fake.pubs
    cdr, msg = runs['cdr'], runs['rclpy']
    assert set(cdr) == set(msg)
    for topic in cdr:
        a, b = cdr[topic].msgs, msg[topic].msgs
        assert len(a) == len(b) and (len(a) == 30 or topic == '/ptc/goal'), topic
        if topic == '/ptc/compute_time':      # wall-clock values: names and stamps only
            a = [(m.header, m.name) for m in a]
            b = [(m.header, m.name) for m in b]
        else:                                 # field for field, NaN included
            a = [serialize_message(m) for m in a]
            b = [serialize_message(m) for m in b]
        assert a == b, topic


def test_both_sim_message_paths_publish_the_same_messages():
    runs = {}
    for messages in MESSAGE_PATHS:
        sim, world, fake = make_sim(messages=messages)
        try:
            tau = gravity_command(world.state()[0])
            tau[8] = 30.0                                  # clamped: applied_torque shows it
            for _ in range(20):
                sim.publish_state()
                sim.on_command(Float64MultiArray(data=list(tau)))
                sim.step()
        finally:
            world.close()
        runs[messages] = fake.pubs
    for topic in ('/joint_states', '/clock', '/ptc/applied_torque', '/ptc/sim_status'):
        a, b = runs['cdr'][topic].msgs, runs['rclpy'][topic].msgs
        assert a and a == b, topic
