"""``ptc bench perf`` section 5: the wall time of ``ptc goal`` against a running stack.

A lockstep sim (holding until the first goal, as the demo does) and a controller are started;
once the controller's /goal_pose subscription is discovered (the graph is up), ``ptc goal`` is
run as a user runs it, one call after another: reachable goals alternating between two poses
(each accepted, the first while the sim holds, the others while the robot moves) and a far
goal (rejected). Per call: wall time from start to exit, the process's CPU time and its exit
code. ``ptc goal --help`` (interpreter start-up and imports, no ROS) gives the floor.
"""
import resource
import subprocess
import time

import numpy as np

from ptc_controller.core import cases
from ptc_controller.tools import launcher as launch
from ptc_controller.tools.bench_perf.stats import distribution
from ptc_controller.tools.stack import Scenario, Stack

FAR_GOAL = ((50.0, 2.0, 0.3), (0.7071, 0.0, 0.7071, 0.0))   # rejected: 49 m from the base


def _goal_args(p, q):
    return [launch.PTC, 'goal', *(repr(float(v)) for v in (*p, *q)), '--timeout', '30']


def timed(args):
    """(wall s, CPU s of the child, exit code, last output line) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=120)
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    text = (proc.stdout + proc.stderr).strip().splitlines()
    return wall, cpu, proc.returncode, text[-1] if text else ''


def run_goal_cli(out_dir, repeats=6, progress=print):
    """The section's figures: wall/CPU distributions per outcome, every call's record."""
    goal_p, goal_q = cases.goal()
    near = (np.asarray(goal_p) + np.array([-0.2, 0.1, 0.1]), goal_q)
    goals = [(goal_p, goal_q), near]
    sc = Scenario(case=1, controller='stc', gains='paper', mode='lockstep',
                  out=out_dir / 'goal_cli.mcap', recorder=False, hold_until_goal=True,
                  extra_meta={'bench': 'perf:goal_cli'})
    stack = Stack(sc, probe_name='ptc_bench_goal')
    calls = []
    try:
        stack.start()      # returns once the controller's /goal_pose reader is discovered
        floor = [timed([launch.PTC, 'goal', '--help'])[0] for _ in range(3)]
        plan = [('accepted', goals[k % 2]) for k in range(repeats)] + [('rejected', FAR_GOAL)]
        for expected, (p, q) in plan:
            stack.check_alive()
            wall, cpu, code, line = timed(_goal_args(p, q))
            calls.append(dict(expected=expected, wall_s=wall, cpu_s=cpu, exit_code=code,
                              output=line))
            progress(f'  ptc goal ({expected}): {wall:.3f} s wall, {cpu:.3f} s CPU, '
                     f'exit {code}')
    finally:
        codes = stack.stop()
    ok = [c for c in calls if c['expected'] == 'accepted']
    return dict(
        calls=calls, exit_codes=codes, help_wall_s=distribution(floor),
        accepted_wall_s=distribution([c['wall_s'] for c in ok]),
        accepted_cpu_s=distribution([c['cpu_s'] for c in ok]),
        rejected_wall_s=distribution([c['wall_s'] for c in calls if c not in ok]),
        all_as_expected=all((c['exit_code'] == 0) == (c['expected'] == 'accepted')
                            for c in calls))


def report_lines(g):
    """report.md's section for ``res['goal_cli']`` (nothing if it did not run)."""
    if not g:
        return []
    lines = ['', '## `ptc goal` wall time (lockstep stack, graph discovered)', '',
             '| calls | wall p50 [s] | wall max [s] | CPU p50 [s] |', '|---|---|---|---|']
    for label, key in (('accepted', 'accepted'), ('rejected (far goal)', 'rejected')):
        w = g[f'{key}_wall_s']
        cpu = g.get(f'{key}_cpu_s', {}).get('p50')
        lines.append(f"| {label} ({w['n']}) | {w['p50']:.3f} | {w['max']:.3f} | "
                     f"{'-' if cpu is None else f'{cpu:.3f}'} |")
    lines += ['', f"`ptc goal --help` (start-up and imports only): {g['help_wall_s']['p50']:.3f} s"
              f" p50. Every exit code as expected: {'yes' if g['all_as_expected'] else 'NO'}."]
    return lines
