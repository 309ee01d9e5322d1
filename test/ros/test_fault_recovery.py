"""Faults with real processes over DDS (README "Faults"): the controller killed mid-motion and
restarted, the simulator restarted (both of the controller's restart branches). Bounds are the
README's figures with a stated allowance."""
import math
import re
import signal

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped

from node_support import arm_margins, lines, stamp
from support import joint_state
from rosutil import PTC, wait_for
from ptc_controller.core import cases
from ptc_controller.core.robot import JOINT_NAMES
from ptc_msgs_py import topics as T
from ptc_msgs_py.conversions import fill_pose

DT = 0.002
LIMIT = 20.0
# the paper's reach: the scenario README "Faults" states its margin for (the goal-aware
# default moves the arm differently: 0.639 rad measured at the same kill time)
CONTROLLER = [PTC, 'controller', '--gains', 'paper', '--model-scale', '1.0', '--reach', 'paper']
MARGIN_AFTER_KILL_RAD = 0.65   # README "Faults": >= 0.65 rad margin, case 2 killed at 2 s


# ------------------------------------------------------------------ faults
def start_pair(children, probe, case, sim_extra=()):
    sim = children.start([PTC, 'sim', '--lockstep', '--case', case, *sim_extra], 'sim')
    probe.wait_for_messages(T.JOINT_STATES.name, 1, 90, alive=[sim])
    ctl = children.start(CONTROLLER, 'controller')
    probe.wait_for_messages(T.COMMANDS.name, 1, 90, alive=[sim, ctl])
    return sim, ctl


def sim_time(probe):
    return stamp(probe.latest(T.JOINT_STATES.name))


