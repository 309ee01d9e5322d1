"""Gain derivation: the Moreno-Osorio condition with a control coefficient b in [b_min, 1], the
measurement of psi (exogenous part, self-consistent) and the fixed point on case 3."""
import numpy as np
import pytest
import yaml

from ptc_controller.tools import gain_cli
from ptc_controller.tools import gain_derivation as G
from ptc_controller.core.gains import load_gain_set, load_gains
from ptc_controller.core.super_twisting import SuperTwisting
from ptc_controller.core.tbg import TimeBaseGenerator

DT = 0.002


def test_condition_reduces_for_delta1_zero():
    k1, M = np.array([8.0, 3.0, 20.0]), np.array([2.0, 28.0, 5.0])
    np.testing.assert_allclose(G.moreno_osorio_k2_min(k1, M), 3 * M + 2 * M ** 2 / k1 ** 2)
    # the general form with delta1 > 0 is larger and needs k1 > 2 delta1
    assert G.moreno_osorio_k2_min(8.0, 2.0, delta1=1.0) > G.moreno_osorio_k2_min(8.0, 2.0)
    with pytest.raises(ValueError):
        G.moreno_osorio_k2_min(2.0, 2.0, delta1=1.0)


def test_condition_with_control_coefficient():
    """(C): b k2 > 3 M + 2 M^2 / (b k1)^2 for all b in [b_min, 1]; b_min is the worst case."""
    k1, M, b_min = 8.0, 10.0, 0.8
    rhs = G.k2_lower_bound(k1, M, b_min)
    assert rhs == pytest.approx((3 * M + 2 * M ** 2 / (b_min * k1) ** 2) / b_min)
    assert G.k2_lower_bound(k1, M, 1.0) == pytest.approx(G.moreno_osorio_k2_min(k1, M))
    k2 = 1.001 * rhs
    for b in np.linspace(b_min, 1.0, 21):      # the effective system has gains (b k1, b k2)
        assert b * k2 > G.moreno_osorio_k2_min(b * k1, M)
    assert not G.satisfies(k1, 0.999 * rhs, M, b_min=b_min)
    with pytest.raises(ValueError):
        G.k2_lower_bound(k1, M, 0.0)
    with pytest.raises(ValueError):
        G.k2_lower_bound(k1, M, 1.2)


def test_paper_gains_against_the_double_integrator_bound():
    """rho = 2 sin t: M = 2 -> k2 > 6.125 for k1 = 8: the paper's k2 = 6 is just below the
    sufficient condition (it converges anyway, test_super_twisting; the condition is not
    necessary)."""
    assert G.moreno_osorio_k2_min(8.0, 2.0) == pytest.approx(6.125)
    assert not G.satisfies(8.0, 6.0, 2.0)
    assert G.satisfies(8.0, 6.2, 2.0)


@pytest.mark.parametrize('margin', [1.05, 1.1, 2.0])
@pytest.mark.parametrize('b_min', [1.0, 0.8])
def test_derive_satisfies_with_margin(margin, b_min):
    L = np.array([6.6, 1.9, 13.4, 2.0, 31.2, 3.8])
    M = np.array([23.7, 2.1, 11.2, 5.0, 55.5, 6.1])
    k1, k2 = G.derive(L, M, margin=margin, t_s=4.0, k1_min=8.0, b_min=b_min)
    assert np.all(k1 >= 8.0) and np.all(k1 >= 1.5 * np.sqrt(M) / b_min - 1e-12)
    assert np.all(G.satisfies(k1, k2, M, L, t_s=4.0, b_min=b_min, margin=margin))
    rhs = np.maximum(G.k2_lower_bound(k1, M, b_min), 4 * L / (b_min * 4.0))
    np.testing.assert_allclose(k2 / rhs, margin)
    np.testing.assert_allclose(G.achieved_margin(k1, k2, M, L, 4.0, b_min), margin)
    # a slightly larger disturbance derivative is no longer covered with the margin
    assert not np.all(G.satisfies(k1, k2, M * 1.05, L, t_s=4.0, b_min=b_min, margin=margin))


def test_derive_rejects_bad_input():
    with pytest.raises(ValueError):
        G.derive(1.0, 1.0, margin=1.0)
    with pytest.raises(ValueError):
        G.derive(-1.0, 1.0)
    with pytest.raises(ValueError):
        G.derive(1.0, 0.0)          # k1 = 1.5 sqrt(0) = 0 without a floor
    with pytest.raises(ValueError):
        G.derive(1.0, 1.0, b_min=0.0)


