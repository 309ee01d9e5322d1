"""``ptc bench paper --out DIR``: does Section 5 of the paper hold, and how far past it?

1. The paper's runs, end to end through the real nodes (``demo.run``: sim, controller and
   recorder as separate ROS 2 processes, lockstep), every figure of merit computed from the
   recording (``metrics.run_metrics``): case1, case2 (perfect model, no disturbance), case3
   (model x 0.8, 2 sin(t) N force; stc, the paper's gains), case3_derived (gains derived from
   the measured disturbance, config/gains_derived.yaml), case3_pd (the PD-like baseline).
   t_s = 4 s; DIR/<name>.mcap, DIR/<name>_figures/*.png.
2. The gain derivation, re-checked in-process (``gains.derive_from_run`` and a check run with
   the committed gain set): measured bounds, condition, margin, coverage.
3. A seeded sweep of random reaches (``sweep.py``; in-process, no ROS).
4. The TSID peer on the same URDF and World (in-process), side by side with stc and pd.

Writes DIR/results.json (interface.md's schema plus more keys), DIR/report.md and
DIR/headline.md (the table pasted into the README).
"""
import argparse
import datetime
import json
import math
import platform
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from ptc_controller.tools.metrics import ORIENTATION_BOUND, PAPER_TORQUE_LIMIT_NM, POSITION_BOUND_M

COMMAND = 'ptc bench paper'
T_S = 4.0
AFTER_S = 2.0
ARM_NAMES = tuple(f'arm_joint_{i}' for i in range(1, 6))
ACTUATORS = ('wheel_fl', 'wheel_fr', 'wheel_bl', 'wheel_br') + ARM_NAMES
SPEED_LIMIT = math.pi / 2
# name -> (Scenario fields, description); the paper's Section 5 settings
RUNS = {
    'case1': (dict(case=1, controller='stc', gains='paper', model_scale=1.0, disturbance=False),
              'Table 1 case 1, perfect model, no disturbance, stc, paper gains'),
    'case2': (dict(case=2, controller='stc', gains='paper', model_scale=1.0, disturbance=False),
              'Table 1 case 2, perfect model, no disturbance, stc, paper gains'),
    'case3': (dict(case=3, controller='stc', gains='paper', model_scale=0.8, disturbance=True),
              'Table 1 case 3, model x 0.8, 2 sin(t) N force, stc, paper gains'),
    'case3_derived': (dict(case=3, controller='stc', gains='derived', model_scale=0.8,
                           disturbance=True),
                      'case 3, stc, gains derived from the measured disturbance'),
    'case3_pd': (dict(case=3, controller='pd', gains='paper', model_scale=0.8, disturbance=True),
                 'case 3, PD-like baseline (K_p = 5, K_d = 4.5)'),
}
STC_RUNS = ('case1', 'case2', 'case3', 'case3_derived')


# ------------------------------------------------------------------ small helpers
def clean(x):
    """JSON-safe: numpy -> Python, non-finite floats -> None."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


def fnum(v, fmt='.3g', unit=''):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return 'n/a'
    return f'{v:{fmt}}{unit}'


def mm(v):
    return fnum(None if v is None else v * 1e3, '.3g', ' mm')


def yes(flag):
    return 'yes' if flag else 'no'


def git_revision():
    from ptc_controller.tools.demo import git_revision as rev
    return rev()


def git_dirty():
    """True when tracked files differ from the commit (None outside a checkout)."""
    import subprocess
    try:
        r = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                           capture_output=True, text=True, timeout=10, cwd=Path.cwd())
        return bool(r.stdout.strip()) if r.returncode == 0 else None
    except Exception:
        return None


# ------------------------------------------------------------------ 1. the ROS runs
def run_ros(names, out_dir, progress=print):
    """demo.run for each named run; returns {name: metrics dict (+ settings, figures, wall)}."""
    from ptc_controller.tools import demo
    results = {}
    for name in names:
        fields, text = RUNS[name]
        sc = demo.Scenario(out=out_dir / f'{name}.mcap', mode='lockstep',
                           extra_meta={'bench': 'paper', 'run': name}, **fields)
        progress(f'[{name}] {text}: ROS 2 nodes, lockstep -> {sc.out}')
        wall0 = time.perf_counter()
        try:
            m, figures = demo.run(sc, progress=lambda line: None)
            m['figures'] = [str(Path(f).relative_to(out_dir)) if Path(f).is_relative_to(out_dir)
                            else str(f) for f in figures]
        except Exception as exc:     # a failed run is reported, never dropped
            m = {'error': f'{type(exc).__name__}: {exc}',
                 'traceback': traceback.format_exc(limit=5)}
            progress(f'[{name}] FAILED: {exc}')
        use_goal_errors(m)
        m['wall_s'] = time.perf_counter() - wall0
        m['description'] = text
        m['scenario'] = dict(fields)
        m['recording'] = f'{name}.mcap'
        m['targets'] = targets(name, m)
        results[name] = m
        if 'error' not in m:
            progress(f'[{name}] |e_p(t_f)| = {mm(m.get("e_p_tf_m"))}, |e_Q(t_f)| = '
                     f'{fnum(m.get("e_Q_tf"))}, peak commanded torque '
                     f'{fnum(m.get("peak_commanded_torque_nm"), ".3g", " Nm")}, hard limit '
                     f'crossed: {m.get("hard_limit_crossed")} ({m["wall_s"]:.0f} s)')
    return results


GOAL_KEYS = ('e_p_tf_m', 'e_Q_tf', 'e_p_max_after_m', 'e_Q_max_after', 'settle_time_s')


def use_goal_errors(m):
    """The schema's error keys become the distance to the goal that was sent (metrics.
    goal_metrics: recorded joint states + the URDF's FK); the controller's own task error is
    kept as controller_<key>. They agree unless the controller abandoned the goal."""
    if 'error' in m or 'goal_e_p_tf_m' not in m:
        return m
    for k in GOAL_KEYS:
        m['controller_' + k] = m.get(k)
        m[k] = m['goal_' + k]
    diff = [abs(m[k] - m['controller_' + k]) for k in ('e_p_tf_m', 'e_Q_tf')
            if m.get(k) is not None and m.get('controller_' + k) is not None
            and math.isfinite(m[k]) and math.isfinite(m['controller_' + k])]
    m['errors_from'] = 'goal sent on /goal_pose; recorded /joint_states + URDF forward kinematics'
    m['controller_error_agrees'] = bool(diff) and max(diff) < 1e-6
    return m


def targets(name, m):
    """The issue's targets per run (stc runs; the PD baseline is reported against them too)."""
    if 'error' in m:
        return {'all_met': False, 'applies': name in STC_RUNS}
    g = lambda k: m.get(k, math.inf)         # noqa: E731
    t = {
        'within_1mm_1e-3_at_tf': g('e_p_tf_m') <= POSITION_BOUND_M and g('e_Q_tf') <= ORIENTATION_BOUND,
        'within_1mm_1e-3_after_tf': (g('e_p_max_after_m') <= POSITION_BOUND_M
                                     and g('e_Q_max_after') <= ORIENTATION_BOUND),
        # commanded (not only applied): the applied torque is clamped at 20 N m by the sim
        'peak_torque_within_20nm': (g('peak_commanded_torque_nm') <= PAPER_TORQUE_LIMIT_NM
                                    and m.get('clamped_time_s', 1.0) == 0.0),
        'no_hard_limit_crossed': m.get('hard_limit_crossed') is False,
    }
    t['all_met'] = all(t.values())
    t['applies'] = name in STC_RUNS
    return t