def test_controller_killed_mid_motion_then_restarted(children, probe, tmp_path):
    """SIGKILL the controller 2 s into case 2's window: the sim brakes 50-52 ms after the last
    command and holds inside every limit; a new controller then holds the pose it finds,
    continuing the brake's torque without a jump. The witness of every 500 Hz message is a
    recorder child (it drops nothing; a Python probe on a loaded machine can); the probe
    keeps only the latest messages, to steer the test."""
    for topic in (T.JOINT_STATES, T.COMMANDS, T.WINDOW, T.TASK_ERROR, T.SIM_STATUS):
        probe.subscribe(topic, keep='last')
    bag = tmp_path / 'kill.mcap'
    rec = children.start([PTC, 'record', '-o', bag, '--topics', T.JOINT_STATES.name,
                          T.APPLIED_TORQUE.name, T.TASK_ERROR.name, T.WINDOW.name], 'recorder')
    wait_for(lambda: probe.node.count_subscribers(T.APPLIED_TORQUE.name) >= 1, 90,
             'the recorder to subscribe', alive=[rec])
    sim, ctl = start_pair(children, probe, 2, ('--lockstep-timeout', '0.02'))
    goal = probe.publisher(T.GOAL)
    wait_for(lambda: goal.get_subscription_count() > 0, 30, 'the controller on /goal_pose')
    goal.publish(fill_pose(PoseStamped(), 0.0, *cases.goal()))
    wait_for(lambda: (m := probe.latest(T.WINDOW.name)) and math.isfinite(m.position[0]), 30,
             'the window')
    t_i = probe.latest(T.WINDOW.name).position[0]
    # The margin depends on when the kill lands (the arm moves fast): freeze the sim (SIGSTOP)
    # as soon as t_i + 2 s is seen, kill the controller, then let the sim go on, so the kill
    # lands at t_i + 2 s within a few steps however loaded the machine is.
    wait_for(lambda: sim_time(probe) >= t_i + 2.0, 300, 'mid-motion', interval=0.001,
             alive=[sim, ctl])
    sim.send_signal(signal.SIGSTOP)
    try:
        ctl.send_signal(signal.SIGKILL)
        ctl.proc.wait(10)
    finally:
        sim.send_signal(signal.SIGCONT)
    wait_for(lambda: lines(sim, 'no command for'), 60, 'the brake', alive=[sim])
    t_brake, t_last = (float(x) for x in re.search(r'at t=([\d.]+) s \(last at t=([\d.]+) s\)',
                                                   lines(sim, 'no command for')[-1]).groups())
    wait_for(lambda: sim_time(probe) >= t_brake + 1.0, 120, '1 s of braking', alive=[sim])
    # restart: hold the pose found, no torque jump at the hand-over from the brake
    ctl2 = children.start(CONTROLLER, 'controller2')
    wait_for(lambda: lines(sim, 'commands resumed'), 90, 'the new controller', alive=[sim, ctl2])
    t_resume = float(re.search(r'resumed at t=([\d.]+)', lines(sim, 'commands resumed')[-1])
                     .group(1))
    for topic in (T.JOINT_STATES, T.TASK_ERROR, T.WINDOW):   # the new controller's too
        wait_for(lambda: stamp(probe.latest(topic.name)) >= t_resume + 0.5, 120,
                 f'0.5 s of holding on {topic.name}', alive=[sim, ctl2])
    # the new controller's latest report, from the probe (the recorder may match the new
    # controller's publishers later than the probe did)
    e_msg, w_msg = probe.latest(T.TASK_ERROR.name), probe.latest(T.WINDOW.name)
    assert ctl2.stop() == 0 and sim.stop() == 0 and rec.stop() == 0

    from ptc_msgs_py.bag import read_topics
    rec_topics = read_topics(bag)
    # one state per stamp (a lockstep sim re-publishes its state while time stands still)
    states = sorted({round(stamp(m), 6): m for _, _, m in rec_topics[T.JOINT_STATES.name]}
                    .values(), key=stamp)
    t_js = np.array([stamp(m) for m in states])
    assert np.max(np.diff(t_js)) <= DT + 1e-6                          # none lost
    q = np.array([m.position[:8] for m in states])
    qd = np.array([m.velocity[:8] for m in states])
    after = t_js >= t_last - 1e-9
    resting = after & (t_js <= t_resume + 1e-9)
    qd_cut = qd[after][0]
    margin = arm_margins(q[resting]).min()
    k_rest = np.flatnonzero(resting)[-1]                  # >= 1 s after the brake engaged
    q_rest, qd_rest = q[k_rest], qd[k_rest]
    fastest = int(np.abs(qd_cut).argmax())
    print(f'\nkill at t={t_last:.3f} s (fastest joint {JOINT_NAMES[fastest]} at '
          f'{abs(qd_cut[fastest]):.2f}, arm {np.abs(qd_cut[3:]).max():.2f} rad/s): brake '
          f'after {1e3 * (t_brake - t_last):.0f} ms, min arm margin {margin:.3f} rad, '
          f'|qd| at t={t_js[k_rest]:.3f} s {np.abs(qd_rest).max():.1e}')
    # README "Faults": brake 50-52 ms after the last command (held exactly); every arm joint
    # >= 0.65 rad inside its limits (held as stated: measured 0.684-0.685 with the kill at
    # t_i + 2.004-2.012 s; premise: the robot moving at 1.56 when killed, >= 1.4 asserted);
    # at rest |qd| ~ 1e-6 within 1 s (measured 1.1-1.2e-6; allowed 10x: the residual of the
    # servo hold depends on where it engaged)
    assert 0.05 - 1e-6 <= t_brake - t_last <= 0.05 + DT + 1e-6
    assert t_js[k_rest] >= t_brake + 1.0 - 1e-9
    assert np.abs(qd_cut).max() >= 1.4
    assert margin >= MARGIN_AFTER_KILL_RAD and np.abs(qd_rest).max() < 1e-5

    applied = {round(stamp(m), 6): np.array(m.effort)
               for _, _, m in rec_topics[T.APPLIED_TORQUE.name]}
    # the step from t_resume applies the first new command (published with the state at
    # t_resume + dt); the one before it is the brake's
    t_b = max(t for t in applied if t <= t_resume + 1e-9)
    t_c = min(t for t in applied if t > t_resume + 1e-9)
    assert t_c - t_b <= DT + 1e-6
    jump = np.abs(applied[t_c] - applied[t_b]).max()
    held = np.array([e for t, e in applied.items() if t_resume < t <= t_resume + 0.5])
    hold = t_js > t_resume
    q_end = q[np.flatnonzero(t_js <= stamp(e_msg) + 1e-9)[-1]]     # the state e_msg answers
    e = np.array(e_msg.position)
    assert stamp(e_msg) >= t_resume + 0.5 and stamp(w_msg) >= t_resume + 0.5
    print(f'restart at t={t_resume:.3f} s: first command - brake torque {jump:.4f} N m, then '
          f'max |tau| {np.abs(held).max():.2f} N m; pose drift at t={stamp(e_msg):.3f} s '
          f'{np.abs(q_end - q_rest).max():.1e} rad, |e_p| {np.linalg.norm(e[:3]):.1e} m')
    # README: <= 0.5 N m, "measured 0.001 N m"; over runs on this loaded machine 0.000-0.050
    # (it depends on which state the new controller answers first): 0.2 N m allowed, 4x the
    # largest measurement and 2.5x tighter than the README's bound
    assert jump < 0.2                                  # no torque jump at the hand-over
    assert np.abs(held).max() <= LIMIT and arm_margins(q[hold]).min() > 0.0
    # holds the pose found: measured drift 1.1e-6 rad, |e_p| 5.6e-7 m after 0.5 s (in-process
    # ~1e-6: test_robustness); allowed 100x for the lockstep's answer lag on a loaded machine
    assert np.abs(q_end - q_rest).max() < 1e-4 and np.linalg.norm(e[:3]) < 1e-4
    assert not math.isfinite(w_msg.position[0])                 # no old window


