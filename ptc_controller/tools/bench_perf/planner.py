"""``ptc bench perf`` section 5 (issue 13): the real-time loop while goals are planned back to back.

``ptc sim --realtime`` + ``ptc controller --reach goal_aware`` (no recorder, default scheduling,
both with ``--stats``) on an isolated localhost domain, case 1; a new goal every
``goal_period`` s (0.6 by default), cycling through GOAL_OFFSETS (arm configurations near the
case's start: each goal is a full IK + path + feasibility plan, 30-500 ms). Variants
(PLANNER_VARIANTS): the worker ``process`` (the node's default), the worker ``thread`` (GIL
shared with the control thread; switch interval 0.2 ms), and ``none``: the same goals with the
paper's reach (nothing planned) as the reference of what the loop costs without planning.

Figures per variant, over the window in which goals are sent: states answered before the next
state (fraction), state -> command at the sim p50 / p99 / max, the controller's callback ->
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
from ptc_controller.tools.bench_perf.analysis import analyse_realtime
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
    started = [e for e in events if e['accepted'] and not e['error']]
    return dict(
        taken=len(events), windows_started=len(started),
        failed=sum(1 for e in events if e['error']),
        rejected=sum(1 for e in events if not e['error'] and not e['accepted']),
        latency_ms=distribution([e['taken_ns'] - e['recv_ns'] for e in started], 1e-6),
        plan_wall_ms=distribution([e['wall_s'] for e in events if e['wall_s'] is not None],
                                  1e3))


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


def run_planner(out_dir, variant, duration=20.0, goal_period=0.6, case=1, progress=print):
    """One variant (PLANNER_VARIANTS) for ``duration`` wall seconds of goals; its figures."""
    ctl_extra = PLANNER_VARIANTS[variant]
    goals = planner_goals(case)
    stack = perf_stack(out_dir, f'planner_{variant}', 'realtime', case, recorder=False,
                       ctl_extra=ctl_extra)
    try:
        stack.start()
        stack.send_goal(*goals[-1])        # the handshake: the controller answers goals
        time.sleep(0.5)                    # settle after it
        c0, w0 = with_worker(stack), time.monotonic_ns()
        progress(f'  planner {variant}: {duration:.0f} s, a goal every {goal_period} s')
        sent = send_goals(stack, goals, duration, goal_period)
        time.sleep(1.0)                    # the last goal's plan arrives inside the window
        c1, w1 = with_worker(stack), time.monotonic_ns()
    finally:
        codes = stack.stop()
    sim, ctl = stack.load_stats(codes)
    rt = analyse_realtime(sim, ctl, window=(w0, w1))
    plans = analyse_plans(ctl, w0, w1)
    plans['superseded'] = sent - plans['taken'] if ctl.get('planner') else None
    return dict(
        variant=variant, options=list(ctl_extra), planner=ctl.get('planner'),
        duration_s=(w1 - w0) * 1e-9, goal_period_s=goal_period, goals_sent=sent,
        states=rt['states'], rate_hz=rt['rate_hz'],
        answered_before_next_fraction=rt['answered_before_next_fraction'],
        missed_ticks=rt.get('missed_ticks'), missed_tick_fraction=rt.get('missed_tick_fraction'),
        latency_ms=rt['latency_ms'], inter_arrival_ms=rt['inter_arrival_ms'],
        controller_recv_to_cmd_ms=rt['controller_recv_to_cmd_ms'],
        controller_step_us=distribution(in_window(ctl, 'step_ns', w0, w1), 1e-3),
        plans=plans, exit_codes=codes, join=rt['join'],
        cpu_percent=cpu_percent(c0, c1, (w1 - w0) * 1e-9))
