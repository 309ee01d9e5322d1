"""Property-based (hypothesis): random and malformed input never escapes as an exception
and never becomes a non-finite or over-ceiling torque.

The ceiling is what the simulator would reject: 10x the actuator limit (interface.md).
Decision (README "Safety and bad input"): the controller may command up to that ceiling;
between the limit and the ceiling the simulator clamps and counts (its actuator model);
beyond it, or non-finite, the controller withholds the command and drops to holding.
"""
import math

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from hypothesis import HealthCheck, assume, given, settings, strategies as st
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from support import joint_state
from support import make_controller_node, on_state
from test_robustness import CEILING, LIMIT

from ptc_controller.core import cases

from ptc_controller.core import gains as params
from ptc_controller.node import settings as node_settings
from ptc_controller.core.robot import JOINT_NAMES
from ptc_msgs_py.fastpath import MESSAGE_PATHS
from ptc_msgs_py.conversions import (QUATERNION_NORM_TOLERANCE, JointStateReader,
                                     command_from_msg, goal_from_msg)

# absurd-but-finite inputs overflow inside numpy on purpose: the outcome is what is tested
pytestmark = pytest.mark.filterwarnings('ignore::RuntimeWarning')
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                      HealthCheck.data_too_large])
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
big_float = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False)
names_pool = st.sampled_from(list(JOINT_NAMES) + ['wheel_fl', 'gripper', '', 'base_x '])
stamps = st.tuples(st.integers(-2**31, 2**31 - 100), st.integers(0, 2**32 - 1))


def set_stamp(stamp, sec_nsec):
    stamp.sec, stamp.nanosec = sec_nsec


@st.composite
def joint_states(draw, t=None):
    """Anything a publisher could send on /joint_states, or (half the time) a plausible
    state near a real configuration with a stamp near ``t``."""
    msg = JointState()
    if t is not None and draw(st.booleans()):
        q = cases.start(draw(st.sampled_from([1, 2, 3])))[0]
        q = q + np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=8, max_size=8)))
        qd = draw(st.lists(st.floats(-3.0, 3.0), min_size=8, max_size=8))
        order = draw(st.permutations(list(range(8))))
        msg.name = [JOINT_NAMES[i] for i in order]
        msg.position = [float(q[i]) for i in order]
        msg.velocity = [float(qd[i]) for i in order]
        dt = draw(st.sampled_from([0.0, 0.002, 0.002, 0.002, 0.004, -0.002, 0.05, -5.0]))
        ns = max(int(round((t + dt) * 1e9)), 0)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        return msg
    if draw(st.booleans()):
        names = list(JOINT_NAMES) + draw(st.lists(names_pool, max_size=2))
    else:
        names = draw(st.lists(names_pool, max_size=10))
    msg.name = names
    n = len(names) + draw(st.sampled_from([0, 0, 0, -1, 1]))
    msg.position = draw(st.lists(st.one_of(any_float, big_float), min_size=max(n, 0),
                                 max_size=max(n, 0)))
    m = len(names) + draw(st.sampled_from([0, 0, -1]))
    msg.velocity = draw(st.lists(st.one_of(any_float, big_float), min_size=max(m, 0),
                                 max_size=max(m, 0)))
    set_stamp(msg.header.stamp, draw(stamps))
    return msg


@st.composite
def goals(draw):
    msg = PoseStamped()
    msg.header.frame_id = draw(st.sampled_from(['world', '', 'map', 'World', 'base_link']))
    p, o = msg.pose.position, msg.pose.orientation
    if draw(st.booleans()):  # mostly sane: reachable-ish, unit-ish quaternion
        p.x, p.y = draw(st.floats(-3, 3)), draw(st.floats(-3, 3))
        p.z = draw(st.floats(-0.5, 1.0))
        quat = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
        quat = quat / max(np.linalg.norm(quat), 1e-3) * draw(st.floats(0.9, 1.1))
        o.w, o.x, o.y, o.z = (float(v) for v in quat)
    else:
        p.x, p.y, p.z = (draw(st.one_of(any_float, big_float)) for _ in range(3))
        o.w, o.x, o.y, o.z = (draw(st.one_of(any_float, big_float)) for _ in range(4))
    set_stamp(msg.header.stamp, draw(stamps))
    return msg


