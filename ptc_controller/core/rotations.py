"""Rotations and unit quaternions, scalar first (w, x, y, z) as in the paper, everywhere.

One module for every conversion the project needs (the controller's hot path included), so a
convention is decided once: quaternions are returned with w >= 0, matrices act on column
vectors, URDF rpy angles are fixed-axis x, y, z.
"""
import math

import numpy as np


def quaternion_from_matrix(R):
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0 (Shepperd's method).

    Plain floats on the nested rows: this runs every control tick, where numpy's per-call
    overhead on a 3x3 matrix costs more than the arithmetic."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (
        R.tolist() if hasattr(R, 'tolist') else R)
    tr = r00 + r11 + r22
    # branch on the largest of (tr, r00, r11, r22) so the square root is never small
    if tr >= r00 and tr >= r11 and tr >= r22:
        w = 0.5 * (1.0 + tr) ** 0.5
        f = 0.25 / w
        q = (w, (r21 - r12) * f, (r02 - r20) * f, (r10 - r01) * f)
    elif r00 >= r11 and r00 >= r22:
        x = 0.5 * (1.0 + r00 - r11 - r22) ** 0.5
        f = 0.25 / x
        q = ((r21 - r12) * f, x, (r01 + r10) * f, (r02 + r20) * f)
    elif r11 >= r22:
        y = 0.5 * (1.0 - r00 + r11 - r22) ** 0.5
        f = 0.25 / y
        q = ((r02 - r20) * f, (r01 + r10) * f, y, (r12 + r21) * f)
    else:
        z = 0.5 * (1.0 - r00 - r11 + r22) ** 0.5
        f = 0.25 / z
        q = ((r10 - r01) * f, (r02 + r20) * f, (r12 + r21) * f, z)
    if q[0] < 0.0:   # the other cover of the same rotation (an exact sign flip)
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


def matrix_from_quaternion(wxyz) -> np.ndarray:
    """Rotation matrix of a (not necessarily normalised) scalar-first quaternion."""
    w, x, y, z = np.asarray(wxyz, dtype=float) / np.linalg.norm(wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy (fixed axes x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def as_matrix(rotation) -> np.ndarray:
    """A 3x3 matrix or a (w, x, y, z) quaternion -> 3x3 matrix."""
    r = np.asarray(rotation, dtype=float)
    if r.shape == (3, 3):
        return r
    if r.shape == (4,):
        return matrix_from_quaternion(r)
    raise ValueError(f'rotation must be 3x3 or a (w, x, y, z) quaternion, got shape {r.shape}')


def relative_quaternion(Q, Q_d):
    """(eta, eps) of Q_d* (x) Q with eta >= 0 (the corrected eq. 31), from two (w, x, y, z).

    Eq. 31 as printed is vec(Q (x) Q_d), which does not vanish at Q = Q_d (findings.md);
    flipping the sign of its middle term gives eta_d eps - eta eps_d - [eps_d]x eps."""
    w, x, y, z = Q
    wd, xd, yd, zd = Q_d
    eta = wd * w + xd * x + yd * y + zd * z
    ex = wd * x - w * xd - (yd * z - zd * y)
    ey = wd * y - w * yd - (zd * x - xd * z)
    ez = wd * z - w * zd - (xd * y - yd * x)
    if eta < 0.0:  # the other cover of the same rotation: take the short way round
        eta, ex, ey, ez = -eta, -ex, -ey, -ez
    return eta, ex, ey, ez


def orientation_error(Q, Q_d) -> float:
    """|vec(Q_d* (x) Q)|: the orientation error the paper's figures plot (0 at the goal)."""
    _, ex, ey, ez = relative_quaternion(Q, Q_d)
    return math.sqrt(ex * ex + ey * ey + ez * ez)
