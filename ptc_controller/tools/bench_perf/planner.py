"""``ptc bench perf`` section 6 (issue 13): the real-time loop while goals are planned back to back.

``ptc sim --realtime`` + ``ptc controller --reach goal_aware`` (no recorder, default scheduling,
both with ``--stats``) on an isolated localhost domain, case 1; a new goal every
``goal_period`` s (0.6 by default), cycling through GOAL_OFFSETS (arm configurations near the
case's start: each goal is a full IK + path + feasibility plan, 30-500 ms). Variants
(PLANNER_VARIANTS): the worker ``process`` (the node's default), the worker ``thread`` (GIL
shared with the control thread; switch interval 0.2 ms), and ``none``: the same goals with the
paper's reach (nothing planned) as the reference of what the loop costs without planning.

The machine is shared and its load drifts by more than the effect measured, so the variants are
interleaved: ``rounds`` rounds, each running every variant once for ``duration / rounds`` s (the
order rotated from round to round), and each variant's figures are taken over all its segments
(per-round figures kept beside them). Figures per variant, over the windows in which goals are
sent: states answered before the next state (fraction), state -> command at the sim p50 / p99 / max, the controller's callback ->
command and its step (read + plan hand-off + step) p99 / max, the controller's inter-arrival
max, missed ticks; the plan latency = goal received by the controller -> the tick that starts
its window (controller ``--stats`` ``plan_events``: monotonic ns) median / max, the plan's own
wall time (``GoalPlan.wall_s``, in the worker), and goals sent / windows started / superseded.
"""
import time

import numpy as np

from ptc_controller.core import cases
from ptc_controller.core.model import RobotModel
from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.core.robot import PERIOD_S
from ptc_controller.tools.bench_perf.analysis import join_ticks
from ptc_controller.tools.bench_perf.dds_runs import perf_stack, stack_cpu
from ptc_controller.tools.bench_perf.stats import (cpu_percent, cpu_seconds, distribution,
                                                   in_window)

GOAL_AWARE = ('--reach', 'goal_aware')
PLANNER_VARIANTS = {  # name: controller options
    'none': ('--reach', 'paper'),
    'thread': GOAL_AWARE + ('--planner', 'thread'),
    'process': GOAL_AWARE + ('--planner', 'process'),
}
DEFAULT_PLANNER = ('none', 'thread', 'process')
GOAL_OFFSETS = (  # rad, added to arm_joint_1..5 of the case's start configuration
    (0.3, -0.2, 0.25, -0.2, 0.3),
    (-0.3, 0.2, -0.25, 0.3, -0.3),
    (0.2, 0.25, -0.3, -0.25, 0.4),
    (-0.2, -0.25, 0.3, 0.25, -0.4),
)


def planner_goals(case=1, offsets=GOAL_OFFSETS):
    """[(position, quat wxyz)]: the end-effector poses of the start configuration moved by each
    arm offset (reachable inside the joint limits by construction)."""
    model, q0 = RobotModel(), np.asarray(cases.start(case)[0], float)
    goals = []
    for off in offsets:
        q = q0.copy()
        q[3:8] += off
        p, R = model.ee_pose(q)
        goals.append((np.asarray(p, float), np.array(quaternion_from_matrix(R))))
    return goals


def send_goals(stack, goals, duration, goal_period):
    """A goal every ``goal_period`` s for ``duration`` s (the first at once); returns the count."""
    k, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < duration:
        stack.check_alive()
        if time.monotonic() >= t0 + k * goal_period:
            stack.goal_pub.publish(stack.goal_message(*goals[k % len(goals)]))
            k += 1
        time.sleep(0.01)
    return k


def analyse_plans(ctl, w0, w1):
    """Plan latency and outcomes from the controller's ``plan_events`` received in [w0, w1]."""
    events = [e for e in ctl.get('plan_events') or [] if w0 <= e['recv_ns'] <= w1]
    return plan_figures(events)


def plan_figures(events):
    started = [e for e in events if e['accepted'] and not e['error']]
    return dict(
        taken=len(events), windows_started=len(started),
        failed=sum(1 for e in events if e['error']),
        rejected=sum(1 for e in events if not e['error'] and not e['accepted']),
        latency_ms=distribution([e['taken_ns'] - e['recv_ns'] for e in started], 1e-6),
        plan_wall_ms=distribution([e['wall_s'] for e in events if e['wall_s'] is not None],
                                  1e3))