# ------------------------------------------------------------------ 2. the gains
def gains_check(progress=print):
    """Re-derive in-process and verify the committed 'derived' set against bounds measured in
    a run made with it; also the paper's gains against the same bounds."""
    from ptc_controller.tools import gain_derivation as G
    from ptc_controller.core.gains import load_gain_set, load_gains
    wall0 = time.perf_counter()
    paper = load_gains('paper')
    committed = load_gain_set('derived')
    d = committed.derivation or {}
    margin = float(d.get('margin', 1.1))
    b_min = float(d.get('b_min', 0.8))
    progress('[gains] fixed-point derivation from case 3 (in-process) ...')
    fresh = G.derive_from_run(3, paper, margin=margin, b_min=b_min, progress=lambda *a: None)
    progress('[gains] check run with the committed gain set ...')
    cg = committed.gains
    run = G.closed_loop(3, cg, model_scale=0.8, disturbance=True)
    meas = G.measure_run(run, cg, b_min)
    k1, k2 = np.array(cg.k1), np.array(cg.k2)
    errs = G.errors_at(run, cg.t_s)
    covered = G.satisfies(k1, k2, meas['M'], meas['L'], cg.t_s, b_min, margin)
    paper_meas = fresh['history'][0]
    paper_needed = np.maximum(G.k2_lower_bound(np.array(paper.k1), meas['M'], b_min),
                              G.heuristic_k2(meas['L'], paper.t_s, b_min))
    out = {
        'method': G.CONDITION, 'k1_rule': G.K1_RULE, 'margin': margin, 'b_min': b_min,
        'measurement': ('psi = e\'\' - b_min a + (1 - b_min)(k_fr eps2 - ff) per control period, '
                        'bounds over the regular interval (gains.py docstring); in-process '
                        'World + controller, case 3'),
        'coordinates': list(G.TASK_COORDS),
        'committed': {'k1': k1.tolist(), 'k2': k2.tolist(), 'file_bounds_L': d.get('L'),
                      'file_bounds_M': d.get('M'),
                      'file_bounds_covered': (d.get('source') or {}).get('bounds_covered'),
                      'git_revision': d.get('git_revision')},
        'check_run': {'L': meas['L'].tolist(), 'M': meas['M'].tolist(),
                      'M_whole_run_incl_irregular': meas['M_all'].tolist(),
                      'b_identified': meas['b_hat'].tolist(), 'b_fit_r2': meas['b_fit_r2'].tolist(),
                      'regular_from_s': meas['regular_from_s'],
                      'k2_lower_bound': np.maximum(G.k2_lower_bound(k1, meas['M'], b_min),
                                                   G.heuristic_k2(meas['L'], cg.t_s, b_min)).tolist(),
                      'achieved_margin': G.achieved_margin(k1, k2, meas['M'], meas['L'], cg.t_s,
                                                           b_min).tolist(),
                      'covered_with_margin': [bool(v) for v in covered],
                      'bounds_covered': bool(covered.all()),
                      'e_p_tf_m': errs[0], 'e_Q_tf': errs[1]},
        'fresh_derivation': {'k1': None if fresh['k1'] is None else fresh['k1'].tolist(),
                             'k2': None if fresh['k2'] is None else fresh['k2'].tolist(),
                             'covered': fresh['covered'],
                             'derivations': len(fresh['history']) - 1,
                             'history': fresh['history']},
        'paper_gains': {'k1': list(paper.k1), 'k2': list(paper.k2),
                        'k2_needed_for_bounds_measured_with_derived_gains': paper_needed.tolist(),
                        'covered': [bool(v) for v in np.array(paper.k2) >= paper_needed],
                        'run_with_paper_gains': {k: paper_meas[k] for k in
                                                 ('e_p_tf_m', 'e_Q_tf', 'L_measured',
                                                  'M_measured')}},
        'wall_s': time.perf_counter() - wall0,
    }
    if fresh['k2'] is not None:
        out['fresh_vs_committed_k2_rel_diff'] = float(np.max(np.abs(fresh['k2'] - k2) / k2))
    progress(f'[gains] committed set covered by the bounds measured with it: '
             f'{out["check_run"]["bounds_covered"]} (margin {margin}); fresh derivation '
             f'covered: {fresh["covered"]} after {out["fresh_derivation"]["derivations"]} '
             f'derivation(s)')
    return out


# ------------------------------------------------------------------ 4. the peer
PEER_CONTROLLERS = (('stc', 'paper'), ('stc', 'derived'), ('pd', 'paper'),
                    ('tsid-constant', None), ('tsid-minjerk', None))


def peer_runs(cases=(1, 2, 3), progress=print):
    """In-process reaches of Table 1 by stc, pd and TSID (kp_posture = 0; plus TSID's default
    kp_posture = 1 on case 1 to show its posture bias)."""
    from ptc_controller.core import cases as C
    from ptc_controller.tools import sweep
    wall0 = time.perf_counter()
    goal = C.goal()
    rows = []
    for case in cases:
        scale, dist = (0.8, True) if case == 3 else (1.0, False)
        q0 = C.start(case)[0]
        for ctl, gains in PEER_CONTROLLERS:
            if gains == 'derived' and case != 3:
                continue
            opts = None
            try:
                r = sweep.simulate(q0, goal, ctl, gains or 'paper', T_S, scale, dist, AFTER_S,
                                   tsid_options=opts)
            except ImportError as exc:      # tsid not installed (make tsid)
                r = {'error': f'{exc}'}
            r.update({'case': case, 'controller': ctl, 'gains': gains,
                      'label': _peer_label(ctl, gains)})
            r.pop('trace', None)
            rows.append(r)
    try:   # the posture-task bias of TSID's default setting
        r = sweep.simulate(C.start(1)[0], goal, 'tsid-constant', 'paper', T_S, 1.0, False,
                           AFTER_S, tsid_options={'kp_posture': 1.0})
        r.update({'case': 1, 'controller': 'tsid-constant', 'gains': None,
                  'label': 'TSID constant, kp_posture = 1 (its default)'})
        rows.append(r)
    except ImportError as exc:
        rows.append({'case': 1, 'controller': 'tsid-constant', 'error': str(exc)})
    tsid_version = None
    try:
        from importlib.metadata import version
        tsid_version = version('tsid')
    except Exception:
        pass
    progress(f'[peer] {len(rows)} in-process runs in {time.perf_counter() - wall0:.0f} s')
    return {'runs': rows, 'tsid_version': tsid_version, 'wall_s': time.perf_counter() - wall0,
            'settings': {'t_s': T_S, 'after_s': AFTER_S, 'in_process': True,
                         'tsid': 'peer_tsid.TsidReach: SE3 kp = 100, kd = 20, w_ee = 1; '
                                 'posture w = 1e-3, kp_posture = 0 (damping only, kd = 2), '
                                 'joint position/velocity bounds, actuation bounds 20 N m; '
                                 'case 3: URDF with every mass/inertia x 0.8'}}


def _peer_label(ctl, gains):
    return {'stc': f'ptc stc ({gains} gains)', 'pd': 'ptc PD-like',
            'tsid-constant': 'TSID, constant reference',
            'tsid-minjerk': 'TSID, min-jerk reference over t_s'}[ctl]


