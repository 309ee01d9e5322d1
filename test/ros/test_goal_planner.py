"""The goal planner's worker process (issue 13, node/goal_planner.py + node/goal_worker.py):
the same plan as ``controller.plan_goal`` in-process, latest goal wins with the real worker,
a killed worker is reported and restarted once, the worker ends with the node and by its pid.

Every wait is for a condition with a timeout (no sleeps); every worker started here is ended by
its planner's ``close()`` (fixture) or by its pid."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from support import goal_msg, joint_state, on_state, robot_model

from ptc_controller.core import cases
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.model import RobotModel
from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.node.goal_planner import PlannerFailure, ProcessGoalPlanner
from ptc_controller.node.goal_worker import fingerprint
from ptc_controller.node.settings import load_settings

UNREACHABLE = (np.array([0.5, 0.0, 0.70]), (0.0, 1.0, 0.0, 0.0))
TIMEOUT = 60.0   # s: a worker's start (imports, model) and a plan on a loaded 2-core machine


def controller(scale=0.8):
    return PredefinedTimeController(RobotModel(inertia_scale=scale), load_settings().gains,
                                    reach='goal_aware')


def goal(offsets=(0.3, -0.2, 0.25, -0.2, 0.3), case=1):
    """(q0, p, Q): a start configuration and the pose of the arm moved from it by ``offsets``."""
    q0 = np.array(cases.start(case)[0], float)
    q = q0.copy()
    q[3:8] += offsets
    p, R = robot_model().ee_pose(q)
    return q0, np.asarray(p, float), quaternion_from_matrix(R)


@pytest.fixture
def planners():
    """ProcessGoalPlanner factory; each one closed (its workers ended and reaped) after the test."""
    made = []

    def make(ctl, **kw):
        made.append(ProcessGoalPlanner(ctl, **kw))
        return made[-1]
    yield make
    for planner in made:
        planner.close()


def wait_for(cond, timeout=TIMEOUT, what='condition'):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.005)   # a poll interval of the wait, not a wait for time to pass


def take_when_done(planner, timeout=TIMEOUT):
    assert planner.wait_idle(timeout), 'planner did not finish'
    return planner.take()


def gone(pid):
    """The process ``pid`` has exited (no such process, or a zombie nobody reaped yet)."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().rsplit(')', 1)[1].split()[0] in ('Z', 'X')
    except FileNotFoundError:
        return True


@pytest.mark.parametrize('scale', [0.8, 1.0])
@pytest.mark.parametrize('offsets', [(0.3, -0.2, 0.25, -0.2, 0.3), (-0.4, 0.3, -0.3, 0.5, -0.6)])
def test_the_worker_plans_what_the_controller_plans_in_process(planners, scale, offsets):
    q0, p, Q = goal(offsets)
    qd = np.full(8, 0.01)
    ctl = controller(scale)
    planner = planners(ctl)
    planner.submit('job', p, Q, q0, qd)
    job, plan, error = take_when_done(planner)
    assert job == 'job' and error is None and planner.ready
    ref = ctl.plan_goal(p, Q, q0, qd)
    assert plan.verdict == ref.verdict and plan.accepted
    np.testing.assert_allclose(plan.q_star, ref.q_star, rtol=0, atol=1e-12)
    assert (plan.delta is None) == (ref.delta is None)
    if ref.delta is not None:
        np.testing.assert_allclose(plan.delta, ref.delta, rtol=0, atol=1e-12)
    assert plan.path_ok == ref.path_ok and plan.feasible == ref.feasible
    assert plan.message == ref.message
    assert plan.path_min_eigenvalue == pytest.approx(ref.path_min_eigenvalue, rel=1e-12)


def test_model_fingerprint_tells_inertia_scales_apart():
    assert fingerprint(RobotModel(inertia_scale=0.8)) == fingerprint(RobotModel(inertia_scale=0.8))
    assert fingerprint(RobotModel(inertia_scale=0.8)) != fingerprint(RobotModel())


def test_a_worker_with_another_model_is_not_used(planners, monkeypatch):
    """The worker's model fingerprint must be the controller's; if not, no plan is used."""
    from ptc_controller.node import goal_planner
    monkeypatch.setattr(goal_planner, 'fingerprint', lambda model: 'another model')
    q0, p, Q = goal()
    said = []
    planner = planners(controller(), report=said.append)
    pid = planner.pid
    planner.submit('a', p, Q, q0, np.zeros(8))
    job, plan, error = take_when_done(planner)
    assert job == 'a' and plan is None and 'differs' in str(error) and said == [planner.broken]
    assert planner.pid is None and not planner.ready
    wait_for(lambda: gone(pid), what='the worker ended')


def test_latest_goal_wins_and_superseded_results_are_dropped(planners):
    q0, p, Q = goal()
    planner = planners(controller())
    planner.submit('a', *UNREACHABLE, q0, np.zeros(8))     # sent to the worker
    planner.submit('b', *UNREACHABLE, q0, np.zeros(8))     # queued while 'a' is planned ...
    planner.submit('c', p, Q, q0, np.zeros(8))             # ... and replaced by 'c'
    assert planner.pending
    job, plan, error = take_when_done(planner)
    assert job == 'c' and error is None and plan.accepted
    assert planner.answers == 2                  # 'a' (dropped) and 'c'; 'b' was never sent
    assert planner.take() is None and not planner.pending
    planner.submit('d', p, Q, q0, np.zeros(8))
    planner.cancel()                             # e.g. a simulator restart
    assert planner.wait_idle(TIMEOUT)
    assert planner.take() is None and not planner.pending and planner.answers == 3


