"""``ptc controller --reach goal_aware`` in-process (issue 13): goals planned off the control
path (node/goal_planner.py), q* on /ptc/goal_configuration, unreachable goals rejected by IK.

The real ControllerNode on a FakeNode (test/support.py); states are fed by hand at a fixed
configuration (no simulator): what is checked is the node's sequencing, not the reach. Each
node test runs with both planners (``planner``: the worker process, the default, and the
thread fallback); the process planner's own behaviour: test_goal_planner.py."""
import time

import numpy as np
import pytest
from support import (DT, FakeNode, commands, goal_msg, joint_state, one_line_per_kind,
                     on_state, robot_model)

from ptc_controller.core import cases
from ptc_controller.core.rotations import matrix_from_quaternion, quaternion_from_matrix
from ptc_controller.core.robot import JOINT_NAMES

GOAL_CONFIGURATION = '/ptc/goal_configuration'
UNREACHABLE = ((0.5, 0.0, 0.70), (0.0, 1.0, 0.0, 0.0))   # (w, x, y, z): known to IK


_MADE = []   # the nodes a test made: their planners (worker processes) closed after it


@pytest.fixture(params=('process', 'thread'))
def planner(request):
    return request.param


@pytest.fixture(autouse=True)
def close_planners():
    yield
    while _MADE:
        node = _MADE.pop()
        if node.planner is not None:
            node.planner.close()


def make_node(reach='goal_aware', planner='process', t_s=None, infeasible='keep'):
    from ptc_controller.core.controller import PredefinedTimeController
    from ptc_controller.core.model import RobotModel
    from ptc_controller.node import controller_node as ctl_node
    from ptc_controller.node import settings as node_settings
    settings = node_settings.load_settings(t_s=t_s, infeasible=infeasible)
    controller = PredefinedTimeController(RobotModel(), settings.gains, reach=reach,
                                          infeasible=settings.infeasible)
    fake = FakeNode()
    node = ctl_node.ControllerNode(fake, controller, settings, fast_io='cdr', planner=planner)
    _MADE.append(node)
    return one_line_per_kind(node), fake


class Feeder:
    """States at a fixed configuration, one tick (DT) apart; each on_state timed."""

    def __init__(self, ctl, q):
        self.ctl, self.q, self.t, self.walls = ctl, np.asarray(q, float), 0.0, []

    def tick(self):
        self.t += DT
        w0 = time.perf_counter()
        on_state(self.ctl, joint_state(self.t, self.q))
        self.walls.append(time.perf_counter() - w0)
        return self.t

    def until_planned(self, timeout=30.0):
        """Tick while the planner works, up to and with the tick that takes its result;
        (ticks fed meanwhile, commands published meanwhile)."""
        fake, n0, ticks = self.ctl.node, len(commands(self.ctl.node)), 0
        deadline = time.monotonic() + timeout
        while self.ctl.planner.pending and time.monotonic() < deadline:
            self.tick()
            ticks += 1
        assert not self.ctl.planner.pending, 'planner did not finish'
        return ticks, len(commands(fake)) - n0


@pytest.fixture
def reachable_goal():
    q0 = cases.start(1)[0]
    q_goal = np.array(q0, float)
    q_goal[3:8] += (0.3, -0.2, 0.25, -0.2, 0.3)          # arm moved, well inside its limits
    m = robot_model()
    p, R = m.ee_pose(q_goal)
    return q0, np.asarray(p, float), quaternion_from_matrix(R)


def fk_residual(q, p, Q):
    pe, Re = robot_model().ee_pose(np.asarray(q, float))
    return max(float(np.linalg.norm(np.asarray(pe) - p)),
               float(np.linalg.norm(np.asarray(Re) - matrix_from_quaternion(Q))))


def test_paper_reach_has_no_planner_and_no_goal_configuration_topic():
    ctl, fake = make_node(reach='paper')
    assert ctl.planner is None and GOAL_CONFIGURATION not in fake.pubs


def test_cli_reach_option_and_the_default_from_controller_yaml():
    # deferred: the settings read the installed controller.yaml (as the node does)
    from ptc_controller.node.controller_cli import build_controller, parse_args
    assert parse_args([])[0].reach is None          # None: controller.yaml decides
    settings, ctl = build_controller(parse_args([])[0])
    assert settings.reach == 'goal_aware' and ctl.reach == 'goal_aware'
    settings, ctl = build_controller(parse_args(['--reach', 'paper'])[0])
    assert settings.reach == 'paper' and ctl.reach == 'paper'
    with pytest.raises(SystemExit):
        parse_args(['--reach', 'bogus'])


def test_goal_configuration_topic_in_the_table():
    from ptc_msgs_py import recorder, topics
    t = topics.BY_NAME[GOAL_CONFIGURATION]
    assert t.type == 'sensor_msgs/msg/JointState' and t.transient_local
    assert (t.relative, t.type) in [(r.name, r.type) for r in recorder.resolve_topics(None)]
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    qos = topics.qos(t)
    assert qos.depth == 1 and qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.reliability == ReliabilityPolicy.RELIABLE


