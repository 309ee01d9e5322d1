"""Past the paper: a seeded sweep of random reaches, and the in-process runner it shares with
the TSID peer comparison of ``ptc bench paper``.

Everything here is **in-process, without ROS**: a PyBullet ``ptc_sim.world.World`` and the
controller (``PredefinedTimeController`` or ``peer_tsid.TsidReach``) stepped directly in one
loop at 2 ms, the controller's torque applied on the next period (what the lockstep nodes
do). The figures of merit are computed from the loop's own arrays the way
``ptc_controller.tools.metrics`` computes them from a recording: the pose error from the plant's
joint state with the true model's forward kinematics (position norm and |vec(Q_d* x Q)|,
corrected eq. 31), the applied (clamped) actuator torques, the arm joints against their
hard limits and pi/2 rad/s.

Sweep problems (``make_problems``, seeded): a start configuration and a goal configuration
drawn independently, arm joints uniformly inside their limits *outside* the 10 % joint-limit
buffers, base x, y uniform in +-``base_range`` m and yaw in +-pi; the goal pose is the forward
kinematics of the goal configuration (so it is reachable). Each problem runs at every t_s of
``T_S_VALUES`` under every condition of ``CONDITIONS``; one run lasts t_s + ``after_s``.

``--reach goal_aware`` (``run_sweep(reach=...)``) runs the issue-13 goal-aware reach
(core/controller.py): the goal plan (IK q*, joint path, feasibility; core/goal_plan.py) is
computed synchronously at tick 0 by ``closed_loop.set_goal`` and its verdicts are kept per
run (``goal_plan``); the default is the paper's reach, unchanged.
"""
import argparse
import json
import math
import os
import re
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from ptc_controller.core import paths
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ARM, PERIOD_S, TORQUE_LIMIT_NM
from ptc_controller.core.rotations import quaternion_from_matrix, relative_quaternion
from ptc_controller.tools import closed_loop as loop
from ptc_controller.tools.metrics import ORIENTATION_BOUND, POSITION_BOUND_M
from ptc_controller.tools.peer_tsid import TsidReach

T_S_VALUES = (1.0, 2.0, 4.0, 8.0)
# condition -> (model scale, disturbance on, gain set)
DEFAULT_CONDITIONS = ('nominal', 'uncertain_derived')
CONDITIONS = {
    'nominal': dict(model_scale=1.0, disturbance=False, gains='paper',
                    text='perfect model, no disturbance, paper gains'),
    'uncertain_paper': dict(model_scale=0.8, disturbance=True, gains='paper',
                            text='0.8 model + 2 sin(t) N force, paper gains'),
    'uncertain_derived': dict(model_scale=0.8, disturbance=True, gains='derived',
                              text='0.8 model + 2 sin(t) N force, derived gains'),
}
DIVERGED_SPEED = 1e3   # rad/s: a run whose arm got faster than this is counted as diverged


# ------------------------------------------------------------------ helpers
@lru_cache(maxsize=1)
def true_model():
    return RobotModel()


def pose_error(q, goal_p, goal_q, model=None):
    """(|e_p| [m], |e_Q|) of configuration q against the goal (true model's FK)."""
    model = model or true_model()
    p, R = model.ee_pose(q)
    _, ex, ey, ez = relative_quaternion(quaternion_from_matrix(R), tuple(goal_q))
    return float(np.linalg.norm(p - goal_p)), math.sqrt(ex * ex + ey * ey + ez * ez)


