"""Goal configuration q* by inverse kinematics when a goal is accepted (issue 13, items 1-2;
the controller's ``reach='goal_aware'``, the node's default; core/goal_plan.py).

Why (beyond the paper). The paper's hierarchy (eq. 16/33) resolves the youBot's 2-D
self-motion by the A-weighted minimum-torque inverse: it moves the light arm rather than the
heavy base and, from a start nobody tuned, drives the arm into a limit or a singularity where
the pose level cannot finish. Knowing *a configuration where the pose task can finish* lets
the lowest null-space level (core/tasks/joint_path.py) steer there.

Problem solved (one goal, from the current configuration q_c):

    find q*:  x(q*) = (p_d, Q_d)                         (eq. 12 = 0, residual ~1e-12)
              arm joints in [lower + beta, upper - beta]  (beta = 10 % range, eq. 27)
              lambda_min(J A^-1 J^T)(q*) >= lambda_bound  (the pose level's smallest
                                                           eigenvalue, eq. 15/22)
              minimising |q* - q_c|_W                     (W: base travel, yaw, arm motion)

Method: per seed, a Gauss-Newton projection onto the goal manifold in the W metric,

    dq = J_W^+ e + (I - J_W^+ J) (q_c - q) g,   J_W^+ = W^-1 J^T (J W^-1 J^T + d^2 I)^-1

(e: world-frame pose error (p_d - p, log3(R_d R^T)); the null-space term is the linearised
closest-point step toward q_c), arm joints clipped to the buffered box each iterate; then a
Newton polish with hard-limit clipping. Seeds are deterministic: q_c itself, q_c with the arm
at mid-range, q_c with the base yaw turned by +-pi/2 and pi (the base yaw + arm_joint_1
self-motion has several branches), and ``n_random`` draws of a fixed-seed generator
(arm uniform in the buffered box, base placed 0.35 m behind the goal). Candidates are ranked
lexicographically: (buffer class: 0 outside every buffer, 1 inside a buffer, 2 beyond a hard
limit), (lambda_min below bound), (too fast: the TBG joint path from q_c to q* in t_s
exceeds an arm joint's rated speed), W-distance.

Speed box (issue 13 item 4; ``solve(..., t_s=...)``). The TBG joint path's peak speed is
PATH_RATE_PEAK |q*_j - q_c,j| / t_s, so with a t_s the seeds are first projected inside the box
|q*_j - q_c,j| <= SPEED_MARGIN v_max,j t_s / PATH_RATE_PEAK (v_max: the URDF's pi/2 rad/s),
intersected with the buffered box; only if that pass finds no regular candidate outside the
buffers are they projected again without it. Measured (plan only, the sweep's 100 goals of
seed 0 from their starts, a one-off script of session 4 that patched the box out): plans
predicted above pi/2 rad/s at t_s = 2 s 44 -> 25, at t_s = 4 s 6 -> 1; plan wall time median
0.57 -> 0.91-1.13 s, max 1.2 -> 3.7 s on the loaded 2-core machine (the second pass; the
sweep and the node's worker pay it, never the 500 Hz loop). The weights are per unit: base x, y per metre,
yaw per radian, arm per radian (defaults favour moving the base rather than the arm, whose
joints are rated pi/2 rad/s).

Verdicts: 'ok' (class 0, regular), 'singular' (class 0, lambda_min < bound: accepted with a
warning), 'buffer' (only class 1 found: accepted with a warning; the limit rows will be
active at t_f), 'unreachable' (no seed converged within the hard limits: reject).

Cost: pure numpy + Pinocchio, ~20-60 us per iteration; worst case bounded by
2 passes x len(seeds) x (iters + 2 polish) iterations (2 x 11 x 120), measured by the prototype on 50 sweep
goals: median 41 ms, max 258 ms, i.e. 20-130 control periods. It must therefore NOT run
inside ``PredefinedTimeController.step``: the caller solves it off the control path (the
node: a worker thread or process; the goal's TBG window starts when q* is ready, with the
state of that moment) and hands q* to ``set_goal(..., goal_configuration=plan)``. In-process
runs (tools/sweep.py) may call it synchronously before the first step. ``max_seeds`` /
``budget_s`` bound it further (stop after the first 'ok' seed once the budget is spent).
"""
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ptc_controller.core.robot import ARM
from ptc_controller.core.rotations import matrix_from_quaternion
from ptc_controller.core.tasks.joint_path import PATH_RATE_PEAK

