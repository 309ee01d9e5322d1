"""The controller's input checks over DDS, with a real controller process: the test's probe
node is the simulator (README "Safety and bad input": Controller, /joint_states and
/goal_pose). Every child is ended by the ``children`` fixture (pid, then group)."""
import math
import re
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from node_support import assert_throttled, lines, stamp
from support import joint_state
from rosutil import PTC, wait_for
from ptc_controller.core import cases
from ptc_controller.core.robot import JOINT_NAMES
from ptc_msgs_py import topics as T
from ptc_msgs_py.conversions import fill_pose, named_vector, sec_to_stamp

DT = 0.002
LIMIT = 20.0
CONTROLLER = [PTC, 'controller', '--gains', 'paper', '--model-scale', '1.0']


# ------------------------------------------------------------------ controller input
def test_controller_rejects_bad_states_and_goals(children, probe):
    """Probe = simulator. A duplicate joint name (its only fault), a missing joint, arrays
    that disagree, non-finite values, backwards and stale states get no command; bad goals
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

    sent = {}

    def publish_bad(msg, t, words, n=30, repeat=True):
        """Bursts of one bad state until its reason is in the log (a condition, not a count:
        two reasons of one kind share a 2 s wall throttle, so a reason may be logged only on a
        later burst; a controller answering only the newest state of a backlog may skip the
        rest of a burst). ``repeat=False``: one burst only (a backwards stamp repeated after
        0.5 s without a valid state is a simulator restart, not jitter)."""
        bad_stamps.append(round(t, 6))

        def burst():
            for _ in range(n):
                pub_state.publish(msg)
            sent[words] = sent.get(words, 0) + n
        if not repeat:
            burst()
        wait_for(lambda: (repeat and burst()) or lines(ctl, words), 30,
                 f'"{words}" in the log', interval=0.25, alive=[ctl])

    wait_for(lambda: valid() or probe.count(T.COMMANDS.name) > 0, 60, 'the first command',
             interval=0.05, alive=[ctl])
    t_start = time.monotonic()
    marker()
    odd = 0.0003                          # bad states carry stamps no valid state has
    dup_names = list(JOINT_NAMES) + ['arm_joint_3']   # every joint present, arrays agree,
    q_dup = np.append(q0, q0[5])                       # finite: the only fault is the name
    bad = {
        'duplicate joint names': lambda t: joint_state(t, q_dup, names=dup_names),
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
        publish_bad(make(clock[0] + odd), t, words, repeat=words != 'went backwards')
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
    assert not lines(ctl, 'simulator restarted'), ctl.tail(20)   # jitter stayed jitter
    assert not got & set(bad_stamps), got & set(bad_stamps)   # no command for a bad state
    assert set(markers) <= got        # answered (a burst may be answered by its newest)
    assert probe.count(T.COMMANDS.name) <= len(valid_stamps)
    cmds = np.array([m.data for m in probe.received(T.COMMANDS.name)])
    assert np.isfinite(cmds).all() and np.abs(cmds).max() <= LIMIT
    echo = probe.received(T.ACTIVE_GOAL.name)
    o = echo[0].pose.orientation
    assert len(echo) == 1 and math.hypot(o.w, o.x, o.y, o.z) == pytest.approx(1.0, abs=1e-9)
    for words in list(bad) + ['behind /clock']:
        assert_throttled(ctl, words, sent[words], elapsed)
    # the duplicate-name state was rejected for that reason, not for another one
    dup_lines = lines(ctl, 'duplicate joint names')
    assert dup_lines and not any('lacks joints' in ln for ln in dup_lines)
    for words in bad_goals:
        assert len(lines(ctl, words)) == 1
    assert ctl.stop() == 0
    stopped = lines(ctl, 'rejected states')[-1]
    assert int(re.search(r'(\d+) rejected states', stopped).group(1)) >= len(bad_stamps)
    print(f'\ncontroller: {len(bad_stamps)} kinds of bad state rejected over {elapsed:.1f} s, '
          f'log lines per kind <= {max(len(lines(ctl, w)) for w in bad)}')
