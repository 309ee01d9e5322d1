"""Bad input and faults with real nodes over DDS (issue 9), on the run's isolated domain.

The test's probe node stands in for the missing side: it is the simulator when a bad
/joint_states must reach a real controller, and the controller when bad commands must reach
a real simulator. Every child is ended by its own pid (fixture ``children``).
"""
import math
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rosutil import PTC, wait_for
from ptc_controller.core import cases
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import JOINT_NAMES
from ptc_msgs_py import topics as T
from ptc_msgs_py.conversions import fill_pose, named_vector, sec_to_stamp, stamp_to_sec

DT = 0.002
LIMIT = 20.0
THROTTLE = 2.0      # s, the nodes' LOG_THROTTLE
CONTROLLER = [PTC, 'controller', '--gains', 'paper', '--model-scale', '1.0']


def joint_state(t, q, qd=None, names=JOINT_NAMES):
    return named_vector(JointState(), t, names=names, position=q,
                        velocity=np.zeros(len(q)) if qd is None else qd,
                        effort=np.zeros(len(q)))


def stamp(msg):
    return stamp_to_sec(msg.header.stamp)


def lines(child, words):
    log = child.log() if child.alive() else child.log_path.read_text(errors='replace')
    return [ln for ln in log.splitlines() if words in ln]


def assert_throttled(child, words, sent, elapsed):
    """The reason is logged, at most once per throttle period, far fewer than sent."""
    n = len(lines(child, words))
    assert 1 <= n <= 1 + elapsed / THROTTLE and n < sent, (words, n, sent, child.tail(40))


def arm_margins(q):
    m = RobotModel()
    return np.minimum(q[..., 3:] - m.lower[3:], m.upper[3:] - q[..., 3:])


def gravity_command(q):
    from ptc_controller.core import actuation
    return actuation.actuators_from_generalized(float(q[2]), RobotModel().gravity(q))


