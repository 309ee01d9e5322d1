"""Integration over real ROS 2 (DDS, separate processes, lockstep): the issue-5 behaviours."""
import json
import math
import signal
import subprocess

import numpy as np
import pytest

from rosutil import PTC, wait_for
from ptc_msgs_py import topics as T

BOUND_P, BOUND_Q = 1e-3, 1e-3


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


def test_demo_case1_converges_at_tf_from_recording(tmp_path):
    out = tmp_path / 'case1.mcap'
    run = subprocess.run([PTC, 'demo', '--case', '1', '--gains', 'paper', '--out', str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    metrics = json.loads(out.with_suffix('.json').read_text())
    assert metrics['e_p_tf_m'] < BOUND_P, metrics
    assert metrics['e_Q_tf'] < BOUND_Q, metrics
    assert metrics['e_p_max_after_m'] < BOUND_P and metrics['e_Q_max_after'] < BOUND_Q
    assert 'error at t_f' in run.stdout
    assert list((tmp_path / 'case1_figures').glob('*.png')), 'demo wrote no figures'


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
    e_p, e_q = errors(probe)
    assert e_p < BOUND_P and e_q < BOUND_Q, (e_p, e_q)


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
    run = subprocess.run([PTC, 'goal', '1', '2', '0.3', '0.7071', '0', '0.7071', '0'],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    wait_for(lambda: window(probe), 30, 'the goal to open a window')


def test_goal_command_fails_without_subscriber():
    run = subprocess.run([PTC, 'goal', '1', '2', '0.3', '1', '0', '0', '0', '--timeout', '1'],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode != 0 and 'no subscriber' in run.stderr


def test_nodes_exit_zero_on_sigterm(children, probe):
    sim, ctl = start_pair(children, probe, case=1)
    assert ctl.stop(signal.SIGTERM) == 0
    assert sim.stop(signal.SIGTERM) == 0