def segment(sim, ctl, w0, w1, dt=PERIOD_S):
    """The raw per-state figures of one run's window [w0, w1] (monotonic ns)."""
    j = join_ticks(sim, ctl)
    pub, arrival = j['pub'], j['arrival']
    sel = (pub >= w0) & (pub <= w1)
    latency = (arrival - pub)[sel]
    answered = ~np.isnan(latency)
    nxt = np.append(pub[1:], np.inf)[sel]
    sched = np.asarray(sim.get('scheduled_ns') or [], dtype=float)
    recv = np.asarray(ctl['recv_ns'], dtype=float)
    recv = recv[(recv >= w0) & (recv <= w1)]
    return dict(
        states=int(sel.sum()), latency=latency[answered],
        before_next=(arrival[sel] < nxt) & answered,
        recv_to_cmd=(j['cmd'] - j['recv'])[sel][answered],
        step=in_window(ctl, 'step_ns', w0, w1), inter=np.diff(recv),
        missed=int(((pub - sched)[sel] > dt * 1e9).sum()) if sched.size == pub.size else None,
        events=[e for e in ctl.get('plan_events') or [] if w0 <= e['recv_ns'] <= w1],
        join=j['join'], planner=ctl.get('planner'), wall_s=(w1 - w0) * 1e-9)


def figures(segs):
    """A variant's figures over all its segments (``segment`` dicts plus goals and CPU)."""
    cat = {k: np.concatenate([s[k] for s in segs]) for k in
           ('latency', 'before_next', 'recv_to_cmd', 'step', 'inter')}
    wall = sum(s['wall_s'] for s in segs)
    plans = plan_figures([e for s in segs for e in s['events']])
    sent = sum(s['goals_sent'] for s in segs)
    plans['superseded'] = sent - plans['taken'] if segs[0]['planner'] else None
    cpu = {k: (None if any(s['cpu'].get(k) is None for s in segs) else
               sum(s['cpu'][k] * s['wall_s'] for s in segs) / wall) for k in segs[0]['cpu']}
    return dict(
        planner=segs[0]['planner'], segments=len(segs), duration_s=wall, goals_sent=sent,
        states=int(sum(s['states'] for s in segs)),
        answered_before_next_fraction=float(cat['before_next'].mean()),
        missed_ticks=sum(s['missed'] or 0 for s in segs),
        latency_ms=distribution(cat['latency'], 1e-6),
        inter_arrival_ms=distribution(cat['inter'], 1e-6),
        controller_recv_to_cmd_ms=distribution(cat['recv_to_cmd'], 1e-6),
        controller_step_us=distribution(cat['step'], 1e-3), plans=plans, cpu_percent=cpu,
        joins=sorted({s['join'] for s in segs}),
        exit_codes=[s['exit_codes'] for s in segs],
        rounds=[dict(answered_before_next_fraction=float(s['before_next'].mean()),
                     latency_p99_ms=distribution(s['latency'], 1e-6)['p99'],
                     controller_step_max_us=distribution(s['step'], 1e-3)['max'],
                     plan_latency_max_ms=plan_figures(s['events'])['latency_ms']['max'])
                for s in segs])


def with_worker(stack):
    """stack_cpu plus the controller's child processes (the planner's worker) as 'planner'."""
    cpu = stack_cpu(stack)
    ctl = stack.children.get('controller')
    try:
        with open(f'/proc/{ctl.pid}/task/{ctl.pid}/children') as fh:
            kids = [int(pid) for pid in fh.read().split()]
        cpu['planner'] = sum(cpu_seconds(pid) for pid in kids) if kids else None
    except (OSError, AttributeError, ValueError):
        cpu['planner'] = None
    return cpu


def run_segment(out_dir, variant, duration, goal_period, case=1, tag='', progress=print):
    """One run of ``variant`` (PLANNER_VARIANTS) with ``duration`` s of goals: its segment."""
    goals = planner_goals(case)
    stack = perf_stack(out_dir, f'planner_{variant}{tag}', 'realtime', case, recorder=False,
                       ctl_extra=PLANNER_VARIANTS[variant])
    try:
        stack.start()
        stack.send_goal(*goals[-1])        # the handshake: the controller answers goals
        time.sleep(0.5)                    # settle after it
        c0, w0 = with_worker(stack), time.monotonic_ns()
        progress(f'  planner {variant}{tag}: {duration:.0f} s, a goal every {goal_period} s')
        sent = send_goals(stack, goals, duration, goal_period)
        time.sleep(1.0)                    # the last goal's plan arrives inside the window
        c1, w1 = with_worker(stack), time.monotonic_ns()
    finally:
        codes = stack.stop()
    sim, ctl = stack.load_stats(codes)
    seg = segment(sim, ctl, w0, w1)
    seg.update(goals_sent=sent, exit_codes=codes,
               cpu=cpu_percent(c0, c1, (w1 - w0) * 1e-9))
    return seg


def run_planner(out_dir, variants=DEFAULT_PLANNER, duration=20.0, goal_period=0.6, rounds=2,
                case=1, progress=print):
    """The section: ``rounds`` interleaved rounds of every variant; {variant: figures}."""
    segs = {v: [] for v in variants}
    per = duration / rounds
    for r in range(rounds):
        for k in range(len(variants)):
            v = variants[(k + r) % len(variants)]
            segs[v].append(run_segment(out_dir, v, per, goal_period, case, f'_r{r + 1}',
                                       progress))
    out = {}
    for v in variants:
        out[v] = figures(segs[v])
        out[v].update(variant=v, options=list(PLANNER_VARIANTS[v]), goal_period_s=goal_period,
                      rounds_run=rounds)
    return out
