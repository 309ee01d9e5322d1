"""Integration over real ROS 2 (DDS, separate processes, lockstep): the README's demos and the
issue-5 behaviours.

Verdicts come from the independent judge (node_support.UrdfJudge: forward kinematics of the
recorded /joint_states against the goal that was *sent*, hard limits from the URDF text); the
controller's own /ptc/task_error is compared with the judge, never used instead of it. Each
``ptc demo`` run is a module-scoped fixture shared by several tests (a run costs ~30 s).
"""
import json
import math
import signal

import numpy as np
import pytest

from node_support import judge, judge_recording, run_cli, stamp
from rosutil import PTC, wait_for
from ptc_controller.core import cases
from ptc_msgs_py import topics as T

DEMO_TIMEOUT_S = 900.0
# README "What the demo shows" / "Results" (case3_derived row, the `ptc demo` defaults):
# e_p(t_f) 0.00147 mm, e_Q(t_f) 8.26e-06, max after t_f 0.00369 mm / 2.07e-05; lockstep
# runs are deterministic (two runs here gave the same digits), so the allowance is for a
# change of platform or library version, not noise: ~5-7x the figure, far below the 1 mm /
# 1e-3 target the README states for the demo.
DEFAULT_TF = dict(e_p=0.01e-3, e_q=5e-5)              # README 0.0015 mm / 1e-5 (x7, x6)
DEFAULT_AFTER = dict(e_p=0.02e-3, e_q=1e-4)           # README 0.00369 mm / 2.07e-5 (x5, x5)
# README: with the goal-aware reach (the default, issue 13) no hard limit is crossed; the
# paper's reach crossed arm_joint_2's by 0.0495 rad here (its joint-limit PD sags under the
# 0.8 model). README: peak arm speed 0.50 rad/s from the singular start with the goal-aware
# reach (session 3: 7.26; the paper's reach 7.25), within the rated pi/2 (issue 13 item 4).
ARM_SPEED_LIMIT = math.pi / 2
# README table, case1 (paper gains, perfect model): 0.00228 mm / 3.88e-07, max after t_f
# 0.00228 mm / 7.54e-07: allowed ~4x / ~5x.
CASE1_TF = dict(e_p=0.01e-3, e_q=2e-6)
CASE1_AFTER = dict(e_p=0.01e-3, e_q=4e-6)
# the judge and the controller's own error: same joint states, same URDF; they differ only
# by rounding (measured 7e-16 m / 6e-16)
AGREE = 1e-9
# second goal mid-motion (case 1, paper gains), judged at the first state seen after t_f:
# measured 0.00086 mm / 7.9e-07; allowed ~12x (the state judged is the one the poll sees)
SECOND_GOAL = dict(e_p=0.01e-3, e_q=1e-5)


def run_demo(tmp_path_factory, name, *args):
    out = tmp_path_factory.mktemp(name) / f'{name}.mcap'
    code, stdout, stderr = run_cli([PTC, 'demo', *args, '--out', out], DEMO_TIMEOUT_S)
    assert code == 0, stdout + stderr
    return dict(out=out, stdout=stdout, metrics=json.loads(out.with_suffix('.json').read_text()),
                judged=judge_recording(out, cases.goal()))


@pytest.fixture(scope='module')
def default_demo(tmp_path_factory):
    """`ptc demo` with no option: case 3, derived gains, model x 0.8, 2 sin(t) N, stc,
    lockstep (interface.md's defaults)."""
    return run_demo(tmp_path_factory, 'demo')


@pytest.fixture(scope='module')
def case1_demo(tmp_path_factory):
    return run_demo(tmp_path_factory, 'case1', '--case', '1', '--gains', 'paper')


def test_default_demo_runs_the_readme_settings(default_demo):
    from ptc_msgs_py.bag import read_metadata
    assert ('ptc demo: case 3, stc controller, reach goal_aware, gains derived, model scale '
            '0.8, disturbance on, lockstep') in default_demo['stdout']
    meta = read_metadata(default_demo['out'])['ptc']
    assert {k: meta[k] for k in ('case', 'controller', 'gains', 'model_scale', 'disturbance',
                                 'mode', 'reach')} == dict(case='3', controller='stc',
                                                           gains='derived', model_scale='0.8',
                                                           disturbance='True', mode='lockstep',
                                                           reach='goal_aware')
    j = default_demo['judged']
    # the goal sent is Table 1's, recorded once; the reach starts at t = 0 (hold until goal)
    (pose,) = j['goals_recorded']
    p, o = pose.position, pose.orientation
    assert (p.x, p.y, p.z, o.w, o.x, o.y, o.z) == (1.0, 2.0, 0.3, 0.7071, 0.0, 0.7071, 0.0)
    assert j['t_i'] == 0.0 and j['t_f'] == pytest.approx(4.0)
    assert 'error at t_f' in default_demo['stdout']
    assert list(default_demo['out'].parent.glob('demo_figures/*.png'))


