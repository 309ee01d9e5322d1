"""``ptc bench perf`` sections 1 and 2, in process: the controller step (stc, pd, TSID, an earlier
revision), the node's diagnostics and the simulator tick, replayed from closed-loop runs."""
import importlib
import io
import math
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

from ptc_controller.core import cases, controller, model
from ptc_controller.core.gains import load_gains
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import ACTUATOR_NAMES, JOINT_NAMES, PERIOD_S
from ptc_controller.tools.bench_perf.stats import ratio, summary
from ptc_controller.tools.gain_derivation import closed_loop
from ptc_controller.tools.peer_tsid import TsidReach
from ptc_controller.tools.stack import CASE_SETTINGS
from ptc_msgs_py.conversions import doubles


def trajectories(cases_=(1, 3), gains_name='derived', duration=None, reach='goal_aware'):
    """Closed-loop runs (PyBullet + our stc controller, goal at t = 0) -> state sequences.

    ``reach``: the closed loop's, the goal-aware reach (the node's default) unless told.
    Why (session 12): replayed into the goal-aware controller, the paper reach's states are
    not where its own joint path goes, and its commands sat at the 20 N m bound in 85 % of
    the ticks (2563 / 2574 of 3001 in cases 1 / 3), a regime its own runs never see; the
    paper reach and the PD law bound no torque, and their step costs do not depend on it."""
    out = []
    for case in cases_:
        cs = CASE_SETTINGS[case]
        gains = load_gains(gains_name)
        r = closed_loop(case, gains, model_scale=cs['model_scale'],
                        disturbance=cs['disturbance'], duration=duration, reach=reach)
        out.append(dict(case=case, gains=gains, t=r['t'], q=r['q'], qd=r['qd'],
                        tau9=r['tau9'], **cs))
    return out


