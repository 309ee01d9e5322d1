"""Issue 13's measurement side: chained reaches, per-row verdicts and causes, the random-reach
tables of ``ptc bench paper``. Fast (tiny in-process runs, no ROS)."""
import json
import math

import numpy as np
import pytest

from ptc_controller.tools import bench_paper as B
from ptc_controller.tools import sweep as S
from ptc_controller.tools import sweep_causes as SC
from ptc_controller.tools.bench_paper import sweep_report as R
from ptc_controller.tools.bench_paper.sweeps import worst_rows

ROW_FIELDS = ('mode', 'condition', 't_s', 'controller', 'reach', 'model_scale', 'disturbance',
              'after_s', 't0', 'goal_p', 'goal_q', 'q_goal', 'q_start', 'qd_start', 'q_end',
              'qd_end', 't_end', 'e_p_tf_m', 'e_Q_tf', 'converged_tf', 'converged_after',
              'hard_limit_crossed', 'max_limit_crossing_rad', 'peak_arm_joint_speed_rad_s',
              'over_speed', 'peak_torque_nm', 'peak_commanded_torque_nm', 'clamped_time_s',
              'torque_at_limit_time_s', 'damped_at_tf', 'limit_active_at_tf', 'goal_plan', 'ok',
              'causes', 'primary_cause', 'wall_s')


@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    """`python -m ptc_controller.tools.sweep` on 1 independent reach + 1 chain of 3 goals."""
    out = tmp_path_factory.mktemp('sweep') / 'sweep.json'
    assert S.main(['--starts', '1', '--chains', '1', '--chain-length', '3', '--t-s', '0.4',
                   '--after', '0.1', '--conditions', 'uncertain_derived', '--workers', '1',
                   '--out', str(out)]) == 0
    return json.loads(out.read_text())


def test_tiny_chained_sweep_rows_have_every_field(tiny):
    rows = tiny['runs']
    assert [r['mode'] for r in rows] == ['chained'] * 3 + ['independent']
    for r in rows:
        assert 'error' not in r, r
        missing = [k for k in ROW_FIELDS if k not in r]
        assert not missing, missing
        assert r['reach'] == 'goal_aware' and r['condition'] == 'uncertain_derived'
        assert r['ok'] == SC.run_ok(r) and r['causes'] == SC.causes(r)
        assert 'feasible' in r['goal_plan'] and 'verdict' in r['goal_plan']
    assert [r['link'] for r in rows[:3]] == [0, 1, 2]
    assert tiny['settings']['chains'] == 1 and tiny['settings']['runs'] == 4
    cell = tiny['chained_summary']['uncertain_derived']['0.4']
    assert cell['runs'] == 3 and cell['not_converged_tf']['runs'] == sum(
        not r['ok'] for r in rows[:3])


def test_chained_start_is_the_previous_end_state(tiny):
    chain = [r for r in tiny['runs'] if r['mode'] == 'chained']
    assert chain[0]['qd_start'] == [0.0] * 8 and chain[0]['t0'] == 0.0
    assert chain[0]['q_start'] == pytest.approx(tiny['chains'][0]['q0'], abs=1e-12)
    for prev, nxt in zip(chain, chain[1:]):
        assert nxt['q_start'] == prev['q_end'] and nxt['qd_start'] == prev['qd_end']
        assert nxt['t0'] == prev['t_end'] == pytest.approx(prev['t0'] + 0.5)
        assert np.abs(prev['qd_end']).max() > 0            # carried over moving, not at rest
    goals = tiny['chains'][0]['goals']
    np.testing.assert_allclose([r['goal_p'] for r in chain], [g['goal_p'] for g in goals])


def test_chains_are_seeded_and_reachable():
    a = S.make_chains(2, 3, seed=5, sampler=S.sample_configuration)
    assert a == S.make_chains(2, 3, seed=5, sampler=S.sample_configuration)
    assert a != S.make_chains(2, 3, seed=6, sampler=S.sample_configuration)
    for g in a[1]['goals']:
        e_p, e_q = S.pose_error(np.array(g['q_goal']), np.array(g['goal_p']),
                                np.array(g['goal_q']))
        assert e_p < 1e-12 and e_q < 1e-9


