"""TBG (eq. 2-4): boundary conditions, continuity, late windows, closed form vs KKT."""
import numpy as np
import pytest

from ptc_controller.core.tbg import (TimeBaseGenerator, _constraints, _gram, rate_peak,
                                     closed_form_coefficients, kkt_coefficients,
                                     normalized_coefficients)


def conditions(tbg):
    t_i, t_f = tbg.t_i, tbg.t_f
    h0, hd0, hdd0 = tbg.evaluate(t_i)
    hf, hdf, hddf = tbg.evaluate(t_f)
    return h0, hd0, hdd0, hf, hdf, hddf


@pytest.mark.parametrize('r', [5, 6, 7, 9])
@pytest.mark.parametrize('t_s', [0.5, 4.0, 10.0])
@pytest.mark.parametrize('t_i', [0.0, 3.7, 500.0])
def test_conditions_eq3(r, t_s, t_i):
    tbg = TimeBaseGenerator(t_s, r=r, t_i=t_i)
    h0, hd0, hdd0, hf, hdf, hddf = conditions(tbg)
    # eq. 3: h1(t_i) = h2'(t_i) = 1, h2(t_i) = h1'(t_i) = 0; eq. 4: h''(t_i) = 0
    np.testing.assert_allclose(h0, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(hd0, [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(hdd0, [0.0, 0.0], atol=1e-12)
    # everything vanishes at t_f (relative to the scale of each quantity)
    scale = np.array([1.0, t_s])
    np.testing.assert_allclose(hf / scale, 0.0, atol=1e-12)
    np.testing.assert_allclose(hdf * np.array([t_s, 1.0]), 0.0, atol=1e-12)
    np.testing.assert_allclose(hddf * np.array([t_s ** 2, t_s]), 0.0, atol=1e-11)


@pytest.mark.parametrize('r', [5, 8])
def test_zero_outside_and_continuous_at_tf(r):
    tbg = TimeBaseGenerator(4.0, r=r, t_i=500.0)
    eps = 1e-9
    for t in (499.0, 500.0 - eps, 504.0 + eps, 510.0):
        for arr in tbg.evaluate(t):
            assert np.all(arr == 0.0)
    # continuity at t_f: left limit equals the (zero) value after t_f
    for arr in tbg.evaluate(504.0 - 1e-7):
        assert np.max(np.abs(arr)) < 1e-6


def test_derivatives_consistent_with_values():
    tbg = TimeBaseGenerator(4.0, r=7, t_i=2.0)
    t = np.linspace(2.01, 5.99, 200)
    dt = 1e-6
    h, hd, hdd = tbg.evaluate(t)
    hp, hdp, _ = tbg.evaluate(t + dt)
    hm, hdm, _ = tbg.evaluate(t - dt)
    np.testing.assert_allclose((hp - hm) / (2 * dt), hd, atol=1e-7)
    np.testing.assert_allclose((hdp - hdm) / (2 * dt), hdd, atol=1e-6)


def test_closed_form_equals_kkt():
    np.testing.assert_allclose(kkt_coefficients(5), closed_form_coefficients(), atol=1e-12)
    x = np.linspace(0, 1, 11)
    h1 = 1 - 10 * x ** 3 + 15 * x ** 4 - 6 * x ** 5
    tbg = TimeBaseGenerator(4.0, r=5, t_i=0.0)
    np.testing.assert_allclose(tbg.evaluate(4.0 * x)[0][:, 0], h1, atol=1e-14)


def test_kkt_is_least_jerk():
    """For r > 5 any other feasible polynomial has at least the KKT solution's jerk cost."""
    r = 8
    C, _ = _constraints(r)
    Q = _gram(r, 3)                  # the squared jerk's
    c = kkt_coefficients(r)
    null = np.linalg.svd(C)[2][C.shape[0]:].T  # directions keeping eq. 3
    rng = np.random.default_rng(1)
    for j in range(2):
        best = c[j] @ Q @ c[j]
        for _ in range(20):
            other = c[j] + null @ rng.standard_normal(null.shape[1]) * 0.1
            assert other @ Q @ other >= best - 1e-12


def test_scalar_fast_path_matches_vector():
    for r in (5, 6):
        tbg = TimeBaseGenerator(4.0, r=r, t_i=500.0)
        for t in (499.0, 500.0, 501.3, 503.999, 504.0, 504.5):
            h, hd, hdd = tbg.evaluate(t)
            np.testing.assert_allclose(tbg.evaluate_scalar(t),
                                       [h[0], h[1], hd[0], hd[1], hdd[0], hdd[1]], atol=1e-12)


def test_vectorised_shape_and_cache():
    tbg = TimeBaseGenerator(4.0)
    h, hd, hdd = tbg.evaluate(np.zeros((3, 4)))
    assert h.shape == hd.shape == hdd.shape == (3, 4, 2)
    assert normalized_coefficients(7) is normalized_coefficients(7)


@pytest.mark.parametrize('bad', [0.0, -1.0, float('nan')])
def test_rejects_bad_ts(bad):
    with pytest.raises(ValueError):
        TimeBaseGenerator(bad)


def test_rejects_bad_degree():
    with pytest.raises(ValueError):
        normalized_coefficients(4)


def test_restart_with_another_window_equals_a_fresh_generator():
    tbg = TimeBaseGenerator(4.0)
    tbg.restart(2.0, 1.5)
    fresh = TimeBaseGenerator(1.5, t_i=2.0)
    t = np.linspace(1.9, 3.6, 40)
    for a, b in zip(tbg.evaluate(t), fresh.evaluate(t)):
        np.testing.assert_array_equal(a, b)
    assert tbg.t_f == 3.5 and tbg.evaluate_scalar(2.7) == fresh.evaluate_scalar(2.7)
    tbg.restart(5.0)                                   # the length stays until changed
    assert tbg.t_f == 6.5
    with pytest.raises(ValueError):
        tbg.restart(5.0, 0.0)


def test_least_acceleration_7_closed_form_equals_kkt_and_is_flatter():
    """The joint path's TBG (tasks/joint_path.PATH_TBG): the closed form equals the KKT
    solution of the least-acceleration QP; p1 falls monotonically; its peak rate is 49/32
    (the quintic's 15/8) for a peak acceleration under 6.25 (5.77); the scalar path equals
    the array path; least jerk of any degree is the quintic."""
    c = normalized_coefficients(7, 'acceleration')
    np.testing.assert_allclose(kkt_coefficients(7, 'acceleration'), c, atol=1e-7)
    tbg = TimeBaseGenerator(2.0, r=7, t_i=1.0, criterion='acceleration')
    t = np.linspace(1.0, 3.0, 2001)
    h, hd, hdd = tbg.evaluate(t)
    assert np.all(hd[:, 0] <= 1e-12)
    assert rate_peak(7, 'acceleration') == pytest.approx(49.0 / 32.0, abs=1e-12)
    assert np.abs(hd[:, 0]).max() * 2.0 == pytest.approx(49.0 / 32.0, rel=1e-6)
    assert 5.77 < np.abs(hdd[:, 0]).max() * 4.0 < 6.25
    for tk in (1.0, 1.37, 2.0, 2.9, 3.0, 3.5):
        hk, hdk, hddk = tbg.evaluate(tk)
        np.testing.assert_allclose(tbg.evaluate_scalar(tk),
                                   [hk[0], hk[1], hdk[0], hdk[1], hddk[0], hddk[1]],
                                   rtol=0, atol=1e-12)
    assert rate_peak(5) == pytest.approx(1.875) and rate_peak(9) == pytest.approx(1.875)
    with pytest.raises(ValueError, match='criterion'):
        normalized_coefficients(7, 'snap')