def test_default_demo_converges_at_tf_by_the_judge(default_demo):
    j = default_demo['judged']
    print(f"\ndefault demo (judge): e_p(t_f) {j['e_p_tf'] * 1e3:.5f} mm, e_Q(t_f) "
          f"{j['e_q_tf']:.2e}, max after {j['e_p_max_after'] * 1e3:.5f} mm / "
          f"{j['e_q_max_after']:.2e}")
    assert j['e_p_tf'] < DEFAULT_TF['e_p'] and j['e_q_tf'] < DEFAULT_TF['e_q']
    assert j['e_p_max_after'] < DEFAULT_AFTER['e_p']
    assert j['e_q_max_after'] < DEFAULT_AFTER['e_q']
    # not trivially: the reach starts far from the goal
    assert j['e_p'][0] > 0.5


def test_default_demo_controller_report_agrees_with_the_judge(default_demo):
    """The controller's /ptc/task_error and demo.json equal the judge's figures; every state
    from t_i on was answered with a diagnostic."""
    j, m = default_demo['judged'], default_demo['metrics']
    rows = j['ctl_rows']
    after_ti = int((j['t'] >= j['t_i']).sum())
    assert len(rows) >= after_ti - 2, (len(rows), after_ti)
    assert np.abs(j['e_p'][rows] - j['ctl_e_p']).max() < AGREE
    assert np.abs(j['e_q'][rows] - j['ctl_e_q']).max() < AGREE
    assert m['e_p_tf_m'] == pytest.approx(j['e_p_tf'], abs=AGREE)
    assert m['e_Q_tf'] == pytest.approx(j['e_q_tf'], abs=AGREE)
    assert m['goal_e_p_tf_m'] == pytest.approx(j['e_p_tf'], abs=AGREE)


def test_default_demo_crosses_no_limit_and_its_speed_is_what_the_readme_says(default_demo):
    """The goal-aware default (README: no hard limit crossed in case 3 with the derived
    gains, peak arm speed within the rated pi/2 rad/s from the singular start)."""
    j, m = default_demo['judged'], default_demo['metrics']
    crossing = j['crossing']
    arm_speed = float(np.abs(j['qd'][:, 3:8]).max())
    print(f"\ndefault demo: hard-limit crossing {crossing}, peak arm speed {arm_speed:.2f} "
          f"rad/s, peak applied torque {np.abs(j['applied']).max():.2f} N m")
    assert not any(crossing.values()), crossing
    assert m['hard_limit_crossed'] is False
    assert arm_speed <= ARM_SPEED_LIMIT
    assert np.abs(j['applied']).max() <= 20.0          # within the actuator limit


def test_demo_case1_converges_at_tf_by_the_judge(case1_demo):
    j, m = case1_demo['judged'], case1_demo['metrics']
    print(f"\ncase 1 (judge): e_p(t_f) {j['e_p_tf'] * 1e3:.5f} mm, e_Q(t_f) {j['e_q_tf']:.2e}"
          f", max after {j['e_p_max_after'] * 1e3:.5f} mm / {j['e_q_max_after']:.2e}, "
          f"crossing {j['crossing']}")
    assert j['e_p_tf'] < CASE1_TF['e_p'] and j['e_q_tf'] < CASE1_TF['e_q']
    assert j['e_p_max_after'] < CASE1_AFTER['e_p'] and j['e_q_max_after'] < CASE1_AFTER['e_q']
    assert not any(j['crossing'].values())          # README table: no hard limit crossed
    assert m['e_p_tf_m'] == pytest.approx(j['e_p_tf'], abs=AGREE)
    assert np.abs(j['e_p'][j['ctl_rows']] - j['ctl_e_p']).max() < AGREE
    assert list(case1_demo['out'].parent.glob('case1_figures/*.png'))


