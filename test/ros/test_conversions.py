"""Validation of incoming messages: bad input raises ValueError naming what is wrong."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ptc_msgs_py.conversions import (JointStateReader, command_from_msg, fill_pose,
                                     goal_from_msg, named_vector, sec_to_stamp, stamp_to_sec)

from support import JOINT_NAMES as JOINTS


def state(names=JOINTS, position=None, velocity=None, t=1.25):
    msg = JointState()
    msg.name = list(names)
    n = len(names)
    msg.position = [float(i) for i in range(n)] if position is None else position
    msg.velocity = [0.1 * i for i in range(n)] if velocity is None else velocity
    sec_to_stamp(t, msg.header.stamp)
    return msg


def test_reader_reorders_and_keeps_extra_names():
    names = list(reversed(JOINTS)) + ['gripper_finger']
    msg = state(names=names)
    t, q, qd = JointStateReader(JOINTS).read(msg)
    assert t == pytest.approx(1.25)
    expected = [float(names.index(j)) for j in JOINTS]
    np.testing.assert_array_equal(q, expected)
    np.testing.assert_allclose(qd, 0.1 * np.array(expected))


@pytest.mark.parametrize('mutate, words', [
    (lambda m: (setattr(m, 'name', list(JOINTS[:-1]) + ['wheel']),), 'lacks joints'),
    (lambda m: setattr(m, 'position', [0.0] * 7), 'arrays disagree'),
    (lambda m: setattr(m, 'velocity', [0.0] * 9), 'arrays disagree'),
    (lambda m: m.position.__setitem__(4, math.nan), 'non-finite'),
    (lambda m: m.velocity.__setitem__(0, math.inf), 'non-finite'),
    (lambda m: setattr(m, 'name', list(JOINTS[:-1]) + ['base_x']), 'lacks joints'),
    # every joint there, one twice (a duplicate, not a missing joint)
    (lambda m: (setattr(m, 'name', list(JOINTS) + ['arm_joint_2']), m.position.append(0.0),
                m.velocity.append(0.0)), 'duplicate joint names'),
    (lambda m: (setattr(m, 'name', ['base_x'] + list(JOINTS)), m.position.append(0.0),
                m.velocity.append(0.0)), 'duplicate joint names'),
])
def test_reader_rejects_bad_states(mutate, words):
    msg = state()
    msg.position, msg.velocity = list(msg.position), list(msg.velocity)
    mutate(msg)
    with pytest.raises(ValueError, match=words):
        JointStateReader(JOINTS).read(msg)


def goal(p=(1.0, 2.0, 0.3), q=(0.7071, 0.0, 0.7071, 0.0), frame='world'):
    return fill_pose(PoseStamped(), 0.0, p, q, frame=frame)


def test_goal_is_normalised_within_tolerance():
    p, q = goal_from_msg(goal(q=(0.7071, 0.0, 0.7071, 0.0)))
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(p, [1.0, 2.0, 0.3])
    _, q = goal_from_msg(goal(q=(1.03, 0.0, 0.0, 0.0), frame=''))
    np.testing.assert_allclose(q, [1, 0, 0, 0])


@pytest.mark.parametrize('kwargs, words', [
    (dict(q=(0.0, 0.0, 0.0, 0.0)), 'norm'),
    (dict(q=(2.0, 0.0, 0.0, 0.0)), 'norm'),
    (dict(q=(math.nan, 0.0, 0.0, 1.0)), 'non-finite'),
    (dict(p=(math.inf, 0.0, 0.0)), 'non-finite'),
    (dict(frame='map'), 'frame_id'),
])
def test_goal_rejections(kwargs, words):
    with pytest.raises(ValueError, match=words):
        goal_from_msg(goal(**kwargs))


def command(values):
    return Float64MultiArray(data=[float(v) for v in values])


def test_command_clamps_between_limit_and_ten_times():
    tau, clamped = command_from_msg(command([25.0, -30.0] + [1.0] * 7), 20.0)
    np.testing.assert_array_equal(tau[:2], [20.0, -20.0])
    assert clamped.tolist() == [True, True] + [False] * 7


@pytest.mark.parametrize('values, words', [
    ([1.0] * 8, 'expected 9'),
    ([1.0] * 10, 'expected 9'),
    ([math.nan] + [0.0] * 8, 'non-finite'),
    ([0.0] * 8 + [201.0], '10x'),
])
def test_command_rejections(values, words):
    with pytest.raises(ValueError, match=words):
        command_from_msg(command(values), 20.0)


def test_stamp_round_trip_and_named_vector():
    msg = named_vector(JointState(), 123.456789, names=['a', 'b'], position=np.array([1.0, 2.0]))
    assert stamp_to_sec(msg.header.stamp) == pytest.approx(123.456789, abs=1e-9)
    assert list(msg.position) == [1.0, 2.0] and list(msg.name) == ['a', 'b']