def test_take_never_blocks_while_the_worker_plans(planners):
    q0, p, Q = goal()
    planner = planners(controller())
    planner.submit('a', p, Q, q0, np.zeros(8))
    polls = 0
    while (done := planner.take()) is None:     # returns at once each time, until the answer
        polls += 1
    assert done[0] == 'a' and polls > 1


def test_a_killed_worker_rejects_its_goal_is_reported_and_restarted_once(planners):
    q0, p, Q = goal()
    said = []
    planner = planners(controller(), report=said.append)
    first = planner.pid
    planner.submit('a', p, Q, q0, np.zeros(8))
    os.kill(first, signal.SIGKILL)
    job, plan, error = take_when_done(planner)
    assert job == 'a' and plan is None and isinstance(error, PlannerFailure)
    assert f'goal planner process (pid {first}) died' in str(error)   # (its exit status:
    # 'killed by signal 9 (SIGKILL)' once reaped; right after the pipe closed it may not be)
    assert len(said) == 1 and 'restarted' in said[0] and planner.failures == 1
    assert planner.pid not in (None, first) and planner.broken is None
    planner.submit('b', p, Q, q0, np.zeros(8))    # the restarted worker plans the next goal
    job, plan, error = take_when_done(planner)
    assert job == 'b' and error is None and plan.accepted
    os.kill(planner.pid, signal.SIGKILL)          # it delivered a plan: restarted once more
    wait_for(lambda: planner.take() is None and planner.failures == 2, what='the death seen')
    assert planner.broken is None and planner.pid is not None


def test_a_worker_dying_twice_in_a_row_is_not_restarted_again(planners):
    q0, p, Q = goal()
    said = []
    planner = planners(controller(), report=said.append)
    os.kill(planner.pid, signal.SIGKILL)
    wait_for(lambda: planner.take() is None and planner.failures == 1, what='the first death')
    second = planner.pid
    os.kill(second, signal.SIGKILL)               # before it delivered any plan
    wait_for(lambda: planner.take() is None and planner.failures == 2, what='the second death')
    assert planner.pid is None and 'not restarted again' in planner.broken
    planner.submit('a', p, Q, q0, np.zeros(8))    # every later goal: rejected with the reason
    job, plan, error = planner.take()
    assert job == 'a' and plan is None and 'not restarted again' in str(error)
    assert gone(second) and said[-1] == planner.broken      # said, not throttled away


def test_close_ends_the_worker_by_its_pid(planners):
    planner = planners(controller())
    pid = planner.pid
    wait_for(lambda: planner.take() is None and planner.ready, what='the worker ready')
    planner.close()
    assert planner.pid is None and gone(pid)


PARENT = """
import sys, time
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.model import RobotModel
from ptc_controller.node.goal_planner import ProcessGoalPlanner
from ptc_controller.node.settings import load_settings
planner = ProcessGoalPlanner(PredefinedTimeController(RobotModel(), load_settings().gains,
                                                      reach='goal_aware'))
print(planner.pid, flush=True)
while not planner.ready:
    planner.take()
    time.sleep(0.01)
print('ready', flush=True)
sys.stdin.read()
"""


def test_the_worker_dies_with_its_parent():
    """A node killed by SIGKILL (no close()): its worker sees its pipe close and exits."""
    import ptc_controller   # the package under test: the parent runs the same one
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [os.path.dirname(os.path.dirname(ptc_controller.__file__)),
         os.environ.get('PYTHONPATH', '')]))
    parent = subprocess.Popen([sys.executable, '-c', PARENT], env=env, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        assert parent.stdout.readline().strip() == 'ready'
        assert not gone(worker)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(TIMEOUT)
        wait_for(lambda: gone(worker), what='the orphaned worker to exit')
    finally:
        if parent.poll() is None:
            os.kill(parent.pid, signal.SIGKILL)
            parent.wait()
        parent.stdin.close()
        parent.stdout.close()


def test_the_node_rejects_the_goal_of_a_killed_worker_and_plans_the_next(planners):
    """ControllerNode with the process planner: the worker killed by its pid while planning."""
    from test_goal_aware_node import make_node
    q0, p, Q = goal()
    ctl, fake = make_node(planner='process')
    try:
        t = [0.0]

        def tick():
            t[0] += 0.002
            on_state(ctl, joint_state(t[0], q0))

        tick()
        ctl.on_goal(goal_msg(p, Q))
        tick()                                        # submitted
        killed = ctl.planner.pid
        os.kill(killed, signal.SIGKILL)
        wait_for(lambda: (tick(), not ctl.planner.pending)[1], what='the failure taken')
        text = fake.logger.text()
        assert 'rejected: the goal planner failed' in text and f'pid {killed}' in text
        assert 'restarted it' in text and not ctl.controller.window
        ctl.on_goal(goal_msg(p, Q))
        tick()
        wait_for(lambda: (tick(), not ctl.planner.pending)[1], what='the next plan taken')
        assert ctl.controller.window and ctl.controller.goal_plan.accepted
        assert fake.pubs['/ptc/goal_configuration'].count == 1
    finally:
        ctl.planner.close()
