"""The goal-aware reach (issue 13) is opt-in: with the defaults the controller's output is the
one of the code before it (a seeded trajectory recorded from commit 7a0c5b2), and the
goal-aware options are refused or inert where they do not apply.

The trajectory: Table 1 case 3's start, the derived gains, a 0.8 controller model, the true
model integrated by Pinocchio's ABA (semi-implicit Euler, 2 ms) with the actuator torques
clamped to 20 N m, 1500 ticks: the arm_joint_2 limit row, the damped pose level and the
posture release are all exercised. Regenerate (only from the old code!) with
``PYTHONPATH=<old tree> PTC_SHARE_DIR=.venv/share/ptc_controller python <this file>``.
"""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ptc_controller.core import actuation, cases
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel

GOLDEN = Path(__file__).parent / 'data' / 'default_trajectory_7a0c5b2.json'
TICKS, EVERY, DT = 1500, 25, 0.002


@pytest.fixture(autouse=True)
def reference_stack(monkeypatch):
    """The recording is compared to 1e-9 through a closed loop from a singular start, which
    amplifies rounding: these tests step the numpy reference stack (the compiled default
    agrees with it to rounding, test_fast_hierarchy.py)."""
    monkeypatch.setenv('PTC_STACK', 'reference')


def trajectory(ctl, q0, ticks=TICKS):
    """(torques every EVERY ticks (k, 9), final q, final qd) of the closed loop above."""
    true = RobotModel()
    q, qd = np.asarray(q0, float).copy(), np.zeros(8)
    tau8 = np.zeros(8)
    out = []
    for k in range(ticks):
        t = k * DT
        if k == 0:
            ctl.set_goal(t, *cases.goal())
        r = ctl.step(t, q, qd)
        tau9 = np.clip(r.actuator_torque, -20.0, 20.0)
        if k % EVERY == 0:
            out.append(np.array(r.actuator_torque, float))
        actuation.generalized_from_actuators(float(q[2]), tau9, out=tau8)
        qd = qd + DT * true.forward_dynamics(q, qd, tau8)
        q = q + DT * qd
    return np.array(out), q, qd


def default_controller(**kw):
    return PredefinedTimeController(RobotModel(inertia_scale=0.8),
                                    load_gains('derived', t_s=4.0), **kw)


# Rounding differs between CPUs (OpenBLAS picks its kernels by CPU): on the machine the golden
# file was recorded on the whole trajectory matched to 1e-9; on another (2026-12-16) the
# torques agree to 1e-9 up to tick ~275, then a discrete event of the singular case-3 start
# (a limit activation / damping switch) falls one tick apart and the difference jumps to
# 1e-4, reaching 2.5e-2 N m by tick 1050 (chaotic). So: rounding-level agreement over the
# regular stretch, and agreement to TAU_LATE_NM over the whole run (a real change of the
# default law moves the torques by more than that: e.g. the goal-aware 'pid' limit rows
# alone move them by 0.6 N m, 0.2 N m within the first 250 ticks). The final configuration
# still agrees to 1.2e-8 rad there.
EXACT_SAMPLES = 11          # ticks 0..250 (every 25)
TAU_LATE_NM = 0.1


def test_default_output_matches_the_code_before_issue_13():
    golden = json.loads(GOLDEN.read_text())
    tau, q, qd = trajectory(default_controller(), cases.start(3)[0])
    ref = np.array(golden['tau9'])
    np.testing.assert_allclose(tau[:EXACT_SAMPLES], ref[:EXACT_SAMPLES], rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(tau, ref, rtol=0.0, atol=TAU_LATE_NM)
    np.testing.assert_allclose(q, golden['q_final'], rtol=0.0, atol=1e-6)


def test_explicit_paper_reach_and_pd_limits_are_the_default():
    """Same machine, same run: bit-for-bit the default controller's torques."""
    ctl = default_controller(reach='paper', limit_mode='pd')
    tau, _, _ = trajectory(ctl, cases.start(3)[0], ticks=500)
    tau0, _, _ = trajectory(default_controller(), cases.start(3)[0], ticks=500)
    np.testing.assert_array_equal(tau, tau0)


def test_defaults_have_no_goal_aware_parts():
    ctl = default_controller()
    assert ctl.reach == 'paper' and ctl.limits.mode == 'pd'
    assert ctl.joint_path is None and ctl.tracking.path is None and ctl.torque_limit is None


def test_goal_configuration_needs_goal_aware():
    ctl = default_controller()
    with pytest.raises(ValueError, match='goal_aware'):
        ctl.set_goal(0.0, *cases.goal(), goal_configuration=np.zeros(8))
    with pytest.raises(ValueError, match='reach'):
        default_controller(reach='fancy')


if __name__ == '__main__':      # regenerate the golden file (from the old code only)
    tau, q, qd = trajectory(default_controller(), cases.start(3)[0])
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps({'commit': '7a0c5b2', 'ticks': TICKS, 'every': EVERY,
                                  'tau9': tau.tolist(), 'q_final': q.tolist(),
                                  'qd_final': qd.tolist()}))
    sys.exit(0)