# ------------------------------------------------------------------ the pure validators
# Each validator is judged against an oracle written from the README's rules, in the
# validator's order of checks: a message is accepted exactly when the oracle finds no
# problem (so a validator rejecting everything fails), accepted values are the message's
# own (finite, in the controller's joint order, quaternion normalised), and a rejection
# carries the kind of the first problem the oracle finds.

def expected_state_problem(msg):
    names = list(msg.name)
    if len(msg.position) != len(names) or len(msg.velocity) != len(names):
        return 'lengths', 'arrays disagree'
    if any(j not in names for j in JOINT_NAMES):
        return 'names', 'lacks joints'
    if len(set(names)) != len(names):
        return 'names', 'duplicate'
    idx = [names.index(j) for j in JOINT_NAMES]
    values = [msg.position[i] for i in idx] + [msg.velocity[i] for i in idx]
    if not all(math.isfinite(v) for v in values):
        return 'nonfinite', 'non-finite'
    return None


@st.composite
def valid_joint_states(draw):
    """Well-formed /joint_states: every controller joint once, in any order, among up to two
    extra joints (whose values may be anything), finite values, any stamp."""
    extra = draw(st.lists(st.sampled_from(['wheel_fl', 'gripper', 'base_x ', 'x']),
                          max_size=2, unique=True))
    names = draw(st.permutations(list(JOINT_NAMES) + extra))
    finite = st.floats(-1e6, 1e6)
    msg = JointState()
    msg.name = names
    msg.position = [draw(any_float if n in extra else finite) for n in names]
    msg.velocity = [draw(any_float if n in extra else finite) for n in names]
    set_stamp(msg.header.stamp, draw(stamps))
    return msg


def check_state_verdict(reader, msg):
    expected = expected_state_problem(msg)
    try:
        t, q, qd = reader.read(msg)
    except ValueError as exc:
        assert expected is not None, f'valid state rejected: {exc}'
        kind, words = expected
        assert getattr(exc, 'kind', None) == kind and words in str(exc), (expected, exc)
        return False
    assert expected is None, f'accepted a state with {expected}'
    names = list(msg.name)
    assert q.dtype == qd.dtype == np.float64 and q.shape == qd.shape == (8,)
    assert q.tolist() == [msg.position[names.index(j)] for j in JOINT_NAMES]
    assert qd.tolist() == [msg.velocity[names.index(j)] for j in JOINT_NAMES]
    assert np.isfinite(q).all() and np.isfinite(qd).all()
    assert t == msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    return True


@settings(max_examples=300, **SETTINGS)
@given(joint_states())
def test_reader_verdict_matches_the_rules(msg):
    check_state_verdict(JointStateReader(JOINT_NAMES), msg)


@settings(max_examples=200, **SETTINGS)
@given(st.lists(st.one_of(valid_joint_states(), joint_states()), min_size=1, max_size=6))
def test_reader_accepts_every_valid_state_in_any_sequence(msgs):
    """One reader for a whole stream (it caches the name order of the last state): a valid
    state is accepted with its own values whatever came before."""
    reader = JointStateReader(JOINT_NAMES)
    for msg in msgs:
        check_state_verdict(reader, msg)


@settings(max_examples=100, **SETTINGS)
@given(valid_joint_states())
def test_valid_state_is_accepted(msg):
    assert check_state_verdict(JointStateReader(JOINT_NAMES), msg)


def expected_goal_problem(msg):
    if msg.header.frame_id not in ('', 'world'):
        return 'frame'
    p, o = msg.pose.position, msg.pose.orientation
    values = [p.x, p.y, p.z, o.w, o.x, o.y, o.z]
    if not all(math.isfinite(v) for v in values):
        return 'nonfinite'
    norm = math.hypot(o.w, o.x, o.y, o.z)                 # (no overflow for huge values)
    if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
        return 'quaternion'
    return None


@st.composite
def valid_goals(draw):
    msg = PoseStamped()
    msg.header.frame_id = draw(st.sampled_from(['world', '']))
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (draw(st.floats(-1e6, 1e6)) for _ in range(3))
    quat = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
    assume(np.linalg.norm(quat) > 1e-3)
    quat = quat / np.linalg.norm(quat) * draw(st.floats(1 - 0.049, 1 + 0.049))
    o.w, o.x, o.y, o.z = (float(v) for v in quat)
    set_stamp(msg.header.stamp, draw(stamps))
    return msg