def test_sim_restarted_controller_resumes(children, probe):
    """Stop the sim at t > 0.3 s; a new sim (case 2, time from 0) gets a controller that
    detects the restart, holds the new pose and keeps the new sim out of its brake."""
    for topic in (T.JOINT_STATES, T.TASK_ERROR, T.SIM_STATUS):
        probe.subscribe(topic, keep='all')
    probe.subscribe(T.COMMANDS, keep='last')
    sim, ctl = start_pair(children, probe, 1)
    wait_for(lambda: sim_time(probe) >= 0.3, 120, 'sim time 0.3 s', alive=[sim, ctl])
    assert sim.stop() == 0
    sim2 = children.start([PTC, 'sim', '--lockstep', '--case', '2'], 'sim2')
    wait_for(lambda: lines(ctl, 'simulator restarted'), 90, 'the restart', alive=[sim2, ctl])
    # The old sim exited before sim2 started (seconds earlier), so everything taken from here
    # on is the new run's; the probe may match sim2 later than the controller did, so the new
    # run's first messages (from t = 0) can be missed: no assumption on the first stamp.
    start = {name: len(probe.received(name))
             for name in (T.JOINT_STATES.name, T.TASK_ERROR.name, T.SIM_STATUS.name)}

    def new_run(name):
        return probe.received(name)[start[name]:]
    for name in (T.JOINT_STATES.name, T.TASK_ERROR.name, T.SIM_STATUS.name):
        wait_for(lambda: (new := new_run(name)) and stamp(new[-1]) >= 0.5, 120,
                 f'the new run on {name} to reach 0.5 s', alive=[sim2, ctl])
    new = new_run(T.JOINT_STATES.name)
    # the new run is case 2's, held at its start (hold error ~1e-6)
    np.testing.assert_allclose(new[0].position, cases.start(2)[0], atol=1e-4)
    status = np.array([m.position for m in new_run(T.SIM_STATUS.name)])
    assert not status[:, 0].any() and not status[:, 3].any()     # never braked
    e = np.array(new_run(T.TASK_ERROR.name)[-1].position)
    print(f'\nsim restart: new run held at |e_p| {np.linalg.norm(e[:3]):.1e} m, '
          f'|e_Q| {np.linalg.norm(e[3:]):.1e}')
    # holds the new start pose: measured 7.5e-7 m / 7.5e-7; allowed ~13x (1e-5)
    assert np.linalg.norm(e[:3]) < 1e-5 and np.linalg.norm(e[3:]) < 1e-5
    assert np.isfinite(probe.latest(T.COMMANDS.name).data).all()
    assert ctl.alive()