def row(ok=True, crossed=False, damped=False, limit=False, clamped=0.0, speed=1.0, plan=None,
        **kw):
    """A constructed sweep row (the fields the verdict and the causes read)."""
    r = {'mode': 'independent', 'condition': 'nominal', 't_s': 2.0, 'converged_tf': ok,
         'converged_after': ok, 'hard_limit_crossed': crossed, 'damped_at_tf': damped,
         'limit_active_at_tf': limit, 'clamped_time_s': clamped, 'torque_at_limit_time_s': 0.0,
         'over_speed': speed > math.pi / 2, 'peak_arm_joint_speed_rad_s': speed,
         'rejected_commands': 0, 'e_p_tf_m': 1e-4 if ok else 0.01, 'e_Q_tf': 1e-5,
         'peak_torque_nm': 5.0, 'peak_commanded_torque_nm': 5.0, 'wall_s': 1.0,
         'max_limit_crossing_rad': 0.05 if crossed else 0.0, 'rejected_commands_fraction': 0}
    if plan is not None:
        r['goal_plan'] = plan
    r.update(kw)
    return r


FEASIBLE = {'verdict': 'ok', 'accepted': True, 'feasible': True}
INFEASIBLE = {'verdict': 'ok', 'accepted': True, 'feasible': False}
REJECTED = {'verdict': 'unreachable', 'accepted': False, 'feasible': True}


def test_cause_counts_add_up_and_come_from_the_row_data():
    rows = [row(), row(plan=FEASIBLE),                              # successes
            row(ok=True, crossed=True),                             # converged but crossed
            row(ok=False, damped=True, limit=True, speed=3.0),
            row(ok=False, plan=INFEASIBLE, clamped=0.1),
            row(ok=False, plan=REJECTED),
            row(ok=False),                                          # none of these
            row(ok=False, limit=True, plan=FEASIBLE),
            {'mode': 'independent', 'condition': 'nominal', 't_s': 2.0, 'error': 'boom'}]
    for r in rows:
        r['causes'] = ['hard_limit_crossed']       # stale stored causes must not be used
    c = SC.count_causes(rows)
    assert c['runs'] == 7 == sum(c['primary'].values())
    assert c['primary'] == {**{k: 0 for k in SC.CAUSES + (SC.NONE,)},
                            'run_error': 1, 'rejected_at_goal_time': 1,
                            'infeasible_at_goal_time': 1, 'hard_limit_crossed': 1,
                            'pose_level_damped_at_tf': 1, 'limit_row_active_at_tf': 1,
                            SC.NONE: 1}
    assert c['flags']['limit_row_active_at_tf'] == 2 and c['flags']['over_speed'] == 1
    assert c['flags']['torque_clamped'] == 1
    assert SC.primary_cause(row(ok=False, crossed=True, damped=True)) == 'hard_limit_crossed'
    assert SC.causes(row(ok=False, crossed=True, damped=True)) == [
        'hard_limit_crossed', 'pose_level_damped_at_tf']
    g = SC.goal_time_split(rows)
    assert g == {'planned': 4, 'infeasible': 1, 'infeasible_ok': 0, 'rejected': 1,
                 'ok_fraction_feasible': 0.5}
    assert SC.target_fraction(S.CONDITIONS['nominal']) == 0.95
    assert SC.target_fraction(S.CONDITIONS['uncertain_derived']) == 0.90


def test_summary_cell_counts_errors_and_flags_targets():
    rows = [row(t_s=ts) for ts in (1.0, 2.0)] + [row(ok=False, t_s=2.0, plan=INFEASIBLE),
                                                  dict(row(t_s=2.0), error='x')]
    s = S.summarise(rows, ['nominal'], (1.0, 2.0))['nominal']
    assert s['2']['runs'] == 3 and s['2']['failed_runs'] == 1
    assert s['2']['ok_fraction'] == pytest.approx(1 / 3)          # the error row is a failure
    assert s['2']['target_applies'] and s['2']['target_met'] is False
    assert not s['1']['target_applies'] and s['1']['target_met'] is None
    assert s['2']['goal_time']['infeasible'] == 1
    assert s['2']['not_converged_tf']['primary']['run_error'] == 1


