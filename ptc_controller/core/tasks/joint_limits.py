"""Joint-limit tasks at the first priority level, eq. 27-29 (sign fixed, smooth activation).

Paper: for the upper limit of joint j, e_j = q~_j - q_j with q~_j = qbar_j - beta (eq. 27),
J_lj = unit row of joint j while the limit is active (eq. 28), u_lj = -k_p e_j - k_d qd_j
(eq. 29), beta = 10 % of the joint's range, k_p = 50, k_d = 40.

Sign. Taken literally, J_lj = +1 with e_j = q~ - q gives e'' = -qdd_j (not +qdd_j), and
u = -k_p e - k_d qd then yields qdd_j = k_p (q_j - q~_j) - k_d qd_j: the joint is pushed
*into* its limit. The intended behaviour, used here for both limits, is

    qdd_j* = -k_p (q_j - q~_j) - k_d qd_j,     q~_j = lower_j + beta_j or upper_j - beta_j,

a spring-damper that pushes the joint out of its buffer back to the buffer edge q~_j. As a
task with the unit row J = e_j^T (J' = 0), the task acceleration is qdd_j and
mu_lj = -(A^-1 b)_j (eq. 28).

Smooth activation (why and how). Switching the row on and off (alpha_j in {0, 1} of eq. 28)
makes the torque jump: a pseudo-inverse of a row that switches on is not continuous. Here
each side has an activation a(q) in [0, 1]: 0 at the buffer edge q~, rising with the quintic
smoothstep 10 s^3 - 15 s^4 + 6 s^5 (C2) to 1 at a depth w = ramp_fraction * beta inside the
buffer, and 1 from there to the hard limit. The two buffers of a joint never overlap (beta
is 10 % of the range), so each joint has at most one active side and one activation a_j.

Each row is handed to the hierarchy with its activation a_j (tasks/base.Level), and the
hierarchy is evaluated as the activation-weighted combination over the active-set
combinations (Mansard's continuous inverse, core/level_stack.py): the torque is continuous when a
limit enters or leaves the active set; 2^|T| solves while |T| joints are in transition
(usually 0 or 1).

Option ``mode='pid'`` (issue 13; ``'pd'``, the paper's law above, is the default). With a
controller model scaled by c = 0.8 (gravity included) the realised joint acceleration is
qdd_j = c qdd_j* - (1 - c)(A^-1 b)_j, so the PD row settles at the depth
(1 - c)(A^-1 g)_j / (c k_p) into its buffer: 0.32 rad measured on arm_joint_2, more than its
0.27 rad buffer (findings.md) -- the hard limit is crossed. The pose task rejects the same
deficit with the integrator v of eq. 6; the paper's limit rows have none. Here each row gets

    qdd_j* = -k_p (q_j - q~_j) - k_d qd_j + v_j,      v_j' = -k_i a_j (q_j - q~_j),

integrated only while the row is active (weighted by its activation a_j: no wind-up outside
the buffer), leaking with time constant ``leak_s`` while a_j = 0, and clamped so that v_j only
ever pushes *out of* the buffer (upper side v <= 0, lower side v >= 0) with |v_j| <= v_max
(200 rad/s^2: the light wrist joints see much larger deficits than arm_joint_2's ~13 rad/s^2
once the 2 N force acts; anti-windup). One row's loop on qdd = c u + d is
s^3 + c k_d s^2 + c k_p s + c k_i (Routh: k_i < k_p k_d = 2000), so a constant deficit d is
rejected; with the smooth activation the equilibrium is a small depth inside the ramp.
k_i = 300 (prototype: on a sweep reach under model error the crossing of arm_joint_4 fell
from 0.52 rad (PD) to 0.17 rad). The integral advances by the time between ``compute`` calls
(at most MAX_DT).
"""
import numpy as np

from ptc_controller.core import fast_tasks
from ptc_controller.core.robot import MAX_DT
from ptc_controller.core.tasks.base import (Level, Task, index_view, smoothstep5,
                                            smoothstep5_scalar, unit_rows_t)

__all__ = ['JointLimits', 'smoothstep5', 'smoothstep5_scalar']
MODES = ('pd', 'pid')