def test_measure_disturbance_on_a_known_plant():
    """e'' = u + rho with rho = 3 sin(2t); u arbitrary: recovers L, M (b = 1, eq. 1)."""
    t = np.arange(0, 6, DT)
    u = np.stack([np.sin(5 * t + j) for j in range(6)], axis=1)
    rho = 3.0 * np.sin(2 * t)[:, None] * np.ones((1, 6))
    e_dot = np.zeros_like(u)
    for k in range(len(t) - 1):  # exact for piecewise-constant u + rho sampled at t_k
        e_dot[k + 1] = e_dot[k] + DT * (u[k] + rho[k])
    m = G.measure_disturbance(e_dot, u, DT, smooth=51)
    np.testing.assert_allclose(m['L'], 3.0, rtol=3e-3)    # 0.1 s average of sin 2t: -0.17 %
    np.testing.assert_allclose(m['M'], 6.0, rtol=2e-2)
    m1 = G.measure_disturbance(e_dot, u, DT)            # default: no smoothing
    np.testing.assert_allclose(m1['M'], 6.0, rtol=2e-2)


def stc_plant(k2, b=0.8, k1=8.0, k_fr=30.0, t_s=4.0, T=6.0):
    """Eq. 6 on e'' = b u + rho0(t), rho0 = 2 sin t + 1, one coordinate per column."""
    m = 6
    tbg = TimeBaseGenerator(t_s)
    stc = SuperTwisting(m, k_fr, k1, k2)
    e1i = np.linspace(0.2, 1.0, m)
    e1, e2 = e1i.copy(), np.zeros(m)
    n = int(round(T / DT))
    rec = {k: np.zeros((n + 1, m)) for k in ('e2', 'u', 'ff', 'e2d')}
    for k in range(n + 1):
        t = k * DT
        h1, h2, h1d, h2d, h1dd, h2dd = tbg.evaluate_scalar(t)
        e1d, e2d, ff = h1 * e1i, h1d * e1i, h1dd * e1i
        u = stc.update(e1, e2, e1d, e2d, ff, DT).copy()
        for key, val in (('e2', e2), ('u', u), ('ff', ff), ('e2d', e2d)):
            rec[key][k] = val
        acc = b * u + 2.0 * np.sin(t) + 1.0
        e1 = e1 + DT * e2 + 0.5 * DT * DT * acc
        e2 = e2 + DT * acc
    return rec


def test_psi_is_gain_independent_and_b_is_identified():
    """The point of the decomposition (P): with the control coefficient b taken out, the
    measured bounds do not grow with the gains; measured as rho = e'' - u they do."""
    low, high = stc_plant(k2=6.0), stc_plant(k2=60.0, k1=20.0)

    def psi_bounds(rec, k_fr=30.0):
        return G.measure_disturbance(rec['e2'], rec['u'], DT, achieved=rec['u'], ff=rec['ff'],
                                     e_dot_ref=rec['e2d'], k_fr=k_fr, b=0.8)

    def naive(rec):
        return G.measure_disturbance(rec['e2'], rec['u'], DT)

    p_low, p_high = psi_bounds(low), psi_bounds(high)
    # psi = rho0 - 0.2 (ff - k_fr eps2): |rho0'| <= 2 plus the TBG feed-forward's share
    np.testing.assert_allclose(p_high['M'], p_low['M'], rtol=0.02)
    np.testing.assert_allclose(p_high['L'], p_low['L'], rtol=0.02)
    assert np.all(naive(high)['M'] > 2.0 * naive(low)['M'])
    # identification: biased low by ~(1 - b) k_fr b dt / 2 = 0.005 (the sampled eps2 echoes
    # the chattering of w one period later)
    np.testing.assert_allclose(p_high['b_hat'], 0.8 - 0.005, atol=0.003)
    assert np.all(p_high['b_fit_r2'] > 0.9)


@pytest.fixture(scope='module')
def fresh_case3():
    """The fixed point derived afresh, in-process, from case 3 (as `ptc gains --from-run 3`
    and bench_paper's gains_check do): ~5 closed loops of 6 s, a few seconds."""
    return G.derive_from_run(3, load_gains('paper'), margin=1.1, progress=lambda *a: None)


def test_derive_from_run_is_self_consistent(fresh_case3):
    """The fixed point on the paper's case 3: the final gains satisfy (C) with the margin for
    the bounds measured in the run made with those same gains."""
    base = load_gains('paper')
    res = fresh_case3
    assert res['covered'] and res['b_min'] == pytest.approx(0.8)
    final = res['history'][-1]
    assert np.all(G.satisfies(res['k1'], res['k2'], final['M_measured'], final['L_measured'],
                              base.t_s, res['b_min'], margin=1.1))
    assert np.all(np.array(final['achieved_margin']) >= 1.1 - 1e-3)
    # b = model scale = 0.8 (gains.py docstring), confirmed by the identification
    np.testing.assert_allclose(final['b_identified'], 0.8, atol=0.02)
    assert final['e_p_tf_m'] < 1e-3 and final['e_Q_tf'] < 1e-3
    assert res['history'][0]['e_Q_tf'] > 1e-3       # the paper's gains do not converge
    assert len(res['history']) <= 7


