"""``ptc bench perf --out DIR``: what the stack costs and how well it keeps time on this machine.

Everything is measured in one run, side by side, so ratios are meaningful on a shared machine
(timings alone are noisy: other processes run on the same 2 cores). Sections:

1. **Controller step** (in process, no ROS): the states of a simulated closed-loop run of
   Table 1's case 1 and case 3 (PyBullet world + our stc controller, the demo's settings) are
   replayed through fresh ``stc`` and ``pd`` controllers and through TSID's step
   (:class:`ptc_controller.tools.peer_tsid.TsidReach`, same URDF, same end-effector task with a
   min-jerk reference over t_s, posture task, bounds) -- interleaved in blocks of 250 ticks,
   so all three see the same machine load. Wall time per step (``time.perf_counter_ns``
   around the call) and thread CPU time (``time.thread_time_ns``: excludes time the thread
   was preempted); the parts model / tasks / hierarchy / mapping from
   ``StepResult.timings``; at least ``--ticks`` ticks per controller. The same with the CPU
   caches evicted before each step (what a node sees between ticks). Diagnostics = filling the node's 10 diagnostic messages
   (``node.Diagnostics.fill``) and publishing them (``send``, no subscriber).
2. **Simulator step** (in process): ``SimNode`` on a real rclpy node replays the recorded
   commands: command callback (validation), step (eq. 26 mapping + PyBullet + state read) and
   publishing the tick's topics.
3. **Real time over DDS** (``--realtime-duration`` s, 60): ``ptc record``, ``ptc sim --realtime``
   and ``ptc controller`` as separate processes on an isolated localhost domain (case 1, goals
   alternating between Table 1's goal and the start pose every ``--goal-period`` s). The sim and
   the controller run with ``--stats FILE`` (monotonic-clock instrumentation written at exit);
   their records are joined per state: the sim's publish time of state k, the controller's
   receive and command-publish times for the state with k's stamp, and the sim's arrival time of
   that command (the n-th command the controller published is the n-th the sim received:
   reliable, in-order, one writer). CPU per node from ``/proc/<pid>/stat`` over the window.
4. **Lockstep** (case 1, sim ``--duration``): simulated seconds per wall second for the demo's
   configuration and variants that remove one cost at a time (no recorder, decimated
   diagnostics, neither), with the per-tick round trip split the same way.

Writes ``DIR/results.json`` and ``DIR/report.md``; ``--baseline FILE`` (an earlier
results.json) adds a before/after column to the report.
"""
import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ptc_controller.tools import launcher as launch

DT = 0.002
TARGETS = {
    'controller_step_p99_us': 150.0,
    'latency_p99_ms': 1.0,
    'realtime_rate_hz': 500.0,
    'missed_tick_fraction': 0.001,
    'lockstep_real_time_factor': 3.0,
}
CASE_SETTINGS = {  # the demo's defaults per case (demo.CASE_DEFAULTS, gains 'derived')
    1: dict(model_scale=1.0, disturbance=False),
    3: dict(model_scale=0.8, disturbance=True),
}


# ---------------------------------------------------------------------- statistics helpers
def summary(values, scale=1.0):
    """{n, median, p99, max, mean, min} of ``values`` times ``scale`` (all None when empty)."""
    x = np.asarray(values, dtype=float).ravel() * scale
    if not x.size:
        return dict(n=0, median=None, p99=None, max=None, mean=None, min=None)
    return dict(n=int(x.size), median=float(np.median(x)), p99=float(np.percentile(x, 99)),
                max=float(x.max()), mean=float(x.mean()), min=float(x.min()))


def distribution(values, scale=1.0):
    """{n, p50, p99, max, mean} (the real-time figures' convention)."""
    s = summary(values, scale)
    return dict(n=s['n'], p50=s['median'], p99=s['p99'], max=s['max'], mean=s['mean'])


def histogram(values, edges):
    """Counts of ``values`` in the bins ``edges`` (last bin open-ended)."""
    x = np.asarray(values, dtype=float)
    edges = np.asarray(edges, dtype=float)
    counts = np.histogram(np.minimum(x, edges[-1]), bins=np.append(edges, np.inf))[0]
    return dict(edges=edges.tolist(), counts=counts.tolist())


def ratio(a, b):
    return None if a is None or not b else float(a) / float(b)