def check_goal_verdict(msg):
    expected = expected_goal_problem(msg)
    try:
        p, quat = goal_from_msg(msg)
    except ValueError as exc:
        assert expected is not None, f'valid goal rejected: {exc}'
        assert getattr(exc, 'kind', None) == expected, (expected, exc)
        return False
    assert expected is None, f'accepted a goal with problem {expected}'
    pm, o = msg.pose.position, msg.pose.orientation
    assert p.tolist() == [pm.x, pm.y, pm.z]
    raw = np.array([o.w, o.x, o.y, o.z])
    np.testing.assert_allclose(quat, raw / np.linalg.norm(raw), rtol=0, atol=1e-15)
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-12)
    return True


@settings(max_examples=300, **SETTINGS)
@given(goals())
def test_goal_verdict_matches_the_rules(msg):
    check_goal_verdict(msg)


@settings(max_examples=100, **SETTINGS)
@given(valid_goals())
def test_valid_goal_is_accepted_and_normalised(msg):
    assert check_goal_verdict(msg)


def expected_command_problem(data):
    if len(data) != 9:
        return 'size'
    if not all(math.isfinite(v) for v in data):
        return 'nonfinite'
    if any(abs(v) > CEILING for v in data):
        return 'huge'
    return None


@settings(max_examples=300, **SETTINGS)
@given(st.one_of(st.lists(st.one_of(any_float, big_float, st.floats(-250.0, 250.0)),
                          max_size=12),
                 st.lists(st.floats(-CEILING, CEILING), min_size=9, max_size=9)))
def test_command_is_clamped_or_rejected_whole(data):
    expected = expected_command_problem(data)
    try:
        tau, clamped = command_from_msg(Float64MultiArray(data=data), LIMIT)
    except ValueError as exc:
        assert expected is not None, f'valid command rejected: {exc}'
        assert getattr(exc, 'kind', None) == expected, (expected, exc)
        return
    assert expected is None, f'accepted a command with problem {expected}'
    a = np.asarray(data)
    assert tau.shape == (9,) and np.isfinite(tau).all() and np.abs(tau).max() <= LIMIT
    np.testing.assert_array_equal(clamped, np.abs(a) > LIMIT)
    np.testing.assert_array_equal(tau[~clamped], a[~clamped])
    np.testing.assert_array_equal(tau[clamped], np.sign(a[clamped]) * LIMIT)


# ------------------------------------------------------------------ the controller node
NODE = {}


def controller_node(messages):
    """One node per message path and test session (model loading is the slow part); reset
    between examples."""
    if messages not in NODE:
        NODE[messages] = make_controller_node(messages=messages)
    ctl, fake = NODE[messages]
    ctl.controller.hold()
    ctl.last_t = ctl.clock_t = ctl.last_wall = ctl.pending_goal = None
    for pub in fake.pubs.values():
        pub.data.clear()
    fake.logger.lines.clear()
    return ctl, fake


@st.composite
def event_streams(draw):
    """A stream of /joint_states, /goal_pose and /clock messages as callbacks get them."""
    t, events = 1.0, []
    for _ in range(draw(st.integers(1, 25))):
        kind = draw(st.sampled_from(['state', 'state', 'state', 'goal', 'clock']))
        if kind == 'state':
            events.append(('state', draw(joint_states(t))))
            t += 0.002
        elif kind == 'goal':
            events.append(('goal', draw(goals())))
        else:
            msg = Clock()
            if draw(st.booleans()):
                ns = int(round((t + draw(st.sampled_from([0.0, 0.002, 0.03, -1.0]))) * 1e9))
                msg.clock.sec, msg.clock.nanosec = divmod(max(ns, 0), 1_000_000_000)
            else:
                set_stamp(msg.clock, draw(stamps))
            events.append(('clock', msg))
    return events


@pytest.mark.parametrize('messages', MESSAGE_PATHS)
@settings(max_examples=150, **SETTINGS)
@given(events=event_streams())
def test_controller_callbacks_never_raise_never_publish_bad_torque(messages, events):
    """...and the node recovers: sane states after the stream are answered again. On the CDR
    path the states arrive as raw bytes, so the bytes parser sees every malformed state."""
    ctl, fake = controller_node(messages)
    callbacks = {'state': lambda msg: on_state(ctl, msg), 'goal': ctl.on_goal,
                 'clock': ctl.on_clock}
    states = 0
    for kind, msg in events:
        callbacks[kind](msg)                       # an exception here fails the property
        states += kind == 'state'
    published = fake.pubs['/effort_controller/commands'].data
    assert len(published) <= states
    for tau in published:
        assert tau.shape == (9,) and np.isfinite(tau).all() and np.abs(tau).max() <= CEILING
    t = max(ctl.last_t or 0.0, ctl.clock_t or 0.0, 0.0) + 0.002
    q0 = cases.start(1)[0]
    answered = []
    for k in range(5):
        n = len(published)
        on_state(ctl, joint_state(t + 0.002 * k, q0))
        answered.append(len(published) > n)
    assert all(answered[2:]), (answered, fake.logger.text()[-600:])
    assert np.isfinite(published[-1]).all() and np.abs(published[-1]).max() <= CEILING


