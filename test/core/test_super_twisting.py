"""Theorem 1 on the perturbed double integrator eq. 1 (rho = 2 sin t), and the PD-like law.

The plant is integrated exactly over each control period: u is held (zero-order hold) and
rho(t) = 2 sin t is integrated analytically,
    e2(t+h) = e2 + h u + 2 (cos t - cos(t+h)),
    e1(t+h) = e1 + h e2 + h^2 u / 2 + 2 (sin t - sin(t+h) + h cos t),
so the only discretisation left is the controller's own (sampled u, Euler integrator v).
"""
import numpy as np
import pytest

from ptc_controller.core.super_twisting import PDLike, SuperTwisting, pd_law
from ptc_controller.core.tbg import TimeBaseGenerator

DT = 0.002
T_S = 4.0


def plant_step(e1, e2, u, t, h):
    c0, c1, s0, s1 = np.cos(t), np.cos(t + h), np.sin(t), np.sin(t + h)
    e1n = e1 + h * e2 + 0.5 * h * h * u + 2.0 * (s0 - s1 + h * c0)
    e2n = e2 + h * u + 2.0 * (c0 - c1)
    return e1n, e2n


def run(e1i, e2i, t_i, k_fr=30.0, k1=8.0, k2=6.0, after=2.0):
    m = e1i.size
    tbg = TimeBaseGenerator(T_S, t_i=t_i)
    stc = SuperTwisting(m, k_fr, k1, k2)
    e1, e2 = e1i.copy(), e2i.copy()
    n = int(round((T_S + after) / DT))
    times = t_i + DT * np.arange(n + 1)
    hist = np.empty((n + 1, m))
    for k in range(n + 1):
        t = times[k]
        hist[k] = e1
        if k == n:
            break
        h1, h2, h1d, h2d, h1dd, h2dd = tbg.evaluate_scalar(t)
        u = stc.update(e1, e2, h1 * e1i + h2 * e2i, h1d * e1i + h2d * e2i,
                       h1dd * e1i + h2dd * e2i, DT)
        e1, e2 = plant_step(e1, e2, u, t, DT)
    return times, hist


@pytest.mark.parametrize('t_i', [0.0, 1.3, 500.0])
def test_theorem1_predefined_time_under_disturbance(t_i):
    e1i = np.array([1.0, -0.5, 0.01, 0.0, 2.0, -3.0])
    e2i = np.array([0.0, 2.0, -1.0, 3.0, -4.0, 0.5])
    times, hist = run(e1i, e2i, t_i)
    k_f = int(round(T_S / DT))
    assert np.isclose(times[k_f], t_i + T_S)
    err_tf = np.abs(hist[k_f])
    err_after = np.abs(hist[k_f:]).max(axis=0)
    print(f't_i={t_i}: |e1(t_f)| max {err_tf.max():.2e}, after t_f max {err_after.max():.2e}')
    assert np.all(err_tf <= 1e-5)
    assert np.all(err_after <= 1e-5)


def test_without_integrator_disturbance_is_not_rejected():
    """Control: with k1 = k2 = 0 eq. 6 is u = ff - k_fr eps2, so s' = rho exactly: the
    surface integrates the disturbance, s(t) = 2 (1 - cos t), and the error follows
    eps1 = (s - eps2) / k_fr with eps2 -> rho / k_fr. The residual is that prediction (not
    just "some error"): the STC terms are what rejects rho."""
    k_fr = 30.0
    e1i = np.array([1.0])
    times, hist = run(e1i, np.array([0.0]), 0.0, k_fr=k_fr, k1=0.0, k2=0.0)
    k_f = int(round(T_S / DT))
    t = times[k_f:]
    predicted = (2.0 * (1.0 - np.cos(t)) - 2.0 * np.sin(t) / k_fr) / k_fr
    residual = hist[k_f:, 0]
    print(f'k1 = k2 = 0: max |e1| after t_f {np.abs(residual).max():.4f}, prediction '
          f'{np.abs(predicted).max():.4f}, largest mismatch '
          f'{np.abs(residual - predicted).max():.1e}')
    assert np.abs(residual).max() > 1e-2
    np.testing.assert_allclose(residual, predicted, atol=0.02 * np.abs(predicted).max())


def test_reset_and_per_coordinate_gains():
    stc = SuperTwisting(3, 30.0, [1.0, 2.0, 3.0], 6.0)
    u = stc.update(np.ones(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.01)
    s = 30.0
    np.testing.assert_allclose(u, -np.array([1.0, 2.0, 3.0]) * np.sqrt(s))
    assert np.all(stc.v == 0.0)      # nothing elapsed under a held sign yet
    stc.update(np.ones(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.01)
    np.testing.assert_allclose(stc.v, -6.0 * 0.01 * np.ones(3))
    stc.reset()
    assert np.all(stc.v == 0.0)
    with pytest.raises(ValueError):
        SuperTwisting(3, 30.0, -1.0, 6.0)


def test_pd_like():
    pd = PDLike(2, 5.0, 4.5)
    u = pd.update(np.array([1.0, -2.0]), np.array([0.5, 0.0]), None, None, None, DT)
    np.testing.assert_allclose(u, pd_law(np.array([1.0, -2.0]), np.array([0.5, 0.0]), 5.0, 4.5))
    np.testing.assert_allclose(u, [-5.0 - 2.25, 10.0])


@pytest.mark.parametrize('impl', ['numpy', 'kernel'])
def test_back_calculation_unwinds_toward_zero_never_past_it(impl):
    """Bounded (the goal-aware reach's): a sustained deficit (u not realised: the hierarchy
    gave its joint to a higher level) moves v toward zero and holds it there, whatever the
    sign of s; the integration of eq. 6 is unchanged without a deficit; the compiled kernel
    (fast_tasks.track_stc) does the same as the numpy update. Unbounded (the paper's
    reach's, the default) the same deficit winds v past zero."""
    refs = np.zeros((3, 2))
    zero = np.zeros(2)

    def tick(stc, e1):
        if impl == 'numpy':
            return stc.update(e1, zero, zero, zero, zero, DT)
        return stc.update_refs(e1, zero, refs, DT)

    stc = SuperTwisting(2, 30.0, 8.0, 6.0, t_aw=0.05, bounded=True)
    stc.v[:] = [3.0, -3.0]
    e1 = np.array([-0.1, 0.1])        # s < 0 / > 0: eq. 6 integrates v up / down by k2
    for _ in range(5):
        tick(stc, e1)
    free = stc.v.copy()
    np.testing.assert_allclose(free, [3.0 + 4 * DT * 6.0, -3.0 - 4 * DT * 6.0])
    for _ in range(2000):             # 4 s of a deficit of the sign of u (u too large)
        stc.back_calculate(np.sign(stc.u) * 50.0)
        tick(stc, e1)
        assert abs(stc.v[0]) <= max(abs(free[0]), DT * 6.0 + 1e-12)
    # unwound to zero (within one tick of eq. 6's own integration), not wound the other way
    assert np.abs(stc.v).max() <= DT * 6.0 + 1e-12
    stc.back_calculate(zero)
    v = stc.v.copy()
    tick(stc, e1)
    np.testing.assert_allclose(stc.v, v + DT * 6.0 * np.array([1.0, -1.0]))
    unbounded = SuperTwisting(2, 30.0, 8.0, 6.0, t_aw=0.05)
    unbounded.v[:] = [3.0, -3.0]
    for _ in range(2000):
        unbounded.back_calculate(np.sign(unbounded.u) * 50.0)
        tick(unbounded, e1)
    assert unbounded.v[0] < -5.0 and unbounded.v[1] > 5.0        # wound the other way
