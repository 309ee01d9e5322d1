"""Joint-speed rows (issue 13, item 4; the goal-aware reach's ``speed_rows`` option): the arm
joints' rated speed as a task between the joint limits and the pose.

The youBot's arm joints are rated about pi/2 rad/s (youbot-facts.md); the paper's hierarchy
bounds positions (eq. 27-29) but no speed. Here, per arm joint j, a unit row e_j^T with the
target

    qdd_j* = -k_v (qd_j - sign(qd_j) v_on),    activation a_j = s5((|qd_j| - v_on) / (v_max - v_on)),

s5 the C2 smoothstep of tasks/joint_limits.py: inactive below v_on = ``on_fraction`` v_max,
fully active from v_max on, and then a first-order pull of the speed back to v_on with time
constant 1 / k_v, plus an integral term -k_i int (qd_j - sign(qd_j) v_on) dt over the time the
row is on (reset when it goes off): k_v = 40, k_i = 400 put a double pole at -20 rad/s, the
path level's. Why the integral: under the 0.8 model the achieved acceleration is 0.8 qdd* -
0.2 A^-1 b, and on the light wrist joints -0.2 A^-1 b is tens to hundreds of rad/s^2
(measured ~70 rad/s^2 on arm_joint_4 from rest), so a P row (k_v = 20, session 4's first
version) did not hold: Table 1 case 3 with the paper's gains ran arm_joint_4 at 5.2 rad/s
into its limit (crossed by 0.128 rad) after t_f; with the PI rows no joint crossed (peak 2.7
rad/s). Tried in session 5, not taken: 100/2500 (a double pole at -50 rad/s). On the 48
sweep runs of session 4 above pi/2 or crossing at t_s >= 4 s it removed their crossings, but
the full sweep (`python -m ptc_controller.tools.sweep --starts 100 --chains 10`, in-process)
lost at t_s <= 2 s: infeasible goals fought the stiffer rows into runaways (hard limits
crossed in chained nominal runs at t_s = 2 s 1 -> 9 %, at 1 s 11 -> 48 %; independent ok at
2 s 73 -> 69 %), and at t_s >= 4 s it changed nothing measurable; 200/10000 ran one
infeasible reach away at 537 rad/s. Tried in session 9 (with the released inverse of
core/hierarchy.py), not taken: on_fraction 0.9 (rows on from 1.41 rad/s, above most planned
peaks) on the same sweep at t_s = 2 / 4 s: nominal ok rose (independent 74 -> 77 / 95 -> 98 %,
chained 71 -> 78 / 97 -> 100 %), under model error it fell (independent 2 s 87 -> 83 %),
crossings came back (chained uncertain 2 s 0 -> 2 %) and the over-speeds at 4 s moved (0 ->
3 % independent uncertain, 5 -> 2 % chained); the largest nominal peaks at 2 s doubled
(5.2 -> 10.3, 29 -> 51 rad/s). The rows are handed to the stack with their activations
like the limit rows (Mansard's continuous inverse, core/level_stack.py), so the torque stays
continuous.

Session 10: the rows' targets also subtract the joint's perturbation estimate rho_hat_j
(``bias``, core/joint_perturbation.py), so a row that comes on achieves its own target under
model error from its first tick instead of waiting for its integral: traced on sweep problem
47 (t_s = 2 s, 0.8 model + force), arm_joint_4's row asked -13 rad/s^2 while the joint
accelerated at +90 rad/s^2 (peak 3.71 rad/s); with the estimate 1.45 rad/s. Since session 12 the estimate
corrects the model's bias of every level by default (core/joint_perturbation.py
'all_levels'; ``bias`` then stays 0): the row achieves its target the same way, and so do
the others; the controller's ``observer='speed_rows'`` keeps this row-only use.

Session 11: **the onset follows the plan.** A path the feasibility check passes may plan an
arm joint up to pi/2, but the rows came on from 0.8 pi/2 and pulled it back to 0.8 pi/2, so a
feasible reach planned at 1.4-1.55 rad/s arrived late (t_s = 2 s sweep: 8 of the 11 feasible
nominal reaches that missed t_f, e_Q 1.8e-3 to 1.7e-2 at t_f, still falling after it). The
controller now sets, every tick, v_on_j = |qd_ref_j(t)| of the joint path clipped to [0.8,
0.9] v_max (``follow``; no path: the fixed 0.8 v_max): a joint that runs its plan is left
alone, a transient above the plan (or above 0.9 v_max) still meets the row. Measured on the
sweep (README "Random reaches", session 11; ok %, t_s = 2 / 4 s): independent nominal 74 ->
77 / 95 -> 98, chained nominal 69 -> 81 / 97 -> 100, under model error 86 -> 87 / 99 -> 99
and 86 -> 89 / 100 -> 100; the counts above pi/2 equal or lower. Tried, not taken: a cap of
0.95 (the same gains, but over pi/2 under model error at 2 s 17 -> 22 % and the largest
nominal peak 29 -> 74 rad/s); following only paths planned within v_max (most of the gain
at 2 s lost: 75 / 74 / 86 / 86 %).

Why a separate level below the joint limits: a limit row must win over a speed row (stopping
at a limit needs deceleration), and above the pose: a row that is active takes its joint's
acceleration away from the pose task -- the pose error then grows where the speed would
exceed the rating, which is the trade the rating asks for. Paths that the goal-time
feasibility check (core/feasibility.py) passes need no active row when tracked; the rows act
on the transients (singular starts, model error).
"""
import numpy as np