# ------------------------------------------------------------------ parameter files
yaml_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), any_float,
              st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=7),
                            st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=12)


CONTROLLER_KEYS = ['controller', 'gains', 't_s', 'model_scale', 'topics', 'joint_names',
                   'actuator_names', 'k1']
GAIN_KEYS = ['k_fr', 'k1', 'k2', 'kp_limit', 'buffer_fraction', 'tbg_degree',
             'posture_reference', 'name']


def load_fuzzed(tmp_path_factory, controller, gains):
    d = tmp_path_factory.mktemp('params')
    base = yaml.safe_load(open(params.paths.config_path('controller.yaml')))
    base = base['ptc_controller']['ros__parameters']
    g = d / 'gains_fuzz.yaml'
    g.write_text(yaml.safe_dump(gains))
    data = {**base, 'gains': str(g), **controller}
    (d / 'controller.yaml').write_text(yaml.safe_dump({'ptc_controller':
                                                       {'ros__parameters': data}}))
    return node_settings.load_settings(params_file=d / 'controller.yaml')


def check_settings(s):
    assert s.gains.t_s > 0 and s.model_scale > 0
    for k in s.gains.k1 + s.gains.k2 + s.gains.k_fr:
        assert math.isfinite(k) and k >= 0
    assert s.joint_names == JOINT_NAMES and s.controller in ('stc', 'pd')


@settings(max_examples=200, **SETTINGS)
@given(st.dictionaries(st.sampled_from(CONTROLLER_KEYS), yaml_values, max_size=4),
       st.dictionaries(st.sampled_from(GAIN_KEYS), yaml_values, max_size=4))
def test_bad_parameter_files_raise_value_error_only(tmp_path_factory, controller, gains):
    """Whatever the YAML holds, load_settings returns valid Settings or raises ValueError
    (which `ptc controller` turns into 'refusing to start', exit 2) whose text names one of
    the keys that were changed (or the gain file, when its content is not a mapping)."""
    try:
        s = load_fuzzed(tmp_path_factory, controller, gains)
    except ValueError as exc:
        text = str(exc)
        assert any(k in text for k in list(controller) + list(gains)) or 'gains_fuzz' in text, (
            controller, gains, text)
        return
    check_settings(s)


positive = st.floats(1e-3, 1e3)


@settings(max_examples=40, **SETTINGS)
@given(st.fixed_dictionaries({}, optional={'controller': st.sampled_from(['stc', 'pd']),
                                           't_s': st.floats(0.1, 60.0),
                                           'model_scale': st.floats(0.05, 5.0)}),
       st.fixed_dictionaries({}, optional={
           'k_fr': positive, 'k2': positive, 'kp_limit': positive,
           'k1': st.one_of(positive, st.lists(positive, min_size=6, max_size=6)),
           'tbg_degree': st.sampled_from([5, 7, 15]), 'buffer_fraction': st.floats(0.01, 0.49)}))
def test_valid_parameter_files_are_accepted_as_written(tmp_path_factory, controller, gains):
    """The accepted side: any valid combination loads, and the values are the file's."""
    s = load_fuzzed(tmp_path_factory, controller, gains)
    check_settings(s)
    assert s.controller == controller.get('controller', 'stc')
    assert s.model_scale == controller.get('model_scale', 1.0)
    assert s.gains.t_s == controller.get('t_s', 4.0)
    k1 = gains.get('k1', 8.0)
    assert s.gains.k1 == (tuple(k1) if isinstance(k1, list) else (k1,) * 6)
    assert s.gains.k2 == (gains.get('k2', 6.0),) * 6
    assert s.gains.k_fr == (gains.get('k_fr', 30.0),) * 6
    for key in ('kp_limit', 'tbg_degree', 'buffer_fraction'):
        if key in gains:
            assert getattr(s.gains, key) == gains[key], key
