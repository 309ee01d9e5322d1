"""Inverse kinematics for the start poses of the paper's Table 1 (full 8-DOF model).

Damped least squares / Newton on the world-frame pose error
    e = (p_d - p, log3(R_d R^T)),   J(q) dq = e   (J LOCAL_WORLD_ALIGNED, model.py)
with a secondary objective in the null space of J (the 2-D self-motion of the 8-DOF robot)
that keeps the arm joints away from their limits (mid-range, out of the 10% buffers of paper
section 5.1) and, optionally, the base near a preferred position. Joint limits are respected by
clipping every iterate to the limits (first the buffered ones, then the hard ones). Seeds are
drawn from a fixed-seed generator: the result is deterministic.

Run as ``python -m ptc_controller.tools.ik [--write config/cases.yaml]`` to (re)compute the cases.
"""
import argparse
import sys
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ptc_controller.core.model import RobotModel
from ptc_controller.core.rotations import matrix_from_quaternion, quaternion_from_matrix

BUFFER_FRACTION = 0.10     # paper section 5.1: buffer = 10 % of the joint range

# Table 1 (Q scalar first)
GOAL = ((1.0, 2.0, 0.3), (0.7071, 0.0, 0.7071, 0.0))
TABLE1 = {
    1: ((0.1430, -0.3490, 0.4465), (0.8001, 0.4619, 0.1913, -0.3314)),
    2: ((-1.0, -0.6249, 0.5140), (0.6124, -0.3536, 0.3536, 0.6124)),
    3: ((1.2599, 1.5, 0.5805), (1.0, 0.0, 0.0, 0.0)),
}


@dataclass
class IKResult:
    q: np.ndarray
    position_residual: float     # |p_d - p| [m]
    rotation_residual: float     # |log3(R_d R^T)| [rad]
    quaternion_residual: float   # min(|Q - Q_d|, |Q + Q_d|)
    buffer_intrusion: float      # max over arm joints of the depth into a 10 % buffer [rad]
    cost: float                  # secondary objective at q


def pose_error(model: RobotModel, q, p_d, r_d):
    """World-frame pose error (6,): position, then rotation vector log3(R_d R^T)."""
    p, r = model.ee_pose(q)
    return np.r_[p_d - p, pin.log3(r_d @ r.T)]


def buffered_limits(model: RobotModel, fraction=BUFFER_FRACTION):
    """(lower, upper) shrunk by ``fraction`` of each finite joint range."""
    span = np.where(np.isfinite(model.upper - model.lower), model.upper - model.lower, 0.0)
    return model.lower + fraction * span, model.upper - fraction * span


def buffer_intrusion(model: RobotModel, q) -> float:
    lo, hi = buffered_limits(model)
    return float(np.max(np.r_[0.0, (lo - q)[3:], (q - hi)[3:]]))


class Objective:
    """Secondary cost: normalized squared distance of the arm joints from mid-range, plus
    ``base_weight`` |(x, y) - base_xy|^2 (0 disables the base term)."""

    def __init__(self, model: RobotModel, base_xy=None, base_weight=0.0):
        self.mid = np.zeros(8)
        self.mid[3:] = 0.5 * (model.lower[3:] + model.upper[3:])
        span = model.upper - model.lower
        self.w = np.zeros(8)
        self.w[3:] = 1.0 / span[3:] ** 2
        self.base_xy = np.zeros(2) if base_xy is None else np.asarray(base_xy, float)
        self.base_weight = float(base_weight)

    def __call__(self, q) -> float:
        d = q - self.mid
        arm = float(np.sum(self.w[3:] * d[3:] ** 2))
        return arm + self.base_weight * float(np.sum((q[:2] - self.base_xy) ** 2))

    def gradient(self, q) -> np.ndarray:
        g = np.zeros(8)
        g[3:] = 2.0 * self.w[3:] * (q[3:] - self.mid[3:])
        g[:2] = 2.0 * self.base_weight * (q[:2] - self.base_xy)
        return g


def _dls_step(jac, err, damping):
    """Damped least squares J^T (J J^T + lambda^2 I)^-1 e, via the SVD (rank-safe)."""
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    return vt.T @ ((s / (s * s + damping * damping)) * (u.T @ err))


def solve(model: RobotModel, p_d, r_d, q0, objective=None, fixed=(), iters=400,
          polish_iters=100, damping=1e-3, gain=0.5, tol=1e-13):
    """Pose IK from seed q0. ``fixed``: indices held at q0. Phase 1 (buffered limits): DLS
    toward the pose plus the null-space gradient step of ``objective``. Phase 2 (hard limits):
    Newton polish with tiny damping. Returns q (8,)."""
    free = np.setdiff1d(np.arange(8), np.asarray(fixed, dtype=int))
    lo_b, hi_b = buffered_limits(model)
    q = np.clip(np.asarray(q0, dtype=float), lo_b, hi_b)
    for _ in range(iters):
        err = pose_error(model, q, p_d, r_d)
        jac = model.ee_jacobian(q)[:, free]
        dq = _dls_step(jac, err, damping)
        if objective is not None:
            pinv = np.linalg.pinv(jac, rcond=1e-6)
            null = np.eye(free.size) - pinv @ jac
            dq -= gain * (null @ objective.gradient(q)[free])
        q[free] = np.clip(q[free] + dq, lo_b[free], hi_b[free])
    for _ in range(polish_iters):
        err = pose_error(model, q, p_d, r_d)
        if np.linalg.norm(err) < tol:
            break
        jac = model.ee_jacobian(q)[:, free]
        q[free] = np.clip(q[free] + _dls_step(jac, err, 1e-9), model.lower[free],
                          model.upper[free])
    return q