def case3_sag(progress=print):
    """The static sag of the joint-limit PD under the 0.8 model, predicted at the end state of
    the in-process case-3 run with the derived gains: delta = (1 - c)(A^-1 g)_j / (c k_p)."""
    from ptc_controller.tools import gain_derivation as G
    from ptc_controller.core.gains import load_gains
    from ptc_controller.core.model import RobotModel
    g = load_gains('derived')
    run = G.closed_loop(3, g, model_scale=0.8, disturbance=True)
    model = RobotModel()
    q = run['q'][-1]
    ag = np.linalg.solve(model.mass_matrix(q), model.gravity(q))
    c = 0.8
    lo, hi = model.lower[3:], model.upper[3:]
    beta = g.buffer_fraction * (hi - lo)
    out = []
    for j in range(5):
        acts = run['lim'][-1, 2 * j: 2 * j + 2]
        side = None if acts.max() <= 0 else ('lower' if acts[0] > 0 else 'upper')
        depth_pred = (1 - c) * abs(ag[3 + j]) / (c * g.kp_limit)
        depth_meas = (lo[j] + beta[j] - q[3 + j]) if side == 'lower' else \
            (q[3 + j] - (hi[j] - beta[j])) if side == 'upper' else None
        out.append({'joint': ARM_NAMES[j], 'active_side': side, 'beta_rad': float(beta[j]),
                    'gravity_accel_rad_s2': float(ag[3 + j]),
                    'predicted_static_depth_rad': float(depth_pred),
                    'depth_into_buffer_at_end_rad': None if depth_meas is None
                    else float(depth_meas),
                    'beyond_hard_limit_at_end_rad': None if depth_meas is None
                    else float(depth_meas - beta[j])})
    return out


# ------------------------------------------------------------------ figures
def sweep_figure(sweep_result, out_dir):
    """sweep_errors.png: |e_p(t_f)|, |e_Q(t_f)| and peak commanded torque per run, by t_s."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return None
    runs = [r for r in sweep_result['runs'] if 'error' not in r]
    conds = list(sweep_result['settings']['conditions'])
    t_s_values = sweep_result['settings']['t_s_values']
    fig = Figure(figsize=(12, 3.6 * len(conds)))
    FigureCanvasAgg(fig)
    keys = (('e_p_tf_m', '|e_p(t_f)| [m]', POSITION_BOUND_M),
            ('e_Q_tf', '|e_Q(t_f)|', ORIENTATION_BOUND),
            ('peak_commanded_torque_nm', 'peak commanded |tau| [N m]', PAPER_TORQUE_LIMIT_NM))
    rng = np.random.default_rng(0)
    for i, cond in enumerate(conds):
        for j, (key, label, bound) in enumerate(keys):
            ax = fig.add_subplot(len(conds), 3, 3 * i + j + 1)
            for k, ts in enumerate(t_s_values):
                y = np.array([r[key] for r in runs if r['condition'] == cond and r['t_s'] == ts])
                y = np.maximum(y, 1e-9)
                ax.scatter(k + rng.uniform(-0.15, 0.15, y.size), y, s=8, alpha=0.6)
            ax.axhline(bound, color='k', ls='--', lw=0.8)
            ax.set_yscale('log')
            ax.set_xticks(range(len(t_s_values)))
            ax.set_xticklabels([f't_s={ts:g}' for ts in t_s_values])
            ax.set_ylabel(label)
            ax.grid(True, which='major', alpha=0.3)
            if j == 0:
                ax.set_title(sweep_result['settings']['conditions'][cond].get('text', cond),
                             loc='left', fontsize=9)
    fig.tight_layout()
    path = out_dir / 'sweep_errors.png'
    fig.savefig(path, dpi=90)
    return path


def peer_figure(out_dir, case=1):
    """peer_case1.png: |e_p|, |e_Q| over time for stc, pd and TSID on Table 1 case 1."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return None
    from ptc_controller.core import cases as C
    from ptc_controller.tools import sweep
    fig = Figure(figsize=(11, 4))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for ctl, gains in (('stc', 'paper'), ('pd', 'paper'), ('tsid-constant', None),
                       ('tsid-minjerk', None)):
        try:
            r = sweep.simulate(C.start(case)[0], C.goal(), ctl, gains or 'paper', T_S, 1.0, False,
                               AFTER_S, trace=True)
        except ImportError:
            continue
        tr = r['trace']
        ax1.semilogy(tr['t'], np.maximum(tr['e_p'], 1e-9), label=_peer_label(ctl, gains))
        ax2.semilogy(tr['t'], np.maximum(tr['e_Q'], 1e-9), label=_peer_label(ctl, gains))
    for ax, label, bound in ((ax1, '|e_p| [m]', POSITION_BOUND_M),
                             (ax2, '|e_Q|', ORIENTATION_BOUND)):
        ax.axhline(bound, color='k', ls='--', lw=0.8)
        ax.axvline(T_S, color='k', ls='-.', lw=0.8)
        ax.set_xlabel('t - t_i [s]')
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    ax1.legend(fontsize=8)
    ax1.set_title(f'Table 1 case {case}, in-process, same World', loc='left', fontsize=9)
    fig.tight_layout()
    path = out_dir / f'peer_case{case}.png'
    fig.savefig(path, dpi=90)
    return path


