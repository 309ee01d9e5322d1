"""Joint-limit level (eq. 27-29, sign fixed, smooth activation): activation, sign, never
crossing a hard limit, and continuity of the torque when a limit enters/leaves the set."""
import numpy as np
import pytest

from ptc_controller.core import cases
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import Gains
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM
from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.core.tasks.base import Level
from ptc_controller.core.tasks.joint_limits import JointLimits, smoothstep5


@pytest.fixture(scope='module')
def model():
    return RobotModel()


def limits_for(model, **kw):
    return JointLimits(np.arange(3, 8), model.lower[ARM], model.upper[ARM], **kw)


def test_activation_profile_and_sign(model):
    lim = limits_for(model)
    j = 1                                          # arm_joint_2
    lo, hi = model.lower[3 + j], model.upper[3 + j]
    beta = 0.1 * (hi - lo)
    q = np.zeros(8)
    q[3:] = 0.5 * (model.lower[3:] + model.upper[3:])
    qd = np.zeros(8)
    for depth, expected in ((-0.01, 0.0), (0.0, 0.0), (0.25, smoothstep5(0.5)),
                            (0.5, 1.0), (0.9, 1.0)):
        q[3 + j] = lo + beta - depth * beta        # depth measured from the buffer edge
        lim.update(q, qd)
        assert lim.side_activation[2 * j] == pytest.approx(expected, abs=1e-12)
        assert lim.side_activation[2 * j + 1] == 0.0
        if expected > 0.0:
            # pushed out of the buffer, towards q~ = lower + beta (never into the limit)
            assert lim.target[j] > 0.0
            assert lim.target[j] == pytest.approx(50.0 * depth * beta)
    # as a level: the unit rows of the arm joints, the targets and the activations
    level = lim.compute(0.0, q, qd, None)
    assert isinstance(level, Level) and level.drift is None and level.weight == 1.0
    np.testing.assert_array_equal(level.jacobian_t, np.eye(8)[:, 3:8])
    assert level.target is lim.target and level.activation is lim.activation
    # upper side: pushed down; damping opposes the velocity
    q[3 + j] = hi - 0.4 * beta                     # 0.6 beta deep: past the ramp
    qd[3 + j] = 1.0
    lim.update(q, qd)
    assert lim.side_activation[2 * j + 1] == 1.0
    assert lim.target[j] == pytest.approx(-50.0 * 0.6 * beta - 40.0 * 1.0)


@pytest.mark.parametrize('j,side', [(1, 'upper'), (3, 'lower')])
def test_eq29_sign_fix_keeps_a_joint_out_of_its_limit(model, j, side):
    """The coded law against eq. 29 as printed, each driving a lone joint (qdd = the row's
    target, 2 ms steps) that enters its buffer at 1.5 rad/s towards the hard limit.
    Printed: e = q~ - q, J = +1, u = -k_p e - k_d qd  =>  qdd = k_p (q - q~) - k_d qd (pushes
    into the limit: crosses it); coded: qdd = -k_p (q - q~) - k_d qd (stops in the buffer)."""
    lim = limits_for(model)
    lo, hi = model.lower[3 + j], model.upper[3 + j]
    edge = lim.q_hi[j] if side == 'upper' else lim.q_lo[j]
    toward = 1.0 if side == 'upper' else -1.0
    dt = 0.002

    def margins(law):
        q = 0.5 * (model.lower + model.upper)
        qd = np.zeros(8)
        q[3 + j], qd[3 + j] = edge, 1.5 * toward
        out = []
        for _ in range(1500):
            lim.update(q, qd)
            if law == 'coded':
                qdd = lim.target[j]
            else:   # the printed law on the same activation
                qdd = lim.activation[j] * (lim.kp * (q[3 + j] - edge) - lim.kd * qd[3 + j])
            qd[3 + j] += dt * qdd
            q[3 + j] += dt * qd[3 + j]
            out.append(min(q[3 + j] - lo, hi - q[3 + j]))
        return np.array(out), lim.activation[j]

    coded, act = margins('coded')
    printed, _ = margins('printed')
    print(f'arm_joint_{j + 1} {side}: closest approach coded {coded.min():.4f} rad, '
          f'printed {printed.min():.4f} rad')
    assert coded.min() > 0.0                       # never reaches the hard limit
    assert coded[-1] > 0.9 * lim.beta[j]           # ... and is pushed back to the buffer edge
    assert act < 0.01
    assert printed.min() < 0.0                     # the printed sign crosses it


def simulate(model, ctl, q, qd, seconds, dt=0.002):
    """Perfect-model closed loop with Pinocchio's ABA (semi-implicit Euler)."""
    qs, acts, taus = [], [], []
    for k in range(int(seconds / dt)):
        r = ctl.step(k * dt, q, qd)
        qdd = model.forward_dynamics(q, qd, r.generalized_torque)
        qd = qd + dt * qdd
        q = q + dt * qd
        qs.append(q.copy())
        acts.append(r.limit_activation)
        taus.append(r.generalized_torque)
    return np.array(qs), np.array(acts), np.array(taus)