# ------------------------------------------------------------------ controller input
def test_controller_rejects_bad_states_and_goals(children, probe):
    """Probe = simulator. Malformed, backwards and stale states get no command; bad goals
    open no window; each reason is in the controller's log, throttled. A command is always
    followed by its diagnostics stamped with the state's stamp, so the stamps on
    /ptc/task_error show exactly which states were answered."""
    probe.subscribe(T.COMMANDS, keep='all')
    probe.subscribe(T.TASK_ERROR, keep='all')
    probe.subscribe(T.ACTIVE_GOAL, keep='all')
    pub_state, pub_clock, pub_goal = (probe.publisher(t) for t in (T.JOINT_STATES, T.CLOCK,
                                                                   T.GOAL))
    ctl = children.start(CONTROLLER, 'controller')
    wait_for(lambda: all(p.get_subscription_count() > 0 for p in (pub_state, pub_clock,
                                                                   pub_goal)),
             90, 'the controller to subscribe', alive=[ctl])
    q0 = cases.start(1)[0]
    clock = [1.0]
    valid_stamps, bad_stamps = [], []

    def valid():
        clock[0] = round(clock[0] + DT, 6)
        valid_stamps.append(clock[0])
        pub_state.publish(joint_state(clock[0], q0))

    def answered():
        return {round(stamp(m), 6) for m in probe.received(T.TASK_ERROR.name)}

    markers = []

    def marker():
        valid()
        markers.append(clock[0])
        wait_for(lambda: clock[0] in answered(), 20, f'the answer to t={clock[0]}',
                 alive=[ctl])

    def publish_bad(msg, t, words, n=30):
        """A burst of one bad state; wait for the reason in the log (a controller that
        answers only the newest state of a backlog may skip the rest of the burst)."""
        bad_stamps.append(round(t, 6))
        for _ in range(n):
            pub_state.publish(msg)
        wait_for(lambda: lines(ctl, words), 20, f'"{words}" in the log', alive=[ctl])

    wait_for(lambda: valid() or probe.count(T.COMMANDS.name) > 0, 60, 'the first command',
             interval=0.05, alive=[ctl])
    t_start = time.monotonic()
    marker()
    odd = 0.0003                          # bad states carry stamps no valid state has
    bad = {
        'lacks joints': lambda t: joint_state(t, q0, names=list(JOINT_NAMES[:-1]) + ['w']),
        'arrays disagree': lambda t: named_vector(JointState(), t, names=JOINT_NAMES,
                                                  position=q0[:7], velocity=np.zeros(8)),
        'non-finite values for': lambda t: joint_state(
            t, np.where(np.arange(8) == 4, np.nan, q0), qd=np.where(np.arange(8) == 0, np.inf,
                                                                     0.0)),
        'went backwards': lambda t: joint_state(t - 0.0106, q0),
    }
    for words, make in bad.items():
        t = clock[0] + odd - (0.0106 if words == 'went backwards' else 0.0)
        publish_bad(make(clock[0] + odd), t, words)
        marker()
    # stale: /clock runs 50 ms ahead of the last valid state
    msg = Clock()
    sec_to_stamp(clock[0] + 0.05, msg.clock)
    pub_clock.publish(msg)
    wait_for(lambda: lines(ctl, 'state is stale'), 20, 'the stale warning', alive=[ctl])
    publish_bad(joint_state(clock[0] + DT + odd, q0), clock[0] + DT + odd,   # 48 ms behind
                'behind /clock')
    clock[0] = round(clock[0] + 0.05 - DT, 6)
    marker()

    # goals: each bad one is rejected (followed by states: the reach check needs one)
    def goal(p, q=(0.7071, 0.0, 0.7071, 0.0), frame='world'):
        return fill_pose(PoseStamped(), 0.0, p, q, frame=frame)
    bad_goals = {'non-finite position': goal((1.0, math.nan, 0.3)),
                 'quaternion norm 2': goal((1.0, 2.0, 0.3), (2.0, 0.0, 0.0, 0.0)),
                 "frame_id 'map'": goal((1.0, 2.0, 0.3), frame='map'),
                 'from the base': goal((100.0, 0.0, 0.3))}
    for words, g in bad_goals.items():
        pub_goal.publish(g)
        wait_for(lambda: valid() or lines(ctl, words), 20, f'goal rejection "{words}"',
                 interval=0.02, alive=[ctl])
    assert probe.count(T.ACTIVE_GOAL.name) == 0
    pub_goal.publish(goal((1.0, 2.0, 0.3), (0.7071 * 1.03, 0.0, 0.7071 * 1.03, 0.0)))
    wait_for(lambda: valid() or probe.count(T.ACTIVE_GOAL.name), 20, 'the good goal echoed',
             interval=0.02, alive=[ctl])
    marker()
    elapsed = time.monotonic() - t_start

    got = answered()
    assert not got & set(bad_stamps)                      # no command for a bad state
    assert set(markers) <= got        # answered (a burst may be answered by its newest)
    assert probe.count(T.COMMANDS.name) <= len(valid_stamps)
    cmds = np.array([m.data for m in probe.received(T.COMMANDS.name)])
    assert np.isfinite(cmds).all() and np.abs(cmds).max() <= LIMIT
    echo = probe.received(T.ACTIVE_GOAL.name)
    o = echo[0].pose.orientation
    assert len(echo) == 1 and math.hypot(o.w, o.x, o.y, o.z) == pytest.approx(1.0, abs=1e-9)
    for words in list(bad) + ['behind /clock']:
        assert_throttled(ctl, words, 30, elapsed)
    for words in bad_goals:
        assert len(lines(ctl, words)) == 1
    assert ctl.stop() == 0
    stopped = lines(ctl, 'rejected states')[-1]
    assert int(re.search(r'(\d+) rejected states', stopped).group(1)) >= len(bad_stamps)
    print(f'\ncontroller: {len(bad_stamps)} kinds of bad state rejected over {elapsed:.1f} s, '
          f'log lines per kind <= {max(len(lines(ctl, w)) for w in bad)}')


# ------------------------------------------------------------------ simulator input
class Responder:
    """Answers each /joint_states with the command of a scripted phase (key, data, n): a
    finite phase sends exactly n answers, then the next queued one starts; an open-ended
    phase (n None) runs until another is queued; data None = silence. Phase switches happen
    in the answering callback itself, so the counts are exact whatever the test thread's
    timing."""

    def __init__(self, probe):
        import threading
        from collections import Counter
        self.pub = probe.publisher(T.COMMANDS)
        self.phases, self.i, self.sent, self.counts = [], 0, 0, Counter()
        self.lock = threading.Lock()
        probe.node.create_subscription(JointState, T.JOINT_STATES.name, self,
                                       T.qos(T.JOINT_STATES))

    def __call__(self, _state):
        with self.lock:
            while self.i < len(self.phases) - 1 and (self.phases[self.i][2] is None or
                                                     self.sent >= self.phases[self.i][2]):
                self.i, self.sent = self.i + 1, 0
            if self.i >= len(self.phases):
                return
            key, data, n = self.phases[self.i]
            if data is None or (n is not None and self.sent >= n):
                return
            self.pub.publish(Float64MultiArray(data=[float(v) for v in data]))
            self.counts[key] += 1
            self.sent += 1

    def then(self, *phases):
        with self.lock:
            self.phases.extend(phases)
        return len(self.phases) - 1

    def wait(self, key, n, alive):
        wait_for(lambda: self.counts[key] >= n, 60, f'{n} x {key}', alive=alive)