def scaled_urdf(factor, directory=None):
    """A copy of the project's URDF with every mass and inertia multiplied by ``factor``
    (what model.scale_inertias does to the controller's Pinocchio model): the TSID peer's
    model in the paper's case 3. Returns the path (cached per factor in ``directory``)."""
    src = Path(paths.urdf_path())
    directory = Path(directory or tempfile.gettempdir()) / f'ptc_urdf_scaled_{os.getuid()}'
    directory.mkdir(parents=True, exist_ok=True)
    out = directory / f'youbot_scaled_{factor:g}.urdf'
    text = src.read_text()

    def num(m):
        return f'{m.group(1)}"{float(m.group(2)) * factor!r}"'
    text = re.sub(r'(<mass\s+value=)"([^"]+)"', num, text)
    text = re.sub(r'(\bi(?:xx|yy|zz|xy|xz|yz)=)"([^"]+)"', num, text)
    out.write_text(text)
    return out


def _percentiles(x):
    x = np.asarray([v for v in x if v is not None and math.isfinite(v)], float)
    if not x.size:
        return {'median': math.nan, 'p95': math.nan, 'max': math.nan, 'n': 0}
    return {'median': float(np.median(x)), 'p95': float(np.percentile(x, 95)),
            'max': float(x.max()), 'n': int(x.size)}


# ------------------------------------------------------------------ one in-process run
def make_controller(controller, gains_name, t_s, model_scale, tsid_options=None,
                    reach='paper'):
    """('stc'|'pd', gain set) -> PredefinedTimeController (``reach``: 'paper' | 'goal_aware',
    core/controller.py); 'tsid-constant'|'tsid-minjerk' -> TsidReach on the (scaled) URDF."""
    if controller in ('stc', 'pd'):
        gains = load_gains(gains_name, t_s=t_s)
        return PredefinedTimeController(RobotModel(inertia_scale=model_scale), gains,
                                        kind=controller, reach=reach)
    if controller.startswith('tsid-'):
        opts = dict(kp_posture=0.0)
        opts.update(tsid_options or {})
        urdf = None if model_scale == 1.0 else scaled_urdf(model_scale)
        return TsidReach(urdf_path=urdf, dt=PERIOD_S, torque_limit=TORQUE_LIMIT_NM,
                         trajectory=controller.removeprefix('tsid-'), t_s=t_s, **opts)
    raise ValueError(f'unknown controller {controller!r}')


def simulate(q0, goal, controller='stc', gains='paper', t_s=4.0, model_scale=1.0,
             disturbance=False, after_s=2.0, tsid_options=None, trace=False, reach='paper'):
    """One reach from rest at q0 to goal = (p, Q wxyz), goal at t = 0, for t_s + after_s
    (``closed_loop.run``).

    Returns a dict of figures of merit (module docstring); with ``trace`` also the arrays
    t, e_p, e_Q, q, qd, tau9 (applied). ``reach='goal_aware'`` adds the goal plan's verdict,
    feasibility and cost (``goal_plan``).
    """
    wall0 = time.perf_counter()
    goal_p = np.asarray(goal[0], float)
    goal_q = np.asarray(goal[1], float)
    goal_q = goal_q / np.linalg.norm(goal_q)
    ctl = make_controller(controller, gains, t_s, model_scale, tsid_options, reach)
    is_tsid = controller.startswith('tsid-')
    model = true_model()
    n = int(round((t_s + after_s) / PERIOD_S))
    tick = {k: np.zeros(n + 1) for k in ('e_p', 'e_q', 'step_time')}
    tick.update({k: np.zeros(n + 1, bool) for k in ('damped', 'limits_on')})

    def on_tick(k, t, q, qd, r):    # closed_loop.run's callback signature
        tick['e_p'][k], tick['e_q'][k] = pose_error(q, goal_p, goal_q, model)
        if is_tsid:
            tick['step_time'][k] = ctl.last_step_time_s
            return
        tick['step_time'][k] = r.timings['total']
        tick['damped'][k] = r.damping_active             # pose level near-singular
        tick['limits_on'][k] = bool((r.limit_activation > 0.0).any())
    run = loop.run(loop.TsidStepper(ctl) if is_tsid else ctl, q0, (goal_p, goal_q), n,
                   disturbance, on_tick)
    out = {'controller': controller, 'gains': gains if not is_tsid else None, 't_s': t_s,
           'model_scale': model_scale, 'disturbance': bool(disturbance)}
    out.update(reach_figures(run, tick, int(round(t_s / PERIOD_S)), model))
    out['wall_s'] = time.perf_counter() - wall0
    if not is_tsid:
        k_f = int(round(t_s / PERIOD_S))
        out['damped_time_s'] = float(tick['damped'].sum() * PERIOD_S)
        out['damped_at_tf'] = bool(tick['damped'][k_f])
        out['limit_active_at_tf'] = bool(tick['limits_on'][k_f])
        out['limit_active_time_s'] = float(tick['limits_on'].sum() * PERIOD_S)
        if ctl.goal_plan is not None:
            out['goal_plan'] = plan_figures(ctl.goal_plan)
    else:
        out['qp_failures'] = int(ctl.failures)
        out['tsid_options'] = {'kp_posture': 0.0, **(tsid_options or {})}
    if trace:
        out['trace'] = {'t': np.arange(n + 1) * PERIOD_S, 'e_p': tick['e_p'], 'e_Q': tick['e_q'],
                        'q': run['q'], 'qd': run['qd'], 'tau9': run['applied']}
    return out