def test_sim_restart_detected_by_a_backwards_jump_of_more_than_1_s(children, probe):
    """The other restart branch (README: "a stamp that goes back by more than 1 s"), with no
    silence: the probe is the simulator and publishes back to back. A reach is under way at
    t = 3 s; a state 0.9 s back is jitter (rejected); a state at t = 0 from another pose is a
    new run: the controller logs the restart with a silence well under the 0.5 s branch,
    closes the old window and holds the new pose, answering every new state."""
    probe.subscribe(T.TASK_ERROR, keep='all')
    probe.subscribe(T.WINDOW, keep='all')
    pub_state, pub_goal = probe.publisher(T.JOINT_STATES), probe.publisher(T.GOAL)
    ctl = children.start(CONTROLLER, 'controller')
    wait_for(lambda: pub_state.get_subscription_count() > 0 and
             pub_goal.get_subscription_count() > 0, 90, 'the controller to subscribe',
             alive=[ctl])
    q_old, q_new = cases.start(1)[0], cases.start(2)[0]
    t = [2.9]

    def answered(at):
        return any(abs(stamp(m) - at) < 1e-7 for m in probe.received(T.TASK_ERROR.name))

    def state(at, q):
        pub_state.publish(joint_state(at, q))

    wait_for(lambda: state(t[0], q_old) or answered(t[0]), 60, 'the first answer',
             interval=0.05, alive=[ctl])
    # a goal: the window opens at the next state
    pub_goal.publish(fill_pose(PoseStamped(), 0.0, *cases.goal()))

    def next_state():
        t[0] = round(t[0] + DT, 6)
        state(t[0], q_old)
    wait_for(lambda: next_state() or any(math.isfinite(m.position[0])
                                         for m in probe.received(T.WINDOW.name)), 30,
             'the window', interval=0.05, alive=[ctl])
    t_last = round(t[0] + DT, 6)
    wait_for(lambda: state(t_last, q_old) or answered(t_last), 30, 'the last old answer',
             interval=0.05, alive=[ctl])
    # jitter: 0.9 s back, immediately -> rejected, not a restart
    state(round(t_last - 0.9, 6), q_old)
    wait_for(lambda: lines(ctl, 'went backwards'), 30, 'the jitter rejection', alive=[ctl])
    assert not lines(ctl, 'simulator restarted')
    # new run: t = 0 right away (the last valid state is well under 0.5 s old)
    new_stamps = [round(k * DT, 6) for k in range(50)]
    state(new_stamps[0], q_new)
    wait_for(lambda: lines(ctl, 'simulator restarted'), 30, 'the restart', alive=[ctl])
    for s in new_stamps[1:]:
        wait_for(lambda: state(s, q_new) or answered(s), 30, f'the answer to t={s}',
                 interval=0.05, alive=[ctl])
    line = lines(ctl, 'simulator restarted')[0]
    back_from, back_to, silent = (float(x) for x in re.search(
        r'went back from t=([\d.]+) s to t=([\d.]+) s after ([\d.]+) s', line).groups())
    print(f'\njump restart: {line.split("]")[-1].strip()}')
    assert back_from == pytest.approx(t_last, abs=1e-3) and back_to == 0.0
    assert silent < 0.5                        # the jump branch, not the silence branch
    assert len(lines(ctl, 'simulator restarted')) == 1
    new_err = [m for m in probe.received(T.TASK_ERROR.name) if stamp(m) < 1.0]
    windows = [m for m in probe.received(T.WINDOW.name) if stamp(m) < 1.0]
    assert new_err and all(np.linalg.norm(m.position[:3]) < 1e-9 for m in new_err)  # holds
    assert windows and not any(math.isfinite(m.position[0]) for m in windows)  # old window gone
    assert ctl.stop() == 0 and '1 simulator restarts' in ctl.log()