@pytest.mark.parametrize('joint,side', [(1, 'upper'), (3, 'upper'), (4, 'lower')])
def test_joint_driven_into_limit_never_crosses(model, joint, side):
    """Goal = the end-effector pose of the start configuration with one joint 0.4 rad beyond
    its limit, reached in t_s = 2 s; the posture level keeps the other joints' shape, so the
    pose task pushes that joint into its limit. Perfect model. The joint must stop short."""
    q0 = np.asarray(cases.start(1)[0], float)
    lo, hi = model.lower[3 + joint], model.upper[3 + joint]
    q_goal = q0.copy()
    q_goal[3 + joint] = lo - 0.4 if side == 'lower' else hi + 0.4
    p, R = model.ee_pose(q_goal)
    col = 2 * joint + (0 if side == 'lower' else 1)

    def closest(gains):
        ctl = PredefinedTimeController(model, gains, posture=True)
        ctl.set_goal(0.0, p, quaternion_from_matrix(R))
        qs, acts, _ = simulate(model, ctl, q0, np.zeros(8), 4.0)
        margin = (qs[:, 3 + joint] - lo) if side == 'lower' else (hi - qs[:, 3 + joint])
        return margin.min(), acts[:, col].max()

    margin, act = closest(Gains(t_s=2.0))
    # control: the same scenario with the limit rows asking only for qdd = 0 (k_p = k_d = 0)
    margin0, _ = closest(Gains(t_s=2.0, kp_limit=0.0, kd_limit=0.0))
    print(f'arm_joint_{joint + 1} {side}: max activation {act:.3f}, closest approach to the '
          f'hard limit {margin:.4f} rad; without the limit PD {margin0:.4f} rad')
    assert act > 0.5                              # the limit really was engaged, deeply
    assert margin > 0.0                           # and never crossed
    assert margin0 < 0.0                          # (the scenario does drive across)


def torque_along(model, ramp_fraction, joint=1, n=400, span=None):
    """Generalized torque as a pure function of q_j swept through the lower activation ramp."""
    gains = Gains(ramp_fraction=ramp_fraction)
    ctl = PredefinedTimeController(model, gains, posture=True)
    q = np.asarray(cases.start(1)[0], float).copy()
    qd = np.full(8, 0.05)
    p, Q = cases.goal()
    ctl.set_goal(0.0, p, Q)
    ctl.step(0.0, q, qd)                   # initialise; later calls at t = 0 advance nothing
    lo, hi = model.lower[3 + joint], model.upper[3 + joint]
    beta = 0.1 * (hi - lo)
    edge = lo + beta
    span = span or (0.05, -(0.5 * beta + 0.05))  # from outside the buffer to fully active
    qs = edge + np.linspace(span[0], span[1], n)
    taus = []
    for qj in qs:
        q[3 + joint] = qj
        taus.append(ctl.step(0.0, q, qd).generalized_torque.copy())
    return qs, np.array(taus)


def test_torque_continuous_through_activation(model):
    """Refining the sweep 10x shrinks the largest torque step ~10x (continuity); a hard
    on/off switch (ramp of 1e-9 rad) keeps a finite jump however fine the sweep."""
    _, t1 = torque_along(model, 0.5, n=200)
    _, t2 = torque_along(model, 0.5, n=2000)
    jump1 = np.abs(np.diff(t1, axis=0)).max()
    jump2 = np.abs(np.diff(t2, axis=0)).max()
    print(f'smooth: max torque step {jump1:.3e} (200 pts) -> {jump2:.3e} (2000 pts)')
    assert jump2 < 0.2 * jump1
    # the same test detects a discontinuity: near-instant switching
    _, h1 = torque_along(model, 1e-9 / 0.27, n=200)
    _, h2 = torque_along(model, 1e-9 / 0.27, n=2000)
    hj1, hj2 = np.abs(np.diff(h1, axis=0)).max(), np.abs(np.diff(h2, axis=0)).max()
    print(f'hard switch: max torque step {hj1:.3e} -> {hj2:.3e}')
    assert hj2 > 0.5 * hj1 and hj2 > 10 * jump2


def test_two_joints_in_transition_blend(model):
    """With two rows in transition the 4 active-set combinations are blended (and counted)."""
    ctl = PredefinedTimeController(model, Gains(), posture=True)
    q = np.asarray(cases.start(1)[0], float).copy()
    lo, hi = model.lower[ARM], model.upper[ARM]
    beta = 0.1 * (hi - lo)
    q[4] = lo[1] + beta[1] - 0.3 * beta[1]       # arm_joint_2 in its lower ramp
    q[6] = hi[3] - beta[3] + 0.2 * beta[3]       # arm_joint_4 in its upper ramp
    p, Q = cases.goal()
    ctl.set_goal(0.0, p, Q)
    r = ctl.step(0.0, q, np.zeros(8))
    assert r.hierarchy_solves == 4
    assert 0 < r.limit_activation[2] < 1 and 0 < r.limit_activation[7] < 1
    assert np.all(np.isfinite(r.generalized_torque))