from ptc_controller.core.robot import MAX_DT
from ptc_controller.core.tasks.base import Level, Task, index_view, smoothstep5, unit_rows_t


# the onset follows a fast planned path up to this share of v_max (module docstring)
PLAN_ONSET_CAP = 0.9


class JointSpeedLimits(Task):
    """Speed rows for the joints ``joint_index`` of an nv-joint model (module docstring)."""

    name = 'joint_speed'

    def __init__(self, joint_index, nv, v_max, on_fraction=0.8, k_v=40.0, k_i=400.0):
        """``v_max``: the joints' rated speeds (scalar or one per joint; the controller
        passes the URDF's, model.velocity_limit)."""
        self.index = np.asarray(joint_index, int)
        v_max = np.broadcast_to(np.asarray(v_max, float), self.index.shape).copy()
        if not 0.0 < on_fraction < 1.0 or np.any(v_max <= 0.0) or k_v <= 0.0:
            raise ValueError('joint speed rows: need v_max > 0, 0 < on_fraction < 1, k_v > 0')
        self.v_max, self.v_on, self.k_v = v_max, on_fraction * v_max, float(k_v)
        self.v_on_base = self.v_on.copy()
        self.v_on_cap = np.maximum(PLAN_ONSET_CAP * v_max, self.v_on_base)
        self._following = False      # v_on set from a plan (follow)
        self._base, self._cap = self.v_on_base.tolist(), self.v_on_cap.tolist()
        self.k_i = float(k_i)
        self.excess = np.zeros(self.index.size)   # int (qd - sign v_on) dt while a row is on
        self._t_prev = None
        self.jacobian_t = unit_rows_t(nv, self.index)
        self._take = index_view(self.index)
        n = self.index.size
        self.activation = np.zeros(n)
        self.target = np.zeros(n)
        # the joints' perturbation estimate, subtracted from the targets (set by the
        # controller each tick: core/joint_perturbation.py); zero: the rows as before
        self.bias = np.zeros(n)
        self._v_on = self.v_on.tolist()
        self._zero = True            # activation, target and excess are all zero

    def follow(self, qd_plan):
        """Set the onsets v_on from the planned joint speeds ``qd_plan`` (nv,) at this tick:
        |qd_plan_j| clipped to [on_fraction v_max, PLAN_ONSET_CAP v_max] (module docstring,
        "Session 11"); None (no path): the fixed onsets."""
        # on Python floats (5 joints): cheaper per tick than numpy calls
        speeds = () if qd_plan is None else [abs(v) for v in qd_plan[self._take].tolist()]
        if not speeds or all(s <= b for s, b in zip(speeds, self._base)):
            if self._following:           # back to the fixed onsets
                self.v_on[:] = self.v_on_base
                self._v_on, self._following = list(self._base), False
            return
        on = [min(max(s, b), c) for s, b, c in zip(speeds, self._base, self._cap)]
        self.v_on[:] = on
        self._v_on, self._following = on, True

    def compute(self, t, q, qd, terms):
        v = qd[self._take]
        dt = 0.0 if self._t_prev is None else min(max(t - self._t_prev, 0.0), MAX_DT)
        self._t_prev = t
        # the usual tick, no row active: a float test, and the rows stay zero
        if not any(abs(x) > on for x, on in zip(v.tolist(), self._v_on)):
            if not self._zero:
                self.activation.fill(0.0)
                self.target.fill(0.0)
                self.excess.fill(0.0)
                self._zero = True
        else:
            self._zero = False
            speed = np.abs(v)
            self.activation[:] = smoothstep5((speed - self.v_on) / (self.v_max - self.v_on))
            over = v - np.sign(v) * self.v_on
            self.excess[:] = np.where(speed > self.v_on, self.excess + over * dt, 0.0)
            np.multiply(-self.k_v, over, out=self.target)
            if self.k_i:
                self.target -= self.k_i * self.excess
            self.target -= self.bias
        return Level(self.jacobian_t, self.target, activation=self.activation)
