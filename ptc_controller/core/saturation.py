"""Priority-preserving torque saturation (issue 13; the goal-aware reach's ``saturation='scale'``).

Why (beyond the paper). The paper's hierarchy (eq. 16/33) assumes the torque it computes is
applied; the youBot's actuators stop at 20 N m (Section 5), and the goal-aware reach clipped
each actuator to that bound after the hierarchy. A clipped torque is no longer the hierarchy's
solution: the joint-limit and rated-speed rows (the first levels) lose the acceleration they
asked for to whatever the clip leaves, and a goal that needs more torque than there is ran
away. Measured on the session 11 sweep (`python -m ptc_controller.tools.sweep --starts 100
--chains 10 --t-s 1 2`, git 7a79510): of its 100 independent t_s = 1 s reaches per condition,
the 28 that ran above 4 rad/s or crossed a hard limit had torques at the clip for 0.1-0.7 s;
the worst at 107 rad/s, a limit crossed by 1.6 rad; chained, one ran to 1e6 rad/s (a joint
turned 9600 rad past its limit) and ruined its chain.

Here the levels below the rated-speed rows (the pose level and the joint path level: the task
motion) are *scaled* instead, as in task-scaling schemes for redundant robots under actuator
limits: with tau(1) the hierarchy's torque and tau(0) the one with those levels' targets e''*
set to 0 (hold the task accelerations; gravity, drift and the first levels' rows unchanged),
tau is affine in the scale because every strict solve and the smooth combinations of
core/level_stack.py are linear in the targets, so

    tau(alpha) = tau(0) + alpha (tau(1) - tau(0)),   alpha = the largest in [0, 1] keeping
                 every actuator (eq. 26's mapping of tau) within the limit,

and the clip afterwards acts only where tau(0) alone exceeds the limit (the first levels then
need more than there is). The pose law's anti-windup (super_twisting.py) sees the scaled
solution's achieved e'' (LevelReport.achieved), so the STC integrator does not wind up on the
part the scale took away. ``saturation='clip'`` keeps session 11's per-actuator clip.
"""
from dataclasses import replace

import numpy as np

from ptc_controller.core import actuation
from ptc_controller.core import fast_tasks as ft
from ptc_controller.core.fast_hierarchy import _stack
from ptc_controller.core.fast_linalg import njit

SATURATIONS = ('scale', 'clip')


@njit(cache=True)
def task_scale(held, full, limit):
    """The largest alpha in [0, 1] with |held_j + alpha (full_j - held_j)| <= limit for every
    actuator j whose ``held`` torque is itself within the limit (the others are clipped
    whatever alpha is); 1 when ``full`` is within the limit. Both (9,) actuator torques."""
    alpha = 1.0
    for j in range(held.shape[0]):
        t0, t1 = held[j], full[j]
        if abs(t1) <= limit or abs(t0) > limit:
            continue
        bound = limit if t1 > t0 else -limit
        alpha = min(alpha, (bound - t0) / (t1 - t0))
    return max(alpha, 0.0)


def scaled_levels(stack, terms, levels, tau, reports, yaw, pose, limit):
    """The general path (controller.step's task list): if tau maps to an actuator beyond
    ``limit``, the path level's targets (the levels after index ``pose``) and then, if that
    is not enough, the pose level's too are scaled (module docstring); the reports' solution
    z is set to the same combination (the pose law's anti-windup reads it). Returns tau."""
    full9 = actuation.actuators_from_generalized(yaw, tau)
    if np.abs(full9).max() <= limit:
        return tau
    z = reports[0]._z
    z_full, tau = z.copy(), tau.copy()
    for first in (pose + 1, pose):          # the lowest level first
        held = [replace(level, target=np.zeros_like(level.target)) if k >= first
                else level for k, level in enumerate(levels)]
        tau_held, held_reports, _ = stack.solve(terms, held)
        z_held, tau_held = held_reports[0]._z.copy(), np.array(tau_held)
        held9 = actuation.actuators_from_generalized(yaw, tau_held)
        if np.abs(held9).max() <= limit or first == pose:
            break
        full9, z_full, tau = held9, z_held, tau_held
    alpha = task_scale(held9, full9, limit)
    z[:] = z_held + alpha * (z_full - z_held)       # in place: every report shares z
    return tau_held + alpha * (tau - tau_held)


@njit(cache=True)
def scaled_lower(A, b, q, Jt, target, drift, act, starts, weights, eps, release, L, X, mu, z,
                 tau, mins, damped, limit, tau9):
    """``scaled_levels`` in the fused kernel (core/fast_step.stack_part): if the stack's tau
    (8,) maps to an actuator beyond ``limit``, the path level's rows (from starts[3]) and
    then, if that is not enough, the pose level's (starts[2] to starts[3]) are scaled. L, X,
    mu, mins, damped do not depend on the targets (each solve rewrites them equal)."""
    ft.actuate(q[2], tau, limit, False, tau9)
    if not _over(tau9, limit):
        return
    saved = target.copy()
    for first in (starts[3], starts[2]):       # the lowest level first
        full9, z1, tau1 = tau9.copy(), z.copy(), tau.copy()
        target[first:] = 0.0
        _stack(A, b, Jt, target, drift, act, starts, weights, eps, release, L, X, mu, z,
               tau, mins, damped)
        ft.actuate(q[2], tau, limit, False, tau9)
        if not _over(tau9, limit) or first == starts[2]:
            alpha = task_scale(tau9, full9, limit)
            for i in range(z.shape[0]):
                z[i] += alpha * (z1[i] - z[i])
                tau[i] += alpha * (tau1[i] - tau[i])
            break
    target[:] = saved


@njit(cache=True)
def _over(tau9, limit):
    for j in range(tau9.shape[0]):
        if abs(tau9[j]) > limit:
            return True
    return False