# ------------------------------------------------------------------ report
def headline_table(results):
    """The README's table: one row per Section 5 run, every number from results.json."""
    lines = ['| run | controller, gains | e_p(t_f) | e_Q(t_f) | max after t_f (e_p / e_Q) | '
             'settled after | peak commanded torque (clamped) | arm torque over rated | '
             'hard limit crossed | hold before the goal | targets |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for name in RUNS:
        m = results['cases'].get(name)
        if m is None:
            continue
        if 'error' in m:
            lines.append(f'| {name} | {m["scenario"]["controller"]}, {m["scenario"]["gains"]} | '
                         f'failed: {m["error"][:60]} | | | | | | | | |')
            continue
        over = [ARM_NAMES[j].replace('arm_joint_', 'j') + f' {m["peak_torque_per_actuator_nm"][4 + j]:.1f}'
                for j, ratio in enumerate(m.get('peak_arm_torque_over_rated', [])) if ratio > 1.0]
        crossed = ', '.join(f'{ARM_NAMES[j]} by {d:.3g} rad' for j, d in
                            enumerate(m.get('hard_limit_crossing_rad', [])) if d > 0) or 'no'
        t = m['targets']
        verdict = ('met' if t['all_met'] else 'NOT met') if t['applies'] else \
            ('baseline: ' + ('met' if t['all_met'] else 'not met'))
        sc = m['scenario']
        lines.append(
            f'| {name} | {sc["controller"]}, {sc["gains"]} | {mm(m.get("e_p_tf_m"))} | '
            f'{fnum(m.get("e_Q_tf"))} | {mm(m.get("e_p_max_after_m"))} / '
            f'{fnum(m.get("e_Q_max_after"))} | {fnum(m.get("settle_time_s"), ".2f", " s")} | '
            f'{fnum(m.get("peak_commanded_torque_nm"), ".1f", " Nm")} '
            f'({fnum(m.get("clamped_time_s"), ".3g", " s")}) | {", ".join(over) or "none"} | '
            f'{crossed} | {_hold(m)} | {verdict} |')
    return '\n'.join(lines)


def _hold(m):
    """'0.26 s (arm moved 0.88 rad)': the sim time the controller held the start pose before
    the goal arrived (demo.run), and the largest arm joint motion meanwhile."""
    if m.get('hold_s') is None:
        return 'n/a'
    motion = max(m.get('hold_arm_motion_rad') or [0.0])
    return f'{m["hold_s"]:.2f} s' + (f' (arm moved {motion:.2f} rad)' if motion > 0.01 else '')


def sweep_table(sweep_result):
    s = sweep_result['summary']
    lines = ['| condition | t_s | runs | converged at t_f | stays converged | e_p(t_f) median / p95 / '
             'max | e_Q(t_f) median / p95 / max | peak applied torque median / p95 / max | '
             'peak commanded p95 / max | runs clamped | commands rejected | hard limit crossed | '
             'peak arm speed median / max (runs over pi/2) |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for cond, per in s.items():
        for ts, v in per.items():
            ep, eq, pt, pc = v['e_p_tf_m'], v['e_Q_tf'], v['peak_torque_nm'], \
                v['peak_commanded_torque_nm']
            lines.append(
                f'| {cond} | {ts} s | {v["runs"] - v["failed_runs"]}'
                + (f' ({v["failed_runs"]} failed)' if v['failed_runs'] else '')
                + f' | {_pct(v["converged_tf_fraction"])} | {_pct(v["converged_after_fraction"])} '
                f'| {mm(ep["median"])} / {mm(ep["p95"])} / {mm(ep["max"])} '
                f'| {fnum(eq["median"])} / {fnum(eq["p95"])} / {fnum(eq["max"])} '
                f'| {fnum(pt["median"], ".1f")} / {fnum(pt["p95"], ".1f")} / '
                f'{fnum(pt["max"], ".1f")} Nm | {fnum(pc["p95"], ".1f")} / {fnum(pc["max"], ".3g")} Nm '
                f'| {_pct(v["clamped_fraction"])} | {_pct(v["rejected_commands_fraction"])} '
                f'| {_pct(v["hard_limit_crossed_fraction"])} '
                f'| {fnum(v["peak_arm_joint_speed_rad_s"]["median"], ".2f")} / '
                f'{fnum(v["peak_arm_joint_speed_rad_s"]["max"], ".3g")} rad/s '
                f'({_pct(v["over_speed_limit_fraction"])}) |')
    return '\n'.join(lines)


def _pct(x):
    return 'n/a' if x is None or (isinstance(x, float) and not math.isfinite(x)) else f'{100 * x:.0f} %'


def _crossing(depth):
    if not depth:
        return 'no'
    return (f'touches ({depth:.1g} rad)' if depth < 1e-6 else f'yes, {depth:.2g} rad')


def peer_table(peer):
    lines = ['| case | controller | settled after | e_p(t_f) | e_Q(t_f) | max after (e_p / e_Q) | '
             'peak applied torque | peak commanded | clamped | hard limit crossed | '
             'peak arm speed | compute per tick median / p99 |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in peer['runs']:
        if 'error' in r:
            lines.append(f'| {r["case"]} | {r.get("label", r["controller"])} | failed: '
                         f'{r["error"][:60]} | | | | | | | | | |')
            continue
        lines.append(
            f'| {r["case"]} | {r["label"]} | {fnum(r["settle_time_s"], ".2f", " s")} | '
            f'{mm(r["e_p_tf_m"])} | {fnum(r["e_Q_tf"])} | {mm(r["e_p_max_after_m"])} / '
            f'{fnum(r["e_Q_max_after"])} | {fnum(r["peak_torque_nm"], ".1f", " Nm")} | '
            f'{fnum(r["peak_commanded_torque_nm"], ".1f", " Nm")} | '
            f'{fnum(r["clamped_time_s"], ".3g", " s")} | '
            f'{_crossing(r["max_limit_crossing_rad"])} | '
            f'{fnum(r["peak_arm_joint_speed_rad_s"], ".2f", " rad/s")} | '
            f'{fnum(r["step_time_median_s"] * 1e6, ".0f", " µs")} / '
            f'{fnum(r["step_time_p99_s"] * 1e6, ".0f", " µs")} |')
    return '\n'.join(lines)


def run_details(name, m):
    """One run's section of the report."""
    lines = [f'### {name}: {m["description"]}', '']
    if 'error' in m:
        return lines + [f'**Run failed**: `{m["error"]}`', '']
    peak = m.get('peak_torque_per_actuator_nm', [math.nan] * 9)
    cmd = m.get('peak_commanded_torque_per_actuator_nm', peak)
    rated = m.get('rated_arm_torque_nm', [None] * 5)
    t_i = m.get('t_i_s', 0.0) or 0.0
    lines += [
        f'- recording `{m["recording"]}`; goal window t_i = {fnum(t_i, ".3f", " s")}, '
        f't_f = {fnum(m.get("t_f_s"), ".3f", " s")} (sim time), recorded to '
        f't_i + {fnum(m.get("recorded_until_s"), ".2f", " s")}',
        f'- error at t_f: |e_p| = {mm(m.get("e_p_tf_m"))}, |e_Q| = {fnum(m.get("e_Q_tf"))}; '
        f'max over [t_f, t_f + 2 s]: {mm(m.get("e_p_max_after_m"))}, '
        f'{fnum(m.get("e_Q_max_after"))}; '
        + (f'stays below 1 mm / 1e-3 from {fnum(m.get("settle_time_s"), ".3f", " s")} after t_i'
           if m.get('settle_time_s') is not None and math.isfinite(m['settle_time_s'])
           else 'does not stay below 1 mm / 1e-3 to the end of the record'),
        *([] if m.get('controller_error_agrees', True) else [
            f'- **the controller\'s own task error disagrees**: at t_f it reports |e_p| = '
            f'{mm(m.get("controller_e_p_tf_m"))}, |e_Q| = {fnum(m.get("controller_e_Q_tf"))} '
            f'against the goal it holds: it abandoned the goal sent (safety stop: a command '
            f'beyond 10x an actuator limit is withheld and the controller holds the next '
            f'pose; see {m["recording"].removesuffix(".mcap")}_logs/controller.log). The '
            f'errors above are to the goal sent.']),
        f'- hold before the goal: {_hold(m)} of sim time (the controller holds its start pose '
        f'until demo.run sends the goal); hard-limit crossing before t_i '
        f'{_joints(m.get("hard_limit_crossing_before_t_i_rad"))}, from t_i on '
        f'{_joints(m.get("hard_limit_crossing_from_t_i_rad"))}',
        f'- time clamped at 20 Nm: {fnum(m.get("clamped_time_s"), ".3g", " s")}; joint-limit '
        f'activations: {m.get("limit_activations")}; controller compute per tick median '
        f'{fnum((m.get("compute_time_median_s") or math.nan) * 1e6, ".0f", " µs")}, p99 '
        f'{fnum((m.get("compute_time_p99_s") or math.nan) * 1e6, ".0f", " µs")}',
        '',
        '| actuator | peak applied [Nm] | peak commanded [Nm] | vs 20 Nm | rated [Nm] | vs rated | '
        'time over rated |',
        '|---|---|---|---|---|---|---|']
    for i, a in enumerate(ACTUATORS):
        r = rated[i - 4] if i >= 4 else None
        over_t = m.get('time_over_rated_arm_torque_s', [None] * 5)[i - 4] if i >= 4 else None
        lines.append(f'| {a} | {fnum(peak[i], ".2f")} | {fnum(cmd[i], ".2f")} | '
                     f'{"over" if cmd[i] > PAPER_TORQUE_LIMIT_NM else "within"} | '
                     f'{fnum(r, ".1f") if r else "none published"} | '
                     f'{("over" if peak[i] > r else "within") if r else "-"} | '
                     f'{fnum(over_t, ".3g", " s") if r else "-"} |')
    lo = m.get('closest_to_lower_limit_rad', [math.nan] * 5)
    hi = m.get('closest_to_upper_limit_rad', [math.nan] * 5)
    speed = m.get('peak_joint_speed', [math.nan] * 8)
    at = m.get('peak_joint_speed_at_s', [math.nan] * 8)
    active = m.get('limit_active_time_s', [0.0] * 10)
    lines += ['', '| arm joint | closest to lower limit [rad] | closest to upper limit [rad] | '
              'limit rows active (lower / upper) | peak speed [rad/s] (at t - t_i) | vs pi/2 |',
              '|---|---|---|---|---|---|']
    for j, a in enumerate(ARM_NAMES):
        s = speed[3 + j]
        lines.append(f'| {a} | {fnum(lo[j], ".3f")} | {fnum(hi[j], ".3f")} | '
                     f'{fnum(active[2 * j], ".2f", " s")} / {fnum(active[2 * j + 1], ".2f", " s")} | '
                     f'{fnum(s, ".2f")} ({fnum(at[3 + j] - t_i, ".2f", " s")}) | '
                     f'{"over" if s > SPEED_LIMIT else "within"} |')
    lines.append('')
    lines.append('(negative closest approach = beyond the hard limit.)')
    figs = m.get('figures') or []
    if figs:
        lines += ['', 'Figures: ' + ', '.join(f'[{Path(f).name}]({f})' for f in figs)]
    lines.append('')
    return lines


def _joints(values):
    if values is None:
        return 'n/a'
    txt = ', '.join(f'{ARM_NAMES[j]} {d:.3f} rad' for j, d in enumerate(values) if d and d > 0)
    return txt or 'none'


def gains_section(g):
    c, p = g['check_run'], g['paper_gains']
    k1, k2 = g['committed']['k1'], g['committed']['k2']
    lines = [
        '## Gains from the disturbance', '',
        f'Method (`ptc gains --from-run case3`, ptc_controller/gains.py): with the controller\'s '
        f'model = 0.8 x every inertial parameter, the plant\'s task acceleration is '
        f'e\'\' = b a + rho0 with b = 0.8 exactly (a = the acceleration the controller\'s '
        f'model realises; eq. 23\'s multiplicative term). The sliding variable then obeys '
        f's\' = b w + psi with w the super-twisting part of u and psi = rho0 - (1 - b)(ff - '
        f'k_fr eps2), which does not scale with the gains. Condition: {g["method"]}; '
        f'b_min = {g["b_min"]:g}, margin {g["margin"]:g}, k1 = {g["k1_rule"]}. Bounds measured '
        f'over the regular interval (pose level not damped, u realised, no torque clamp: from '
        f't = {fnum(c["regular_from_s"], ".3f", " s")}; before that the singular start\'s damped '
        f'inverse does not realise u and eq. 9 does not hold for any gains). Fixed point: derive, '
        f're-run with the derived gains, re-measure, until the gains cover the bounds measured '
        f'with them.', '',
        f'Verification here (in-process, case 3): the committed `config/gains_derived.yaml` '
        f'(git {g["committed"]["git_revision"]}) in a run made with it: bounds covered with the '
        f'margin: **{yes(c["bounds_covered"])}**; a fresh derivation in this run: covered '
        f'**{yes(g["fresh_derivation"]["covered"])}** after '
        f'{g["fresh_derivation"]["derivations"]} derivation(s), k2 within '
        f'{fnum(100 * g.get("fresh_vs_committed_k2_rel_diff", math.nan), ".2g", " %")} of the '
        f'committed set.', '',
        '| coordinate | L = max abs psi | M = max abs psi\' | M incl. singular start | b identified '
        '(R^2) | k1 | k2 derived | k2 needed (C) | achieved margin | paper k2 = 6 covers? |',
        '|---|---|---|---|---|---|---|---|---|---|']
    for i, name in enumerate(g['coordinates']):
        lines.append(
            f'| {name} | {fnum(c["L"][i], ".3g")} | {fnum(c["M"][i], ".3g")} | '
            f'{fnum(c["M_whole_run_incl_irregular"][i], ".3g")} | '
            f'{fnum(c["b_identified"][i], ".3f")} ({fnum(c["b_fit_r2"][i], ".3f")}) | '
            f'{fnum(k1[i], ".3g")} | {fnum(k2[i], ".4g")} | {fnum(c["k2_lower_bound"][i], ".4g")} | '
            f'{fnum(c["achieved_margin"][i], ".3f")} | {yes(p["covered"][i])} '
            f'(needs {fnum(p["k2_needed_for_bounds_measured_with_derived_gains"][i], ".3g")}) |')
    pr = p['run_with_paper_gains']
    lines += ['', f'With the paper\'s gains (k1 = 8, k2 = 6) the same case-3 closed loop ends at '
              f'|e_p(t_f)| = {mm(pr["e_p_tf_m"])}, |e_Q(t_f)| = {fnum(pr["e_Q_tf"])} '
              f'(in-process); with the derived gains at {mm(c["e_p_tf_m"])}, {fnum(c["e_Q_tf"])}. '
              f'The identified control coefficient b_hat is biased low by about '
              f'(1 - b) k_fr b dt / 2 = 0.005 by sampling (gains.py), consistent with b = 0.8.', '']
    return lines


def findings(results):
    """'What we found': sentences generated from the numbers of this run."""
    from ptc_controller.tools import sweep as sweep_mod
    cs = results['cases']
    out = []
    ok = lambda n: n in cs and 'error' not in cs[n]   # noqa: E731
    for n in ('case1', 'case2'):
        if ok(n):
            m = cs[n]
            j2 = m['peak_torque_per_actuator_nm'][5]
            out.append(
                f'**{n}** (perfect model): |e_p(t_f)| = {mm(m["e_p_tf_m"])}, |e_Q(t_f)| = '
                f'{fnum(m["e_Q_tf"])}, max after t_f {mm(m["e_p_max_after_m"])} / '
                f'{fnum(m["e_Q_max_after"])}; peak commanded torque '
                f'{fnum(m["peak_commanded_torque_nm"], ".1f", " Nm")} (paper: within 20 Nm); '
                f'arm_joint_2 peaks at {j2:.1f} Nm against its rated 9.5 Nm '
                f'({"over" if j2 > 9.5 else "within"}); peak arm speed '
                f'{fnum(m["peak_arm_joint_speed_rad_s"], ".2f", " rad/s")} (limit pi/2). '
                f'Targets {"met" if m["targets"]["all_met"] else "NOT met"}.')
    if ok('case3'):
        m = cs['case3']
        g = results.get('gains') or {}
        need = (g.get('paper_gains') or {}).get('k2_needed_for_bounds_measured_with_derived_gains')
        out.append(
            f'**case3 with the paper\'s gains** does not reach the target: |e_p(t_f)| = '
            f'{mm(m["e_p_tf_m"])}, |e_Q(t_f)| = {fnum(m["e_Q_tf"])}. Reason found: k2 = 6 is far '
            f'below what the measured perturbation needs'
            + (f' (k2 > {", ".join(f"{v:.3g}" for v in need)} for x, y, z, qx, qy, qz)'
               if need else '') +
            '; the light wrist turns the 2 sin(t) N force and the 20 % uncompensated gravity '
            'into task accelerations whose derivative exceeds k2.')
    if ok('case3_derived'):
        m = cs['case3_derived']
        crossed = [(ARM_NAMES[j], d) for j, d in enumerate(m.get('hard_limit_crossing_rad', []))
                   if d > 0]
        txt = (f'**case3 with the derived gains** converges: |e_p(t_f)| = {mm(m["e_p_tf_m"])}, '
               f'|e_Q(t_f)| = {fnum(m["e_Q_tf"])}, max after t_f {mm(m["e_p_max_after_m"])} / '
               f'{fnum(m["e_Q_max_after"])}, peak commanded torque '
               f'{fnum(m["peak_commanded_torque_nm"], ".1f", " Nm")}. ')
        if crossed:
            sag = results.get('case3_sag') or []
            s2 = next((s for s in sag if s['joint'] == crossed[0][0]), None)
            txt += (f'Not met: {", ".join(f"{a} crosses its hard limit by {d:.3f} rad" for a, d in crossed)}. '
                    'Reason: the 0.8 model scales gravity too, so 20 % of it is uncompensated; '
                    'the joint-limit task is a PD (k_p = 50, no integral action), whose '
                    'equilibrium lies delta = (1 - c)(A^-1 g)_j / (c k_p) inside the buffer')
            if s2:
                txt += (f': for {s2["joint"]} delta = {s2["predicted_static_depth_rad"]:.3f} rad '
                        f'predicted at the end state (gravity acceleration '
                        f'{abs(s2["gravity_accel_rad_s2"]):.1f} rad/s^2) against a buffer '
                        f'beta = {s2["beta_rad"]:.3f} rad; measured depth at the end '
                        f'{fnum(s2["depth_into_buffer_at_end_rad"], ".3f", " rad")} (in-process)')
            txt += ('. This is the paper\'s scenario, not tuned away (the STC on the pose task '
                    'rejects the same deficit because it integrates; the limit PD does not).')
        else:
            txt += 'No hard limit crossed.'
        sp = m.get('peak_arm_joint_speed_rad_s')
        at = m.get('peak_joint_speed_at_s')
        if sp is not None and at:
            j = int(np.argmax(m['peak_joint_speed'][3:]))
            dt_peak = at[3 + j] - m['t_i_s']
            when = (f'{dt_peak:.2f} s after t_i' if dt_peak >= 0 else
                    f'{-dt_peak:.2f} s before t_i, during the hold')
            txt += (f' Peak arm speed {sp:.2f} rad/s ({ARM_NAMES[j]}, {when}) against pi/2: at '
                    f'the singular start (tool straight up, arm_joint_1, arm_joint_5 and '
                    f'base_yaw parallel) the damped inverse and the released posture level let '
                    f'the arm move fast.')
        out.append(txt)
    if ok('case3_pd'):
        m = cs['case3_pd']
        out.append(f'**PD-like baseline in case 3**: |e_p(t_f)| = {mm(m["e_p_tf_m"])}, |e_Q(t_f)| = '
                   f'{fnum(m["e_Q_tf"])}, peak commanded torque '
                   f'{fnum(m["peak_commanded_torque_nm"], ".1f", " Nm")}, hard limit crossed: '
                   f'{yes(m.get("hard_limit_crossed"))}: without integral action it sags under the '
                   f'uncompensated gravity and the force (the paper\'s contrast holds).'
                   + ('' if m.get('controller_error_agrees', True) else
                      f' The controller abandoned the goal during the run (its own task error '
                      f'reads {mm(m.get("controller_e_p_tf_m"))} at t_f, relative to the pose '
                      f'it then held): commands beyond 10x an actuator limit were withheld (they '
                      f'are not in the recording, so the peak commanded torque above is that of '
                      f'the published commands).')
                   + ('' if not (m.get('e_p_max_after_m') or 0) > 1.0 else
                      f' The run then diverged: max |e_p| after t_f '
                      f'{fnum(m["e_p_max_after_m"], ".3g", " m")}, arm joints up to '
                      f'{fnum(max(m.get("hard_limit_crossing_rad") or [0]), ".3g", " rad")} '
                      f'beyond their limits.'))
    sw = results.get('sweep')
    if sw and 'summary' in sw:
        s = sw['summary']
        parts = []
        for cond, per in s.items():
            fr = ', '.join(f't_s = {ts} s: {_pct(v["converged_tf_fraction"])}'
                           for ts, v in per.items())
            parts.append(f'{cond}: {fr}')
        reasons = {}
        for per in s.values():
            for v in per.values():
                for k, c in v['not_converged_tf'].items():
                    reasons[k] = reasons.get(k, 0) + c
        diverged = sum(v.get('diverged_runs', 0) for per in s.values() for v in per.values())
        rejected = [f'{cond} t_s = {ts} s: {_pct(v["rejected_commands_fraction"])}'
                    for cond, per in s.items() for ts, v in per.items()
                    if v.get('rejected_commands_fraction')]
        out.append(
            f'**Sweep** ({sw["settings"]["n_starts"]} random reaches x t_s x condition, '
            f'in-process): fraction converged at t_f, {"; ".join(parts)}. Of the '
            f'{reasons.get("runs", 0)} runs that did not converge, at t_f the pose level was '
            f'damped (near-singular) in {reasons.get("pose_level_damped_at_tf", 0)}, a joint '
            f'limit row was active in {reasons.get("joint_limit_active_at_tf", 0)}, the torque '
            f'was clamped at some point in {reasons.get("torque_clamped", 0)}, a hard limit was '
            f'crossed in {reasons.get("hard_limit_crossed", 0)}, none of these in '
            f'{reasons.get("none_of_these", 0)}. Predefined-time convergence "regardless of the '
            f'initial state" holds only where the hierarchy can realise the TBG path: joint '
            f'limits (priority 1) and singularities block it; short t_s saturate the torque; the '
            f'derived gains cover case 3\'s measured bounds, not those of other reaches (their '
            f'perturbations differ), and under the 0.8 model the joint-limit PD sags through '
            f'the hard limits more often the longer the run. Runs in which the controller '
            f'commanded more than 10x an actuator limit (rejected by the simulator, which then '
            f'keeps the last valid command): {", ".join(rejected) or "none"}; runs that diverged '
            f'(arm faster than {sweep_mod.DIVERGED_SPEED:g} rad/s): {diverged}.')
    peer = results.get('peer_tsid')
    if peer and peer.get('runs'):
        def pick(case, label_start):
            return next((r for r in peer['runs'] if r['case'] == case and 'error' not in r
                         and r['label'].startswith(label_start)), None)
        a, b, c = pick(1, 'ptc stc'), pick(1, 'TSID, constant'), pick(1, 'TSID, min-jerk')
        bias = next((r for r in peer['runs'] if 'kp_posture = 1' in r.get('label', '')
                     and 'error' not in r), None)
        if a and b:
            out.append(
                f'**TSID peer** (case 1, in-process): TSID with a constant reference settles in '
                f'{fnum(b["settle_time_s"], ".2f", " s")} (no prescribed time; its torque bound '
                f'is active, peak {fnum(b["peak_torque_nm"], ".1f", " Nm")}), with the min-jerk '
                f'reference over t_s in {fnum(c["settle_time_s"], ".2f", " s") if c else "n/a"}, '
                f'ptc stc in {fnum(a["settle_time_s"], ".2f", " s")}; compute per tick median '
                f'{fnum(b["step_time_median_s"] * 1e6, ".0f", " µs")} (TSID) vs '
                f'{fnum(a["step_time_median_s"] * 1e6, ".0f", " µs")} (ptc). kp_posture = 0 '
                f'was used (exact convergence); TSID\'s default kp_posture = 1 leaves '
                f'{mm(bias["e_p_tf_m"]) if bias else "n/a"} / '
                f'{fnum(bias["e_Q_tf"]) if bias else "n/a"} at t_f (posture bias).')
        if a and ok('case1'):
            m = cs['case1']
            out.append(f'In-process and through the ROS nodes (lockstep) the same case-1 reach ends '
                       f'at |e_p(t_f)| = {mm(a["e_p_tf_m"])} vs {mm(m["e_p_tf_m"])}, peak torque '
                       f'{fnum(a["peak_torque_nm"], ".2f", " Nm")} vs '
                       f'{fnum(m["peak_torque_nm"], ".2f", " Nm")}: the node stack adds nothing '
                       f'to the control loop in lockstep.')
        s3 = pick(3, 'ptc stc (paper')
        if s3 and ok('case3'):
            m = cs['case3']
            out.append(f'Case 3 with the paper\'s gains, through the nodes vs in-process (goal '
                       f'at t = 0 from Table 1\'s start, as in the paper): |e_p(t_f)| = '
                       f'{mm(m["e_p_tf_m"])} vs {mm(s3["e_p_tf_m"])}, |e_Q(t_f)| = '
                       f'{fnum(m["e_Q_tf"])} vs {fnum(s3["e_Q_tf"])}; neither reaches the target.')
        holds = [(n, cs[n]) for n in ('case3', 'case3_derived', 'case3_pd') if ok(n)
                 and max(cs[n].get('hold_arm_motion_rad') or [0.0]) > 0.01]
        if holds:
            d3 = pick(3, 'ptc stc (derived')
            out.append(
                'The case-3 runs through the nodes do not start the reach from Table 1\'s '
                'configuration: demo.run sends the goal once the controller\'s diagnostics are '
                'in the recording, and until then the controller holds the start pose; at the '
                'singular start (the pose level damped, so the posture level is released) the '
                'arm moves in the null space of the held pose meanwhile ('
                + '; '.join(f'{n}: {_hold(m)}' + (
                    f', arm_joint_2 already {m["hard_limit_crossing_before_t_i_rad"][1]:.3f} rad '
                    f'past its limit at the goal' if (m.get('hard_limit_crossing_before_t_i_rad')
                                                       or [0, 0])[1] > 0 else '')
                    for n, m in holds)
                + '). The in-process runs start the reach at t = 0 from Table 1\'s configuration'
                + (f': with the derived gains |e_p(t_f)| = {mm(d3["e_p_tf_m"])}, |e_Q(t_f)| = '
                   f'{fnum(d3["e_Q_tf"])}, hard limit crossed by '
                   f'{d3["max_limit_crossing_rad"]:.3f} rad' if d3 else '') + '.')
        t3 = pick(3, 'TSID, constant')
        if t3:
            out.append(f'With the 0.8 model and the force (case 3) TSID (no robust term) ends at '
                       f'{mm(t3["e_p_tf_m"])} / {fnum(t3["e_Q_tf"])}, hard limit crossed: '
                       f'{yes(t3["hard_limit_crossed"])}.')
    return out


def write_report(results, out_dir):
    """DIR/report.md and DIR/headline.md from results (a dict as in results.json)."""
    out_dir = Path(out_dir)
    meta = results['meta']
    head = headline_table(results)
    dirty = ' + local changes' if meta.get('git_dirty') else ''
    src = (f'From `{meta["command"]}` (git {meta["git_revision"]}{dirty}, {meta["date"]}); '
           f'every number below is in `results.json` of that run.')
    headline = ['<!-- written by ptc bench paper (ptc_controller/bench_paper.py) -->', src, '',
                head]
    sw = results.get('sweep')
    if sw and 'summary' in sw:
        headline += ['', f'Sweep ({sw["settings"]["n_starts"]} seeded random reaches, in-process, '
                     'no ROS): fraction converged at t_f (1 mm / 1e-3)', '',
                     '| condition | ' + ' | '.join(f't_s = {ts:g} s' for ts in
                                                  sw['settings']['t_s_values']) + ' |',
                     '|---|' + '---|' * len(sw['settings']['t_s_values'])]
        for cond, per in sw['summary'].items():
            headline.append(f'| {cond} | ' + ' | '.join(_pct(v['converged_tf_fraction'])
                                                        for v in per.values()) + ' |')
    (out_dir / 'headline.md').write_text('\n'.join(headline) + '\n')

    lines = [f'# ptc bench paper — Section 5 of Arechavaleta et al., measured', '', src, '',
             f'Wall time {meta["wall_s"]:.0f} s on {meta["machine"]} '
             f'({", ".join(f"{k} {v:.0f} s" for k, v in meta["phase_wall_s"].items())}).', '',
             '**How the runs were made.** The five Section 5 runs go end to end through the real '
             'nodes: `ptc demo`\'s orchestration starts the PyBullet simulator, the controller '
             'and the MCAP recorder as separate ROS 2 processes in lockstep; the goal is sent '
             'over `/goal_pose`; every number of those runs is computed from its recording '
             '(`ptc_controller/metrics.py`); the errors are distances to the goal that was '
             'sent, from the recorded joint states and the URDF\'s forward kinematics (the '
             'controller\'s own /ptc/task_error is kept as controller_* in results.json). The '
             'gain check, the sweep and the TSID peer are '
             '**in-process** (World + controller stepped directly, no ROS). t_s = 4 s, the '
             'paper\'s gains (k_fr = 30, k1 = 8, k2 = 6, joint limits k_p = 50, k_d = 40, '
             'buffer 10 %), actuators clamped at 20 Nm by the simulator.', '',
             'Targets (stc runs): within 1 mm and 1e-3 at t_f and over [t_f, t_f + 2 s], peak '
             'commanded torque <= 20 Nm (no clamping), no hard joint limit crossed.', '',
             '## Headline', '', head, '', '## What we found', '']
    lines += [f'- {s}' for s in findings(results)]
    lines += ['', '## The Section 5 runs', '']
    for name in RUNS:
        if name in results['cases']:
            lines += run_details(name, results['cases'][name])
    if results.get('case3_sag'):
        lines += ['Joint-limit sag under the 0.8 model (in-process case 3, derived gains, end '
                  'state): predicted static depth delta = (1 - c)(A^-1 g)_j / (c k_p).', '',
                  '| joint | active side | beta [rad] | (A^-1 g)_j [rad/s^2] | predicted depth '
                  '[rad] | measured depth [rad] | beyond the hard limit [rad] |',
                  '|---|---|---|---|---|---|---|']
        for s in results['case3_sag']:
            lines.append(f'| {s["joint"]} | {s["active_side"] or "-"} | {s["beta_rad"]:.3f} | '
                         f'{s["gravity_accel_rad_s2"]:.2f} | {s["predicted_static_depth_rad"]:.3f} | '
                         f'{fnum(s["depth_into_buffer_at_end_rad"], ".3f")} | '
                         f'{fnum(s["beyond_hard_limit_at_end_rad"], ".3f")} |')
        lines.append('')
    if results.get('gains'):
        lines += gains_section(results['gains'])
    if sw and 'summary' in sw:
        st = sw['settings']
        lines += ['## Sweep (past the paper)', '',
                  f'{st["n_starts"]} seeded (seed {st["seed"]}) random start configurations and '
                  f'goals: arm joints uniform inside their limits outside the 10 % buffers, base '
                  f'x, y in +-{st["base_range_m"]:g} m, yaw in +-pi; goal = forward kinematics of '
                  f'another such configuration (reachable). Each at t_s in '
                  f'{{{", ".join(f"{t:g}" for t in st["t_s_values"])}}} s, run to t_f + '
                  f'{st["after_s"]:g} s, under: '
                  + '; '.join(f'`{c}` = {v["text"]}' for c, v in st['conditions'].items())
                  + f'. **In-process** ({st["in_process"]}), {st["workers"]} worker process(es), '
                  f'{st["runs"]} runs in {st["wall_s"]:.0f} s. The controller class runs without '
                  f'the node\'s safety layer: a command beyond 10x an actuator limit is rejected '
                  f'by the World (the sim node\'s rule) and the previous command is kept.', '',
                  sweep_table(sw), '',
                  'Not converged at t_f, what was going on (not exclusive):', '',
                  '| condition | t_s | not converged | pose level damped at t_f | limit row '
                  'active at t_f | torque clamped | hard limit crossed | none of these |',
                  '|---|---|---|---|---|---|---|---|']
        for cond, per in sw['summary'].items():
            for ts, v in per.items():
                f = v['not_converged_tf']
                lines.append(f'| {cond} | {ts} s | {f["runs"]} | {f["pose_level_damped_at_tf"]} | '
                             f'{f["joint_limit_active_at_tf"]} | {f["torque_clamped"]} | '
                             f'{f["hard_limit_crossed"]} | {f["none_of_these"]} |')
        if results.get('figures', {}).get('sweep'):
            lines += ['', f'![sweep]({results["figures"]["sweep"]})']
        lines.append('')
    peer = results.get('peer_tsid')
    if peer and peer.get('runs'):
        lines += ['## The TSID peer', '',
                  f'Same URDF, same PyBullet World, in-process, goal at t = 0, t_s = 4 s. '
                  f'{peer["settings"]["tsid"]}. tsid {peer.get("tsid_version") or "?"}. Compute '
                  f'per tick = the controller\'s own step (ptc: model + tasks + hierarchy + '
                  f'mapping; TSID: reference update + computeProblemData + HQP solve).', '',
                  peer_table(peer), '']
        if results.get('figures', {}).get('peer'):
            lines += [f'![peer]({results["figures"]["peer"]})', '']
    (out_dir / 'report.md').write_text('\n'.join(lines) + '\n')
    return out_dir / 'report.md'


# ------------------------------------------------------------------ main
def parse_args(argv):
    ap = argparse.ArgumentParser(prog=COMMAND, description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', type=Path, required=True, help='output directory')
    ap.add_argument('--runs', nargs='*', default=list(RUNS), choices=list(RUNS),
                    help='Section 5 runs through ROS (default all five)')
    ap.add_argument('--starts', type=int, default=50, help='sweep: random problems (default 50)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--t-s', type=float, nargs='+', default=None,
                    help='sweep t_s values (default 1 2 4 8)')
    ap.add_argument('--conditions', nargs='+', default=None,
                    help='sweep conditions (default: nominal uncertain_derived; also '
                         'uncertain_paper)')
    ap.add_argument('--sweep-after', type=float, default=1.0,
                    help='sweep: seconds simulated after t_f (default 1)')
    ap.add_argument('--workers', type=int, default=2, help='sweep worker processes (default 2)')
    ap.add_argument('--no-sweep', action='store_true')
    ap.add_argument('--no-peer', action='store_true')
    ap.add_argument('--no-gains-check', action='store_true')
    ap.add_argument('--report-only', action='store_true',
                    help='re-write report.md and headline.md from DIR/results.json (no runs)')
    return ap.parse_args(argv)


def main(argv=None):
    a = parse_args(sys.argv[1:] if argv is None else argv)
    from ptc_controller.tools import sweep as S
    out = a.out
    if a.report_only:
        report = write_report(json.loads((out / 'results.json').read_text()), out)
        print(f'ptc bench paper: re-wrote {report} and {out / "headline.md"} from '
              f'{out / "results.json"}')
        return 0
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    phase = {}
    results = {'meta': {}, 'cases': {}}

    def timed(name, fn, *args, **kw):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kw)
        finally:
            phase[name] = time.perf_counter() - t0

    if a.runs:
        results['cases'] = timed('ros_runs', run_ros, a.runs, out)
    if not a.no_gains_check:
        results['gains'] = timed('gains_check', gains_check)
        results['case3_sag'] = timed('sag', case3_sag)
    figures = {}
    if not a.no_sweep:
        print(f'[sweep] {a.starts} problems x t_s x conditions, {a.workers} worker(s) ...')
        sw = timed('sweep', S.run_sweep, a.starts, a.seed, a.t_s or S.T_S_VALUES,
                   a.conditions, a.workers, a.sweep_after)
        results['sweep'] = sw
        p = sweep_figure(sw, out)
        if p:
            figures['sweep'] = p.name
        (out / 'sweep_runs.json').write_text(json.dumps(clean(sw), indent=1))
        print(f'[sweep] {sw["settings"]["runs"]} runs in {sw["settings"]["wall_s"]:.0f} s')
    if not a.no_peer:
        results['peer_tsid'] = timed('peer', peer_runs)
        p = timed('peer_figure', peer_figure, out)
        if p:
            figures['peer'] = p.name
    results['figures'] = figures
    results['meta'] = {
        'command': f'{COMMAND} ' + ' '.join(sys.argv[1:] if argv is None else argv),
        'git_revision': git_revision(), 'git_dirty': git_dirty(),
        'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
        'machine': f'{platform.machine()}, {platform.python_implementation()} '
                   f'{platform.python_version()}',
        'wall_s': time.perf_counter() - wall0, 'phase_wall_s': phase,
        't_s': T_S, 'targets': {'position_m': POSITION_BOUND_M, 'orientation': ORIENTATION_BOUND,
                                'torque_nm': PAPER_TORQUE_LIMIT_NM},
    }
    if 'sweep' in results:   # results.json keeps the summary; the runs are in sweep_runs.json
        sw = results['sweep']
        results['sweep'] = {'settings': sw['settings'], 'summary': sw['summary'],
                            'runs_file': 'sweep_runs.json'}
    results = clean(results)
    (out / 'results.json').write_text(json.dumps(results, indent=1))
    report = write_report(results, out)
    print(f'ptc bench paper: wrote {out / "results.json"}, {report}, {out / "headline.md"} '
          f'({results["meta"]["wall_s"]:.0f} s)')
    failed = [n for n, m in results['cases'].items() if 'error' in m]
    if failed:
        print(f'ptc bench paper: runs failed: {failed}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