def test_reachable_goal_is_planned_off_the_loop_then_started(reachable_goal, planner):
    q0, p, Q = reachable_goal
    ctl, fake = make_node(planner=planner)
    feed = Feeder(ctl, q0)
    for _ in range(5):
        feed.tick()
    assert not ctl.controller.window
    ctl.on_goal(goal_msg(p, Q))
    t_seen = feed.tick()                                 # hands the goal to the planner
    assert ctl.planner.pending and not ctl.controller.window
    ticks, sent = feed.until_planned()
    # the loop never waited: every state fed while planning was answered with a command
    # (timing is measured by `ptc bench perf --sections planner`, not asserted here)
    assert ticks >= 2 and sent == ticks, (ticks, sent)
    plan_s = ctl.controller.goal_plan.wall_s
    print(f'{planner}: planned in {plan_s * 1e3:.1f} ms over {ticks} ticks; worst on_state '
          f'meanwhile {max(feed.walls[6:]) * 1e3:.2f} ms')
    t_i = feed.t                                         # the tick that took the plan
    assert t_i > t_seen and ctl.controller.window and ctl.controller.t_i == pytest.approx(t_i)
    msgs = fake.pubs[GOAL_CONFIGURATION].msgs
    assert len(msgs) == 1
    msg = msgs[0]
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    assert stamp == pytest.approx(t_i, abs=1e-9)
    assert tuple(msg.name) == tuple(JOINT_NAMES) and len(msg.position) == 8
    np.testing.assert_allclose(msg.position, ctl.controller.goal_plan.q_star)
    assert fk_residual(msg.position, p, Q) < 1e-6
    assert fake.pubs['/ptc/goal'].count == 1
    assert 'goal accepted' in fake.logger.text()
    for _ in range(5):                                   # tracking: one command per state
        feed.tick()
    assert len(commands(fake)) == len(feed.walls)
    ctl.planner.close()


def test_unreachable_goal_rejected_by_ik_previous_goal_kept(reachable_goal, planner):
    q0, p, Q = reachable_goal
    ctl, fake = make_node(planner=planner)
    feed = Feeder(ctl, q0)
    feed.tick()
    ctl.on_goal(goal_msg(p, Q))
    feed.tick()
    feed.until_planned()
    t_i, plan = ctl.controller.t_i, ctl.controller.goal_plan
    assert ctl.controller.window
    ctl.on_goal(goal_msg(*UNREACHABLE))
    feed.tick()
    assert ctl.planner.pending
    ticks, sent = feed.until_planned()
    assert sent == ticks                                 # never blocked
    for _ in range(3):
        feed.tick()
    text = fake.logger.text()
    assert fake.logger.count('no configuration with every arm joint inside its hard limits') == 1
    assert 'keeping the previous goal' in text
    assert ctl.controller.window and ctl.controller.t_i == t_i
    assert ctl.controller.goal_plan is plan
    assert fake.pubs[GOAL_CONFIGURATION].count == 1 and fake.pubs['/ptc/goal'].count == 1
    assert len(commands(fake)) == len(feed.walls)
    ctl.planner.close()


def test_newer_goal_supersedes_one_being_planned(reachable_goal, planner):
    q0, p, Q = reachable_goal
    ctl, fake = make_node(planner=planner)
    feed = Feeder(ctl, q0)
    feed.tick()
    ctl.on_goal(goal_msg(*UNREACHABLE))
    feed.tick()                                          # being planned
    ctl.on_goal(goal_msg(p, Q))
    feed.tick()                                          # supersedes it
    feed.until_planned()
    ctl.planner.wait_idle()
    for _ in range(3):
        feed.tick()
    assert 'no configuration' not in fake.logger.text()  # the superseded result is dropped
    assert fake.pubs[GOAL_CONFIGURATION].count == 1
    assert fk_residual(fake.pubs[GOAL_CONFIGURATION].msgs[0].position, p, Q) < 1e-6
    ctl.planner.close()


@pytest.mark.parametrize('policy', ('keep', 'stretch'))
def test_infeasible_goal_said_at_acceptance_and_stretched_on_request(policy):
    """Table 1's goal from case 3's start at t_s = 1 s needs ~1.04 s at the rated speed:
    accepted with that said (both policies); 'stretch' announces and uses the longer window."""
    from ptc_msgs_py import goal_status
    ctl, fake = make_node(t_s=1.0, infeasible=policy)
    assert ctl.settings.infeasible == policy
    feed = Feeder(ctl, cases.start(3)[0])
    feed.tick()
    ctl.on_goal(goal_msg(*cases.goal()))
    feed.tick()
    feed.until_planned(timeout=120.0)
    plan = ctl.controller.goal_plan
    assert not plan.feasible and 1.0 < plan.feasibility.shortest_t_s < 1.1
    status = goal_status.parse(fake.pubs['/ptc/goal_status'].msgs[-1])
    window = status['t_f'] - status['t_i']
    assert status['t_i'] == pytest.approx(feed.t) and ctl.controller.t_f == status['t_f']
    text = fake.logger.text()
    assert 'infeasible within t_s' in text and 'shortest feasible t_s 1.0' in text
    if policy == 'keep':
        assert window == pytest.approx(1.0) and 'window stretched' not in text
    else:
        assert window == pytest.approx(plan.feasibility.shortest_t_s / 0.9)
        assert 'window stretched from t_s = 1 s to 1.1' in text
        assert 'window stretched' in status['message']