def load_before(rev, repo='.'):
    """The controller package of git revision ``rev`` (the code before a change), imported
    under the name ``ptc_before`` so it runs beside the current one in this process; None
    (with the reason) when ``repo`` is not a git checkout holding ``rev``."""
    try:
        data = subprocess.run(['git', '-C', str(repo), 'archive', rev, 'ptc_controller'],
                              capture_output=True, check=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f'git archive {rev} failed: {exc}'
    root = Path(tempfile.mkdtemp(prefix='ptc_before_'))
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(root, filter='data')
    pkg = root / 'ptc_before'
    (root / 'ptc_controller').rename(pkg)
    imports = re.compile(r'^(\s*)(from|import) ptc_controller\b', re.M)
    for f in pkg.rglob('*.py'):
        f.write_text(imports.sub(r'\1\2 ptc_before', f.read_text()))
    sys.path.insert(0, str(root))
    try:
        return importlib.import_module('ptc_before'), None
    except Exception as exc:  # noqa: BLE001 - report, do not fail the benchmark
        return None, f'importing {rev}: {exc!r}'


def _before_module(before, name):
    """``name`` of the earlier revision: core/<name>.py (today's layout) or <name>.py."""
    try:
        return importlib.import_module(f'{before.__name__}.core.{name}')
    except ModuleNotFoundError:
        return importlib.import_module(f'{before.__name__}.{name}')


# the controllers stepped: name -> (kind, reach). 'goal': the node's default, the goal-aware
# reach (its defaults: singular_phase='demote_direction', speed rows) with a plan from
# plan_goal at the trajectory's start state (computed once per revision and case)
VARIANTS = {'stc': ('stc', 'paper'), 'pd': ('pd', 'paper'), 'goal': ('stc', 'goal_aware')}
KINDS = ('stc', 'pd', 'goal')
_PLANS = {}


def _controller(ctl_mod, model_mod, traj, name, tag):
    kind, reach = VARIANTS[name]
    goal_p, goal_q = cases.goal()
    c = ctl_mod.PredefinedTimeController(model_mod.RobotModel(inertia_scale=traj['model_scale']),
                                         traj['gains'], kind=kind, reach=reach)
    plan = None
    if reach == 'goal_aware':
        key = (tag, traj['case'])
        if key not in _PLANS:
            _PLANS[key] = c.plan_goal(goal_p, goal_q, np.asarray(traj['q'][0], float),
                                      np.asarray(traj['qd'][0], float))
        plan = _PLANS[key]
    c.set_goal(float(traj['t'][0]), goal_p, goal_q, goal_configuration=plan)
    return c


def _new_controllers(traj, kinds, with_tsid, before=None):
    goal_p, goal_q = cases.goal()
    t0 = float(traj['t'][0])
    ctls = {name: _controller(controller, model, traj, name, 'now') for name in kinds}
    if before is not None:
        old_ctl, old_model = (_before_module(before, name) for name in ('controller', 'model'))
        for name in kinds:
            ctls[name + '_before'] = _controller(old_ctl, old_model, traj, name, 'before')
    if with_tsid:
        ts = TsidReach(trajectory='minjerk', t_s=traj['gains'].t_s, dt=PERIOD_S)
        ts.set_goal(t0, goal_p, goal_q)
        ctls['tsid'] = ts
    return ctls


def tsid_available():
    """TSID importable and usable (a mismatched libtsid aborts the interpreter: probe it)."""
    try:
        probe = subprocess.run(
            [sys.executable, '-c', 'from ptc_controller.tools.peer_tsid import TsidReach; TsidReach()'],
            capture_output=True, timeout=120)
        return probe.returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def bench_controller(trajs, min_ticks=10_000, with_tsid=True, keep_results=0, block=250,
                     before=None):
    """Replay the trajectories through stc, pd (and TSID), interleaved in blocks of
    ``block`` ticks (each controller runs a block of consecutive states with its caches
    warm, then the next one: all see the same machine load within a fraction of a second)."""
    kinds = KINDS
    names = kinds + (tuple(k + '_before' for k in kinds) if before is not None else ()) + \
        (('tsid',) if with_tsid else ())
    wall = {k: {tr['case']: [] for tr in trajs} for k in names}
    cpu = {k: {tr['case']: [] for tr in trajs} for k in names}
    parts = {k: {p: [] for p in ('model', 'tasks', 'hierarchy', 'mapping', 'total')}
             for k in names if k != 'tsid'}
    kept = []
    per_pass = sum(len(tr['t']) for tr in trajs)
    passes = max(1, math.ceil(min_ticks / per_pass))
    pc, tt = time.perf_counter_ns, time.thread_time_ns
    tick = 0
    for _ in range(passes):
        for tr in trajs:
            ctls = _new_controllers(tr, kinds, with_tsid, before)
            order = list(names)
            wl = {k: wall[k][tr['case']] for k in names}
            cl = {k: cpu[k][tr['case']] for k in names}
            states = [(float(t), q, qd) for t, q, qd in zip(tr['t'], tr['q'], tr['qd'])]
            for b0 in range(0, len(states), block):
                chunk = states[b0:b0 + block]
                order = order[1:] + order[:1]          # rotate: no fixed first/last
                for name in order:
                    c = ctls[name]
                    for t, q, qd in chunk:
                        c0 = tt()
                        w0 = pc()
                        r = c.step(t, q, qd)
                        w1 = pc()
                        c1 = tt()
                        wl[name].append(w1 - w0)
                        cl[name].append(c1 - c0)
                        if name in parts:
                            for p, v in r.timings.items():
                                parts[name][p].append(v)
                            if name == 'stc' and len(kept) < keep_results:
                                kept.append((t, r))
                tick += len(chunk)
    out = _step_summaries(names, kinds, wall, cpu, parts, with_tsid, before)
    out['ticks_per_controller'] = int(tick)
    out['passes'] = passes
    out['cases'] = [tr['case'] for tr in trajs]
    return out, kept


def _step_summaries(names, kinds, wall, cpu, parts, with_tsid, before):
    """bench_controller's figures from the raw per-step times."""
    out = {}
    for name in names:
        all_w = np.concatenate([np.asarray(v, float) for v in wall[name].values()])
        all_c = np.concatenate([np.asarray(v, float) for v in cpu[name].values()])
        entry = dict(wall_us=summary(all_w, 1e-3), cpu_us=summary(all_c, 1e-3),
                     per_case={f'case{c}': dict(wall_us=summary(v, 1e-3),
                                                cpu_us=summary(cpu[name][c], 1e-3))
                               for c, v in wall[name].items()})
        if name in parts:
            entry['parts_us'] = {p: summary(v, 1e6) for p, v in parts[name].items()}
        out[name] = entry
    if with_tsid:
        out['ratio_to_tsid'] = {
            k: {m: ratio(out[k]['wall_us'][m], out['tsid']['wall_us'][m])
                for m in ('median', 'p99', 'mean')} | {
                'cpu_median': ratio(out[k]['cpu_us']['median'], out['tsid']['cpu_us']['median'])}
            for k in names if k != 'tsid'}
    if before is not None:
        out['speedup_over_before'] = {
            k: {m: ratio(out[k + '_before']['wall_us'][m], out[k]['wall_us'][m])
                for m in ('median', 'p99')} for k in kinds}
    return out


def bench_controller_cold(trajs, ticks=3000, with_tsid=True, sweep_mb=32, before=None):
    """The same replay with the CPU caches evicted before every step (a ``sweep_mb`` MB
    array is read between steps): what a 500 Hz node sees when other processes ran in the
    2 ms between its ticks. Every ``stride``-th state, each controller stepped cold."""
    kinds = KINDS
    names = kinds + (tuple(k + '_before' for k in kinds) if before is not None else ()) + \
        (('tsid',) if with_tsid else ())
    per_pass = sum(len(tr['t']) for tr in trajs)
    stride = max(1, per_pass // max(ticks, 1))
    sweep = np.ones(int(sweep_mb * 2 ** 20 / 8))
    wall = {k: [] for k in names}
    pc = time.perf_counter_ns
    for tr in trajs:
        ctls = _new_controllers(tr, kinds, with_tsid, before)
        for k, (t, q, qd) in enumerate(zip(tr['t'], tr['q'], tr['qd'])):
            t = float(t)
            for name in names:
                if k % stride == 0:
                    sweep.sum()
                    w0 = pc()
                    ctls[name].step(t, q, qd)
                    wall[name].append(pc() - w0)
                else:
                    ctls[name].step(t, q, qd)   # keep the controller's own state moving
    out = {k: dict(wall_us=summary(v, 1e-3)) for k, v in wall.items()}
    if with_tsid:
        out['ratio_to_tsid'] = {k: {m: ratio(out[k]['wall_us'][m], out['tsid']['wall_us'][m])
                                    for m in ('median', 'p99')} for k in kinds}
    if before is not None:
        out['speedup_over_before'] = {
            k: {m: ratio(out[k + '_before']['wall_us'][m], out[k]['wall_us'][m])
                for m in ('median', 'p99')} for k in kinds}
    out['sweep_mb'] = sweep_mb
    return out


def bench_diagnostics(node, results, t_s, fast=True):
    """Fill (build) and send (publish, no subscriber) the node's diagnostics per StepResult;
    ``fast``: the CDR templates (the node's default), else rclpy message objects."""
    from ptc_controller.node.diagnostics import Diagnostics  # deferred: rclpy
    diag = Diagnostics(node, list(JOINT_NAMES), list(ACTUATOR_NAMES), fast=fast)
    build, publish = [], []
    pc = time.perf_counter_ns
    for t, r in results:
        a = pc()
        filled = diag.fill(t, r, t_s)
        b = pc()
        diag.send(filled)
        c = pc()
        build.append(b - a)
        publish.append(c - b)
    total = np.asarray(build, float) + np.asarray(publish, float)
    return dict(build_us=summary(build, 1e-3), publish_us=summary(publish, 1e-3),
                total_us=summary(total, 1e-3), messages=len(diag.pubs) + 1)


def bench_sim_step(node, trajs):
    """SimNode on ``node``: command callback + step + publish per recorded tick."""
    # deferred: rclpy message types and the sim node (rclpy, pybullet), this section only
    from std_msgs.msg import Float64MultiArray

    from ptc_sim import node as simnode
    from ptc_sim.world import PaperDisturbance, World
    res = {'command_us': [], 'step_us': [], 'publish_us': [], 'total_us': []}
    pc = time.perf_counter_ns
    for tr in trajs:
        argv = ['--lockstep', '--case', str(tr['case'])]
        if tr['disturbance']:
            argv.append('--disturbance')
        args = simnode.parse_args(argv)
        world = World(dt=PERIOD_S, torque_limit=args.torque_limit,
                      disturbance=PaperDisturbance() if tr['disturbance'] else None)
        world.reset(cases.start(tr['case'])[0])
        sim = simnode.SimNode(node, world, args)
        msgs = [Float64MultiArray(data=doubles(tau)) for tau in tr['tau9']]
        try:
            sim.publish_state()
            for msg in msgs:
                a = pc()
                sim.on_command(msg)
                b = pc()
                sim.step()
                c = pc()
                sim.publish_state()
                d = pc()
                res['command_us'].append(b - a)
                res['step_us'].append(c - b)
                res['publish_us'].append(d - c)
                res['total_us'].append(d - a)
        finally:
            world.close()
    return {k: summary(v, 1e-3) for k, v in res.items()}