def test_sim_rejects_insane_commands_clamps_and_brakes_on_timeout(children, probe):
    """Probe = controller, answering each state of a lockstep sim with a scripted command."""
    for topic in (T.JOINT_STATES, T.SIM_STATUS):
        probe.subscribe(topic, keep='last')
    probe.subscribe(T.APPLIED_TORQUE, keep='all')
    answer = Responder(probe)
    sim = children.start([PTC, 'sim', '--lockstep', '--case', '1', '--lockstep-timeout', '0.01'],
                         'sim')
    probe.wait_for_messages(T.JOINT_STATES.name, 1, 90, alive=[sim])
    wait_for(lambda: answer.pub.get_subscription_count() > 0, 30, 'the sim to subscribe',
             alive=[sim])
    good = gravity_command(cases.start(1)[0])
    over = good.copy()
    over[0], over[1] = 25.0, -150.0           # two wheels between the limit and 10x
    t0 = time.monotonic()
    # before its first valid command a lockstep sim holds time, whatever it receives
    answer.then(('size', [1.0] * 8, 20))
    answer.wait('size', 20, [sim])
    assert stamp(probe.latest(T.JOINT_STATES.name)) == 0.0
    # valid commands: time runs; then insane ones for 8 + 8 steps (32 ms < the 50 ms
    # timeout): the last valid command stays applied
    answer.then(('good', good, 50), ('nan', [math.nan] + [0.0] * 8, 8),
                ('huge', list(good[:8]) + [201.0], 8), ('good2', good, 20),
                ('over', over, 3), ('good3', good, None))
    answer.wait('good3', 60, [sim])
    applied = [(round(stamp(m), 6), np.array(m.effort), np.array(m.position))
               for m in probe.received(T.APPLIED_TORQUE.name)]
    t_valid = [t for t, e, c in applied if t > 0.0]
    # steps 51-66 ran on the last valid command (states stamped 0.102 ... 0.132 s show it)
    kept = [e for t, e, c in applied if 0.1 + DT <= t <= 0.1 + 16 * DT + 1e-9]
    assert len(kept) >= 12 and all(np.allclose(e, good, atol=1e-9) for e in kept), t_valid[:5]
    clamped = [(e, c) for t, e, c in applied if c[0] > 0.5]
    assert len(clamped) == 3 and all(e[0] == 20.0 and e[1] == -20.0 for e, c in clamped)
    wait_for(lambda: probe.latest(T.SIM_STATUS.name).position[1] >= 3, 30, 'clamped steps')
    assert not lines(sim, 'no command for')                 # never braked so far
    # silence: brake after the 50 ms timeout, recover when commands return
    answer.then(('silence', None, None))
    wait_for(lambda: probe.latest(T.SIM_STATUS.name).position[0] == 1.0, 60, 'braking',
             alive=[sim])
    brake = lines(sim, 'no command for 50 ms')[-1]
    t_brake, t_last = (float(x) for x in re.search(r'at t=([\d.]+) s \(last at t=([\d.]+) s\)',
                                                   brake).groups())
    assert 0.05 - 1e-6 <= t_brake - t_last <= 0.05 + 2 * DT
    answer.then(('good4', good, None))
    wait_for(lambda: probe.latest(T.SIM_STATUS.name).position[0] == 0.0, 60, 'braking off',
             alive=[sim])
    assert lines(sim, 'commands resumed')
    answer.then(('silence2', None, None))
    elapsed = time.monotonic() - t0
    efforts = np.array([m.effort for m in probe.received(T.APPLIED_TORQUE.name)])
    assert np.isfinite(efforts).all() and np.abs(efforts).max() <= LIMIT
    assert sim.stop() == 0
    c = answer.counts
    insane = c['size'] + c['nan'] + c['huge']
    assert insane == 36 and lines(sim, f'rejected commands {insane},')
    for words, key in (('expected 9', 'size'), ('non-finite', 'nan'), ('10x', 'huge'),
                       ('clamped to', 'over')):
        assert_throttled(sim, words, c[key] + 1, elapsed)
    print(f'\nsim: {insane} insane commands rejected, brake {1e3 * (t_brake - t_last):.0f} ms '
          f'after the last command')