def plan_figures(plan):
    """The JSON-able goal-time verdicts of a goal_plan.GoalPlan."""
    out = {k: v for k, v in plan.info.items() if not k.startswith('q_star')}
    out.update(verdict=plan.verdict, feasible=bool(plan.feasible), path_ok=bool(plan.path_ok),
               via_bump=plan.delta is not None, wall_s=plan.wall_s, message=plan.message)
    return out


def reach_figures(run, tick, k_f, model):
    """Figures of merit of one ``closed_loop.run`` with per-tick pose errors and step times."""
    e_p, e_q, qs, qds = tick['e_p'], tick['e_q'], run['q'], run['qd']
    n = len(e_p) - 1
    ok = (e_p < POSITION_BOUND_M) & (e_q < ORIENTATION_BOUND)
    bad = np.flatnonzero(~ok)
    settle = (0.0 if not bad.size else (bad[-1] + 1) * PERIOD_S if bad[-1] < n else math.nan)
    lo, hi = model.lower[ARM], model.upper[ARM]
    margin_lo = (qs[:, ARM] - lo).min(axis=0)
    margin_hi = (hi - qs[:, ARM]).min(axis=0)
    crossing = float(max(0.0, -margin_lo.min(), -margin_hi.min()))
    peak = np.abs(run['applied']).max(axis=0)
    commanded_peak = np.abs(run['tau9'][:n]).max(axis=0)
    return {
        'e_p_tf_m': float(e_p[k_f]), 'e_Q_tf': float(e_q[k_f]),
        'e_p_max_after_m': float(e_p[k_f:].max()), 'e_Q_max_after': float(e_q[k_f:].max()),
        'e_p_initial_m': float(e_p[0]), 'e_Q_initial': float(e_q[0]),
        'initial_rotation_deg': math.degrees(2.0 * math.asin(min(float(e_q[0]), 1.0))),
        'converged_tf': bool(ok[k_f]), 'converged_after': bool(ok[k_f:].all()),
        'settle_time_s': float(settle),
        'peak_torque_nm': float(peak.max()), 'peak_torque_per_actuator_nm': peak.tolist(),
        'peak_commanded_torque_nm': float(commanded_peak.max()),
        'clamped_time_s': float(run['clamped'].sum() * PERIOD_S),
        'rejected_commands': run['rejected_commands'],
        'closest_to_lower_limit_rad': margin_lo.tolist(),
        'closest_to_upper_limit_rad': margin_hi.tolist(),
        'hard_limit_crossed': bool(crossing > 0.0), 'max_limit_crossing_rad': crossing,
        'peak_arm_joint_speed_rad_s': float(np.abs(qds[:, ARM]).max()),
        'step_time_median_s': float(np.median(tick['step_time'])),
        'step_time_p99_s': float(np.percentile(tick['step_time'], 99)),
    }


