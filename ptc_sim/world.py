"""The PyBullet youBot world (torque mode, no contacts). No rclpy.

Used by the sim node and by in-process closed-loop tests. Several worlds per process work:
each has its own physics client.

Physics set-up (each point checked in test/test_world.py against Pinocchio):
- fixed base at the URDF root link ``world``; the planar base rides on its prismatic/revolute
  joints (no wheels, no ground, no contacts: the URDF has no collision elements and every
  link's collision filter is cleared as well);
- inertias taken from the URDF (``URDF_USE_INERTIA_FROM_FILE``; PyBullet would otherwise
  recompute them from collision shapes);
- the default velocity motors are disabled (VELOCITY_CONTROL with force 0), and linear,
  angular and joint damping are 0 (PyBullet's defaults add damping Pinocchio does not have);
- NO joint position limits are enforced, so a crossing of a hard limit is measurable (the
  controller's joint-limit task is what must keep the arm inside), not hidden by a stop.
  PyBullet creates a limit constraint from the URDF limits; ``changeDynamics(
  jointLowerLimit=1, jointUpperLimit=-1)`` does NOT remove it in pybullet 3.2.7 (measured: the
  joint still stops at the URDF limit), so the limits are moved to +-1e9, where the
  constraint can never become active (verified: a joint driven past its URDF limit follows
  Pinocchio's aba to 1e-14). That call must not carry ``maxJointVelocity`` (findings.md,
  confirmed: the limits are then silently ignored), so the velocity clamp is a separate call;
- no maximum joint velocity: PyBullet clamps every joint speed to one per-body value (default
  100 rad/s, measured); it is raised to 1e6;
- the URDF efforts are not applied by PyBullet in torque mode (measured): the only torque
  limit is this class's ``torque_limit`` on the actuators;
- sleeping (deactivation) disabled.

Actuation: 9 actuator torques (wheel_fl, wheel_fr, wheel_bl, wheel_br, arm_joint_1..5) are
clamped to +-torque_limit and mapped to the 8 generalized forces by paper eq. 26
(:func:`ptc_controller.core.actuation.generalized_from_actuators`) with the current yaw, every step.

Disturbance: a world-frame force f(t) at the ``end_effector`` point, applied as its exact
generalized equivalent J_p(q)^T f (paper section 5: rho = J^T f_rho), J_p from Pinocchio on the
same URDF, added to the joint torques. (PyBullet's ``applyExternalForce(..., WORLD_FRAME)`` at
the point read by ``getLinkState`` agrees only to single precision, ~1e-6 relative, because
that position is single precision; the tests check both agree.)
"""
import math

import numpy as np
import pybullet as p

from ptc_controller.core import actuation, paths, robot
from ptc_controller.core.robot import (EE_FRAME, JOINT_NAMES, PERIOD_S, REJECT_FACTOR,
                                      TORQUE_LIMIT_NM)

GRAVITY = -9.81
# brake damping D [N s/m, N m s/rad] per generalized coordinate: -D qd, then clamped
BRAKE_DAMPING = np.array([20.0, 20.0, 20.0, 2.0, 2.0, 2.0, 2.0, 2.0])


class PaperDisturbance:
    """The paper's f_rho = 2 sin(t) N (section 5) read componentwise: each world-axis
    component equals amplitude * direction_i * sin(t); direction (1, 1, 1) = all three."""

    def __init__(self, amplitude: float = 2.0, direction=(1.0, 1.0, 1.0)):
        self.amplitude = float(amplitude)
        self.direction = np.asarray(direction, dtype=float).reshape(3)

    def __call__(self, t: float) -> np.ndarray:
        return (self.amplitude * math.sin(t)) * self.direction

    force = __call__

    def __repr__(self):
        return f'PaperDisturbance(amplitude={self.amplitude}, direction={self.direction.tolist()})'


def _disturbance_fn(disturbance):
    if disturbance is None or callable(disturbance):
        return disturbance
    if hasattr(disturbance, 'force'):
        return disturbance.force
    raise TypeError('disturbance must be None, a callable f(t) -> (3,) or have .force(t)')


