"""Lowest-priority null-space posture and damping level (beyond the paper).

Why: the paper's two levels (joint limits, pose) fix 6 + (active limits) of the youBot's 8
accelerations; the remaining self-motions get whatever the minimum-torque solution of eq. 16
gives them. That solution minimises tau^T A^-1 tau, so it prefers to move the light arm rather
than the 20+ kg base: in the closed loop the arm stretches or folds to carry the end effector
while the base lags, the arm joints reach many rad/s (findings.md: ~12-17 rad/s against the
real robot's pi/2 rad/s), and after convergence base_yaw and arm_joint_1 keep drifting since
nothing acts on the self-motion velocity.

What: a third level, the arm-joint task (rows e_j^T of the five arm joints, J' = 0) with

    qdd_arm* = -K_p (q_arm - q_ref) - K_d qd_arm,

solved like any other level (hierarchy.py) strictly below the pose task: it only acts in the
null space of the levels above, so it changes no higher-level task acceleration (tested).
Given the end-effector pose and the arm joints the base pose is determined, so regulating the
arm joints in the null space regulates every self-motion: the base is then the one that
carries the end effector over long distances, and the self-motion is damped (no drift).
The base joints get no posture row, so the level never asks the base to stay or return.

q_ref ('posture_reference'): 'start' = the configuration at the start of each goal window
(keep the arm's shape, let the base move; the default), or 'mid' = the middle of each arm
joint's range.

Release near singularities (``posture_weight``, the level's weight, tasks/base.Level): while the pose level is damped
(smallest eigenvalue of J A^-1 N J^T below the damping threshold eps, e.g. case 3's start with
the tool vertical) the posture level is faded out (weight 0 at eps, 1 at 2 eps, C2 in
between; torque = blend of the solutions with and without the level, so it stays
continuous). Measured reason: holding the arm's shape at case 3's singular start keeps the
robot in the singular configuration while the TBG reference moves on, and the pose task then
asks for a large acceleration along the weakly controllable direction (torques beyond
200 N m); released, the null space moves the robot out of the singularity as in the paper's
two-level scheme, and the posture level takes over again once the pose level is regular.
Cost: the self-motion is undamped during that phase (arm joint speeds up to ~7 rad/s in
case 3, reported).
"""
import numpy as np

from ptc_controller.core.tasks.base import (Level, Task, index_view, smoothstep5_scalar,
                                            unit_rows_t)

REFERENCES = ('start', 'mid')


def posture_weight(min_eig, eps):
    """Posture-level weight: 1 when the pose level is regular (smallest eigenvalue of
    J A^-1 N J^T >= 2 eps), 0 at or below the damping threshold eps, quintic in between."""
    if eps <= 0.0:
        return 1.0
    return smoothstep5_scalar(min_eig / eps - 1.0)


class Posture(Task):
    """Arm-joint posture targets for the lowest level; kp/kd scalars or one per arm joint.

    ``released_by``: the task (the pose task) whose level's conditioning in the previous tick
    sets this level's weight, ``posture_weight(min eigenvalue, eps)``; None: weight 1.
    """

    name = 'posture'

    def __init__(self, model, arm_index, kp, kd, reference='start', released_by=None,
                 eps=0.0):
        if reference not in REFERENCES:
            raise ValueError(f'posture reference must be one of {REFERENCES}, got {reference!r}')
        self.index = np.asarray(arm_index, dtype=int)
        n = self.index.size
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (n,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, dtype=float), (n,)).copy()
        if np.any(self.kp < 0) or np.any(self.kd < 0):
            raise ValueError('posture gains must be >= 0')
        self.reference = reference
        self.q_ref = 0.5 * (model.lower[self.index] + model.upper[self.index])
        self.qdd = np.zeros(n)
        self._tmp = np.zeros(n)
        self._take = index_view(self.index)
        self.jacobian_t = unit_rows_t(model.nv, self.index)
        self.released_by, self.eps = released_by, float(eps)

    def capture(self, q):
        """A new goal window starts at configuration q ('start' reference only)."""
        if self.reference == 'start':
            self.q_ref[:] = q[self.index]

    def compute(self, t, q, qd, terms):
        """The posture level: rows e_j^T (J' = 0) of the arm joints, target qdd_arm*."""
        weight = 1.0
        report = None if self.released_by is None else self.released_by.report
        if report is not None:
            weight = posture_weight(report.min_eigenvalue, self.eps)
        return Level(self.jacobian_t, self.update(q, qd), weight=weight)

    def update(self, q, qd):
        """qdd_arm* = -K_p (q_arm - q_ref) - K_d qd_arm for the state (q, qd)."""
        np.subtract(q[self._take], self.q_ref, out=self._tmp)
        np.multiply(self.kp, self._tmp, out=self.qdd)
        np.multiply(self.kd, qd[self._take], out=self._tmp)
        self.qdd += self._tmp
        np.negative(self.qdd, out=self.qdd)
        return self.qdd