def synthetic_sweep(controller='stc'):
    rows = []
    for mode in ('independent', 'chained'):
        for ts in (1.0, 2.0):
            for cond in ('nominal', 'uncertain_derived'):
                rows += [row(mode=mode, t_s=ts, condition=cond, plan=FEASIBLE),
                         row(ok=False, mode=mode, t_s=ts, condition=cond, limit=True,
                             plan=INFEASIBLE)]
    conds = ['nominal', 'uncertain_derived']
    settings = {'n_starts': 1, 'chains': 1, 'chain_length': 1, 'seed': 0, 'reach': 'goal_aware',
                'controller': controller, 't_s_values': [1.0, 2.0], 'after_s': 1.0,
                'base_range_m': 0.5, 'workers': 1, 'runs': len(rows), 'wall_s': 3.0,
                'estimated_wall_s': 4.0, 'in_process': 'no ROS',
                'conditions': {c: S.CONDITIONS[c] for c in conds}}
    return {'settings': settings, 'runs': rows,
            'summary': S.summarise(rows, conds, (1.0, 2.0), 'independent'),
            'chained_summary': S.summarise(rows, conds, (1.0, 2.0), 'chained')}


def test_report_renders_the_random_reach_tables(tmp_path):
    from test_bench_paper import synthetic_results      # the Section 5 part of the results
    ours, peer = synthetic_sweep(), synthetic_sweep('tsid-minjerk')
    worst = worst_rows(ours['runs'])
    assert worst['nominal']['chained']['converged_tf'] is False
    results = synthetic_results()
    results.update(sweep={k: ours[k] for k in ('settings', 'summary', 'chained_summary')},
                   sweep_peer={k: peer[k] for k in ('settings', 'summary', 'chained_summary')},
                   sweep_estimate={'simulated_s': 10.0, 'ours_wall_per_sim_s': 0.5,
                                   'peer_wall_per_sim_s': 0.2, 'workers': 1},
                   worst={'nominal': {'chained': {
                       'row': {**worst['nominal']['chained'], 'chain': 0, 'link': 0,
                               'causes': SC.causes(worst['nominal']['chained'])},
                       'figure': 'worst_nominal_chained.png', 'rerun_e_p_tf_m': 0.01,
                       'rerun_agrees': True}}})
    B.write_report(B.clean(results), tmp_path)
    report, headline = (tmp_path / 'report.md').read_text(), (tmp_path / 'headline.md').read_text()
    assert '| chained | uncertain_derived | 90 % | 50 % / 50 % | **50 % / 50 %** | 1 of 2 (0) |' \
        in headline
    assert '## Random reaches (issue 13)' in report and '### Ours beside the TSID peer' in report
    assert '| independent | nominal | 2 s | 2 | 50 % (target 95 %: NOT met) |' in report
    assert '| 1 (0 ok); 100 % of the feasible ok |' in report
    assert '| chained | nominal | 2 s | 50 % / 50 % |' in report          # ours / TSID
    assert '| independent | nominal | 1 s | 1 | 1 (1) | 0 (1) |' in report   # causes
    assert '![worst nominal chained](worst_nominal_chained.png)' in report
    assert '**Random reaches, chained, nominal**' in report


def test_tsid_peer_chained_tiny():
    pytest.importorskip('tsid')
    res = S.run_sweep(n_starts=0, chains=1, chain_length=2, t_s_values=(0.3,),
                      conditions=['nominal'], workers=1, after_s=0.1, progress=None,
                      controller='tsid-minjerk', estimate=False)
    a, b = res['runs']
    assert 'error' not in a and b['q_start'] == a['q_end'] and b['qd_start'] == a['qd_end']
    assert a['reach'] is None and 'qp_failed' in SC.CAUSES and a['ok'] == SC.run_ok(a)
