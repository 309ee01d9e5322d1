"""The task kernels (core/fast_tasks.py, the controller's default) against the reference code
they replace (PTC_TASKS=reference), to 1e-12 relative on seeded states: the pose task (e,
e_dot, J, Jdot_qd, the quaternions, every branch of Shepperd's method and both covers of the
``sign_hint`` flip), the STC law (u, s, v, the held sign, the back-calculation anti-windup),
the TBG references, the joint path and its posture target (the via bump, the clamped
integral), the joint-limit rows ('pd' and 'pid') and the pose level's anti-windup input.
The whole controller step is compared in test_fast_hierarchy.py (both reaches)."""
from types import SimpleNamespace

import numpy as np
import pytest

from ptc_controller.core import fast_tasks
from ptc_controller.core.gains import load_gains
from ptc_controller.core.rotations import matrix_from_quaternion
from ptc_controller.core.super_twisting import SuperTwisting
from ptc_controller.core.tasks.base import LevelReport
from ptc_controller.core.tasks.joint_limits import JointLimits
from ptc_controller.core.tasks.joint_path import (INTEGRAL_LIMIT, JointPathPosture,
                                                  JointTBGReference)
from ptc_controller.core.tasks.pose import PoseTask
from ptc_controller.core.tracking import PredefinedTimeTracking

REL = 1e-12
NV = 8


