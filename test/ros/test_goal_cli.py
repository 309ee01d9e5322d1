"""`ptc goal` against real nodes (issue 20): its outcome and exit code -- accepted (t_i, t_f),
rejected (the controller's reason), no controller, no answer -- the answer it reads is the one
to *its* goal, and the lockstep hold publishes its t = 0 state without flooding.

Real processes on the run's isolated domain (conftest.py); every wait is a condition with a
timeout; children are stopped by pid by the ``children`` fixture.
"""
import signal
import subprocess
import time

import numpy as np

from node_support import end_group, lines, run_cli, stamp
from rosutil import PTC, wait_for
from ptc_controller.node.goal import RESENDS
from ptc_msgs_py import goal_status
from ptc_msgs_py import topics as T

GOAL = ('1', '2', '0.3', '0.7071', '0', '0.7071', '0')       # Table 1's goal
NEAR = ('0.8', '2.1', '0.4', '0.7071', '0', '0.7071', '0')   # reachable from there
FAR = ('50', '2', '0.3', '0.7071', '0', '0.7071', '0')       # 49 m from the base: rejected
CLI_TIMEOUT_S = 120.0


def start_held_pair(children, probe):
    """Sim (lockstep, holding until a goal is accepted) and controller (case 1, paper gains)."""
    for topic in (T.COMMANDS, T.WINDOW):
        probe.subscribe(topic, keep='last')
    probe.subscribe(T.JOINT_STATES, keep='all')
    probe.subscribe(T.ACTIVE_GOAL, keep='all')
    probe.subscribe(T.GOAL_STATUS, keep='all')
    sim = children.start([PTC, 'sim', '--lockstep', '--case', '1', '--hold-until-goal'], 'sim')
    probe.wait_for_messages(T.JOINT_STATES.name, 1, 90, alive=[sim])
    ctl = children.start([PTC, 'controller', '--gains', 'paper', '--model-scale', '1.0'],
                         'controller')
    probe.wait_for_messages(T.COMMANDS.name, 1, 90, alive=[sim, ctl])
    return sim, ctl


def goal(*args, timeout='60'):
    return run_cli([PTC, 'goal', *args, '--timeout', timeout], CLI_TIMEOUT_S)


def test_accepted_goal_reports_its_window_and_the_hold_does_not_flood(children, probe):
    t0 = time.monotonic()
    sim, ctl = start_held_pair(children, probe)
    code, out, err = goal(*GOAL)
    held_s = time.monotonic() - t0       # an upper bound of the wall time the sim held
    assert code == 0, out + err
    assert 'accepted' in out and 't_i = 0.000 s' in out and 't_f = 4.000 s' in out, out
    # the controller's echo of the goal is stamped t_i, its answer echoes the goal's stamp
    (echo,) = probe.received(T.ACTIVE_GOAL.name)
    assert stamp(echo) == 0.0
    answers = [goal_status.parse(m) for m in probe.received(T.GOAL_STATUS.name)]
    assert [a['outcome'] for a in answers] == ['accepted'] and answers[0]['t_i'] == 0.0
    # time runs from t = 0: after the hold every state is a new 2 ms tick, never repeated (the
    # Python probe may drop some under load: gaps are multiples of 2 ms)
    wait_for(lambda: probe.count(T.JOINT_STATES.name) > 300, 120, 'the reach to run',
             alive=[sim, ctl])
    ns = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                   for m in probe.received(T.JOINT_STATES.name)])
    held = int((ns == 0).sum())
    moving = ns[ns > 0]
    assert len(moving) > 200 and (np.diff(moving) > 0).all() and (moving % 2_000_000 == 0).all()
    # held copies (ptc_sim.hold): one on entering the hold, one per newly matched endpoint
    # (probe, the controller's 2, this goal's /clock reader: <= 6 with slack), one per wall
    # second held, two per copy of the goal (ptc goal resends a lost one, RESENDS at most);
    # before issue 20 the sim republished at the loop's rate, hundreds per second
    ctl.stop()
    sim.stop()
    (summary,) = lines(sim, 'held state published')
    published = int(summary.split('held state published ')[1].split()[0])
    print(f'\nheld state: {held} copies received by the probe, {published} published in '
          f'{held_s:.1f} s of hold')
    bound = 1 + 6 + held_s / 1.0 + 2 * (1 + RESENDS)
    assert 1 <= held <= published <= bound, (held, published, held_s)


