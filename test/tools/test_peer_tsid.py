"""The TSID peer (ptc_controller.tools.peer_tsid).

The pure-numpy helpers are tested always; everything that needs TSID is skipped cleanly when
the optional ``tsid`` package is not installed (``make tsid`` installs it), and also when it
is installed but unusable (a libtsid built against another libpinocchio aborts the
interpreter inside tsid.RobotWrapper: that is probed in a subprocess first).

The closed-loop runs use the project's PyBullet world from Table 1's case 1 and report TSID's
step time (median over >= 1000 ticks); timing is printed and recorded, never asserted
(``pytest -s test/test_peer_tsid.py`` shows it).
"""
import math
import subprocess
import sys

import numpy as np
import pytest

from ptc_controller.core import actuation
from ptc_controller.core.robot import TORQUE_LIMIT_NM

from ptc_controller.core import paths
from ptc_controller.tools.peer_tsid import generalized_force_bounds, min_jerk

DT = 0.002
TORQUE_LIMIT = TORQUE_LIMIT_NM


# ---------------------------------------------------------------------- no TSID needed
def test_min_jerk_profile():
    assert min_jerk(-0.1) == (0.0, 0.0, 0.0)
    assert min_jerk(0.0) == (0.0, 0.0, 0.0)
    assert min_jerk(1.0) == (1.0, 0.0, 0.0)
    assert min_jerk(1.5) == (1.0, 0.0, 0.0)
    assert min_jerk(0.5)[0] == pytest.approx(0.5)
    eps = 1e-6
    for x in np.linspace(0.05, 0.95, 19):
        h, dh, ddh = min_jerk(x)
        assert dh == pytest.approx((min_jerk(x + eps)[0] - min_jerk(x - eps)[0]) / (2 * eps),
                                   abs=1e-7)
        assert ddh == pytest.approx((min_jerk(x + eps)[1] - min_jerk(x - eps)[1]) / (2 * eps),
                                    abs=1e-6)
        # the paper's TBG with r = 5 is 1 - h (findings.md)
        assert 1.0 - h == pytest.approx(1 - 10 * x**3 + 15 * x**4 - 6 * x**5, abs=1e-14)


@pytest.mark.parametrize('share', [0.25, 0.5, 0.75])
def test_generalized_force_box_keeps_every_wheel_within_its_limit(share):
    """Every corner of the generalized-force box, at any yaw, maps (eq. 26 inverse) to wheel
    torques within the limit; at yaw 0 some corner reaches it exactly (the box is tight)."""
    ub = generalized_force_bounds(TORQUE_LIMIT, share)
    assert ub[3:] == pytest.approx([TORQUE_LIMIT] * 5)
    corners = np.array([[sx, sy, sm] for sx in (-1, 1) for sy in (-1, 1) for sm in (-1, 1)])
    worst = {}
    for yaw in np.linspace(-math.pi, math.pi, 73):
        peak = 0.0
        for c in corners:
            tau8 = np.concatenate((c * ub[:3], np.zeros(5)))
            peak = max(peak, np.abs(actuation.actuators_from_generalized(yaw, tau8)[:4]).max())
        worst[yaw] = peak
        assert peak <= TORQUE_LIMIT * (1 + 1e-12)
    assert worst[0.0] == pytest.approx(TORQUE_LIMIT, rel=1e-12)


def test_generalized_force_bounds_reject_bad_share():
    with pytest.raises(ValueError):
        generalized_force_bounds(TORQUE_LIMIT, 0.0)


# ---------------------------------------------------------------------- TSID
@pytest.fixture(scope='module')
def tsid_ok():
    pytest.importorskip('tsid')
    urdf = paths.urdf_path()
    probe = ('import pinocchio, tsid, sys; '
             f'r = tsid.RobotWrapper({str(urdf)!r}, [{str(urdf.parent)!r}], False); '
             'sys.exit(0 if r.nv == 8 else 3)')
    res = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                         timeout=120)
    if res.returncode != 0:
        pytest.skip('tsid is installed but tsid.RobotWrapper fails '
                    f'(exit {res.returncode}: libtsid built against another libpinocchio? '
                    f'run `make tsid`): {res.stderr.strip()[-300:]}')
    return True


def _world_and_case1():
    from ptc_controller.core import cases
    from ptc_sim.world import World
    q0, _, _ = cases.start(1)
    p_goal, quat_goal = cases.goal()
    world = World(dt=DT, torque_limit=TORQUE_LIMIT)
    world.reset(q0)
    return world, q0, p_goal, quat_goal


def _pose_errors(ctrl, q, p_ref, R_ref):
    import pinocchio as pin
    p, R = ctrl.ee_pose(q)
    return float(np.linalg.norm(p - p_ref)), float(np.linalg.norm(pin.log3(R.T @ R_ref)))


