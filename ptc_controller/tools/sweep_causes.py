"""Issue 13's verdict of one sweep row, and the cause of each failure, from the row's own data.

A run **succeeds** when it converged at t_f (1 mm / 1e-3) without crossing a hard joint limit
(``run_ok``); a row with an ``error`` (the run raised, or its chain stopped before it) is a
failure too, never dropped. Each failure gets every cause that its row shows (``causes``, not
exclusive) and one **primary** cause, the first of ``CAUSES`` in that order that it shows
(``primary_cause``; 'none_of_these' when it shows none), so that the primary counts of a set
of failures add up to the number of failures (``count_causes``):

- ``run_error``: no figures (the row's ``error``);
- ``start_diverged``: the reach started from a diverged state (an arm joint faster than
  ``DIVERGED_SPEED``: a chained reach after a reach that ran away);
- ``start_beyond_limit``: the reach started with an arm joint beyond its hard limit (a chained
  reach after a reach that crossed one);
- ``rejected_at_goal_time``: the goal plan's IK found no configuration (``goal_plan.accepted``
  false, verdict 'unreachable');
- ``infeasible_at_goal_time``: the goal plan predicted the path beyond the speed or torque
  bound within t_s (``goal_plan.feasible`` false);
- ``commands_rejected``: a command beyond 10x an actuator limit, withheld by the World;
- ``hard_limit_crossed``: an arm joint beyond its hard limit at some tick;
- ``pose_level_damped_at_tf``: the pose level's inverse damped (near-singular) at t_f;
- ``limit_row_active_at_tf``: a joint-limit row active at t_f;
- ``torque_clamped``: an actuator command clamped at 20 N m at some tick (by the World or by
  the goal-aware controller's own clamp);
- ``over_speed``: an arm joint faster than pi/2 rad/s at some tick;
- ``qp_failed``: the TSID peer's QP failed at some tick.

Targets (issue 13): a fraction of successes of at least ``target_fraction`` per condition for
t_s >= ``TARGET_MIN_T_S`` (t_s = 1 s is reported beside its goal-time feasibility verdicts).
"""
import numpy as np

from ptc_controller.core.robot import ARM
from ptc_controller.tools.sweep_sim import true_model

CAUSES = ('run_error', 'start_diverged', 'start_beyond_limit', 'rejected_at_goal_time',
          'infeasible_at_goal_time', 'commands_rejected',
          'hard_limit_crossed', 'pose_level_damped_at_tf', 'limit_row_active_at_tf',
          'torque_clamped', 'over_speed', 'qp_failed')
NONE = 'none_of_these'
TARGET_NOMINAL = 0.95      # perfect model, no disturbance
TARGET_UNCERTAIN = 0.90    # model error and/or disturbance
TARGET_MIN_T_S = 2.0
DIVERGED_SPEED = 1e3       # rad/s: an arm faster than this has run away


def target_fraction(condition):
    """The issue's target for a condition dict of sweep.CONDITIONS (its own 'target' if set)."""
    if condition.get('target') is not None:
        return float(condition['target'])
    nominal = condition['model_scale'] == 1.0 and not condition['disturbance']
    return TARGET_NOMINAL if nominal else TARGET_UNCERTAIN


def run_ok(row):
    """Converged at t_f without a hard-limit crossing (False for an error row)."""
    return 'error' not in row and bool(row['converged_tf']) and not row['hard_limit_crossed']


def plan_flags(row):
    """(rejected, infeasible) at goal time from the row's goal plan (False without a plan)."""
    plan = row.get('goal_plan') or {}
    if not plan:
        return False, False
    rejected = not plan.get('accepted', plan.get('verdict') != 'unreachable')
    return rejected, (not rejected) and plan.get('feasible') is False


def causes(row):
    """Every cause of ``CAUSES`` that the row shows (module docstring), in that order."""
    if 'error' in row:
        return ['run_error']
    rejected, infeasible = plan_flags(row)
    torque = row.get('clamped_time_s', 0) > 0 or row.get('torque_at_limit_time_s', 0) > 0
    start_speed = max((abs(v) for v in (row.get('qd_start') or [0.0] * 8)[3:]), default=0.0)
    flags = {'start_diverged': not start_speed <= DIVERGED_SPEED,
             'start_beyond_limit': start_beyond_limit(row),
             'rejected_at_goal_time': rejected, 'infeasible_at_goal_time': infeasible,
             'commands_rejected': row.get('rejected_commands', 0) > 0,
             'hard_limit_crossed': bool(row['hard_limit_crossed']),
             'pose_level_damped_at_tf': bool(row.get('damped_at_tf', False)),
             'limit_row_active_at_tf': bool(row.get('limit_active_at_tf', False)),
             'torque_clamped': bool(torque), 'over_speed': bool(row.get('over_speed', False)),
             'qp_failed': row.get('qp_failures', 0) > 0}
    return [c for c in CAUSES if flags.get(c)]


def start_beyond_limit(row):
    """An arm joint beyond its hard limit at the row's start (False without a start)."""
    q = row.get('q_start')
    if not q:
        return False
    model = true_model()
    arm = np.asarray(q, float)[ARM]
    return bool(np.any(arm < model.lower[ARM]) or np.any(arm > model.upper[ARM]))


def fresh_start(row):
    """Neither diverged nor beyond a hard limit at the start (not inherited in a chain)."""
    return not {'start_diverged', 'start_beyond_limit'} & set(causes(row))


def primary_cause(row):
    """The first cause the row shows, or 'none_of_these'."""
    found = causes(row)
    return found[0] if found else NONE


def annotate(row):
    """Add ``ok``, ``causes`` and ``primary_cause`` (for a failure) to a row; returns it."""
    row['ok'] = run_ok(row)
    row['causes'] = causes(row)
    row['primary_cause'] = None if row['ok'] else primary_cause(row)
    return row


def count_causes(rows):
    """Over the failures among ``rows``: {'runs': failures, 'primary': {cause: n} (adds up to
    'runs'), 'flags': {cause: n} (not exclusive)}. Recomputed from the rows' data, not from
    their stored ``causes``."""
    failed = [r for r in rows if not run_ok(r)]
    primary = {c: 0 for c in CAUSES + (NONE,)}
    flags = {c: 0 for c in CAUSES}
    for r in failed:
        primary[primary_cause(r)] += 1
        for c in causes(r):
            flags[c] += 1
    return {'runs': len(failed), 'primary': primary, 'flags': flags}


def goal_time_split(rows):
    """Runs flagged infeasible / rejected at goal time and how many of each still succeeded,
    and the success fraction among the runs the plan called feasible (None without plans)."""
    with_plan = [r for r in rows if r.get('goal_plan')]
    if not with_plan:
        return {'planned': 0, 'infeasible': None, 'infeasible_ok': None, 'rejected': None,
                'ok_fraction_feasible': None}
    infeasible = [r for r in with_plan if plan_flags(r)[1]]
    rejected = [r for r in with_plan if plan_flags(r)[0]]
    feasible = [r for r in with_plan if not any(plan_flags(r))]
    return {'planned': len(with_plan), 'infeasible': len(infeasible),
            'infeasible_ok': sum(run_ok(r) for r in infeasible), 'rejected': len(rejected),
            'ok_fraction_feasible': (sum(run_ok(r) for r in feasible) / len(feasible)
                                     if feasible else None)}