def cpu_seconds(pid):
    """utime + stime [s] of a live process (all threads), from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    ticks = int(fields[11]) + int(fields[12])   # utime, stime (fields 14, 15 of stat(5))
    return ticks / os.sysconf('SC_CLK_TCK')


def join_ticks(sim, ctl):
    """Join the sim's and the controller's ``--stats`` records per published state.

    Returns a dict of per-state arrays (sim state index order): ``pub`` (sim publish time),
    ``recv`` (controller callback start, NaN if never handled), ``cmd`` (controller command
    handed to publish), ``arrival`` (command arrived at the sim) -- monotonic ns -- and ``join``:
    'stamp' when every command names the state it answers (ptc controller's command layout
    label, recorded by the sim as ``cmd_answers_ns``); otherwise 'sequence' when the n-th
    published command is the n-th arrival (counts agree and no arrival precedes its
    publication), else 'time' (each arrival matched to the latest command published
    before it).
    """
    pub = np.asarray(sim['state_pub_ns'], dtype=float)
    stamps = np.asarray(sim['state_stamp_ns'], dtype=np.int64)
    arrival = np.asarray(sim['cmd_arrival_ns'], dtype=float)
    c_stamp = np.asarray(ctl['stamp_ns'], dtype=np.int64)
    c_recv = np.asarray(ctl['recv_ns'], dtype=float)
    c_cmd = np.asarray(ctl['cmd_ns'], dtype=float)
    # the command exists from the moment it is handed to publish (the sim may get it before
    # publish() returns in the controller)
    c_ready = np.asarray(ctl.get('cmd_ready_ns') or ctl['cmd_ns'], dtype=float)
    n = pub.size
    out = dict(pub=pub, recv=np.full(n, np.nan), cmd=np.full(n, np.nan),
               arrival=np.full(n, np.nan), stamps=stamps)
    # the sim may re-publish the same stamp (lockstep before the first command): the last one
    index = {int(s): k for k, s in enumerate(stamps)}
    answers = np.asarray(sim.get('cmd_answers_ns') or [], dtype=np.int64)
    if answers.size == arrival.size and answers.size and (answers >= 0).all():
        # exact: each command names the state stamp it answers (command_cdr's label)
        out['join'] = 'stamp'
        by_stamp = {int(s): i for i, s in enumerate(c_stamp)}
        for a, s in zip(arrival, answers):
            k = index.get(int(s))
            if k is not None and np.isnan(out['arrival'][k]):
                out['arrival'][k] = a             # the first answer to state k
        for s, k in index.items():
            i = by_stamp.get(s)
            if i is not None:
                out['recv'][k], out['cmd'][k] = c_recv[i], c_ready[i]
        return out
    if c_cmd.size and arrival.size and c_cmd.size == arrival.size and \
            np.all(arrival >= c_ready):
        out['join'] = 'sequence'
        match = np.arange(c_cmd.size)
        arr = arrival
    else:
        out['join'] = 'time'
        j = np.searchsorted(c_ready, arrival, side='right') - 1
        ok = j >= 0
        match, arr = j[ok], arrival[ok]
        # several arrivals matched to one command (should not happen): keep the first
        match, first = np.unique(match, return_index=True)
        arr = arr[first]
    for i, a in zip(match, arr):
        k = index.get(int(c_stamp[i]))
        if k is None:
            continue
        out['recv'][k] = c_recv[i]
        out['cmd'][k] = c_ready[i]
        if np.isnan(out['arrival'][k]):
            out['arrival'][k] = a
    return out


def analyse_realtime(sim, ctl, window=None, dt=DT):
    """Real-time figures from the joined records; ``window`` = (t0, t1) monotonic ns."""
    j = join_ticks(sim, ctl)
    pub, arrival = j['pub'], j['arrival']
    sched = np.asarray(sim.get('scheduled_ns') or [], dtype=float)
    if window is None:
        answered = np.flatnonzero(~np.isnan(arrival))
        lo = pub[answered[0]] if answered.size else pub[0]
        window = (lo, pub[-1])
    t0, t1 = window
    sel = np.flatnonzero((pub >= t0) & (pub <= t1))
    n = sel.size
    span = (pub[sel[-1]] - pub[sel[0]]) if n > 1 else float('nan')
    latency = arrival[sel] - pub[sel]
    answered = ~np.isnan(latency)
    nxt = np.append(pub[1:], np.inf)[sel]
    before_next = (arrival[sel] < nxt) & answered
    recv = np.asarray(ctl['recv_ns'], dtype=float)
    recv = recv[(recv >= t0) & (recv <= t1)]
    inter = np.diff(recv)
    out = dict(
        join=j['join'], states=int(n), window_s=(t1 - t0) * 1e-9,
        rate_hz=(n - 1) / (span * 1e-9) if n > 1 else None,
        inter_arrival_ms=distribution(inter, 1e-6),
        jitter_ms=distribution(np.abs(inter - dt * 1e9), 1e-6),
        latency_ms=distribution(latency[answered], 1e-6),
        latency_histogram_us=histogram(latency[answered] * 1e-3,
                                       [0, 100, 200, 300, 400, 500, 750, 1000, 1500, 2000,
                                        5000, 10000]),
        answered_fraction=float(answered.mean()) if n else None,
        answered_before_next_fraction=float(before_next.mean()) if n else None,
        unanswered_before_next=int(n - before_next.sum()),
        controller_recv_to_cmd_ms=distribution((j['cmd'] - j['recv'])[sel][answered], 1e-6),
        sim_to_controller_ms=distribution((j['recv'] - pub)[sel][answered], 1e-6),
        controller_to_sim_ms=distribution((arrival - j['cmd'])[sel][answered], 1e-6),
    )
    if sched.size == pub.size:
        late = (pub - sched)[sel]
        expected = int(round((t1 - t0) / (dt * 1e9)))
        out.update(
            lateness_ms=distribution(late, 1e-6),
            missed_ticks=int((late > dt * 1e9).sum()),
            skipped_slots=max(expected - int(n), 0),
        )
        out['missed_tick_fraction'] = (out['missed_ticks'] + out['skipped_slots']) / max(
            expected, 1)
    return out


def analyse_lockstep(sim, ctl, t_start=None, t_end=None):
    """Lockstep figures: sim seconds per wall second over the states stamped in
    [t_start, t_end] [s] (after the first command)."""
    pub = np.asarray(sim['state_pub_ns'], dtype=float)
    stamp = np.asarray(sim['state_stamp_ns'], dtype=float)
    arrival = np.asarray(sim['cmd_arrival_ns'], dtype=float)
    first = float(arrival[0]) if arrival.size else pub[0]
    sel = pub >= first
    if t_start is not None:
        sel &= stamp >= t_start * 1e9
    if t_end is not None:
        sel &= stamp <= t_end * 1e9
    idx = np.flatnonzero(sel)
    if idx.size < 2:
        return dict(states=int(idx.size), real_time_factor=None)
    wall = (pub[idx[-1]] - pub[idx[0]]) * 1e-9
    simt = (stamp[idx[-1]] - stamp[idx[0]]) * 1e-9
    j = join_ticks(sim, ctl)
    lat = (j['arrival'] - j['pub'])[idx]
    lat = lat[~np.isnan(lat)]
    tick = np.diff(pub[idx])
    step = np.asarray(sim['step_ns'], dtype=float)
    publish = np.asarray(sim['publish_ns'], dtype=float)
    out = dict(states=int(idx.size), wall_s=wall, sim_s=simt,
               real_time_factor=simt / wall if wall > 0 else None,
               tick_ms=distribution(tick, 1e-6),
               latency_ms=distribution(lat, 1e-6),
               sim_step_us=distribution(step, 1e-3),
               sim_publish_us=distribution(publish[idx] if publish.size == pub.size
                                           else publish, 1e-3))
    for key, x in (('controller_recv_to_cmd_us', j['cmd'] - j['recv']),
                   ('sim_to_controller_us', j['recv'] - j['pub']),
                   ('controller_to_sim_us', j['arrival'] - j['cmd'])):
        x = x[idx]
        out[key] = distribution(x[~np.isnan(x)], 1e-3)
    diag = np.asarray(ctl.get('diag_build_ns', []), dtype=float) + \
        np.asarray(ctl.get('diag_publish_ns', []), dtype=float)
    c_stamp = np.asarray(ctl.get('stamp_ns', []), dtype=float)
    c_sel = (c_stamp >= stamp[idx[0]]) & (c_stamp <= stamp[idx[-1]])
    if diag.size == c_stamp.size:
        out['controller_diagnostics_us'] = distribution(diag[c_sel], 1e-3)
    c_step = np.asarray(ctl.get('step_ns', []), dtype=float)
    if c_step.size == c_stamp.size:
        out['controller_step_us'] = distribution(c_step[c_sel], 1e-3)
    return out


# ---------------------------------------------------------------------- 1. controller step
def trajectories(cases_=(1, 3), gains_name='derived', duration=None):
    """Closed-loop runs (PyBullet + our stc controller, goal at t = 0) -> state sequences."""
    from ptc_controller.tools.gain_derivation import closed_loop
    from ptc_controller.core.gains import load_gains
    out = []
    for case in cases_:
        cs = CASE_SETTINGS[case]
        gains = load_gains(gains_name)
        r = closed_loop(case, gains, model_scale=cs['model_scale'],
                        disturbance=cs['disturbance'], duration=duration)
        out.append(dict(case=case, gains=gains, t=r['t'], q=r['q'], qd=r['qd'],
                        tau9=r['tau9'], **cs))
    return out


def load_before(rev, repo='.'):
    """The controller package of git revision ``rev`` (the code before a change), imported
    under the name ``ptc_before`` so it runs beside the current one in this process; None
    (with the reason) when ``repo`` is not a git checkout holding ``rev``."""
    import importlib
    import re
    import tarfile
    import tempfile
    try:
        data = subprocess.run(['git', '-C', str(repo), 'archive', rev, 'ptc_controller'],
                              capture_output=True, check=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f'git archive {rev} failed: {exc}'
    root = Path(tempfile.mkdtemp(prefix='ptc_before_'))
    import io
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


def _new_controllers(traj, kinds, with_tsid, before=None):
    from ptc_controller.core import cases
    from ptc_controller.core.controller import PredefinedTimeController
    from ptc_controller.core.model import RobotModel
    goal_p, goal_q = cases.goal()
    t0 = float(traj['t'][0])
    ctls = {}
    for kind in kinds:
        c = PredefinedTimeController(RobotModel(inertia_scale=traj['model_scale']),
                                     traj['gains'], kind=kind)
        c.set_goal(t0, goal_p, goal_q)
        ctls[kind] = c
    if before is not None:
        import importlib
        old_ctl = importlib.import_module(before.__name__ + '.controller')
        old_model = importlib.import_module(before.__name__ + '.model')
        for kind in kinds:
            c = old_ctl.PredefinedTimeController(
                old_model.RobotModel(inertia_scale=traj['model_scale']), traj['gains'],
                kind=kind)
            c.set_goal(t0, goal_p, goal_q)
            ctls[kind + '_before'] = c
    if with_tsid:
        from ptc_controller.tools.peer_tsid import TsidReach
        ts = TsidReach(trajectory='minjerk', t_s=traj['gains'].t_s, dt=DT)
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
    kinds = ('stc', 'pd')
    names = kinds + (('stc_before', 'pd_before') if before is not None else ()) + \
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
    out['ticks_per_controller'] = int(tick)
    out['passes'] = passes
    out['cases'] = [tr['case'] for tr in trajs]
    return out, kept


def bench_controller_cold(trajs, ticks=3000, with_tsid=True, sweep_mb=32):
    """The same replay with the CPU caches evicted before every step (a ``sweep_mb`` MB
    array is read between steps): what a 500 Hz node sees when other processes ran in the
    2 ms between its ticks. Every ``stride``-th state, each controller stepped cold."""
    kinds = ('stc', 'pd')
    names = kinds + (('tsid',) if with_tsid else ())
    per_pass = sum(len(tr['t']) for tr in trajs)
    stride = max(1, per_pass // max(ticks, 1))
    sweep = np.ones(int(sweep_mb * 2 ** 20 / 8))
    wall = {k: [] for k in names}
    pc = time.perf_counter_ns
    for tr in trajs:
        ctls = _new_controllers(tr, kinds, with_tsid)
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
    out['sweep_mb'] = sweep_mb
    return out


def bench_diagnostics(node, results, t_s, fast=True):
    """Fill (build) and send (publish, no subscriber) the node's diagnostics per StepResult;
    ``fast``: the CDR templates (the node's default), else rclpy message objects."""
    from ptc_controller.core.robot import ACTUATOR_NAMES
    from ptc_controller.core.robot import JOINT_NAMES
    from ptc_controller.node.diagnostics import Diagnostics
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


# ---------------------------------------------------------------------- 2. simulator step
def bench_sim_step(node, trajs):
    """SimNode on ``node``: command callback + step + publish per recorded tick."""
    from std_msgs.msg import Float64MultiArray

    from ptc_msgs_py.conversions import doubles
    from ptc_sim import node as simnode
    from ptc_sim.world import PaperDisturbance, World
    from ptc_controller.core import cases
    res = {'command_us': [], 'step_us': [], 'publish_us': [], 'total_us': []}
    pc = time.perf_counter_ns
    for tr in trajs:
        argv = ['--lockstep', '--case', str(tr['case'])]
        if tr['disturbance']:
            argv.append('--disturbance')
        args = simnode.parse_args(argv)
        world = World(dt=DT, torque_limit=args.torque_limit,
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


# ---------------------------------------------------------------------- 3./4. DDS runs
class Stack:
    """recorder + sim + controller as separate processes on a fresh isolated domain."""

    def __init__(self, out_dir, name, mode, case=1, recorder=True, sim_extra=(),
                 ctl_extra=(), progress=print):
        from ptc_msgs_py import topics as T
        self.T = T
        self.dir = Path(out_dir)
        self.name, self.mode, self.case, self.progress = name, mode, case, progress
        self.logs = self.dir / f'{name}_logs'
        self.logs.mkdir(parents=True, exist_ok=True)
        self.sim_stats = self.logs / 'sim_stats.json'
        self.ctl_stats = self.logs / 'controller_stats.json'
        for f in (self.sim_stats, self.ctl_stats):
            if f.exists():
                f.unlink()
        self.mcap = self.dir / f'{name}.mcap'
        self.recorder = recorder
        self.sim_extra, self.ctl_extra = list(sim_extra), list(ctl_extra)
        self.children = {}
        self.probe = None

    def start(self):
        T = self.T
        launch.isolate_environment(launch.choose_domain_id())
        self.probe = launch.TopicProbe('ptc_bench_perf')
        self.probe.subscribe(T.ACTIVE_GOAL, keep='all')     # one message per accepted goal
        node = self.probe.node
        ptc = launch.PTC
        cs = CASE_SETTINGS[self.case]
        if self.recorder:
            if self.mcap.exists():
                self.mcap.unlink()
            self.children['recorder'] = launch.Child(
                [ptc, 'record', '-o', self.mcap, '--meta', f'bench=perf:{self.name}'],
                self.logs / 'record.log', name='recorder')
            launch.wait_for(lambda: node.count_subscribers(T.JOINT_STATES.name) >= 1, 90,
                            'the recorder to subscribe', alive=self._alive())
        sim = [ptc, 'sim', '--case', self.case, f'--{self.mode}', '--stats', self.sim_stats]
        if cs['disturbance']:
            sim.append('--disturbance')
        self.children['sim'] = launch.Child(sim + self.sim_extra, self.logs / 'sim.log',
                                            name='sim')
        launch.wait_for(lambda: node.count_publishers(T.JOINT_STATES.name) >= 1, 90,
                        'the simulator', alive=self._alive())
        ctl = [ptc, 'controller', '--gains', 'derived', '--model-scale', cs['model_scale'],
               '--stats', self.ctl_stats]
        self.children['controller'] = launch.Child(ctl + self.ctl_extra,
                                                   self.logs / 'controller.log',
                                                   name='controller')
        launch.wait_for(lambda: node.count_publishers(T.COMMANDS.name) >= 1, 90,
                        'the controller', alive=self._alive())
        if self.recorder:
            launch.wait_for(lambda: node.count_subscribers(T.TASK_ERROR.name) >= 1, 90,
                            'the recorder to match the controller', alive=self._alive())
        self.goal_pub = self.probe.publisher(T.GOAL)
        launch.wait_for(lambda: self.goal_pub.get_subscription_count() > 0, 60,
                        'the controller on /goal_pose', alive=self._alive())
        return self

    def _alive(self):
        return list(self.children.values())

    def send_goal(self, position, quat, timeout=30.0, resend=1.0):
        """Publish the goal (again every ``resend`` s until the controller echoes it: a
        volatile message sent before the controller's reader has matched the probe's
        writer is lost); returns its t_i from the echo on /ptc/goal."""
        from ptc_msgs_py.conversions import fill_pose
        from ptc_msgs_py.topics import message_class
        T = self.T
        n = self.probe.count(T.ACTIVE_GOAL.name)
        msg = fill_pose(message_class(T.GOAL.type)(), 0.0, position, quat)
        deadline = time.monotonic() + timeout
        while True:
            self.goal_pub.publish(msg)
            try:
                launch.wait_for(lambda: self.probe.count(T.ACTIVE_GOAL.name) > n,
                                min(resend, max(deadline - time.monotonic(), 0.01)),
                                'the controller to accept the goal', alive=self._alive())
                break
            except TimeoutError:
                if time.monotonic() >= deadline:
                    raise
        msg = self.probe.received(T.ACTIVE_GOAL.name)[-1]
        return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def cpu(self):
        out = {}
        for name, child in self.children.items():
            try:
                out[name] = cpu_seconds(child.pid)
            except OSError:
                out[name] = None
        return out

    def stop(self, order=('controller', 'sim', 'recorder')):
        codes = {}
        for name in order:
            if name in self.children:
                codes[name] = self.children[name].stop()
        if self.probe is not None:
            self.probe.close()
            self.probe = None
        return codes

    def load_stats(self, name, codes):
        """The two nodes' --stats files (written at exit); RuntimeError if one is missing."""
        if not (self.sim_stats.exists() and self.ctl_stats.exists()):
            raise RuntimeError(f'{name}: stats files missing (exit codes {codes}); logs in '
                               f'{self.logs}')
        return json.loads(self.sim_stats.read_text()), json.loads(self.ctl_stats.read_text())


def _cpu_percent(c0, c1, wall):
    return {k: (None if c0.get(k) is None or c1.get(k) is None
                else 100.0 * (c1[k] - c0[k]) / wall) for k in c0}


def run_realtime(out_dir, duration=60.0, case=1, goal_period=10.0, name='realtime',
                 ctl_extra=(), sim_extra=(), recorder=True, progress=print):
    """sim --realtime + controller + recorder for ``duration`` wall seconds; the figures."""
    from ptc_controller.core import cases
    from ptc_controller.core.model import RobotModel
    from ptc_controller.core.rotations import quaternion_from_matrix
    goal_p, goal_q = cases.goal()
    p0, R0 = RobotModel().ee_pose(np.asarray(cases.start(case)[0], float))
    goals = [(goal_p, goal_q), (p0, np.array(quaternion_from_matrix(R0)))]
    stack = Stack(out_dir, name, 'realtime', case, recorder, sim_extra, ctl_extra, progress)
    codes = {}
    try:
        stack.start()
        t_goal = stack.send_goal(*goals[0])
        time.sleep(0.5)                    # settle after the goal handshake
        c0, w0 = stack.cpu(), time.monotonic_ns()
        progress(f'  {name}: {duration:.0f} s of real time (goal accepted at t = {t_goal:.3f} s)')
        k, next_goal = 1, time.monotonic() + goal_period
        end = time.monotonic() + duration
        while time.monotonic() < end:
            for child in stack.children.values():
                if not child.alive():
                    raise RuntimeError(f'{child.name} exited early:\n{child.tail()}')
            if time.monotonic() >= next_goal:
                stack.goal_pub.publish(_pose_msg(*goals[k % 2]))
                k += 1
                next_goal += goal_period
            time.sleep(0.05)
        c1, w1 = stack.cpu(), time.monotonic_ns()
    finally:
        codes = stack.stop()
    sim, ctl = stack.load_stats(name, codes)
    res = analyse_realtime(sim, ctl, window=(w0, w1))
    res.update(duration_s=(w1 - w0) * 1e-9, goals_sent=k, exit_codes=codes,
               cpu_percent=_cpu_percent(c0, c1, (w1 - w0) * 1e-9),
               controller_step_us=distribution(_in_window(ctl, 'step_ns', w0, w1), 1e-3),
               controller_diagnostics_us=distribution(
                   _in_window(ctl, 'diag_build_ns', w0, w1)
                   + _in_window(ctl, 'diag_publish_ns', w0, w1), 1e-3),
               sim_step_us=distribution(_sim_in_window(sim, 'step_ns', w0, w1), 1e-3),
               sim_publish_us=distribution(_sim_in_window(sim, 'publish_ns', w0, w1), 1e-3),
               recording=str(stack.mcap) if recorder else None,
               options=dict(controller=list(ctl_extra), sim=list(sim_extra)))
    return res


def _pose_msg(position, quat):
    from ptc_msgs_py.conversions import fill_pose
    from ptc_msgs_py.topics import GOAL, message_class
    return fill_pose(message_class(GOAL.type)(), 0.0, position, quat)


def _in_window(ctl, key, w0, w1):
    recv = np.asarray(ctl['recv_ns'], dtype=float)
    vals = np.asarray(ctl.get(key, []), dtype=float)
    n = min(recv.size, vals.size)
    sel = (recv[:n] >= w0) & (recv[:n] <= w1)
    return vals[:n][sel]


def _sim_in_window(sim, key, w0, w1):
    pub = np.asarray(sim['state_pub_ns'], dtype=float)
    vals = np.asarray(sim.get(key, []), dtype=float)
    n = min(pub.size, vals.size)
    sel = (pub[:n] >= w0) & (pub[:n] <= w1)
    return vals[:n][sel]


def run_lockstep(out_dir, name, sim_seconds=6.0, case=1, recorder=True, ctl_extra=(),
                 sim_extra=(), progress=print):
    """sim --lockstep + controller (+ recorder): the real-time factor over the
    ``sim_seconds`` after the goal (followed on /ptc/sim_status, 10 Hz of sim time)."""
    from ptc_controller.core import cases
    from ptc_msgs_py import topics as T
    stack = Stack(out_dir, name, 'lockstep', case, recorder, sim_extra, ctl_extra, progress)
    codes = {}
    try:
        stack.start()
        stack.probe.subscribe(T.SIM_STATUS, keep='last')
        t_goal = stack.send_goal(*cases.goal())
        c0, w0 = stack.cpu(), time.monotonic()
        t_end = t_goal + sim_seconds

        def sim_time():
            msg = stack.probe.latest(T.SIM_STATUS.name)
            return None if msg is None else msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        while (sim_time() or 0.0) < t_end + 0.1:
            for child in stack.children.values():
                if not child.alive():
                    raise RuntimeError(f'{child.name} exited early:\n{child.tail()}')
            if time.monotonic() - w0 > 600:
                raise RuntimeError(f'{name}: {sim_seconds} s of sim time took over 600 s')
            time.sleep(0.02)
        cpu = _cpu_percent(c0, stack.cpu(), time.monotonic() - w0)
    finally:
        codes = stack.stop()
    sim, ctl = stack.load_stats(name, codes)
    res = analyse_lockstep(sim, ctl, t_start=t_goal, t_end=t_end)
    res.update(goal_t_i=t_goal, exit_codes=codes, cpu_percent=cpu,
               options=dict(recorder=recorder, controller=list(ctl_extra),
                             sim=list(sim_extra)),
               recording=str(stack.mcap) if recorder else None)
    return res


# ---------------------------------------------------------------------- report
def evaluate_targets(res):
    """{target: {target, measured, met}} for the issue's targets."""
    out = {}
    cs = res.get('controller_step') or {}
    if 'stc' in cs:
        p99 = cs['stc']['wall_us']['p99']
        tsid = cs.get('tsid', {}).get('wall_us', {})
        out['controller_step_p99_us'] = dict(
            target=f"<= {TARGETS['controller_step_p99_us']:.0f} us and below TSID's",
            measured=p99, tsid_p99=tsid.get('p99'),
            met=bool(p99 <= TARGETS['controller_step_p99_us']
                     and (tsid.get('p99') is None or p99 < tsid['p99'])))
    for key, suffix in (('realtime', ''), ('realtime_rt', ' (--rt-priority 50)')):
        rt = res.get(key)
        if not rt:
            continue
        lat = rt['latency_ms']['p99']
        out['latency_p99_ms' + suffix] = dict(
            target='<= 1 ms', measured=lat,
            met=lat is not None and lat <= TARGETS['latency_p99_ms'])
        miss = rt.get('missed_tick_fraction')
        out['realtime_500hz' + suffix] = dict(
            target='500 Hz held, < 0.1 % missed ticks over 60 s', rate_hz=rt['rate_hz'],
            missed_tick_fraction=miss,
            met=bool(rt['rate_hz'] and rt['rate_hz'] >= 0.999 * TARGETS['realtime_rate_hz']
                     and miss is not None and miss < TARGETS['missed_tick_fraction']))
    for key, suffix in (('demo', ''), ('demo_rt', ' (--rt-priority 50)')):
        ls = (res.get('lockstep') or {}).get(key)
        if not ls:
            continue
        f = ls['real_time_factor']
        out['lockstep_real_time_factor' + suffix] = dict(
            target='>= 3x real time', measured=f,
            met=f is not None and f >= TARGETS['lockstep_real_time_factor'])
    return out


def _fmt(v, digits=1):
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if abs(v) >= 1000 or abs(v) < 0.01 and v != 0:
        return f'{v:.3g}'
    return f'{v:.{digits}f}'


def _get(d, path):
    for key in path.split('.'):
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


HEADLINES = [
    ('controller step stc, median [us]', 'controller_step.stc.wall_us.median'),
    ('controller step stc, p99 [us]', 'controller_step.stc.wall_us.p99'),
    ('controller step stc, max [us]', 'controller_step.stc.wall_us.max'),
    ('controller step pd, median [us]', 'controller_step.pd.wall_us.median'),
    ('controller step pd, p99 [us]', 'controller_step.pd.wall_us.p99'),
    ('TSID step, median [us]', 'controller_step.tsid.wall_us.median'),
    ('TSID step, p99 [us]', 'controller_step.tsid.wall_us.p99'),
    ('controller step stc at --before-rev, median [us]',
     'controller_step.stc_before.wall_us.median'),
    ('controller step stc at --before-rev, p99 [us]', 'controller_step.stc_before.wall_us.p99'),
    ('stc speed-up over --before-rev, median', 'controller_step.speedup_over_before.stc.median'),
    ('stc / TSID, median', 'controller_step.ratio_to_tsid.stc.median'),
    ('stc / TSID, p99', 'controller_step.ratio_to_tsid.stc.p99'),
    ('stc step CPU time, median [us]', 'controller_step.stc.cpu_us.median'),
    ('stc step, cold caches, median [us]', 'controller_step_cold.stc.wall_us.median'),
    ('TSID step, cold caches, median [us]', 'controller_step_cold.tsid.wall_us.median'),
    ('stc step CPU time, p99 [us]', 'controller_step.stc.cpu_us.p99'),
    ('diagnostics build, median [us]', 'diagnostics.build_us.median'),
    ('diagnostics publish, median [us]', 'diagnostics.publish_us.median'),
    ('diagnostics as rclpy messages: build, median [us]', 'diagnostics_rclpy.build_us.median'),
    ('diagnostics as rclpy messages: publish, median [us]',
     'diagnostics_rclpy.publish_us.median'),
    ('sim tick (command + step + publish), median [us]', 'sim_step.total_us.median'),
    ('sim tick, p99 [us]', 'sim_step.total_us.p99'),
    ('realtime: /joint_states rate [Hz]', 'realtime.rate_hz'),
    ('realtime: inter-arrival p50 [ms]', 'realtime.inter_arrival_ms.p50'),
    ('realtime: inter-arrival p99 [ms]', 'realtime.inter_arrival_ms.p99'),
    ('realtime: inter-arrival max [ms]', 'realtime.inter_arrival_ms.max'),
    ('realtime: state->command p50 [ms]', 'realtime.latency_ms.p50'),
    ('realtime: state->command p99 [ms]', 'realtime.latency_ms.p99'),
    ('realtime: state->command max [ms]', 'realtime.latency_ms.max'),
    ('realtime: answered before next state', 'realtime.answered_before_next_fraction'),
    ('realtime: missed ticks (late >= 1 period)', 'realtime.missed_ticks'),
    ('realtime: missed tick fraction', 'realtime.missed_tick_fraction'),
    ('realtime: CPU sim [%]', 'realtime.cpu_percent.sim'),
    ('realtime: CPU controller [%]', 'realtime.cpu_percent.controller'),
    ('realtime: CPU recorder [%]', 'realtime.cpu_percent.recorder'),
    ('realtime, rclpy executor + messages: state->command p50 [ms]',
     'realtime_rclpy.latency_ms.p50'),
    ('realtime, rclpy executor + messages: state->command p99 [ms]',
     'realtime_rclpy.latency_ms.p99'),
    ('realtime, rclpy executor + messages: missed tick fraction',
     'realtime_rclpy.missed_tick_fraction'),
    ('realtime --rt-priority 50: state->command p50 [ms]', 'realtime_rt.latency_ms.p50'),
    ('realtime --rt-priority 50: state->command p99 [ms]', 'realtime_rt.latency_ms.p99'),
    ('realtime --rt-priority 50: state->command max [ms]', 'realtime_rt.latency_ms.max'),
    ('realtime --rt-priority 50: rate [Hz]', 'realtime_rt.rate_hz'),
    ('realtime --rt-priority 50: missed tick fraction', 'realtime_rt.missed_tick_fraction'),
    ('realtime --rt-priority 50: answered before next state',
     'realtime_rt.answered_before_next_fraction'),
    ('lockstep (demo config): sim s per wall s', 'lockstep.demo.real_time_factor'),
    ('lockstep: tick round trip p50 [ms]', 'lockstep.demo.tick_ms.p50'),
    ('lockstep, rclpy executor + messages (before): sim s per wall s',
     'lockstep.rclpy_executor_and_messages.real_time_factor'),
    ('lockstep --rt-priority 50: sim s per wall s', 'lockstep.demo_rt.real_time_factor'),
]


def write_report(res, path, baseline=None):
    lines = ['# ptc bench perf', '',
             f"Command: `{res['command']}` on {res['machine']['cpus']} CPUs "
             f"({res['machine']['platform']}), git {res['machine']['git_revision']}, "
             f"load average {res['machine']['load_before']} before / "
             f"{res['machine']['load_after']} after. Shared machine: compare ratios within one "
             'run.', '']
    lines += ['## Targets', '', '| target | measured | met |', '|---|---|---|']
    for key, t in res.get('targets', {}).items():
        meas = ', '.join(f'{k} {_fmt(v, 3)}' for k, v in t.items() if k not in ('target', 'met'))
        lines.append(f"| {key}: {t['target']} | {meas} | {_fmt(t['met'])} |")
    cols = '| figure | this run |' + (' baseline |' if baseline else '')
    lines += ['', '## Headline figures', '', cols,
              '|---|---|' + ('---|' if baseline else '')]
    for label, key in HEADLINES:
        row = f'| {label} | {_fmt(_get(res, key), 3)} |'
        if baseline:
            row += f' {_fmt(_get(baseline, key), 3)} |'
        lines.append(row)
    cs = res.get('controller_step')
    if cs:
        lines += ['', '## Controller step (wall time per call, us)', '',
                  '| controller | case | median | p99 | max | CPU median | CPU p99 |',
                  '|---|---|---|---|---|---|---|']
        for name in ('stc', 'pd', 'stc_before', 'pd_before', 'tsid'):
            if name not in cs:
                continue
            e = cs[name]
            rows = [('all', e)] + list(e['per_case'].items())
            for case, v in rows:
                w, c = v['wall_us'], v['cpu_us']
                lines.append(f"| {name} | {case} | {_fmt(w['median'])} | {_fmt(w['p99'])} | "
                             f"{_fmt(w['max'])} | {_fmt(c['median'])} | {_fmt(c['p99'])} |")
        lines += ['', 'Parts (from StepResult.timings, us):', '',
                  '| controller | part | median | p99 | max |', '|---|---|---|---|---|']
        for name in ('stc', 'pd', 'stc_before', 'pd_before'):
            if name not in cs:
                continue
            for part, v in cs[name]['parts_us'].items():
                lines.append(f"| {name} | {part} | {_fmt(v['median'])} | {_fmt(v['p99'])} | "
                             f"{_fmt(v['max'])} |")
        cold = res.get('controller_step_cold')
        if cold:
            lines += ['', f"Cold caches (a {cold['sweep_mb']} MB sweep before each step, as "
                      'in a node between ticks), us:', '',
                      '| controller | median | p99 | max |', '|---|---|---|---|']
            for name in ('stc', 'pd', 'tsid'):
                if name in cold:
                    w = cold[name]['wall_us']
                    lines.append(f"| {name} | {_fmt(w['median'])} | {_fmt(w['p99'])} | "
                                 f"{_fmt(w['max'])} |")
        d = res.get('diagnostics')
        if d:
            lines += ['', f"Diagnostics ({d['messages']} messages per tick, in the node "
                      f"after the command): build median {_fmt(d['build_us']['median'])} us, "
                      f"p99 {_fmt(d['build_us']['p99'])} us; publish median "
                      f"{_fmt(d['publish_us']['median'])} us, p99 "
                      f"{_fmt(d['publish_us']['p99'])} us (no subscriber)."]
        lines += ['', f"{cs['ticks_per_controller']} ticks per controller "
                  f"({cs['passes']} passes over cases {cs['cases']}), interleaved in blocks "
                  "of 250 ticks."]
    ss = res.get('sim_step')
    if ss:
        lines += ['', '## Simulator tick (in process, us)', '', '| part | median | p99 | max |',
                  '|---|---|---|---|']
        for k, v in ss.items():
            lines.append(f"| {k[:-3]} | {_fmt(v['median'])} | {_fmt(v['p99'])} | "
                         f"{_fmt(v['max'])} |")
    for key in [k for k in res if k.startswith('realtime')]:
        rt = res[key]
        lines += ['', f'## Real time over DDS: `{key}` ({_fmt(rt["duration_s"])} s, options '
                  f'{rt["options"]})', '',
                  '| figure | p50 | p99 | max |', '|---|---|---|---|']
        for label, k in (('inter-arrival at the controller [ms]', 'inter_arrival_ms'),
                         ('jitter abs(inter-arrival - 2 ms) [ms]', 'jitter_ms'),
                         ('state -> command at the sim [ms]', 'latency_ms'),
                         ('  sim publish -> controller callback [ms]', 'sim_to_controller_ms'),
                         ('  controller callback -> command published [ms]',
                          'controller_recv_to_cmd_ms'),
                         ('  command published -> sim callback [ms]', 'controller_to_sim_ms'),
                         ('sim tick lateness [ms]', 'lateness_ms'),
                         ('controller step in the node [us]', 'controller_step_us'),
                         ('controller diagnostics in the node [us]', 'controller_diagnostics_us'),
                         ('sim step [us]', 'sim_step_us'), ('sim publish [us]', 'sim_publish_us')):
            v = rt.get(k)
            if v:
                lines.append(f"| {label} | {_fmt(v['p50'], 3)} | {_fmt(v['p99'], 3)} | "
                             f"{_fmt(v['max'], 3)} |")
        lines += ['', f"Rate {_fmt(rt['rate_hz'], 2)} Hz over {rt['states']} states; answered "
                  f"before the next state {_fmt(rt['answered_before_next_fraction'], 4)}; "
                  f"missed ticks {rt.get('missed_ticks')} + skipped slots "
                  f"{rt.get('skipped_slots')} (fraction {_fmt(rt.get('missed_tick_fraction'), 5)});"
                  f" CPU % {json.dumps({k: _round(v) for k, v in rt['cpu_percent'].items()})}; "
                  f"join {rt['join']}."]
    ls = res.get('lockstep')
    if ls:
        lines += ['', '## Lockstep (case 1)', '',
                  '| variant | sim s / wall s | tick p50 [ms] | tick p99 [ms] | '
                  'state->cmd p50 [us] | sim->ctl p50 [us] | ctl cb->cmd p50 [us] | '
                  'cmd->sim p50 [us] | sim step p50 [us] | sim publish p50 [us] | '
                  'diag p50 [us] | CPU % |',
                  '|---|---|---|---|---|---|---|---|---|---|---|---|']
        for name, v in ls.items():
            lines.append(
                f"| {name} ({v['options']}) | {_fmt(v['real_time_factor'], 2)} | "
                f"{_fmt(v['tick_ms']['p50'], 3)} | {_fmt(v['tick_ms']['p99'], 3)} | "
                f"{_fmt(v['latency_ms']['p50'] * 1e3 if v['latency_ms']['p50'] else None)} | "
                f"{_fmt(v['sim_to_controller_us']['p50'])} | "
                f"{_fmt(v['controller_recv_to_cmd_us']['p50'])} | "
                f"{_fmt(v['controller_to_sim_us']['p50'])} | {_fmt(v['sim_step_us']['p50'])} | "
                f"{_fmt(v['sim_publish_us']['p50'])} | "
                f"{_fmt(v['controller_diagnostics_us']['p50'])} | "
                f"{json.dumps({k: _round(c) for k, c in v['cpu_percent'].items()})} |")
    if res.get('notes'):
        lines += ['', '## Notes', ''] + [f'- {n}' for n in res['notes']]
    Path(path).write_text('\n'.join(lines) + '\n')


def _round(v):
    return None if v is None else round(v, 1)


# ---------------------------------------------------------------------- command line
def parse_args(argv):
    ap = argparse.ArgumentParser(prog='ptc bench perf', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', type=Path, required=True, help='output directory')
    ap.add_argument('--ticks', type=int, default=10_000,
                    help='minimum controller steps per controller (default %(default)s)')
    ap.add_argument('--realtime-duration', type=float, default=60.0,
                    help='wall seconds of the real-time run (default %(default)s)')
    ap.add_argument('--goal-period', type=float, default=10.0,
                    help='realtime: seconds between alternating goals (default %(default)s)')
    ap.add_argument('--lockstep-seconds', type=float, default=6.0,
                    help='sim seconds of each lockstep run after its goal (default %(default)s'
                         ' = t_s + 2, the demo)')
    ap.add_argument('--sections', nargs='+',
                    default=['controller', 'sim', 'realtime', 'lockstep'],
                    choices=['controller', 'sim', 'realtime', 'lockstep'])
    ap.add_argument('--lockstep-variants', nargs='+', default=list(DEFAULT_LOCKSTEP),
                    choices=list(LOCKSTEP_VARIANTS))
    ap.add_argument('--realtime-variants', nargs='+', default=list(REALTIME_VARIANTS),
                    choices=list(REALTIME_VARIANTS),
                    help='realtime = default scheduling (the headline figures); realtime_rt = '
                         'sim and controller with --rt-priority 50; realtime_rclpy = both '
                         'with rclpy executor + messages (the loop before issue 8)')
    ap.add_argument('--no-tsid', action='store_true', help='skip the TSID peer')
    ap.add_argument('--before-rev', default=None, metavar='REV',
                    help='also step the controller of git revision REV (e.g. the commit '
                         'before a change) in the same blocks: before/after in one run')
    ap.add_argument('--baseline', type=Path, default=None,
                    help='an earlier results.json: adds a before/after column to report.md')
    return ap.parse_args(argv)


NO_DIAGNOSTICS = str(10 ** 9)
RT = ('--rt-priority', '50')
CLASSIC = ('--executor', 'rclpy', '--messages', 'rclpy')  # the nodes before issue 8's changes
LOCKSTEP_VARIANTS = {  # name: (recorder, controller options, sim options)
    'demo': (True, (), ()),
    'no_recorder': (False, (), ()),
    'diag_every_10': (True, ('--diagnostics-every', '10'), ()),
    'bare': (False, ('--diagnostics-every', NO_DIAGNOSTICS), ()),
    'rclpy_executor_and_messages': (True, CLASSIC, CLASSIC),
    'demo_rt': (True, RT, RT),
    'demo_rt_cpu1': (True, RT + ('--cpu', '1'), RT + ('--cpu', '1')),
}
DEFAULT_LOCKSTEP = ('demo', 'no_recorder', 'diag_every_10', 'bare',
                    'rclpy_executor_and_messages', 'demo_rt')
REALTIME_VARIANTS = {  # name: (controller options, sim options)
    'realtime': ((), ()),
    'realtime_rt': (RT, RT),
    'realtime_rclpy': (CLASSIC, CLASSIC),
}


def machine_info():
    from ptc_controller.tools.demo import git_revision
    return dict(cpus=os.cpu_count(), platform=platform.platform(),
                python=platform.python_version(), git_revision=git_revision(),
                load_before=_load())


def _load():
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    res = dict(command='ptc bench perf ' + ' '.join(sys.argv[1:] if argv is None else argv),
               machine=machine_info(), targets_definition=TARGETS, notes=[])
    baseline = json.loads(args.baseline.read_text()) if args.baseline else None

    def save():
        res['machine']['load_after'] = _load()
        res['targets'] = evaluate_targets(res)
        (out / 'results.json').write_text(json.dumps(res, indent=1, default=_json_default))
        write_report(res, out / 'report.md', baseline)

    launch.isolate_environment(launch.choose_domain_id())
    t_all = time.monotonic()
    if 'controller' in args.sections or 'sim' in args.sections:
        print('bench perf: simulating case 1 and case 3 (states to replay)', flush=True)
        trajs = trajectories()
    if 'controller' in args.sections:
        with_tsid = not args.no_tsid and tsid_available()
        if not with_tsid:
            res['notes'].append('TSID not measured (not installed or --no-tsid; `make tsid`).')
        print(f'bench perf: controller steps (stc, pd{", TSID" if with_tsid else ""}), '
              f'>= {args.ticks} ticks each', flush=True)
        before = None
        if args.before_rev:
            before, why = load_before(args.before_rev)
            if before is None:
                res['notes'].append(f'--before-rev {args.before_rev}: {why}')
            else:
                res['before_rev'] = args.before_rev
        res['controller_step'], kept = bench_controller(trajs, args.ticks, with_tsid,
                                                        keep_results=6000, before=before)
        print('bench perf: controller steps with cold caches', flush=True)
        res['controller_step_cold'] = bench_controller_cold(trajs, 2000, with_tsid)
        from ptc_msgs_py.rosnode import ros_context
        with ros_context('ptc_bench_perf_diag') as node:
            res['diagnostics'] = bench_diagnostics(node, kept, trajs[0]['gains'].t_s)
            res['diagnostics_rclpy'] = bench_diagnostics(node, kept, trajs[0]['gains'].t_s,
                                                         fast=False)
        save()
    if 'sim' in args.sections:
        print('bench perf: simulator tick', flush=True)
        from ptc_msgs_py.rosnode import ros_context
        with ros_context('ptc_bench_perf_sim') as node:
            res['sim_step'] = bench_sim_step(node, trajs)
        save()
    if 'realtime' in args.sections:
        for name in args.realtime_variants:
            ctl_extra, sim_extra = REALTIME_VARIANTS[name]
            print(f'bench perf: {name} over DDS, {args.realtime_duration:.0f} s', flush=True)
            res[name] = run_realtime(out, args.realtime_duration, goal_period=args.goal_period,
                                     name=name, ctl_extra=ctl_extra, sim_extra=sim_extra)
            save()
    if 'lockstep' in args.sections:
        res['lockstep'] = {}
        for name in args.lockstep_variants:
            recorder, ctl_extra, sim_extra = LOCKSTEP_VARIANTS[name]
            print(f'bench perf: lockstep {name}', flush=True)
            res['lockstep'][name] = run_lockstep(out, f'lockstep_{name}',
                                                 args.lockstep_seconds, recorder=recorder,
                                                 ctl_extra=ctl_extra, sim_extra=sim_extra)
            save()
    res['elapsed_s'] = time.monotonic() - t_all
    save()
    print((out / 'report.md').read_text())
    return 0


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)
