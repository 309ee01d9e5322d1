"""Closed loop in PyBullet without ROS: World at 2 ms, the controller every step, goal at
t = 0 (t_f = 4 s). Table 1 / Section 5 of the paper. Target for every case: |e_p(t_f)| <= 1 mm
and |e_Q(t_f)| <= 1e-3, and staying there for the 2 s after t_f."""
import math

import numpy as np
import pytest

from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel
from ptc_controller.tools import gain_derivation as G
from ptc_controller.tools.gain_derivation import closed_loop, errors_at

T_F = 4.0
BOUND_P, BOUND_Q = 1e-3, 1e-3
RESULTS = {}


def run(case, gains=None, **kw):
    key = (case, id(gains), tuple(sorted(kw.items())))
    if key not in RESULTS:
        RESULTS[key] = closed_loop(case, gains or load_gains('paper'), **kw)
    return RESULTS[key]


def report(name, r):
    e_p, e_q, e_p_after, e_q_after = errors_at(r, T_F)
    arm_speed = np.abs(r['qd'][:, 3:]).max(axis=0)
    print(f'\n{name}: |e_p(t_f)| {e_p:.2e} m, |e_Q(t_f)| {e_q:.2e}, after t_f max '
          f'{e_p_after:.2e} m / {e_q_after:.2e}; peak |tau| {np.abs(r["tau9"]).max():.1f} Nm; '
          f'max arm joint speed {arm_speed.max():.2f} rad/s (per joint {arm_speed.round(2)}); '
          f'median step {np.median(r["total"]) * 1e6:.0f} us')
    return e_p, e_q, e_p_after, e_q_after


def hard_limit_margin(r):
    m = RobotModel()
    q = r['q'][:, 3:]
    return np.minimum(q - m.lower[3:], m.upper[3:] - q).min(axis=0)


@pytest.mark.parametrize('case', [1, 2])
def test_perfect_model_reaches_goal_at_tf(case):
    r = run(case, model_scale=1.0, disturbance=False)
    e_p, e_q, e_p_after, e_q_after = report(f'case {case} stc paper gains', r)
    assert e_p <= BOUND_P and e_q <= BOUND_Q
    assert e_p_after <= BOUND_P and e_q_after <= BOUND_Q
    assert np.abs(r['tau9']).max() <= 20.0          # the real robot's 20 Nm (paper Fig. 5)
    assert np.all(hard_limit_margin(r) > 0.0)
    # the posture level keeps every arm joint below the real robot's pi/2 rad/s
    assert np.abs(r['qd'][:, 3:]).max() < math.pi / 2


def test_case3_perfect_model_singular_start():
    r = run(3, model_scale=1.0, disturbance=False)
    e_p, e_q, e_p_after, e_q_after = report('case 3 perfect model', r)
    assert r['damped'][0]                             # singular start: damping on
    assert not r['damped'][int(T_F / 0.002):].any()   # ... and off again by t_f
    assert e_p <= BOUND_P and e_q <= BOUND_Q and e_p_after <= BOUND_P and e_q_after <= BOUND_Q


def test_case3_paper_gains_do_not_reach_the_bound():
    """Findings: with k1 = 8, k2 = 6 the 0.8 model + 2 sin t N force is not rejected. Not just
    "some error" (a broken controller has that too): the loop stays sane (finite, bounded
    torques, nothing rejected, the error at t_f well below the start error: the TBG does its
    part), and the perturbation measured in this very run is beyond what Moreno-Osorio's
    condition lets k1 = 8, k2 = 6 reject, in every coordinate."""
    paper = load_gains('paper')
    r = run(3, paper, model_scale=0.8, disturbance=True)
    e_p, e_q, e_p_after, _ = report('case 3, 0.8 model, PaperDisturbance, paper gains', r)
    print(f'hard-limit margins (arm joints 1-5) {hard_limit_margin(r).round(3)} rad')
    assert e_p > BOUND_P or e_q > BOUND_Q
    assert e_q > 10 * BOUND_Q                       # measured 0.08: clearly not converged
    assert np.isfinite(r['tau9']).all() and r['rejected_commands'] == 0
    assert np.abs(r['tau9']).max() <= 20.0
    e0 = np.linalg.norm(r['e'][0, :3])
    assert e_p < 0.1 * e0 and e_p_after < 0.5 * e0  # measured 5 mm, 60 mm after, from 0.63 m
    m = G.measure_run(r, paper, 0.8)
    covered = G.satisfies(np.array(paper.k1), np.array(paper.k2), m['M'], m['L'], paper.t_s,
                          0.8)
    print(f'measured M {np.round(m["M"], 2)}; covered by the paper gains: {covered}')
    assert not covered.any()


def test_case3_derived_gains_reach_the_bound():
    r = run(3, load_gains('derived'), model_scale=0.8, disturbance=True)
    e_p, e_q, e_p_after, e_q_after = report('case 3, 0.8 model, PaperDisturbance, derived', r)
    print(f'hard-limit margins (arm joints 1-5) {hard_limit_margin(r).round(3)} rad')
    assert e_p <= BOUND_P and e_q <= BOUND_Q
    assert e_p_after <= BOUND_P and e_q_after <= BOUND_Q


def test_joint_speeds_without_posture_level():
    """The paper's two levels alone: the minimum-torque solution moves the light arm fast
    (reported; the real robot's limit is pi/2 rad/s)."""
    r = run(1, model_scale=1.0, disturbance=False, posture=False)
    e_p, e_q, _, _ = report('case 1 without the posture level', r)
    assert e_p <= BOUND_P and e_q <= BOUND_Q          # the task converges either way
    assert np.abs(r['qd'][:, 3:]).max() > math.pi / 2  # ... but the arm is far too fast


def test_pd_like_baseline():
    r = run(1, model_scale=1.0, disturbance=False, kind='pd')
    e_p, e_q, _, _ = report('case 1 PD-like (K_p 5, K_d 4.5)', r)
    # exponential: e(4 s) ~ e0 exp(-2.25*4)(1 + 2.25*4) ~ 4 mm for e0 ~ 2.9 m (no TBG)
    assert BOUND_P < e_p < 1e-2
    # case 3: what fails is the PD against the model error and the force, not the reach: the
    # same law from the same singular start with a perfect model gets within 1 cm (measured
    # 1 mm), with the 0.8 model and 2 sin t N it stays > 10 cm away (measured 0.41 m)
    r3n = run(3, model_scale=1.0, disturbance=False, kind='pd')
    e_p3n, e_q3n, _, _ = report('case 3 PD-like, perfect model', r3n)
    assert e_p3n < 1e-2 and e_q3n < 1e-2
    r3 = run(3, model_scale=0.8, disturbance=True, kind='pd')
    e_p3, e_q3, _, _ = report('case 3 PD-like, 0.8 model, PaperDisturbance', r3)
    print(f'commands rejected by the world (beyond 10x the torque limit): '
          f'{r3["rejected_commands"]}')
    assert e_p3 > BOUND_P or e_q3 > BOUND_Q
    assert e_p3 > 0.1 and e_p3 > 10 * e_p3n