class JointLimits(Task):
    """Buffers, activations and desired accelerations for the limited (arm) joints.

    ``joint_index``: indices of the limited joints in q (the 5 arm joints); ``lower``/``upper``
    their hard limits. ``update(q, qd)`` fills, per limited joint, ``activation`` (a_j),
    ``target`` (qdd_j*), and ``side_activation`` (2 per joint: [lower, upper], the diagnostic
    ordering arm_joint_1_lower, arm_joint_1_upper, arm_joint_2_lower, ...). As a task
    (``compute``) it is the level of the unit rows e_j^T (J' = 0) with targets qdd_j* and
    per-row activations a_j; ``nv`` (default: the largest index + 1) sizes the rows.
    """

    name = 'joint_limits'

    def __init__(self, joint_index, lower, upper, buffer_fraction=0.1, ramp_fraction=0.5,
                 kp=50.0, kd=40.0, nv=None, mode='pd', ki=300.0, leak_s=0.5, v_max=200.0):
        self.index = np.asarray(joint_index, dtype=int)
        self.lower = np.asarray(lower, dtype=float).copy()
        self.upper = np.asarray(upper, dtype=float).copy()
        n = self.index.size
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise ValueError('joint limits: lower/upper must have one entry per limited joint')
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))
                and np.all(self.upper > self.lower)):
            raise ValueError('joint limits: need finite limits with upper > lower')
        if not 0.0 < buffer_fraction < 0.5:
            raise ValueError(f'buffer_fraction must be in (0, 0.5), got {buffer_fraction!r}')
        if not 0.0 < ramp_fraction <= 1.0:
            raise ValueError(f'ramp_fraction must be in (0, 1], got {ramp_fraction!r}')
        self.beta = buffer_fraction * (self.upper - self.lower)
        self.q_lo = self.lower + self.beta          # q~ for the lower limit
        self.q_hi = self.upper - self.beta          # q~ for the upper limit
        self.ramp = ramp_fraction * self.beta
        self.kp, self.kd = float(kp), float(kd)
        self.activation = np.zeros(n)
        self.target = np.zeros(n)
        self.side_activation = np.zeros(2 * n)
        self.any_active = False      # some a_j > 0 after the last update
        self._take = index_view(self.index)
        nv = int(self.index.max()) + 1 if nv is None and n else (nv or 0)
        self.jacobian_t = unit_rows_t(nv, self.index)
        self._edges = list(zip(self.q_lo.tolist(), self.q_hi.tolist()))
        if mode not in MODES:
            raise ValueError(f'joint-limit mode must be one of {MODES}, got {mode!r}')
        if ki < 0.0 or leak_s <= 0.0 or v_max < 0.0:
            raise ValueError('joint limits: need ki >= 0, leak_s > 0, v_max >= 0')
        self.mode, self.ki, self.leak, self.v_max = mode, float(ki), 1.0 / leak_s, float(v_max)
        self.v = np.zeros(n)         # the integral terms ('pid')
        self._t_prev = None
        self.fast = fast_tasks.fast()    # _integrate by fast_tasks.limit_integrate
        self._idx = self.index.astype(np.int64)
        self._lim = np.array([self.q_lo, self.q_hi, self.ramp])

    def compute(self, t, q, qd, terms):
        """The joint-limit level of eq. 27-29: rows e_j^T, targets qdd_j*, activations a_j."""
        if self.mode == 'pid':
            dt = 0.002 if self._t_prev is None else min(max(t - self._t_prev, 0.0), MAX_DT)
            self._t_prev = t
            self.update(q, qd, dt)
        else:
            self.update(q, qd)
        return Level(self.jacobian_t, self.target, activation=self.activation)

    def update(self, q, qd, dt=0.002):
        """Activations and targets for the state (q, qd) ('pid': the integral advances by
        dt); returns self."""
        if self.fast:
            self.any_active = fast_tasks.limits_update(
                np.asarray(q, dtype=float), np.asarray(qd, dtype=float), self._idx, self._lim,
                self.side_activation, self.activation, self.target, self.v, self.any_active,
                self.mode == 'pid', dt, self.kp, self.kd, self.ki, self.leak, self.v_max)
            return self
        self._update_pd(q, qd)
        if self.mode == 'pid' and (self.any_active or self.v.any()):
            self._integrate(q, dt)
        return self

    def _integrate(self, q, dt):
        """'pid': v_j' = -k_i a_j (q_j - q~_j), leak while inactive, outward-only clamp."""
        if self.fast:
            fast_tasks.limit_integrate(np.asarray(q, dtype=float), self._idx,
                                       self.side_activation, self.activation, self.q_lo,
                                       self.q_hi, self.v, self.target, dt, self.ki, self.leak,
                                       self.v_max)
            return
        a = self.activation
        upper = self.side_activation[1::2] > 0.0
        lower = self.side_activation[0::2] > 0.0
        edge = np.where(upper, self.q_hi, self.q_lo)
        self.v -= dt * self.ki * a * (q[self._take] - edge)
        self.v -= dt * self.leak * (a <= 0.0) * self.v
        self.v[upper] = np.clip(self.v[upper], -self.v_max, 0.0)
        self.v[lower] = np.clip(self.v[lower], 0.0, self.v_max)
        self.target += np.where(a > 0.0, self.v, 0.0)

    def _update_pd(self, q, qd):
        qj = q[self._take]
        # the usual case, every joint outside its buffers: floats, no array work
        if all(lo <= x <= hi for x, (lo, hi) in zip(qj.tolist(), self._edges)):
            if self.any_active:
                self.side_activation.fill(0.0)
                self.activation.fill(0.0)
                self.target.fill(0.0)
                self.any_active = False
            return self
        qdj = qd[self._take]
        depth_lo = (self.q_lo - qj) / self.ramp       # > 0 inside the lower buffer
        depth_hi = (qj - self.q_hi) / self.ramp       # > 0 inside the upper buffer
        self.any_active = True
        a_lo = smoothstep5(depth_lo)
        a_hi = smoothstep5(depth_hi)
        self.side_activation[0::2] = a_lo
        self.side_activation[1::2] = a_hi
        np.maximum(a_lo, a_hi, out=self.activation)  # at most one side is non-zero
        edge = np.where(a_hi > 0.0, self.q_hi, self.q_lo)
        # qdd* = -k_p (q - q~) - k_d qd: back out of the buffer, never into the limit
        np.multiply(-self.kp, qj - edge, out=self.target)
        self.target -= self.kd * qdj
        return self

    def active(self):
        """Indices (into the limited-joint list) with a_j > 0."""
        return np.flatnonzero(self.activation > 0.0)
