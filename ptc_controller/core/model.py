"""The youBot rigid-body model (Pinocchio) loaded from the one URDF: the terms of every tick.

Generalized coordinates (paper eq. 25): q = (base_x, base_y, base_yaw, arm_joint_1..5), an
8-vector; the equations of motion are A(q) qdd + b(q, qd) = tau (paper eq. 10), computed with
Featherstone's recursive algorithms (paper section 5) as implemented by Pinocchio.

Quaternions are scalar-first (w, x, y, z) everywhere in this project, as in the paper.
"""
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ptc_controller.core import paths
from ptc_controller.core.robot import EE_FRAME, JOINT_NAMES
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(slots=True)
class ModelTerms:
    """Everything one controller tick needs (all world axes, SI units).

    A (8x8) symmetric inertia matrix; b (8,) nonlinear effects (Coriolis, centrifugal,
    gravity) with A qdd + b = tau; ee_position (3,), ee_rotation (3x3) of EE_FRAME;
    J (6x8) = [J_p; J_w] LOCAL_WORLD_ALIGNED (origin linear velocity, angular velocity);
    Jdot_qd (6,) = d/dt(J qd) - J qdd: classical origin acceleration and angular acceleration
    at qdd = 0.
    """
    A: np.ndarray
    b: np.ndarray
    ee_position: np.ndarray
    ee_rotation: np.ndarray
    J: np.ndarray
    Jdot_qd: np.ndarray

    def with_bias(self, b):
        """These terms with the bias ``b`` (a new object sharing the other arrays; direct
        construction: dataclasses.replace costs 2 us a tick here)."""
        return ModelTerms(self.A, b, self.ee_position, self.ee_rotation, self.J, self.Jdot_qd)


def scale_inertias(model: pin.Model, factor: float) -> None:
    """Multiply every body's mass, first moment and rotational inertia by ``factor`` in place
    (the paper's "0.8 times the real parameters", section 5): A and b scale exactly."""
    for i in range(len(model.inertias)):
        body = model.inertias[i]
        model.inertias[i] = pin.Inertia(factor * body.mass, body.lever.copy(),
                                        factor * body.inertia)


class RobotModel:
    """Pinocchio model of the youBot built from ``urdf_path`` (default: the installed URDF).

    ``inertia_scale`` multiplies all inertial parameters (see :func:`scale_inertias`).
    Attributes: model, data, nv (8), ee_frame_id, lower/upper (8,) position limits (+-inf for
    the base joints, whose URDF limits are placeholders), velocity_limit (8,), effort_limit (8,).
    """

    def __init__(self, urdf_path=None, inertia_scale: float = 1.0):
        self.urdf_path = Path(urdf_path) if urdf_path is not None else paths.urdf_path()
        self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        names = tuple(self.model.names[1:])
        assert names == JOINT_NAMES, f'URDF joint order {names} != {JOINT_NAMES}'
        assert self.model.nq == self.model.nv == 8, 'every joint must have one coordinate'
        self.inertia_scale = float(inertia_scale)
        if self.inertia_scale != 1.0:
            scale_inertias(self.model, self.inertia_scale)
        self.data = self.model.createData()
        self.nv = self.model.nv
        self.ee_frame_id = self.model.getFrameId(EE_FRAME)
        assert self.ee_frame_id < len(self.model.frames), f'no frame {EE_FRAME!r}'
        self.lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.model.upperPositionLimit, dtype=float)
        self.lower[:3], self.upper[:3] = -np.inf, np.inf
        self.velocity_limit = np.array(self.model.velocityLimit, dtype=float)
        self.effort_limit = np.array(self.model.effortLimit, dtype=float)
        self._lower_idx = np.tril_indices(self.nv, -1)
        self._upper_idx = (self._lower_idx[1], self._lower_idx[0])
        self._symmetrize = not self._crba_fills_full_matrix()
        self._zero = np.zeros(self.nv)

    def _crba_fills_full_matrix(self) -> bool:
        """Pinocchio >= 3 fills both triangles; older versions only the upper one."""
        q = 0.5 * (np.clip(self.lower, -1, 1) + np.clip(self.upper, -1, 1)) + 0.1
        m = pin.crba(self.model, self.data, q)
        return bool(np.abs(m[self._lower_idx]).max() > 0.0)

    def _full(self, m: np.ndarray) -> np.ndarray:
        a = m.copy()
        if self._symmetrize:
            a[self._lower_idx] = a[self._upper_idx]
        return a

    # ---------------------------------------------------------------- the hot path
    def compute(self, q, qd) -> ModelTerms:
        """One controller tick's model terms in the fewest, cheapest Pinocchio calls: forward
        kinematics with qdd = 0 (placements, velocities and the accelerations of the classical
        drift J' qd), CRBA, RNEA at qdd = 0, the joint Jacobians, then the EE placement, its
        Jacobian and its classical acceleration (= J' qd). computeAllTerms would also compute
        terms no tick uses (centre of mass, its Jacobian, energies); results agree with it to
        rounding (~1e-15)."""
        model, data, fid = self.model, self.data, self.ee_frame_id
        pin.forwardKinematics(model, data, q, qd, self._zero)
        A = pin.crba(model, data, q)
        if self._symmetrize:
            A = self._full(A)
        b = pin.nonLinearEffects(model, data, q, qd)
        pin.computeJointJacobians(model, data)     # from the placements above (same values)
        placement = pin.updateFramePlacement(model, data, fid)
        return ModelTerms(A, b, placement.translation.copy(), placement.rotation,
                          pin.getFrameJacobian(model, data, fid, _LWA),
                          pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector)

    # ---------------------------------------------------------------- conveniences
    def mass_matrix(self, q) -> np.ndarray:
        """A(q) (8x8, symmetric) by CRBA."""
        return self._full(pin.crba(self.model, self.data, q))

    def nonlinear_effects(self, q, qd) -> np.ndarray:
        """b(q, qd) = C(q, qd) qd + g(q) by RNEA at zero acceleration."""
        return pin.nonLinearEffects(self.model, self.data, q, qd).copy()

    def gravity(self, q) -> np.ndarray:
        """g(q), the generalized gravity forces."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """qdd = A^-1 (tau - b) by the articulated-body algorithm."""
        return pin.aba(self.model, self.data, q, qd, tau).copy()

    def ee_pose(self, q):
        """(p (3,), R (3x3)) of EE_FRAME in the world."""
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, self.ee_frame_id)
        return placement.translation.copy(), placement.rotation.copy()

    def ee_jacobian(self, q) -> np.ndarray:
        """J (6x8) of EE_FRAME, LOCAL_WORLD_ALIGNED, rows (linear; angular)."""
        return pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id, _LWA)

    def frame_pose(self, q, frame: str):
        """(p, R) of any URDF link/frame, e.g. for drawing the robot."""
        fid = self.model.getFrameId(frame)
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, fid)
        return placement.translation.copy(), placement.rotation.copy()