def test_far_goal_is_rejected_with_the_controllers_reason(children, probe):
    start_held_pair(children, probe)
    code, out, err = goal(*FAR)
    assert code == 1, out + err
    assert 'rejected' in err and 'from the base horizontally' in err, err
    assert not probe.received(T.ACTIVE_GOAL.name)
    # nothing accepted, so the sim still holds t = 0
    assert stamp(probe.received(T.JOINT_STATES.name)[-1]) == 0.0


def test_second_goal_reads_its_own_answer_not_the_older_one(children, probe):
    """Both goals' answers are in /ptc/goal_status's history (transient-local); the second
    call must report the second window, not the first (same pose, later stamp)."""
    sim, ctl = start_held_pair(children, probe)
    code, out, err = goal(*GOAL)
    assert code == 0 and 't_i = 0.000 s' in out, out + err
    wait_for(lambda: stamp(probe.received(T.JOINT_STATES.name)[-1]) > 0.5, 120,
             'the reach to run', alive=[sim, ctl])
    code, out, err = goal(*GOAL)
    assert code == 0, out + err
    echoes = probe.received(T.ACTIVE_GOAL.name)
    assert len(echoes) == 2 and stamp(echoes[1]) > 0.5
    assert f't_i = {stamp(echoes[1]):.3f} s' in out, (out, stamp(echoes[1]))


def test_goal_without_a_controller_exits_3():
    code, out, err = goal(*GOAL, timeout='1')
    assert code == 3, out + err
    assert 'no controller listening' in err


def test_goal_to_a_plain_subscriber_exits_0_once_delivered(probe):
    """interface.md: 0 once a subscriber got it -- a subscriber that is no ptc controller
    (nothing publishes /ptc/goal_status) gets the goal once, acknowledged, exit 0."""
    probe.subscribe(T.GOAL, keep='all')
    code, out, err = goal(*GOAL, timeout='10')
    assert code == 0, out + err
    assert 'delivered' in out and 'not a ptc controller' in out
    wait_for(lambda: len(probe.received(T.GOAL.name)) >= 1, 10.0, 'the goal at the probe')
    assert len(probe.received(T.GOAL.name)) == 1


def test_goal_to_a_controller_that_never_answers_exits_4(probe):
    probe.subscribe(T.GOAL, keep='all')      # a subscriber and an answer topic, no answer
    probe.publisher(T.GOAL_STATUS)
    code, out, err = goal(*GOAL, timeout='2')
    assert code == 4, out + err
    assert 'outcome is unknown' in err
    # delivered, and resent unanswered (RESENDS at most), every copy the same goal
    copies = {goal_status.goal_key(m) for m in probe.received(T.GOAL.name)}
    assert 1 <= len(probe.received(T.GOAL.name)) <= 1 + RESENDS and len(copies) == 1


def test_controller_killed_after_accepting_still_reports_accepted(children, probe):
    sim, ctl = start_held_pair(children, probe)
    proc = subprocess.Popen([PTC, 'goal', *NEAR, '--timeout', '60'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        probe.wait_for_messages(T.ACTIVE_GOAL.name, 1, 120, alive=[sim, ctl])
        ctl.send_signal(signal.SIGKILL)      # right after it accepted (its echo is out)
        out, err = proc.communicate(timeout=CLI_TIMEOUT_S)
    finally:
        end_group(proc)
    assert proc.returncode == 0, out + err
    assert 'accepted' in out and 't_i = 0.000 s' in out, out


def test_goal_in_another_frame_is_rejected_with_the_reason(children, probe):
    start_held_pair(children, probe)
    code, out, err = goal(*GOAL, '--frame', 'map')
    assert code == 1, out + err
    assert "frame_id 'map' is not 'world'" in err