def evaluate(model: RobotModel, q, p_d, quat_d, objective=None) -> IKResult:
    r_d = matrix_from_quaternion(quat_d)
    p, r = model.ee_pose(q)
    quat = quaternion_from_matrix(r)
    qd = np.asarray(quat_d, float) / np.linalg.norm(quat_d)
    return IKResult(q=q.copy(), position_residual=float(np.linalg.norm(p_d - p)),
                    rotation_residual=float(np.linalg.norm(pin.log3(r_d @ r.T))),
                    quaternion_residual=float(min(np.linalg.norm(quat - qd),
                                                  np.linalg.norm(quat + qd))),
                    buffer_intrusion=buffer_intrusion(model, q),
                    cost=float(objective(q)) if objective is not None else 0.0)


def wrap_angle(a: float) -> float:
    """a wrapped into [-pi, pi)."""
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


def seeds(model: RobotModel, p_d, n, rng):
    """Deterministic seeds: arm uniform inside the buffered limits, base at the target's
    (x, y) minus a random reach, random yaw."""
    lo_b, hi_b = buffered_limits(model)
    for _ in range(n):
        q = np.empty(8)
        q[3:] = rng.uniform(lo_b[3:], hi_b[3:])
        q[2] = rng.uniform(-np.pi, np.pi)
        q[:2] = np.asarray(p_d[:2]) - 0.3 * np.array([np.cos(q[2]), np.sin(q[2])])
        yield q


def solve_case(model: RobotModel, p_d, quat_d, base_xy=None, base_weight=0.0, n_seeds=40,
               seed=0, fixed=(), q_fixed=None, pos_tol=1e-9, rot_tol=1e-9):
    """Best IK solution over deterministic seeds: among the converged ones, the least buffer
    intrusion, then the lowest secondary cost."""
    p_d = np.asarray(p_d, float)
    r_d = matrix_from_quaternion(quat_d)
    objective = Objective(model, base_xy, base_weight)
    rng = np.random.default_rng(seed)
    best = None
    for q0 in seeds(model, p_d, n_seeds, rng):
        if q_fixed is not None:
            q0[list(fixed)] = np.asarray(q_fixed, float)[list(fixed)]
        q = solve(model, p_d, r_d, q0, objective, fixed=fixed)
        q[2] = wrap_angle(q[2])
        res = evaluate(model, q, p_d, quat_d, objective)
        if res.position_residual > pos_tol or res.rotation_residual > rot_tol:
            continue
        key = (round(res.buffer_intrusion, 9), res.cost)
        if best is None or key < (round(best.buffer_intrusion, 9), best.cost):
            best = res
    return best


def solve_table1(model: RobotModel = None, n_seeds=40):
    """The three start configurations. Case 1: base_x = base_y = 0 held fixed (Table 1's
    case 1 is reachable with the base at the origin; yaw 0 as well is not: 2 cm residual), a
    weighted base-near-origin preference if that failed. Cases 2, 3: free base, arm mid-range."""
    model = model or RobotModel()
    out = {}
    for case, (p_d, quat_d) in TABLE1.items():
        res = None
        if case == 1:
            res = solve_case(model, p_d, quat_d, fixed=(0, 1), q_fixed=np.zeros(8),
                             n_seeds=n_seeds, seed=case)
        if res is None:
            res = solve_case(model, p_d, quat_d, base_xy=(0.0, 0.0),
                             base_weight=10.0 if case == 1 else 0.0, n_seeds=n_seeds,
                             seed=case)
        if res is None:
            raise RuntimeError(f'IK failed for case {case}')
        out[case] = res
    return out


def cases_yaml(results) -> str:
    """config/cases.yaml text (full-precision floats via repr)."""
    f = lambda x: repr(float(x))  # noqa: E731
    vec = lambda v: '[' + ', '.join(f(x) for x in v) + ']'  # noqa: E731
    lines = [
        '# Table 1 of the paper: start configurations (case 1..3) and the common goal.',
        '# Generated by `python -m ptc_controller.tools.ik --write config/cases.yaml` (deterministic',
        '# seeds; damped least squares on the 8-DOF model, limits respected, preferring the',
        '# arm out of the 10 % limit buffers; case 1 with the base near the origin).',
        '# Quaternions are scalar first (w, x, y, z). q in JOINT_NAMES order:',
        '# base_x, base_y, base_yaw, arm_joint_1..5 (Convention A).',
        '# Case 3 (Q = identity, tool straight up) is a singular pose: arm_joint_1,',
        '# arm_joint_5 and base_yaw are parallel there.',
        'goal:',
        f'  position: {vec(GOAL[0])}',
        f'  quaternion_wxyz: {vec(GOAL[1])}',
        'cases:',
    ]
    for case, res in results.items():
        p_d, quat_d = TABLE1[case]
        lines += [
            f'  {case}:',
            f'    position: {vec(p_d)}',
            f'    quaternion_wxyz: {vec(quat_d)}',
            f'    q: {vec(res.q)}',
            f'    residual_position_m: {res.position_residual:.3e}',
            f'    residual_rotation_rad: {res.rotation_residual:.3e}',
            f'    residual_quaternion: {res.quaternion_residual:.3e}',
            f'    buffer_intrusion_rad: {res.buffer_intrusion:.3e}',
        ]
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m ptc_controller.tools.ik', description=__doc__)
    ap.add_argument('--write', metavar='FILE', help='write the cases YAML here')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    results = solve_table1()
    text = cases_yaml(results)
    if args.write:
        with open(args.write, 'w') as fh:
            fh.write(text)
    print(text, end='')
    return 0


if __name__ == '__main__':
    sys.exit(main())