# ------------------------------------------------------------------ the sweep
def sample_configuration(rng, base_range=0.5, buffer_fraction=0.1):
    """q (8,): arm joints uniform in [lower + beta, upper - beta] (outside the buffers),
    base x, y uniform in +-base_range [m], yaw uniform in +-pi."""
    model = true_model()
    lo, hi = model.lower[ARM], model.upper[ARM]
    beta = buffer_fraction * (hi - lo)
    q = np.zeros(8)
    q[:2] = rng.uniform(-base_range, base_range, 2)
    q[2] = rng.uniform(-math.pi, math.pi)
    q[ARM] = rng.uniform(lo + beta, hi - beta)
    return q


def make_problems(n, seed=0, base_range=0.5):
    """n seeded (start q, goal configuration, goal pose) problems."""
    rng = np.random.default_rng(seed)
    model = true_model()
    problems = []
    for i in range(n):
        q0 = sample_configuration(rng, base_range)
        qg = sample_configuration(rng, base_range)
        p, R = model.ee_pose(qg)
        Q = np.array(quaternion_from_matrix(R))
        Q = Q if Q[0] >= 0 else -Q
        problems.append({'index': i, 'q0': q0.tolist(), 'q_goal': qg.tolist(),
                         'goal_p': p.tolist(), 'goal_q': Q.tolist()})
    return problems


def _run_task(task):
    problem, condition, t_s, after_s, reach = task
    c = CONDITIONS[condition]
    try:
        r = simulate(problem['q0'], (problem['goal_p'], problem['goal_q']), 'stc',
                     c['gains'], t_s, c['model_scale'], c['disturbance'], after_s,
                     reach=reach)
    except Exception as exc:     # a run that fails is reported, not hidden
        r = {'error': f'{type(exc).__name__}: {exc}'}
    r.update({'problem': problem['index'], 'condition': condition, 't_s': t_s})
    return r


def run_sweep(n_starts=50, seed=0, t_s_values=T_S_VALUES, conditions=None, workers=2,
              after_s=1.0, base_range=0.5, progress=print, reach='paper'):
    """All (problem x t_s x condition) runs; returns {'settings', 'runs', 'summary'}."""
    conditions = list(conditions or DEFAULT_CONDITIONS)
    problems = make_problems(n_starts, seed, base_range)
    tasks = [(p, c, float(ts), after_s, reach) for ts in sorted(t_s_values, reverse=True)
             for c in conditions for p in problems]           # longest first
    wall0 = time.perf_counter()
    runs = []
    if workers <= 1:
        for i, task in enumerate(tasks):
            runs.append(_run_task(task))
            if progress and (i + 1) % 50 == 0:
                progress(f'  sweep: {i + 1}/{len(tasks)} runs, {time.perf_counter() - wall0:.0f} s')
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context('spawn')) as ex:
            for i, r in enumerate(ex.map(_run_task, tasks, chunksize=4)):
                runs.append(r)
                if progress and (i + 1) % 50 == 0:
                    progress(f'  sweep: {i + 1}/{len(tasks)} runs, '
                             f'{time.perf_counter() - wall0:.0f} s')
    wall = time.perf_counter() - wall0
    settings = {'n_starts': n_starts, 'seed': seed, 't_s_values': list(map(float, t_s_values)),
                'conditions': {c: CONDITIONS[c] for c in conditions}, 'after_s': after_s,
                'base_range_m': base_range, 'workers': workers, 'reach': reach, 'dt_s': PERIOD_S,
                'torque_limit_nm': TORQUE_LIMIT_NM, 'runs': len(tasks), 'wall_s': wall,
                'in_process': 'World + PredefinedTimeController stepped directly, no ROS'}
    return {'settings': settings, 'problems': problems, 'runs': runs,
            'summary': summarise(runs, conditions, t_s_values)}