# q* is searched within SPEED_MARGIN of the arm distance the TBG path covers at the rated
# speed (GoalIK.speed_box): the margin leaves room for the pose task's own task-space path
SPEED_MARGIN = 0.9



@dataclass
class GoalIKResult:
    verdict: str                     # ok | singular | buffer | unreachable
    q: np.ndarray                    # q* (8,) (best candidate even if unreachable)
    position_residual: float
    rotation_residual: float
    buffer_depth: float              # max depth of an arm joint into its buffer (0 = outside)
    limit_margin: np.ndarray         # (5,) distance of each arm joint to its nearest hard limit
    buffer_margin: float             # min distance of an arm joint to its buffer edge (>= 0 ok)
    min_eigenvalue: float            # lambda_min(J A^-1 J^T) at q*
    distance: float                  # W-distance from q_c
    seeds_tried: int
    seeds_converged: int
    wall_s: float
    candidates: list = field(default_factory=list)

    @property
    def accepted(self):
        return self.verdict != 'unreachable'

    @property
    def warning(self):
        return self.verdict in ('singular', 'buffer')


class Kinematics:
    """EE pose, Jacobian, inertia and RNEA of a model.RobotModel on a Pinocchio data of its
    own (the controller's ``model.data`` is the control loop's: a planner running beside it,
    e.g. in a worker thread, must not write into it)."""

    def __init__(self, model):
        self.model, self.fid = model.model, model.ee_frame_id
        self.data = model.model.createData()

    def ee_pose(self, q):
        pin.forwardKinematics(self.model, self.data, q)
        pl = pin.updateFramePlacement(self.model, self.data, self.fid)
        return pl.translation.copy(), pl.rotation.copy()

    def pose_eigenvalue(self, q):
        """lambda_min(J A^-1 J^T), angular rows scaled by 1/2 (see GoalIK.pose_eigenvalue)."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.fid,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()
        J[3:] *= 0.5
        A = pin.crba(self.model, self.data, q)
        A = np.triu(A) + np.triu(A, 1).T
        return float(np.linalg.eigvalsh(J @ np.linalg.solve(A, J.T))[0])

    def rnea(self, q, qd, qdd):
        return pin.rnea(self.model, self.data, q, qd, qdd)


def wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class GoalIK:
    """``GoalIK(model).solve(p_d, Q_d, q_c)`` -> GoalIKResult (see module docstring)."""

    def __init__(self, model, buffer_fraction=0.1, extra_margin=0.02, weights=None,
                 lambda_bound=1e-2, n_random=6, iters=60, polish=30, tol=1e-12, seed=13):
        self.model = model
        lo, hi = model.lower[ARM], model.upper[ARM]
        self.lo, self.hi = lo, hi
        beta = buffer_fraction * (hi - lo)
        self.blo, self.bhi = lo + beta, hi - beta            # buffer edges (eq. 27's q~)
        self.clo, self.chi = self.blo + extra_margin, self.bhi - extra_margin  # iterate box
        # W: base x, y [1/m^2], yaw [1/rad^2], arm [1/rad^2]
        w = np.array([1.0, 1.0, 0.5, 4.0, 4.0, 4.0, 4.0, 4.0]) if weights is None else \
            np.asarray(weights, float)
        self.W = w
        self.Winv = 1.0 / w
        self.lambda_bound = float(lambda_bound)
        self.n_random, self.iters, self.polish, self.tol = int(n_random), iters, polish, tol
        self.seed = int(seed)
        self._fid = model.ee_frame_id
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.kin = Kinematics(model)     # its own Pinocchio data: safe beside the control loop

    # ------------------------------------------------------------------ pieces
    def _err_jac(self, q, p_d, R_d):
        m, d = self.model.model, self.kin.data
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacement(m, d, self._fid)
        pl = d.oMf[self._fid]
        e = np.empty(6)              # (not np.r_: its indexing machinery cost 10 % of a plan)
        e[:3] = p_d - pl.translation
        e[3:] = pin.log3(R_d @ pl.rotation.T)
        J = pin.computeFrameJacobian(m, d, q, self._fid, self._lwa)
        return e, J

    def pose_eigenvalue(self, q):
        """lambda_min(J A^-1 J^T) with J the pose task's Jacobian (eq. 15's G; J_Q of eq. 31
        differs from J_w by E R^T, which is orthogonal up to the factor 1/2 at the goal, so
        the world-frame J is used here with the angular rows scaled by 1/2)."""
        return self.kin.pose_eigenvalue(q)

    def speed_box(self, q_c, t_s):
        """(lo, hi) of the arm joints reachable from q_c within t_s at the rated speed: the
        TBG joint path's peak speed is PATH_RATE_PEAK |q*_j - q_c,j| / t_s (tasks/joint_path.py), so
        |q*_j - q_c,j| <= SPEED_MARGIN v_max,j t_s / PATH_RATE_PEAK (v_max: the URDF's), intersected with the iterate box.
        None when no t_s is given, or when the box is empty for a joint."""
        if t_s is None:
            return None
        reach = SPEED_MARGIN * self.model.velocity_limit[ARM] * float(t_s) / PATH_RATE_PEAK
        qa = np.asarray(q_c, float)[ARM]
        lo, hi = np.maximum(self.clo, qa - reach), np.minimum(self.chi, qa + reach)
        return None if np.any(lo > hi) else (lo, hi)

    def _project(self, q0, q_c, p_d, R_d, box=None):
        clo, chi = (self.clo, self.chi) if box is None else box
        q = q0.copy()
        q[ARM] = np.clip(q[ARM], clo, chi)
        Wi0 = self.Winv
        Wi = Wi0.copy()
        for _ in range(self.iters):
            e, J = self._err_jac(q, p_d, R_d)
            # active set: an arm joint on the box edge is (almost) frozen, so the step is
            # taken by the others instead of being clipped away every iterate
            qa = q[ARM]
            Wi[ARM] = np.where((qa <= clo + 1e-12) | (qa >= chi - 1e-12),
                               1e-4 * Wi0[ARM], Wi0[ARM])
            JW = J * Wi                                   # J W^-1
            G = JW @ J.T + 1e-10 * np.eye(6)
            Jp = JW.T @ np.linalg.inv(G)                  # W^-1 J^T (J W^-1 J^T)^-1
            d = q_c - q
            d[2] = wrap(d[2])
            dq = Jp @ e + 0.5 * (d - Jp @ (J @ d))
            q = q + dq
            q[ARM] = np.clip(q[ARM], clo, chi)
            if np.linalg.norm(e) < 1e-10 and np.linalg.norm(dq) < 1e-7:
                break
        for lo, hi in ((self.blo, self.bhi), (self.lo, self.hi)):   # Newton polish:
            for _ in range(self.polish):                 # buffered box first, then hard
                e, J = self._err_jac(q, p_d, R_d)
                if np.linalg.norm(e) < self.tol:
                    break
                JW = J * Wi0
                q = q + JW.T @ np.linalg.solve(JW @ J.T + 1e-14 * np.eye(6), e)
                q[ARM] = np.clip(q[ARM], lo, hi)
            else:
                continue
            break
        e, _ = self._err_jac(q, p_d, R_d)
        return q, float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))

    def seeds(self, q_c, p_d):
        q_c = np.asarray(q_c, float)
        out = [q_c.copy()]
        s = q_c.copy()
        s[ARM] = 0.5 * (self.blo + self.bhi)
        out.append(s)
        for dy in (0.5 * math.pi, -0.5 * math.pi, math.pi):
            s = q_c.copy()
            s[2] = wrap(q_c[2] + dy)
            # keep the arm_joint_1 axis' heading to the goal: turn joint 1 the other way
            s[3] = np.clip(q_c[3] - dy, self.clo[0], self.chi[0])
            out.append(s)
        rng = np.random.default_rng(self.seed)
        for _ in range(self.n_random):
            s = np.empty(8)
            s[ARM] = rng.uniform(self.clo, self.chi)
            s[2] = rng.uniform(-math.pi, math.pi)
            s[:2] = np.asarray(p_d[:2]) - 0.35 * np.array([math.cos(s[2]), math.sin(s[2])])
            out.append(s)
        return out

    def _classify(self, q):
        qa = q[ARM]
        hard = max(0.0, float(np.max(self.lo - qa)), float(np.max(qa - self.hi)))
        depth = max(0.0, float(np.max(self.blo - qa)), float(np.max(qa - self.bhi)))
        cls = 2 if hard > 1e-12 else (1 if depth > 1e-12 else 0)
        return cls, depth

    def distance(self, q, q_c):
        d = q - q_c
        d[2] = wrap(d[2])
        return float(math.sqrt(np.sum(self.W * d * d)))

    # ------------------------------------------------------------------ main
    def too_fast(self, q, q_c, t_s):
        """True when the TBG joint path q_c -> q in t_s (from rest) exceeds an arm joint's
        rated speed: PATH_RATE_PEAK |q_j - q_c,j| / t_s > v_max,j (False without a t_s)."""
        if t_s is None:
            return False
        rate = PATH_RATE_PEAK * np.abs(q[ARM] - np.asarray(q_c, float)[ARM]) / float(t_s)
        return bool(np.any(rate > self.model.velocity_limit[ARM]))

    def solve(self, p_d, quat_d, q_c, budget_s=None, max_seeds=None, pos_tol=1e-9,
              rot_tol=1e-9, t_s=None):
        """q* for the goal (p_d, quat_d) from q_c. With ``t_s`` the seeds are first projected
        inside the speed box (``speed_box``: every arm joint reachable at its rated speed on
        the TBG path), and again without it only if that pass found no regular candidate
        outside the buffers; candidates are ranked (buffer class, singular, too fast for
        t_s, W-distance)."""
        t0 = time.perf_counter()
        p_d = np.asarray(p_d, float)
        R_d = matrix_from_quaternion(quat_d)
        q_c = np.asarray(q_c, float)
        best, best_key, cands, conv, tried = None, None, [], 0, 0
        box = self.speed_box(q_c, t_s)
        for pass_box in ((box, None) if box is not None else (None,)):
            for s in self.seeds(q_c, p_d)[:max_seeds]:
                tried += 1
                q, rp, rr = self._project(s, q_c, p_d, R_d, pass_box)
                if rp <= pos_tol and rr <= rot_tol:
                    conv += 1
                    cls, depth = self._classify(q)
                    lam = self.pose_eigenvalue(q)
                    dist = self.distance(q, q_c)
                    key = (cls, lam < self.lambda_bound, self.too_fast(q, q_c, t_s),
                           round(dist, 9))
                    cands.append((key, q.copy(), lam))
                    if best_key is None or key < best_key:
                        best, best_key = (q, rp, rr, depth, lam, dist), key
                if (budget_s is not None and best_key is not None
                        and best_key[:3] == (0, False, False)
                        and time.perf_counter() - t0 > budget_s):
                    break
            if best_key is not None and best_key[:3] == (0, False, False):
                break
        wall = time.perf_counter() - t0
        if best is None or best_key[0] == 2:
            q = s if best is None else best[0]
            return GoalIKResult('unreachable', q, math.nan, math.nan, math.nan,
                                np.full(5, math.nan), math.nan, math.nan, math.nan, tried, conv,
                                wall, cands)
        cands.sort(key=lambda c: c[0])
        for c in cands:
            c[1][2] = q_c[2] + wrap(c[1][2] - q_c[2])
        q, rp, rr, depth, lam, dist = best
        q = q.copy()
        q[2] = q_c[2] + wrap(q[2] - q_c[2])               # nearest yaw branch to q_c
        qa = q[ARM]
        margin = np.minimum(qa - self.lo, self.hi - qa)
        bmargin = float(np.min(np.minimum(qa - self.blo, self.bhi - qa)))
        verdict = 'buffer' if best_key[0] == 1 else ('singular' if best_key[1] else 'ok')
        return GoalIKResult(verdict, q, rp, rr, depth, margin, bmargin, lam, dist, tried, conv,
                            wall, cands)