def close(a, b, rel=REL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(1.0, float(np.abs(b).max()) if b.size else 1.0)
    assert a.shape == b.shape
    assert np.abs(a - b).max(initial=0.0) <= rel * scale, (a, b)


def pair(monkeypatch, make):
    out = []
    for impl in ('fast', 'reference'):
        monkeypatch.setenv('PTC_TASKS', impl)
        out.append(make())
    return out


def _terms(rng, fortran):
    Q = rng.standard_normal(4)
    J = rng.standard_normal((6, NV))
    return SimpleNamespace(ee_rotation=matrix_from_quaternion(Q), ee_position=rng.normal(size=3),
                           J=np.asfortranarray(J) if fortran else J,
                           Jdot_qd=rng.standard_normal(6))


def test_pose_task(monkeypatch):
    rng = np.random.default_rng(30)
    fast, ref = pair(monkeypatch, lambda: PoseTask(NV))
    assert fast.fast and not ref.fast
    hint = {'h': None}
    for task in (fast, ref):
        task.sign_hint = lambda: hint['h']
    branches, flips = set(), 0
    for k in range(400):
        if k % 20 == 0:
            goal = (rng.normal(size=3), rng.standard_normal(4))
            for task in (fast, ref):
                task.set_goal(*goal)
        terms = _terms(rng, fortran=k % 2 == 0)
        qd = rng.normal(size=NV) * 2.0
        # no hint, a hint on either side (the cover flip), every 3rd tick
        hint['h'] = (None if k % 3 == 0 else
                     tuple((rng.standard_normal(4) * (1 if k % 3 == 1 else -1)).tolist()))
        fast.update(terms, qd)
        ref.update(terms, qd)
        for name in ('e', 'e_dot', 'J', 'Jdot_qd'):
            close(getattr(fast, name), getattr(ref, name))
        close(fast.quaternion, ref.quaternion)
        close(fast.relative, ref.relative)
        R = terms.ee_rotation
        branches.add(int(np.argmax([np.trace(R), R[0, 0], R[1, 1], R[2, 2]])))
        if hint['h'] is not None:
            from ptc_controller.core.rotations import relative_quaternion
            plain = relative_quaternion(ref.quaternion, ref.goal_quaternion)
            flips += plain[0] != ref.relative[0]
    assert branches == {0, 1, 2, 3}, 'every branch of Shepperd\'s method'
    assert flips >= 20, 'the sign_hint flipped the cover'


def test_pose_comparison_can_fail(monkeypatch):
    """A goal moved by 1e-9 (or the other cover) is seen by the same comparison."""
    rng = np.random.default_rng(31)
    fast, ref = pair(monkeypatch, lambda: PoseTask(NV))
    goal = (rng.normal(size=3), rng.standard_normal(4))
    fast.set_goal(goal[0] + 1e-9, goal[1])
    ref.set_goal(*goal)
    terms, qd = _terms(rng, False), rng.normal(size=NV)
    fast.update(terms, qd)
    ref.update(terms, qd)
    with pytest.raises(AssertionError):
        close(fast.e, ref.e)
    fast.set_goal(*goal)
    fast.sign_hint = lambda: tuple((-np.array(ref.relative)).tolist())
    fast.update(terms, qd)
    with pytest.raises(AssertionError):
        close(fast.e, ref.e)


def test_super_twisting_kernel():
    rng = np.random.default_rng(32)
    for t_aw in (0.0, 0.3):
        a = SuperTwisting(6, rng.uniform(1, 30, 6), rng.uniform(1, 10, 6), rng.uniform(1, 8, 6),
                          t_aw)
        b = SuperTwisting(6, a.k_fr.copy(), a.k1.copy(), a.k2.copy(), t_aw)
        zeros = 0
        for k in range(300):
            e1, e2 = rng.normal(size=6), rng.normal(size=6)
            refs = rng.normal(size=(3, 6))
            if k % 7 == 0:
                refs[0, :3], refs[1, :3] = e1[:3], e2[:3]       # s = 0 exactly: sign 0
            dt = float(rng.uniform(0.0, 0.01))
            ua = a.update_refs(e1, e2, refs, dt).copy()
            ub = b.update(e1, e2, refs[0], refs[1], refs[2], dt).copy()
            close(ua, ub)
            close(a.s, b.s)
            close(a.v, b.v)
            close(a._sign, b._sign)
            zeros += int(np.sum(b._sign == 0.0))
            d = rng.normal(size=6)
            a.back_calculate(d)
            b.back_calculate(d)
            if k == 150:
                a.reset()
                b.reset()
        assert zeros > 0, 'sign(s) = 0 held'
        assert np.abs(b.v).max() > 0.0


def test_tracking_tbg_references_and_law(monkeypatch):
    """PredefinedTimeTracking.desired: Theorem 1's references (before, in and after the
    window), eq. 6 with the anti-windup input of ``realised``; a hold (no window)."""
    rng = np.random.default_rng(33)
    gains = load_gains('derived', t_s=0.5)         # windows of 500 ticks run past t_f
    fast, ref = pair(monkeypatch, lambda: PredefinedTimeTracking(gains, 'stc'))
    assert fast.fast and not ref.fast
    t, after = 0.0, 0
    for k in range(1500):
        if k % 500 == 0:
            for tr in (fast, ref):
                tr.start(t + 0.01 if k else t)       # the first tick before t_i
        if k == 1200:
            for tr in (fast, ref):
                tr.stop()
        e, ed = rng.normal(size=6), rng.normal(size=6)
        uf = fast.desired(t, e, ed).copy()
        ur = ref.desired(t, e, ed).copy()
        close(uf, ur)
        for name in ('e1d', 'e2d', 'ff', 'e1i', 'e2i'):
            close(getattr(fast, name), getattr(ref, name))
        close(fast.law.s, ref.law.s)
        close(fast.law.v, ref.law.v)
        ach = rng.normal(size=6)
        fast.realised(ach)
        ref.realised(ach)
        t += float(rng.uniform(0.001, 0.004)) * (60 if k % 400 == 399 else 1)   # and gaps
        after += fast.window and t > fast.t_f
    assert after > 100


def test_realised_kernel(monkeypatch):
    """PoseTask.observe's kernel: achieved (LevelReport), DirectionDemotion's rotation back,
    the deficit in the tracking's and the law's buffers."""
    rng = np.random.default_rng(34)
    gains = load_gains('derived')
    for rotated in (False, True):
        fast, ref = pair(monkeypatch, lambda: PoseTask(NV, law=PredefinedTimeTracking(gains)))
        U = np.linalg.eigh(np.cov(rng.normal(size=(6, 20))))[1] if rotated else None
        for task in (fast, ref):
            task.demotion = SimpleNamespace(U=U, to_task=lambda a: a if U is None else U @ a)
            task.law.u[:] = rng.normal(size=6) if task is fast else fast.law.u
        X = rng.normal(size=(NV, 20))
        report = LevelReport(0.1, False, X[:, 5:11], rng.normal(size=20)[5:11],
                             rng.normal(size=NV))
        fast.observe(report)
        ref.observe(report)
        close(fast.law._deficit, ref.law._deficit)
        close(fast.law.law._deficit, ref.law.law._deficit)
        assert np.abs(ref.law._deficit).max() > 0.0


@pytest.mark.parametrize('via', [False, True])
def test_joint_path_and_posture_target(monkeypatch, via):
    rng = np.random.default_rng(35 + via)
    t_s = 2.0
    (pf, rf) = pair(monkeypatch, lambda: JointTBGReference(NV, t_s))
    ki = 8000.0
    monkeypatch.setenv('PTC_TASKS', 'fast')
    post_f = JointPathPosture(NV, pf, kp=1200.0, kd=60.0, ki=ki)
    monkeypatch.setenv('PTC_TASKS', 'reference')
    post_r = JointPathPosture(NV, rf, kp=1200.0, kd=60.0, ki=ki)
    assert pf.fast and post_f.fast and not rf.fast and not post_r.fast
    q_i, qd_i, q_star = rng.normal(size=NV), rng.normal(size=NV), rng.normal(size=NV)
    delta = rng.normal(size=NV) * 0.3 if via else None
    for r, p in ((pf, post_f), (rf, post_r)):
        r.start(0.5, q_i, qd_i, q_star, delta)
        p.capture(q_i)
    clamped = 0
    for k in range(1400):
        t = 0.4 + 0.002 * k                 # before t_i, in the window, after t_f
        q = q_i + rng.normal(size=NV) * 0.02
        qd = rng.normal(size=NV) * 0.1
        lf, lr = post_f.compute(t, q, qd, None), post_r.compute(t, q, qd, None)
        for name in ('q', 'qd', 'qdd'):
            close(getattr(pf, name), getattr(rf, name))
        close(lf.target, lr.target)
        close(post_f.integral, post_r.integral)
        clamped += int(np.sum(np.abs(post_r.integral) == INTEGRAL_LIMIT))
    assert clamped > 0, 'the integral clamp was reached'


@pytest.mark.parametrize('mode', ['pd', 'pid'])
def test_joint_limits(monkeypatch, mode):
    rng = np.random.default_rng(37)
    lower, upper = -np.ones(5) * 2.0, np.ones(5) * 2.5
    fast, ref = pair(monkeypatch, lambda: JointLimits(np.arange(3, 8), lower, upper, nv=NV,
                                                      mode=mode))
    assert fast.fast and not ref.fast
    edge_hi, edge_lo = fast.q_hi, fast.q_lo
    transitions = 0
    t = 0.0
    for k in range(900):
        q = rng.normal(size=NV) * 0.3
        phase = (k // 150) % 3               # inside the buffers, in the ramps, deep in
        if phase:
            j = rng.integers(5)
            depth = rng.uniform(0.0, 1.0) * fast.ramp[j] * (3 if phase == 2 else 1)
            q[3 + j] = edge_hi[j] + depth if k % 2 else edge_lo[j] - depth
        qd = rng.normal(size=NV)
        lf, lr = fast.compute(t, q, qd, None), ref.compute(t, q, qd, None)
        close(lf.target, lr.target)
        close(lf.activation, lr.activation)
        close(fast.side_activation, ref.side_activation)
        close(fast.v, ref.v)
        assert fast.any_active == ref.any_active
        transitions += int(np.sum((lr.activation > 0) & (lr.activation < 1)))
        t += 0.002
    assert transitions > 50
    if mode == 'pid':
        assert np.abs(ref.v).max() > 0.0


def test_selection(monkeypatch):
    monkeypatch.setenv('PTC_TASKS', 'reference')
    assert fast_tasks.impl() == 'reference' and not PoseTask(NV).fast
    monkeypatch.setenv('PTC_TASKS', 'other')
    with pytest.raises(ValueError):
        fast_tasks.impl()
    monkeypatch.delenv('PTC_TASKS')
    assert fast_tasks.impl() == 'fast' and PoseTask(NV).fast
