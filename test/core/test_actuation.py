"""Eq. 26 torque distribution (ptc_controller.core.actuation) against facts 1b."""
import math

import numpy as np
import pytest

from ptc_controller.core import actuation as act
from ptc_controller.core import robot

R = act.WHEEL_RADIUS
L = act.L


def test_constants_and_names():
    assert R == 0.0475
    assert L == pytest.approx(0.385)
    assert robot.ACTUATOR_NAMES == ('wheel_fl', 'wheel_fr', 'wheel_bl', 'wheel_br',
                                  'arm_joint_1', 'arm_joint_2', 'arm_joint_3',
                                  'arm_joint_4', 'arm_joint_5')


@pytest.mark.parametrize('yaw', [0.0, 0.3, -2.0, 3.1])
def test_round_trip_generalized(yaw):
    rng = np.random.default_rng(1)
    for _ in range(20):
        tau8 = rng.normal(size=8) * 10
        tau9 = act.actuators_from_generalized(yaw, tau8)
        assert tau9.shape == (9,)
        np.testing.assert_allclose(act.generalized_from_actuators(yaw, tau9), tau8,
                                   rtol=0, atol=1e-12)
        np.testing.assert_array_equal(tau9[4:], tau8[3:])


def test_matches_matrix_form():
    rng = np.random.default_rng(2)
    for yaw in rng.uniform(-4, 4, 10):
        jb = act.base_jacobian(yaw)
        assert jb.shape == (3, 4)
        c, s = math.cos(yaw), math.sin(yaw)
        expect = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ act.H.T / R
        np.testing.assert_allclose(jb, expect, atol=1e-14)
        tau9 = rng.normal(size=9)
        np.testing.assert_allclose(act.generalized_from_actuators(yaw, tau9)[:3],
                                   jb @ tau9[:4], atol=1e-12)
        f = rng.normal(size=3) * 50
        np.testing.assert_allclose(act.wheel_torques(yaw, f), np.linalg.pinv(jb) @ f,
                                   atol=1e-12)


def test_forward_sideways_turning_patterns_at_zero_yaw():
    """Facts 1b statics: equal torques push forward, (-,+,+,-) sideways, (-,+,-,+) turn."""
    tau = 0.5
    fwd = act.generalized_from_actuators(0.0, [tau, tau, tau, tau, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(fwd[:3], [4 * tau / R, 0, 0], atol=1e-12)
    side = act.generalized_from_actuators(0.0, [-tau, tau, tau, -tau, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(side[:3], [0, 4 * tau / R, 0], atol=1e-12)
    turn = act.generalized_from_actuators(0.0, [-tau, tau, -tau, tau, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(turn[:3], [0, 0, 4 * L * tau / R], atol=1e-12)
    # and the inverse maps a pure wrench back onto the same patterns
    np.testing.assert_allclose(act.wheel_torques(0.0, [1.0, 0, 0]), R / 4 * np.ones(4))
    np.testing.assert_allclose(act.wheel_torques(0.0, [0, 1.0, 0]),
                               R / 4 * np.array([-1, 1, 1, -1]))
    np.testing.assert_allclose(act.wheel_torques(0.0, [0, 0, 1.0]),
                               R / (4 * L) * np.array([-1, 1, -1, 1]))


def test_kinematics_duality():
    """u = H v / r (facts 1b inverse kinematics) is J_b^T qdot_b: virtual power balances."""
    rng = np.random.default_rng(3)
    for yaw in rng.uniform(-3, 3, 5):
        qd_b = rng.normal(size=3)              # world-frame (xdot, ydot, yawdot)
        c, s = math.cos(yaw), math.sin(yaw)
        v_base = np.array([c * qd_b[0] + s * qd_b[1], -s * qd_b[0] + c * qd_b[1], qd_b[2]])
        u = act.H @ v_base / R
        np.testing.assert_allclose(act.base_jacobian(yaw).T @ qd_b, u, atol=1e-12)
        tau_w = rng.normal(size=4)
        f = act.generalized_from_actuators(yaw, np.r_[tau_w, np.zeros(5)])[:3]
        assert tau_w @ u == pytest.approx(f @ qd_b, abs=1e-10)


def test_rotation_with_yaw():
    """At yaw = 90 deg the forward pattern pushes along world +y."""
    tau = 1.0
    f = act.generalized_from_actuators(math.pi / 2, [tau] * 4 + [0] * 5)
    np.testing.assert_allclose(f[:3], [0, 4 * tau / R, 0], atol=1e-12)
    w = act.wheel_torques(math.pi / 2, [0, 1.0, 0])
    np.testing.assert_allclose(w, R / 4 * np.ones(4), atol=1e-15)


def test_minimum_norm():
    """Any other wheel torques giving the same wrench differ by the null space of J_b
    and have a larger norm."""
    rng = np.random.default_rng(4)
    for yaw in rng.uniform(-3, 3, 10):
        f = rng.normal(size=3) * 30
        tau = act.wheel_torques(yaw, f)
        null = np.array([1.0, 1.0, -1.0, -1.0])   # H^T null = 0
        np.testing.assert_allclose(act.base_jacobian(yaw) @ null, 0, atol=1e-12)
        assert abs(tau @ null) < 1e-12           # orthogonal to the null space
        for alpha in (1e-3, 0.1, -2.0):
            other = tau + alpha * null
            np.testing.assert_allclose(act.base_jacobian(yaw) @ other, f, atol=1e-9)
            assert np.linalg.norm(other) > np.linalg.norm(tau)


def test_out_parameter_reused():
    out9 = np.empty(9)
    res = act.actuators_from_generalized(0.2, np.arange(8.0), out=out9)
    assert res is out9
    out8 = np.empty(8)
    assert act.generalized_from_actuators(0.2, out9, out=out8) is out8
    np.testing.assert_allclose(out8, np.arange(8.0), atol=1e-12)