# ------------------------------------------------------------------ faults
def start_pair(children, probe, case, sim_extra=()):
    sim = children.start([PTC, 'sim', '--lockstep', '--case', case, *sim_extra], 'sim')
    probe.wait_for_messages(T.JOINT_STATES.name, 1, 90, alive=[sim])
    ctl = children.start(CONTROLLER, 'controller')
    probe.wait_for_messages(T.COMMANDS.name, 1, 90, alive=[sim, ctl])
    return sim, ctl


def sim_time(probe):
    return stamp(probe.latest(T.JOINT_STATES.name))


def test_controller_killed_mid_motion_then_restarted(children, probe):
    """SIGKILL the controller 2 s into case 2's window: the sim brakes 50 ms after the last
    command and holds inside every limit; a new controller then holds the pose it finds,
    continuing the brake's torque without a jump."""
    probe.subscribe(T.JOINT_STATES, keep='all')
    probe.subscribe(T.APPLIED_TORQUE, keep='all')
    for topic in (T.COMMANDS, T.WINDOW, T.TASK_ERROR, T.SIM_STATUS):
        probe.subscribe(topic, keep='last')
    sim, ctl = start_pair(children, probe, 2, ('--lockstep-timeout', '0.02'))
    goal = probe.publisher(T.GOAL)
    wait_for(lambda: goal.get_subscription_count() > 0, 30, 'the controller on /goal_pose')
    goal.publish(fill_pose(PoseStamped(), 0.0, *cases.goal()))
    wait_for(lambda: (m := probe.latest(T.WINDOW.name)) and math.isfinite(m.position[0]), 30,
             'the window')
    t_i = probe.latest(T.WINDOW.name).position[0]
    wait_for(lambda: sim_time(probe) >= t_i + 2.0, 300, 'mid-motion', alive=[sim, ctl])
    ctl.send_signal(signal.SIGKILL)
    ctl.proc.wait(10)
    wait_for(lambda: lines(sim, 'no command for'), 60, 'the brake', alive=[sim])
    t_brake, t_last = (float(x) for x in re.search(r'at t=([\d.]+) s \(last at t=([\d.]+) s\)',
                                                   lines(sim, 'no command for')[-1]).groups())
    wait_for(lambda: sim_time(probe) >= t_brake + 1.0, 120, '1 s of braking', alive=[sim])
    states = probe.received(T.JOINT_STATES.name)
    after = [m for m in states if stamp(m) >= t_last]
    q_after = np.array([m.position for m in after])
    qd_cut = np.array(min(after, key=stamp).velocity)
    margin = arm_margins(q_after).min()
    q_rest, qd_rest = np.array(states[-1].position), np.array(states[-1].velocity)
    print(f'\nkill at t={t_last:.3f} s (|qd| {np.abs(qd_cut).max():.2f}): brake after '
          f'{1e3 * (t_brake - t_last):.0f} ms, min arm margin {margin:.3f} rad, |qd| 1 s '
          f'later {np.abs(qd_rest).max():.1e}')
    assert 0.05 - 1e-6 <= t_brake - t_last <= 0.05 + 2 * DT
    assert margin > 0.0 and np.abs(qd_rest).max() < 1e-3

    # restart: hold the pose found, no torque jump at the hand-over from the brake
    ctl2 = children.start(CONTROLLER, 'controller2')
    wait_for(lambda: lines(sim, 'commands resumed'), 90, 'the new controller', alive=[sim, ctl2])
    t_resume = float(re.search(r'resumed at t=([\d.]+)', lines(sim, 'commands resumed')[-1])
                     .group(1))
    wait_for(lambda: sim_time(probe) >= t_resume + 0.5, 120, '0.5 s of holding',
             alive=[sim, ctl2])
    applied = [(round(stamp(m), 6), np.array(m.effort))
               for m in probe.received(T.APPLIED_TORQUE.name)]
    # the step from t_resume applies the first new command (published with the state at
    # t_resume + dt); the one before it is the brake's
    t_b, tau_b = max(((t, e) for t, e in applied if t <= t_resume), key=lambda x: x[0])
    t_c, tau_c = min(((t, e) for t, e in applied if t > t_resume), key=lambda x: x[0])
    assert t_c - t_b <= DT + 1e-6
    jump = np.abs(tau_c - tau_b).max()
    held = np.array([e for t, e in applied if t_resume < t <= t_resume + 0.5])
    for topic in (T.TASK_ERROR, T.WINDOW):   # the new controller's, not the killed one's
        wait_for(lambda: stamp(probe.latest(topic.name)) > t_resume + 0.4, 60,
                 f"the new controller's {topic.name}", alive=[sim, ctl2])
    states = probe.received(T.JOINT_STATES.name)
    q_end = np.array(states[-1].position)
    q_held = np.array([m.position for m in states if stamp(m) > t_resume])
    e = np.array(probe.latest(T.TASK_ERROR.name).position)
    print(f'restart at t={t_resume:.3f} s: first command - brake torque {jump:.3f} N m, then '
          f'max |tau| {np.abs(held).max():.2f} N m; pose drift after 0.5 s '
          f'{np.abs(q_end - q_rest).max():.1e} rad, |e_p| {np.linalg.norm(e[:3]):.1e} m')
    assert jump < 0.5                                   # no torque jump at the hand-over
    assert np.abs(held).max() <= LIMIT and arm_margins(q_held).min() > 0.0
    # holds the pose found; bounds allow for the lockstep's answer lag on a loaded machine
    # (in-process, without lag, the drift is ~1e-6: test_robustness)
    assert np.abs(q_end - q_rest).max() < 1e-2 and np.linalg.norm(e[:3]) < 1e-2
    assert not math.isfinite(probe.latest(T.WINDOW.name).position[0])   # no old window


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
    assert np.linalg.norm(e[:3]) < 1e-3 and np.linalg.norm(e[3:]) < 1e-3
    assert np.isfinite(probe.latest(T.COMMANDS.name).data).all()
    assert ctl.alive()


