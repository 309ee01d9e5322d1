"""The simulator's command checks over DDS, with a real simulator process: the test's probe
node is the controller (README "Safety and bad input": Simulator, /effort_controller/commands;
the command timeout's brake; the hold before the first command in realtime mode)."""
import math
import re
import time

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from node_support import assert_throttled, arm_margins, lines, stamp
from support import gravity_command
from rosutil import PTC, wait_for
from ptc_controller.core import cases
from ptc_msgs_py import topics as T

DT = 0.002
LIMIT = 20.0
# The hold before the first command: measured drift 5e-19 rad and |qd| 4e-15 after 2 s; an
# unheld arm sags by tenths of a radian. Bound = the README's "at rest" figure (|qd| ~ 1e-6).
HOLD_DRIFT_RAD, HOLD_SPEED = 1e-6, 1e-6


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
    sim = children.start([PTC, 'sim', '--lockstep', '--case', '1', '--lockstep-timeout', '0.05'],
                         'sim')
    probe.wait_for_messages(T.JOINT_STATES.name, 1, 90, alive=[sim])
    wait_for(lambda: answer.pub.get_subscription_count() > 0, 30, 'the sim to subscribe',
             alive=[sim])
    good = gravity_command(cases.start(1)[0])
    over = good.copy()
    over[0], over[1] = 25.0, -150.0           # two wheels between the limit and 10x
    t0 = time.monotonic()
    # before its first valid command a lockstep sim holds time, whatever it receives (it
    # publishes the held state once per wall second then, not at the loop's rate: 2 answers)
    answer.then(('size', [1.0] * 8, 2))
    answer.wait('size', 2, [sim])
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
    # (conditions, not counts: a lockstep answer later than the 50 ms wall timeout is applied
    # one step late, and the newest of two queued commands wins)
    kept = [e for t, e, c in applied if 0.1 + DT <= t <= 0.1 + 16 * DT + 1e-9]
    assert kept and all(np.allclose(e, good, atol=1e-9) for e in kept), t_valid[:5]
    assert all(np.isfinite(e).all() and np.abs(e).max() <= LIMIT for t, e, c in applied)
    clamped = [(e, c) for t, e, c in applied if c[0] > 0.5]
    assert 1 <= len(clamped) <= 3 and all(e[0] == 20.0 and e[1] == -20.0 for e, c in clamped)
    wait_for(lambda: probe.latest(T.SIM_STATUS.name).position[1] >= len(clamped), 30,
             'clamped steps')
    assert not lines(sim, 'no command for')                 # never braked so far
    # silence: brake after the 50 ms timeout, recover when commands return
    answer.then(('silence', None, None))
    wait_for(lambda: probe.latest(T.SIM_STATUS.name).position[0] == 1.0, 60, 'braking',
             alive=[sim])
    brake = lines(sim, 'no command for 50 ms')[-1]
    t_brake, t_last = (float(x) for x in re.search(r'at t=([\d.]+) s \(last at t=([\d.]+) s\)',
                                                   brake).groups())
    # README: the brake engages 50-52 ms of sim time after the last command (the 50 ms
    # timeout, checked once per 2 ms step): held exactly, no allowance
    assert 0.05 - 1e-6 <= t_brake - t_last <= 0.05 + DT + 1e-6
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
    # every insane command the responder sent is counted (the responder's count is exact)
    assert insane == 2 + 8 + 8      # the phases 'size', 'nan', 'huge'
    wait_for(lambda: lines(sim, f'rejected commands {insane},'), 10, 'the final count')
    for words, key in (('expected 9', 'size'), ('non-finite', 'nan'), ('10x', 'huge'),
                       ('clamped to', 'over')):
        assert_throttled(sim, words, c[key] + 1, elapsed)
    print(f'\nsim: {insane} insane commands rejected, brake {1e3 * (t_brake - t_last):.0f} ms '
          f'after the last command')


def test_realtime_sim_holds_its_pose_before_the_first_command(children, probe):
    """README: the brake's servo hold "applies before the first command in realtime mode":
    a realtime sim with no controller runs its clock and holds Table 1's start pose against
    gravity (a damping-only brake would let the arm sag)."""
    probe.subscribe(T.JOINT_STATES, keep='all')
    probe.subscribe(T.SIM_STATUS, keep='last')
    sim = children.start([PTC, 'sim', '--realtime', '--case', '1'], 'sim_rt')
    probe.wait_for_messages(T.JOINT_STATES.name, 1, 90, alive=[sim])
    wait_for(lambda: stamp(probe.latest(T.JOINT_STATES.name)) >= 2.0 and
             (m := probe.latest(T.SIM_STATUS.name)) and stamp(m) >= 1.0, 120,
             '2 s of sim time (and a status from the second half)', alive=[sim])
    states = probe.received(T.JOINT_STATES.name)
    q0 = cases.start(1)[0]
    q = np.array([m.position[:8] for m in states])
    qd_end = np.array(states[-1].velocity[:8])
    drift = np.abs(q - q0).max()
    status = probe.latest(T.SIM_STATUS.name)
    print(f'\nrealtime, no command for {stamp(states[-1]):.2f} s of sim time: max drift from '
          f'the start pose {drift:.1e} rad, |qd| at the end {np.abs(qd_end).max():.1e}, '
          f'status {list(status.position)}')
    assert stamp(states[-1]) >= 2.0               # the clock runs without a command
    assert arm_margins(q).min() > 0.0
    assert drift < HOLD_DRIFT_RAD and np.abs(qd_end).max() < HOLD_SPEED
    assert status.position[3] == 0.0              # no command timeout: nothing was due yet
    assert sim.stop() == 0
