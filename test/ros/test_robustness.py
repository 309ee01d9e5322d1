"""Faults and safety without a ROS graph (issue 9): closed loops of the controller node and
PyBullet (far goals, goals at 100 Hz), the output guard, the simulator's command timeout and
holding brake, a restarted controller. The real node classes run on a fake rclpy node
(test/support.py), on both message paths. The same behaviours over DDS with real processes
are in test_faults.py."""
import math

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

from ptc_controller.core import cases
from ptc_controller.core import gains as params
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.model import RobotModel
from ptc_msgs_py.conversions import command_from_msg
from ptc_sim.brake import HoldingBrake
from ptc_sim.world import PaperDisturbance, World
from support import (arm_margins, commands, goal_msg, gravity_command, joint_state,
                     make_controller_node, make_sim, on_state)

from support import CEILING, DT, LIMIT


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
    # README "Safety and bad input": commands up to ~116 N m, ~48 m/s asked of the base,
    # arm_joint_1 ~4.8 rad and arm_joint_4 ~0.27 rad past their limits (deterministic
    # in-process run: measured 115.8 N m, 47.9 m/s, -4.804 / -0.269 rad); +-5 % bands.
    assert 110.0 <= np.abs(r['commanded']).max() <= 122.0
    assert 45.5 <= np.abs(r['qd']).max() <= 50.3
    assert -5.05 <= margins[0] <= -4.55 and -0.285 <= margins[3] <= -0.255
    assert (margins[[1, 2, 4]] > 0).all()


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
