"""README tables of a sweep file: ``python -m ptc_controller.tools.sweep_table SWEEP.json``.

Reads the rows a sweep wrote (``python -m ptc_controller.tools.sweep --out SWEEP.json``) and
prints two markdown tables per mode x condition x t_s: success against issue 13's targets
with the primary cause of each failure (tools/sweep_causes.py), and the same runs split by
the goal plan's feasibility verdict (feasible at goal time: predicted peak arm speed <= the
rated speed and torque <= 20 N m; core/feasibility.py).
"""
import argparse
import collections
import json

from ptc_controller.tools.metrics import SPEED_LIMIT_RAD_S
from ptc_controller.tools.sweep_causes import primary_cause, run_ok


def _groups(rows):
    groups = collections.defaultdict(list)
    for r in rows:
        groups[(r['mode'], r['condition'], r['t_s'])].append(r)
    return [(k, groups[k]) for k in sorted(groups, key=lambda k: (k[0] != 'independent',
                                                                  k[1] != 'nominal', k[2]))]


def _feasible(r):
    return bool((r.get('goal_plan') or {}).get('feasible', True))


def _pct(k, n):
    return f'{100 * k / n:.0f} %' if n else 'n/a'


def success_table(rows):
    out = ['| mode | condition | t_s | ok (converged at t_f, no crossing) | converged at t_f '
           'and after | hard limit crossed | peak arm speed > pi/2 | flagged infeasible at '
           'goal time (of them ok) | primary causes of the failures |',
           '|---|---|---|---|---|---|---|---|---|']
    for (mode, cond, t_s), rs in _groups(rows):
        good = [r for r in rs if 'error' not in r]
        n = len(rs)
        after = sum(r['converged_tf'] and r['converged_after'] for r in good)
        cross = sum(r['hard_limit_crossed'] for r in good)
        fast = sum(r['peak_arm_joint_speed_rad_s'] > SPEED_LIMIT_RAD_S for r in good)
        flagged = [r for r in good if not _feasible(r)]
        causes = collections.Counter(primary_cause(r) for r in rs if not run_ok(r))
        text = ', '.join(f'{c} {v}' for c, v in causes.most_common())
        out.append(f'| {mode} | {cond} | {t_s:g} s | {_pct(sum(map(run_ok, rs)), n)} | '
                   f'{_pct(after, n)} | {_pct(cross, n)} | {_pct(fast, n)} | {len(flagged)} '
                   f'({sum(map(run_ok, flagged))}) | {text} |')
    return '\n'.join(out)


def feasibility_table(rows):
    out = ['| mode | condition | t_s | feasible at goal time | ok among them | over pi/2 among '
           'them | peak arm speed median / max, all runs [rad/s] |',
           '|---|---|---|---|---|---|---|']
    for (mode, cond, t_s), rs in _groups(rows):
        good = [r for r in rs if 'error' not in r]
        feas = [r for r in good if _feasible(r)]
        ok = sum(map(run_ok, feas))
        fast = sum(r['peak_arm_joint_speed_rad_s'] > SPEED_LIMIT_RAD_S for r in feas)
        sp = sorted(r['peak_arm_joint_speed_rad_s'] for r in good)
        spread = f'{sp[len(sp) // 2]:.2f} / {sp[-1]:.3g}' if sp else 'n/a'
        out.append(f'| {mode} | {cond} | {t_s:g} s | {len(feas)} of {len(rs)} | {ok} '
                   f'({_pct(ok, len(feas))}) | {fast} | {spread} |')
    return '\n'.join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('sweep', help='a sweep.json written by ptc_controller.tools.sweep --out')
    a = ap.parse_args(argv)
    with open(a.sweep) as f:
        rows = json.load(f)['runs']
    print(success_table(rows))
    print()
    print(feasibility_table(rows))


if __name__ == '__main__':
    main()