class World:
    """The PyBullet youBot. State and commands in JOINT_NAMES / ACTUATOR_NAMES order.

    ``torque_limit``: scalar or (9,) [N m], per actuator. ``disturbance``: None, a callable
    f(t) -> world force (3,) [N] at the end_effector, or an object with ``.force(t)``
    (e.g. :class:`PaperDisturbance`).

    Read-only after each step: ``time`` [s], ``applied_actuator_torque`` (9,) and
    ``applied_generalized_force`` (8,) (actuators only, eq. 26), ``last_clamped`` (9,) bool
    mask of the current command, ``clamped_steps`` (steps run with a clamped command),
    ``last_disturbance_force`` (3,), ``disturbance_generalized_force`` (8,) = J_p^T f,
    ``urdf_text``, ``joint_names``, ``actuator_names``, ``dt``.
    """

    joint_names = JOINT_NAMES
    actuator_names = robot.ACTUATOR_NAMES

    def __init__(self, urdf_path=None, dt: float = PERIOD_S, gui: bool = False,
                 torque_limit=TORQUE_LIMIT_NM, disturbance=None):
        self.urdf_path = str(urdf_path if urdf_path is not None else paths.urdf_path())
        with open(self.urdf_path) as fh:
            self.urdf_text = fh.read()
        self.dt = float(dt)
        self.torque_limit = np.broadcast_to(np.asarray(torque_limit, dtype=float),
                                            (9,)).copy()
        self.disturbance = disturbance
        self._disturbance = _disturbance_fn(disturbance)
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError('pybullet: cannot connect')
        self._setup_physics()
        self._load_robot()
        self.time = 0.0
        self.clamped_steps = 0
        self._tau9 = np.zeros(9)               # the stored (clamped) command
        self._damping = None                   # brake mode when not None
        self.last_clamped = np.zeros(9, dtype=bool)
        self.applied_actuator_torque = np.zeros(9)
        self.applied_generalized_force = np.zeros(8)
        self.last_disturbance_force = np.zeros(3)
        self.disturbance_generalized_force = np.zeros(8)
        self._model = None                     # Pinocchio, for J_p^T f (lazy)
        self._read_state()

    # ------------------------------------------------------------------ set-up
    def _setup_physics(self):
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, GRAVITY, physicsClientId=c)
        p.setTimeStep(self.dt, physicsClientId=c)
        p.setPhysicsEngineParameter(numSolverIterations=10, numSubSteps=0,
                                    physicsClientId=c)

    def _load_robot(self):
        c = self.client
        self.body = p.loadURDF(self.urdf_path, useFixedBase=True,
                               flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        index = {}
        self.link_names = {-1: p.getBodyInfo(self.body, physicsClientId=c)[0].decode()}
        for j in range(p.getNumJoints(self.body, physicsClientId=c)):
            info = p.getJointInfo(self.body, j, physicsClientId=c)
            index[info[1].decode()] = j
            self.link_names[j] = info[12].decode()
        self.joint_indices = [index[name] for name in JOINT_NAMES]
        self.ee_link = next(j for j, n in self.link_names.items() if n == EE_FRAME)
        p.setJointMotorControlArray(self.body, self.joint_indices, p.VELOCITY_CONTROL,
                                    forces=[0.0] * 8, physicsClientId=c)
        for link in self.link_names:
            p.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0,
                             activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
                             physicsClientId=c)
            p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=c)
        for j in self.joint_indices:   # limits pushed to +-1e9: never active
            p.changeDynamics(self.body, j, jointLowerLimit=-1e9, jointUpperLimit=1e9,
                             physicsClientId=c)
        p.changeDynamics(self.body, -1, maxJointVelocity=1e6, physicsClientId=c)

    def close(self):
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ state
    def reset(self, q, qd=None, time: float = 0.0):
        """Set the joint state (8,) (and velocities, default 0); the clock restarts at
        ``time``. The current command / brake mode is kept."""
        q = np.asarray(q, dtype=float).reshape(8)
        qd = np.zeros(8) if qd is None else np.asarray(qd, dtype=float).reshape(8)
        for j, qi, vi in zip(self.joint_indices, q, qd):
            p.resetJointState(self.body, j, float(qi), float(vi), physicsClientId=self.client)
        self.time = float(time)
        self._read_state()

    def _read_state(self):
        states = p.getJointStates(self.body, self.joint_indices, physicsClientId=self.client)
        self._q = np.array([s[0] for s in states])
        self._qd = np.array([s[1] for s in states])

    def state(self):
        """(q (8,), qd (8,)) float64 copies, JOINT_NAMES order."""
        return self._q.copy(), self._qd.copy()

    def ee_pose(self):
        """(p (3,), R (3x3)) of the end_effector link frame (PyBullet: single precision)."""
        return self.link_pose(self.ee_link)

    def link_pose(self, link: int):
        ls = p.getLinkState(self.body, link, computeForwardKinematics=1,
                            physicsClientId=self.client)
        rot = np.array(p.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
        return np.array(ls[4]), rot

    def link_poses(self) -> dict:
        """{link name: (p (3,), quaternion (w, x, y, z))} of every URDF link frame."""
        poses = {self.link_names[-1]: (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))}
        links = [j for j in self.link_names if j >= 0]
        states = p.getLinkStates(self.body, links, computeForwardKinematics=1,
                                 physicsClientId=self.client)
        for j, ls in zip(links, states):
            x, y, z, w = ls[5]
            poses[self.link_names[j]] = (np.array(ls[4]), np.array([w, x, y, z]))
        return poses

    # ------------------------------------------------------------------ commands
    def command_actuators(self, tau9) -> int:
        """Store the 9 actuator torques (applied every step until replaced), clamped to
        +-torque_limit; returns the number of clamped entries. Raises ValueError (and keeps
        the previous command) for a wrong length, a non-finite value or any value beyond
        10x its limit (interface.md, 'Commands that are not sane')."""
        tau = np.asarray(tau9, dtype=float)
        if tau.shape != (9,):
            raise ValueError(f'expected 9 actuator torques, got shape {tau.shape}')
        if not np.isfinite(tau).all():
            raise ValueError('non-finite actuator torque')
        if (np.abs(tau) > REJECT_FACTOR * self.torque_limit).any():
            raise ValueError(f'actuator torque beyond {REJECT_FACTOR:g}x its limit: {tau}')
        np.greater(np.abs(tau), self.torque_limit, out=self.last_clamped)
        np.clip(tau, -self.torque_limit, self.torque_limit, out=self._tau9)
        self._damping = None
        return int(self.last_clamped.sum())

    def brake(self, damping=None):
        """Until the next command: generalized force -D qd (D = BRAKE_DAMPING by default,
        scalar or (8,)), mapped to actuator torques and clamped to the torque limits."""
        d = BRAKE_DAMPING if damping is None else damping
        self._damping = np.broadcast_to(np.asarray(d, dtype=float), (8,)).copy()
        self.last_clamped[:] = False

    @property
    def braking(self) -> bool:
        return self._damping is not None

    def _actuator_torques(self, yaw):
        if self._damping is None:
            return self._tau9
        act9 = actuation.actuators_from_generalized(yaw, -self._damping * self._qd)
        return np.clip(act9, -self.torque_limit, self.torque_limit, out=act9)

    # ------------------------------------------------------------------ stepping
    def step(self):
        """Apply the actuator torques (eq. 26 with the current yaw) and the disturbance,
        advance the physics by dt and read the new state."""
        c, body = self.client, self.body
        tau9 = self._actuator_torques(self._q[2])
        self.applied_actuator_torque[:] = tau9
        gen = actuation.generalized_from_actuators(self._q[2], tau9,
                                                   out=self.applied_generalized_force)
        if self._damping is None and self.last_clamped.any():
            self.clamped_steps += 1
        if self._disturbance is not None:
            gen = gen + self._disturbance_torque(self._disturbance(self.time))
        p.setJointMotorControlArray(body, self.joint_indices, p.TORQUE_CONTROL,
                                    forces=gen.tolist(), physicsClientId=c)
        p.stepSimulation(physicsClientId=c)
        self.time += self.dt
        self._read_state()

    def _disturbance_torque(self, force) -> np.ndarray:
        """J_p(q)^T f for a world-frame force f at the end_effector point (8,)."""
        if self._model is None:
            # deferred: loads pinocchio, which only a world with a disturbance needs
            from ptc_controller.core.model import RobotModel
            self._model = RobotModel(self.urdf_path)
        self.last_disturbance_force[:] = force
        jac = self._model.ee_jacobian(self._q)
        np.dot(jac[:3].T, self.last_disturbance_force, out=self.disturbance_generalized_force)
        return self.disturbance_generalized_force

    # ------------------------------------------------------------------ model wrappers
    def mass_matrix(self, q) -> np.ndarray:
        """PyBullet's A(q) (8x8)."""
        return np.array(p.calculateMassMatrix(self.body, [float(x) for x in q],
                                              physicsClientId=self.client))

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """PyBullet's A qdd + b(q, qd) (8,), gravity included."""
        tau = p.calculateInverseDynamics(self.body, [float(x) for x in q],
                                         [float(x) for x in qd], [float(x) for x in qdd],
                                         physicsClientId=self.client)
        return np.array(tau)

    def jacobian(self, q) -> np.ndarray:
        """PyBullet's end_effector Jacobian (6x8), world axes, rows (linear; angular), at the
        link origin (the end_effector link is massless with its COM frame at its origin, so
        calculateJacobian's COM-relative localPosition [0, 0, 0] is the link origin)."""
        zeros = [0.0] * 8
        lin, ang = p.calculateJacobian(self.body, self.ee_link, [0.0, 0.0, 0.0],
                                       [float(x) for x in q], zeros, zeros,
                                       physicsClientId=self.client)
        return np.vstack([np.array(lin), np.array(ang)])