def test_tsid_model_matches_project_model(tsid_ok):
    from ptc_controller.core.model import RobotModel
    from ptc_controller.tools.peer_tsid import TsidReach
    ctrl = TsidReach(dt=DT)
    ref = RobotModel()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = ref.lower.copy()
        q[:3] = rng.uniform(-1, 1, 3)
        q[3:] = rng.uniform(ref.lower[3:], ref.upper[3:])
        terms = ref.compute(q, np.zeros(8))
        p, R = ctrl.ee_pose(q)
        assert p == pytest.approx(terms.ee_position, abs=1e-12)
        assert R == pytest.approx(terms.ee_rotation, abs=1e-12)


def test_tsid_holds_its_first_pose_before_a_goal(tsid_ok):
    from ptc_controller.tools.peer_tsid import TsidReach
    world, q0, _, _ = _world_and_case1()
    ctrl = TsidReach(dt=DT, torque_limit=TORQUE_LIMIT)
    p0, R0 = ctrl.ee_pose(q0)
    for k in range(500):
        q, qd = world.state()
        tau = ctrl.step(k * DT, q, qd)
        world.command_actuators(actuation.actuators_from_generalized(q[2], tau))
        world.step()
    q, _ = world.state()
    e_p, e_o = _pose_errors(ctrl, q, p0, R0)
    assert ctrl.failures == 0
    assert e_p < 1e-6 and e_o < 1e-6


@pytest.mark.parametrize('trajectory', ['minjerk', 'constant'])
def test_tsid_reach_converges_from_case1(tsid_ok, trajectory, record_property):
    """Closed loop in the PyBullet world: TSID torques -> eq. 26 -> 9 actuators, t_s = 4 s,
    run to t_s + 2 s. Converges, stays inside the arm's limits and never needs clamping."""
    import pinocchio as pin
    from ptc_controller.tools.peer_tsid import TsidReach
    world, q0, p_goal, quat_goal = _world_and_case1()
    t_s = 4.0
    ctrl = TsidReach(dt=DT, torque_limit=TORQUE_LIMIT, trajectory=trajectory, t_s=t_s)
    R_goal = pin.Quaternion(*quat_goal).normalized().toRotationMatrix()
    ctrl.set_goal(0.0, p_goal, quat_goal)
    lower = ctrl.model.lowerPositionLimit[3:]
    upper = ctrl.model.upperPositionLimit[3:]
    n = int(round((t_s + 2.0) / DT))
    worst_limit = -np.inf
    worst_speed = 0.0
    worst_tracking = 0.0
    peak_actuator = 0.0
    e_at_ts = None
    for k in range(n):
        t = k * DT
        q, qd = world.state()
        tau = ctrl.step(t, q, qd)
        tau9 = actuation.actuators_from_generalized(q[2], tau)
        peak_actuator = max(peak_actuator, float(np.abs(tau9).max()))
        world.command_actuators(tau9)
        world.step()
        worst_limit = max(worst_limit, float(np.max(np.maximum(lower - q[3:], q[3:] - upper))))
        worst_speed = max(worst_speed, float(np.abs(qd[3:]).max()))
        if trajectory == 'minjerk' and k % 50 == 0:
            p_ref, R_ref = ctrl.reference(t)[:2]
            worst_tracking = max(worst_tracking, _pose_errors(ctrl, q, p_ref, R_ref)[0])
        if abs(t - t_s) < 0.5 * DT:
            e_at_ts = _pose_errors(ctrl, q, p_goal, R_goal)
    q, _ = world.state()
    e_p, e_o = _pose_errors(ctrl, q, p_goal, R_goal)
    timing = ctrl.timing()
    assert timing['n'] >= 1000
    summary = {
        'trajectory': trajectory, 'ticks': timing['n'],
        'step_median_us': 1e6 * timing['step_median_s'],
        'step_p99_us': 1e6 * timing['step_p99_s'],
        'solve_median_us': 1e6 * timing['solve_median_s'],
        'e_p_tf_m': e_p, 'e_Q_tf_rad': e_o, 'e_p_ts_m': e_at_ts[0], 'e_Q_ts_rad': e_at_ts[1],
        'peak_actuator_nm': peak_actuator, 'peak_arm_speed': worst_speed,
        'max_tracking_m': worst_tracking,
    }
    for key, value in summary.items():
        record_property(f'tsid_{key}', value)
    print('\nTSID peer, case 1:', ', '.join(
        f'{k}={v:.3g}' if isinstance(v, float) else f'{k}={v}' for k, v in summary.items()))

    assert ctrl.failures == 0
    assert world.clamped_steps == 0                   # the actuation box is respected
    assert peak_actuator <= TORQUE_LIMIT
    assert worst_limit <= 1e-6                        # arm inside its URDF limits
    assert worst_speed <= math.pi / 2 * 1.01          # and (about) its velocity limits
    # the low-weight posture task biases the end pose by ~1e-5 (w_posture kp_posture / kp)
    assert e_p < 1e-4 and e_o < 1e-4
    if trajectory == 'minjerk':
        assert worst_tracking < 1e-3
        assert e_at_ts[0] < 1e-3 and e_at_ts[1] < 1e-3