# ------------------------------------------------------------------ parameters
def test_controller_refuses_bad_parameters(tmp_path):
    import yaml
    from ptc_controller.core import paths
    base = yaml.safe_load(paths.config_path('controller.yaml').read_text())
    gains = yaml.safe_load(paths.config_path('gains_paper.yaml').read_text())
    neg = tmp_path / 'gains_neg.yaml'
    neg.write_text(yaml.safe_dump({**gains, 'k1': -8.0}))
    files = {
        'joints.yaml': {**base, 'joint_names': list(reversed(base['joint_names']))},
        'gains.yaml': {**base, 'gains': str(neg)},
        'ts.yaml': {**base, 't_s': 0.0},
    }
    for name, data in files.items():
        (tmp_path / name).write_text(yaml.safe_dump(data))
    runs = {
        't_s': ['--t-s', '-1'],
        'joint_names': ['--params', tmp_path / 'joints.yaml'],
        'gains.k1': ['--params', tmp_path / 'gains.yaml'],
        'gains.t_s': ['--params', tmp_path / 'ts.yaml'],
        'model_scale': ['--model-scale', '0'],
        'torque-limit': ['--torque-limit', 'nan'],
        'not found': ['--gains', 'no_such_set'],
    }
    procs = {k: subprocess.Popen([PTC, 'controller', *map(str, v)], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for k, v in runs.items()}
    for words, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 2, (words, out, err)
        assert 'refusing to start' in err and words in err, (words, err)


# ------------------------------------------------------------------ safe defaults
def test_demo_children_see_only_localhost(monkeypatch, tmp_path):
    """Even from an environment opened to the network, ``ptc demo`` starts its nodes on a
    fresh domain with localhost-only discovery and no static peers."""
    from ptc_controller.tools import demo
    from ptc_controller.tools import launcher as launch
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                'RMW_IMPLEMENTATION', 'AMENT_PREFIX_PATH', 'PYTHONUNBUFFERED'):
        if key in os.environ:
            monkeypatch.setenv(key, os.environ[key])   # restored after the test
        else:
            monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('ROS_STATIC_PEERS', '192.0.2.7')
    seen = {}

    class EnvDump(launch.Child):
        """The first child demo starts, replaced by one that prints its environment."""

        def __init__(self, args, log_path, name=None, env=None, cwd=None):
            dump = 'import json, os; print(json.dumps(dict(os.environ)))'
            super().__init__([sys.executable, '-c', dump], log_path, name, env, cwd)
            self.proc.wait(30)
            seen.update(__import__('json').loads(self.log()))
            self.stop()
            raise RuntimeError('stop here')
    monkeypatch.setattr(launch, 'Child', EnvDump)
    with pytest.raises(RuntimeError, match='stop here'):
        demo.run(demo.Scenario(case=1, out=tmp_path / 'demo.mcap'), progress=lambda s: None)
    assert seen['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS' not in seen
    assert 1 <= int(seen['ROS_DOMAIN_ID']) <= 100
    assert seen['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