def _failure_reasons(failed):
    """Counts of what was going on at t_f in the runs that did not converge (not exclusive;
    'none_of_these' = none of the four)."""
    out = {'runs': len(failed), 'pose_level_damped_at_tf': 0, 'joint_limit_active_at_tf': 0,
           'torque_clamped': 0, 'hard_limit_crossed': 0, 'none_of_these': 0}
    for r in failed:
        flags = (r.get('damped_at_tf', False), r.get('limit_active_at_tf', False),
                 r['clamped_time_s'] > 0, r['hard_limit_crossed'])
        for key, flag in zip(('pose_level_damped_at_tf', 'joint_limit_active_at_tf',
                              'torque_clamped', 'hard_limit_crossed'), flags):
            out[key] += bool(flag)
        out['none_of_these'] += not any(flags)
    return out


def summarise(runs, conditions, t_s_values):
    """Per condition and t_s: distributions and convergence fractions."""
    out = {}
    for c in conditions:
        out[c] = {}
        for ts in t_s_values:
            rs = [r for r in runs if r.get('condition') == c and r.get('t_s') == float(ts)]
            good = [r for r in rs if 'error' not in r]
            n = len(good)
            frac = (lambda key: sum(bool(r[key]) for r in good) / n if n else math.nan)
            out[c][f'{float(ts):g}'] = {
                'runs': len(rs), 'failed_runs': len(rs) - n,
                'e_p_tf_m': _percentiles([r['e_p_tf_m'] for r in good]),
                'e_Q_tf': _percentiles([r['e_Q_tf'] for r in good]),
                'peak_torque_nm': _percentiles([r['peak_torque_nm'] for r in good]),
                'peak_commanded_torque_nm': _percentiles(
                    [r['peak_commanded_torque_nm'] for r in good]),
                'peak_arm_joint_speed_rad_s': _percentiles(
                    [r['peak_arm_joint_speed_rad_s'] for r in good]),
                'converged_tf_fraction': frac('converged_tf'),
                'converged_after_fraction': frac('converged_after'),
                'clamped_fraction': (sum(r['clamped_time_s'] > 0 for r in good) / n
                                     if n else math.nan),
                'hard_limit_crossed_fraction': frac('hard_limit_crossed'),
                'rejected_commands_fraction': (sum(r['rejected_commands'] > 0 for r in good) / n
                                               if n else math.nan),
                'over_speed_limit_fraction': (sum(r['peak_arm_joint_speed_rad_s'] > math.pi / 2
                                                  for r in good) / n if n else math.nan),
                'diverged_runs': sum(r['peak_arm_joint_speed_rad_s'] > DIVERGED_SPEED
                                     for r in good),
                'not_converged_tf': _failure_reasons([r for r in good if not r['converged_tf']]),
                'wall_s_per_run': _percentiles([r['wall_s'] for r in good]),
            }
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog='python -m ptc_controller.tools.sweep', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--starts', type=int, default=50)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--t-s', type=float, nargs='+', default=list(T_S_VALUES))
    ap.add_argument('--conditions', nargs='+', choices=list(CONDITIONS), default=None)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--after', type=float, default=1.0, help='seconds run after t_f')
    ap.add_argument('--out', type=Path, default=None, help='write the result as JSON')
    ap.add_argument('--reach', choices=['paper', 'goal_aware'], default='paper',
                    help="the controller's reach (core/controller.py; default: the paper's)")
    a = ap.parse_args(argv)
    res = run_sweep(a.starts, a.seed, a.t_s, a.conditions, a.workers, a.after,
                    reach=a.reach)
    print(json.dumps(res['summary'], indent=1, default=float))
    if a.out:
        a.out.write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == '__main__':
    sys.exit(main())
