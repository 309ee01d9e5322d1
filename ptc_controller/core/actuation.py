"""Mecanum torque distribution of the youBot base (paper eq. 26), pure numpy.

    tau = blkdiag(J_b, I_5) [tau_b; tau_m]                                   (eq. 26)

with tau (8,) the generalized forces of q = (x, y, yaw, q_1..q_5) (eq. 25), tau_b (4,) the
wheel torques in the order FL, FR, BL, BR and tau_m (5,) the arm joint torques.

From the virtual power tau_b . u = F . v (facts 1b): the planar wrench in the base frame is
F = (1/r) H^T tau_b, and in world axes J_b = blkdiag(R(yaw), 1) H^T / r, where

    H = [[1, -1, -L],   FL     (u = H v / r: wheel rates from the base twist, facts 1b)
         [1,  1,  L],   FR
         [1,  1, -L],   BL
         [1, -1,  L]]   BR

Since H^T H = diag(4, 4, 4 L^2), the minimum-norm inverse is closed form:
J_b^+ = r H diag(1, 1, 1/L^2) blkdiag(R(yaw)^T, 1) / 4, i.e. facts 1b's
tau_FL = (r/4)(Fx - Fy - Mz/L) etc. with (Fx, Fy) in the base frame.

L = lx + ly = 0.235 + 0.150 = 0.385 (youbot_driver cfg and Modern Robotics [S3, S6]; the
URDF's wheel centres use the same numbers). r = 0.0475 [S3, S6].
Everything here is scalar math on small arrays: it runs at 500 Hz in the controller.
"""
import math

import numpy as np


WHEEL_RADIUS = 0.0475
L = 0.385  # lx + ly [m]

# H (4x3), rows FL, FR, BL, BR; columns (vx, vy, omega)  (facts 1b)
H = np.array([[1.0, -1.0, -L],
              [1.0, 1.0, L],
              [1.0, 1.0, -L],
              [1.0, -1.0, L]])


def base_jacobian(yaw: float) -> np.ndarray:
    """J_b (3x4) of eq. 26: generalized base forces (Fx_w, Fy_w, Mz) = J_b tau_wheels."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rot @ H.T / WHEEL_RADIUS


def _wrench_to_wheels(c, s, fx_w, fy_w, mz, out, offset=0):
    """Minimum-norm wheel torques J_b^+ (Fx_w, Fy_w, Mz) written into out[offset:offset+4]."""
    fx = c * fx_w + s * fy_w      # R(yaw)^T: world -> base frame
    fy = -s * fx_w + c * fy_w
    m = mz / L
    k = 0.25 * WHEEL_RADIUS
    out[offset] = k * (fx - fy - m)
    out[offset + 1] = k * (fx + fy + m)
    out[offset + 2] = k * (fx + fy - m)
    out[offset + 3] = k * (fx - fy + m)
    return out


def wheel_torques(yaw: float, base_force_world3, out=None) -> np.ndarray:
    """Minimum-norm wheel torques (4,) [FL, FR, BL, BR] producing the world-frame base
    generalized force (Fx_w, Fy_w, Mz): J_b^+ f (facts 1b, 'minimum-norm wheel torques')."""
    if out is None:
        out = np.empty(4)
    f = base_force_world3
    return _wrench_to_wheels(math.cos(yaw), math.sin(yaw), f[0], f[1], f[2], out)


def generalized_from_actuators(yaw: float, tau9, out=None) -> np.ndarray:
    """Eq. 26: the 8 generalized forces from the 9 actuator torques (ACTUATOR_NAMES order)."""
    if out is None:
        out = np.empty(8)
    t = tau9
    ir = 1.0 / WHEEL_RADIUS
    fx = (t[0] + t[1] + t[2] + t[3]) * ir          # base frame, F = H^T tau / r
    fy = (-t[0] + t[1] + t[2] - t[3]) * ir
    c, s = math.cos(yaw), math.sin(yaw)
    out[0] = c * fx - s * fy
    out[1] = s * fx + c * fy
    out[2] = L * (-t[0] + t[1] - t[2] + t[3]) * ir
    out[3:8] = t[4:9]
    return out


def actuators_from_generalized(yaw: float, tau8, out=None) -> np.ndarray:
    """Inverse of eq. 26 (minimum-norm for the wheels): 9 actuator torques from 8
    generalized forces; the arm torques pass through."""
    if out is None:
        out = np.empty(9)
    t = tau8
    _wrench_to_wheels(math.cos(yaw), math.sin(yaw), t[0], t[1], t[2], out)
    out[4:9] = t[3:8]
    return out