def start_pair(children, probe, case=1, extra_sim=(), extra_ctl=()):
    """Sim (lockstep) and controller (paper gains, perfect model), both answering."""
    for topic in (T.JOINT_STATES, T.COMMANDS, T.WINDOW, T.TASK_ERROR, T.SIM_STATUS):
        probe.subscribe(topic, keep='last')
    sim = children.start([PTC, 'sim', '--lockstep', '--case', case, *extra_sim], 'sim')
    probe.wait_for_messages(T.JOINT_STATES.name, 1, 90, alive=[sim])
    ctl = children.start([PTC, 'controller', '--gains', 'paper', '--model-scale', '1.0',
                          *extra_ctl], 'controller')
    probe.wait_for_messages(T.COMMANDS.name, 1, 90, alive=[sim, ctl])
    return sim, ctl


def sim_time(probe):
    msg = probe.latest(T.JOINT_STATES.name)
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def errors(probe):
    e = np.array(probe.latest(T.TASK_ERROR.name).position)
    return np.linalg.norm(e[:3]), np.linalg.norm(e[3:])


def window(probe):
    msg = probe.latest(T.WINDOW.name)
    return (msg.position[0], msg.position[1]) if msg and math.isfinite(msg.position[0]) else None


def send_goal(probe, p, q):
    from geometry_msgs.msg import PoseStamped
    from ptc_msgs_py.conversions import fill_pose
    pub = probe.publisher(T.GOAL)
    wait_for(lambda: pub.get_subscription_count() > 0, 30, 'controller subscribed to /goal_pose')
    pub.publish(fill_pose(PoseStamped(), 0.0, p, q))


def test_second_goal_mid_motion_restarts_window(children, probe):
    from ptc_controller.core import cases
    start_pair(children, probe, case=1)
    p_goal, q_goal = cases.goal()
    send_goal(probe, p_goal, q_goal)
    t_i1, t_f1 = wait_for(lambda: window(probe), 30, 'first window')
    assert t_f1 - t_i1 == pytest.approx(4.0)
    wait_for(lambda: sim_time(probe) >= t_i1 + 2.0, 300, 'mid-motion')
    p2 = p_goal + np.array([-0.2, 0.1, 0.1])  # a nearby reachable pose, same orientation
    send_goal(probe, p2, q_goal)
    t_i2, t_f2 = wait_for(lambda: (w := window(probe)) and w[0] > t_i1 + 1.0 and w, 30,
                          'second window')
    assert t_i2 >= t_i1 + 2.0 and t_f2 == pytest.approx(t_i2 + 4.0)
    wait_for(lambda: sim_time(probe) >= t_f2 + 0.01, 300, 'second t_f')
    state, e_ctl = probe.latest(T.JOINT_STATES.name), errors(probe)
    (e_p,), (e_q,) = judge().errors(list(state.name), [list(state.position)], p2, q_goal)
    print(f'\nsecond goal (judge, t={stamp(state):.3f} s, t_f={t_f2:.3f} s): e_p '
          f'{e_p * 1e3:.5f} mm, e_Q {e_q:.2e}; controller {e_ctl[0] * 1e3:.5f} mm')
    assert e_p < SECOND_GOAL['e_p'] and e_q < SECOND_GOAL['e_q'], (e_p, e_q)
    # the controller's report, a few ms apart at most, while holding: the same figure
    assert abs(e_ctl[0] - e_p) < 1e-5 and abs(e_ctl[1] - e_q) < 1e-5


def test_sim_brakes_when_controller_is_killed(children, probe):
    sim, ctl = start_pair(children, probe, case=1)
    wait_for(lambda: sim_time(probe) > 0.2, 120, 'the loop to run')
    ctl.send_signal(signal.SIGKILL)
    ctl.proc.wait(10)
    wait_for(lambda: (m := probe.latest(T.SIM_STATUS.name)) and m.position[0] == 1.0, 60,
             'the sim to report braking')
    assert sim.alive()
    assert 'braking' in sim.log()


def test_goal_command_exits_zero_once_delivered(children, probe):
    start_pair(children, probe, case=1)
    code, _, err = run_cli([PTC, 'goal', '1', '2', '0.3', '0.7071', '0', '0.7071', '0'], 60)
    assert code == 0, err
    wait_for(lambda: window(probe), 30, 'the goal to open a window')


def test_goal_command_fails_without_subscriber():
    code, _, err = run_cli([PTC, 'goal', '1', '2', '0.3', '1', '0', '0', '0', '--timeout', '1'],
                           60)
    assert code != 0 and 'no subscriber' in err


def test_nodes_exit_zero_on_sigterm(children, probe):
    sim, ctl = start_pair(children, probe, case=1)
    assert ctl.stop(signal.SIGTERM) == 0
    assert sim.stop(signal.SIGTERM) == 0