def test_cli_writes_a_loadable_gain_set(tmp_path, capsys):
    rc = gain_cli.main(['--L', '1', '2', '3', '4', '5', '6', '--M', '10', '--margin', '1.2',
                 '--b-min', '0.8', '--name', 'unit', '--out-dir', str(tmp_path)])
    assert rc == 0
    path = tmp_path / 'gains_unit.yaml'
    doc = yaml.safe_load(path.read_text())
    d = doc['derivation']
    assert d['margin'] == 1.2 and 'Moreno' in d['condition'] and d['b_min'] == 0.8
    gs = load_gain_set(str(path))
    assert G.satisfies(np.array(gs.gains.k1), np.array(gs.gains.k2), 10.0, b_min=0.8,
                       margin=1.2).all()
    assert gs.gains.k_fr == (30.0,) * 6             # the other gains come from the base set


def test_committed_derived_set_covers_its_measured_bounds():
    gs = load_gain_set('derived')
    d = gs.derivation
    k1, k2 = np.array(gs.gains.k1), np.array(gs.gains.k2)
    assert d['source']['bounds_covered'] is True
    assert G.satisfies(k1, k2, np.array(d['M']), np.array(d['L']), t_s=gs.gains.t_s,
                       b_min=d['b_min'], margin=d['margin']).all()
    # ... and the bounds measured in the check run made with these very gains
    check = d['source']['iterations'][-1]
    np.testing.assert_allclose(check['k2'], k2, rtol=1e-6)
    assert G.satisfies(k1, k2, np.array(check['M_measured']), np.array(check['L_measured']),
                       t_s=gs.gains.t_s, b_min=d['b_min'], margin=d['margin']).all()
    assert d['git_revision']


# Tolerances of the committed set against a fresh derivation. k1 = max(1.5 sqrt(M) / b_min, 8)
# is 8 except for qy, where it moves with sqrt(M): 1e-4. k2 follows M itself, and the
# bounds measured since the set was derived (git ae45cd5) have moved with the controller's
# arithmetic (the performance work changed torques by ~1e-5 N m, README): measured at HEAD
# the fresh k2 differ by 1.5 % (x) and 0.9 % (qx), the others < 1e-4. 2 % holds that and
# still catches a change of the margin (k2 is proportional to it: 1.1 -> 1.05 is -4.5 %).
K1_RTOL, K2_RTOL = 1e-4, 0.02


def test_committed_derived_set_is_reproduced_by_a_fresh_derivation(fresh_case3):
    committed = load_gain_set('derived')
    k1, k2 = np.array(committed.gains.k1), np.array(committed.gains.k2)
    assert fresh_case3['covered']
    rel1 = np.abs(fresh_case3['k1'] - k1) / k1
    rel2 = np.abs(fresh_case3['k2'] - k2) / k2
    print(f'fresh vs committed: k1 rel. diff {rel1.max():.1e}, k2 rel. diff {rel2.round(4)}')
    np.testing.assert_allclose(fresh_case3['k1'], k1, rtol=K1_RTOL)
    np.testing.assert_allclose(fresh_case3['k2'], k2, rtol=K2_RTOL)
    d = committed.derivation
    assert d['margin'] == 1.1 and d['b_min'] == pytest.approx(0.8)


def test_committed_derived_set_covers_the_bounds_of_a_fresh_run():
    """README: the gains cover the bounds measured with them, margin 1.1; measured again now,
    in a fresh case-3 run with the committed set (not the numbers stored in the file)."""
    gs = load_gain_set('derived')
    g = gs.gains
    run = G.closed_loop(3, g, model_scale=0.8, disturbance=True)
    m = G.measure_run(run, g, gs.derivation['b_min'])
    achieved = G.achieved_margin(np.array(g.k1), np.array(g.k2), m['M'], m['L'], g.t_s,
                                 gs.derivation['b_min'])
    e_p, e_q = G.errors_at(run, g.t_s)[:2]
    print(f'committed set in a fresh run: achieved margins {np.round(achieved, 4)}, '
          f'|e_p(t_f)| {e_p:.1e} m, |e_Q(t_f)| {e_q:.1e}')
    assert np.all(achieved >= 1.1 - 1e-3)
    assert e_p < 1e-3 and e_q < 1e-3
