"""Robust joint-limit rows (tasks/joint_limits.py, mode='pid'; issue 13): under a 0.8 model
(gravity included) the paper's PD sags past the buffer of arm_joint_2 while the integral row
settles inside it; the integral only pushes outward, is bounded and leaks when inactive."""
import numpy as np
import pinocchio as pin
import pytest

from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM
from ptc_controller.core.tasks.joint_limits import JointLimits

J2 = 4                              # arm_joint_2 in q


def _settle(mode, t_end=6.0, dt=1e-3):
    """arm_joint_2 pushed by gravity into its buffer; the other joints held by a stiff PD in
    the same 0.8 model; tau = A^ qdd* + b^ (what a fully active limit row at level 1
    realises); the plant is the true model. Returns (max depth, final depth, beta)."""
    true, ctl = RobotModel(), RobotModel(inertia_scale=0.8)
    lim = JointLimits(np.arange(8)[ARM], true.lower[ARM], true.upper[ARM], 0.1, 0.5,
                      50.0, 40.0, nv=8, mode=mode)
    q = np.zeros(8)
    q[ARM] = 0.5 * (true.lower[ARM] + true.upper[ARM])
    q[5] = -1.3                                      # arm_joint_3 bent: long lever on joint 2
    j = J2 - 3
    g_acc = -np.linalg.solve(true.mass_matrix(q), true.gravity(q))[J2]
    upper = g_acc > 0.0
    q[J2] = lim.q_hi[j] if upper else lim.q_lo[j]    # start at the buffer edge, at rest
    q0, qd = q.copy(), np.zeros(8)
    depths = []
    for k in range(int(t_end / dt)):
        lim.compute(k * dt, q, qd, None)
        qdd = -400.0 * (q - q0) - 40.0 * qd          # hold the other joints
        qdd[J2] = lim.target[j] if lim.activation[j] > 0.0 else 0.0
        tau = pin.rnea(ctl.model, ctl.data, q, qd, qdd)
        qd = qd + dt * pin.aba(true.model, true.data, q, qd, tau)
        q = q + dt * qd
        depths.append((q[J2] - lim.q_hi[j]) if upper else (lim.q_lo[j] - q[J2]))
    return max(depths), depths[-1], lim.beta[j]


def test_pd_sags_beyond_buffer_under_08_model():
    _, final, beta = _settle('pd')
    assert final > 0.8 * beta        # the paper's PD: depth (1-c)(A^-1 g)_j / (c k_p)


def test_integral_row_steady_depth_inside_buffer():
    peak, final, beta = _settle('pid')
    assert peak < beta               # never reaches the hard limit
    assert final < 0.5 * beta        # settles in the ramp, not at the PD's sag
    assert final < 0.5 * _settle('pd')[1]


def test_integral_pushes_outward_only_bounded_and_leaks():
    lim = JointLimits(np.arange(5), np.zeros(5), np.ones(5), mode='pid', v_max=50.0)
    q, qd = np.full(5, 0.97), np.zeros(5)            # inside every upper buffer
    for k in range(2000):
        lim.compute(k * 0.002, q, qd, None)
    assert np.all(lim.v <= 0.0) and np.all(lim.v >= -lim.v_max)
    assert np.abs(lim.v).max() == pytest.approx(50.0)  # bounded
    v0 = np.abs(lim.v).max()
    q = np.full(5, 0.5)                              # outside: the integral leaks away
    for k in range(2000, 4000):
        level = lim.compute(k * 0.002, q, qd, None)
    assert np.all(np.abs(lim.v) < 1e-2 * v0)
    assert not np.any(level.activation)


def test_pd_mode_is_the_paper_law():
    lim = JointLimits(np.arange(5), np.zeros(5), np.ones(5))
    assert lim.mode == 'pd'
    q, qd = np.full(5, 0.97), np.full(5, 0.1)
    for k in range(100):
        lim.compute(k * 0.002, q, qd, None)
    np.testing.assert_allclose(lim.target, -50.0 * (0.97 - 0.9) - 40.0 * 0.1)
    assert not lim.v.any()
    with pytest.raises(ValueError):
        JointLimits(np.arange(5), np.zeros(5), np.ones(5), mode='sliding')
