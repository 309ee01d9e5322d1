"""Gains for a class of reaches (tools/gain_reaches.py, ``ptc gains --from-reaches``): how a
round's bounds are combined over the reaches, the CLI end to end on a tiny set, and the
committed ``reaches`` gain set against its own provenance."""
import numpy as np
import pytest
import yaml

from ptc_controller.core.gains import load_gain_set
from ptc_controller.tools import gain_cli
from ptc_controller.tools import gain_derivation as G
from ptc_controller.tools.gain_reaches import combine_reaches
from ptc_controller.core.gains import Gains


def meta(L, M, b, r2, e_p, e_q):
    m = {'L': np.full(6, L, float), 'M': np.full(6, M, float), 'b_hat': np.full(6, b, float),
         'b_fit_r2': np.full(6, r2, float)}
    e = {'e_p_tf_m': e_p, 'e_Q_tf': e_q, 'clamped_periods': 0, 'regular_fraction': 0.9}
    return m, e


def test_bounds_come_from_the_converged_reaches_only():
    metas = [meta(1.0, 10.0, 0.80, 0.99, 1e-6, 1e-6),       # converged
             meta(5.0, 1e5, 0.50, 0.99, 0.2, 0.5),          # failed: ignored for the bounds
             meta(2.0, 30.0, 0.79, 0.95, 1e-5, 1e-5)]       # converged
    bounds, entry = combine_reaches(metas, 3, Gains())
    np.testing.assert_allclose(bounds['L'], 2.0)
    np.testing.assert_allclose(bounds['M'], 30.0)
    np.testing.assert_allclose(bounds['b_hat'], 0.79)        # smallest well-fitted b
    assert entry['converged_tf'] == 2 and entry['bounds_from_reaches'] == [0, 2]
    assert entry['M_all_reaches'][0] == pytest.approx(1e5)   # reported, not used
    assert entry['e_p_tf_m'] == 0.2 and entry['reaches'] == 3


def test_without_a_converged_reach_every_reach_counts():
    metas = [meta(1.0, 10.0, 0.8, 0.5, 0.1, 0.1), meta(3.0, 20.0, 0.8, 0.5, 0.2, 0.2)]
    bounds, entry = combine_reaches(metas, 0, Gains())
    np.testing.assert_allclose(bounds['M'], 20.0)
    assert entry['converged_tf'] == 0 and entry['bounds_from_reaches'] == [0, 1]
    assert not np.isfinite(bounds['b_hat']).any()            # no fit with R^2 >= 0.9


def test_cli_from_reaches_writes_a_gain_set_with_its_provenance(tmp_path):
    rc = gain_cli.main(['--from-reaches', '2', '--seed', '1000', '--iterations', '1',
                        '--base', 'derived', '--name', 'unit', '--out-dir', str(tmp_path)])
    doc = yaml.safe_load((tmp_path / 'gains_unit.yaml').read_text())
    src = doc['derivation']['source']
    assert rc in (0, 1) and (rc == 0) == src['bounds_covered']
    assert len(src['iterations']) == 2 and src['iterations'][0]['reaches'] == 2
    assert '--from-reaches 2' in doc['derivation']['command']


def test_committed_reaches_set_is_what_its_last_round_derived():
    gs = load_gain_set('reaches')
    d = gs.derivation
    rounds = d['source']['iterations']
    assert 'seed 1000' in d['source']['reaches']
    k1, k2 = G.derive(np.array(d['L']), np.array(d['M']), d['margin'], gs.gains.t_s,
                      k1_min=8.0, b_min=d['b_min'])
    np.testing.assert_allclose(gs.gains.k1, k1, rtol=1e-5)
    np.testing.assert_allclose(gs.gains.k2, k2, rtol=1e-5)
    # the bounds only grow: every round before the kept gains' own is covered by the bounds
    # they were derived from (a stopped derivation also measured one more round)
    used = rounds[:-2] if d['source']['stopped'] else rounds[:-1]
    assert used
    for r in used:
        # (the round records keep 4 decimals, the derivation block 6)
        assert np.all(np.array(r['M_measured']) <= np.array(d['M']) + 1e-4)
    np.testing.assert_allclose(rounds[len(used)]['k2'], gs.gains.k2, rtol=1e-5)
