"""The per-tick task math as numba kernels (issue 18, round 3): the fast path of the tasks.

Kernels (each ``@njit(cache=True)``, plain loops on float64, the same formulas and the same
order of operations as the reference code they replace; results agree to rounding, 1e-12
relative, test/core/test_fast_tasks.py):

  ``pose_update``   tasks/pose.PoseTask.update: e_r, e_r', J_r, J_r' qd of eq. 30-32
                    (Shepperd's quaternion, the corrected eq. 31 with eta >= 0, the
                    ``sign_hint`` cover flip, E R^T J_w, E' w_b + E R^T J_w' qd);
  ``track_stc``     tracking.PredefinedTimeTracking.desired + super_twisting.SuperTwisting
                    .update: the TBG references [e^d; e^d'; e^d''] = H [e_1i; e_2i] (when
                    they come from Theorem 1) and eq. 6 with its back-calculation
                    anti-windup, in one call;
  ``joint_ref``     tasks/joint_path.JointTBGReference.evaluate (q_ref, qd_ref, qdd_ref of
                    the joint TBG path, the via bump);
  ``path_target``   tasks/joint_path.JointPathPosture's target with its clamped integral;
  ``path_refs``     the end of JointPathPoseReference.fill (e^d, e^d', e^d'' of the path);
  ``limits_update`` tasks/joint_limits.JointLimits.update (activations, targets, the 'pid'
                    integral: ``limit_integrate``);
  ``speed_rows``    tasks/joint_speed.JointSpeedLimits.compute's rows (fast_step.py);
  ``realised``      PoseTask.observe's anti-windup input (the achieved e'' of the level,
                    rotated back by DirectionDemotion's U, u - achieved);
  ``actuate``       the controller's mapping: actuation.actuators_from_generalized and the
                    goal-aware torque clamp (np.clip alone costs ~3 us per tick).

Selection: ``impl()`` reads PTC_TASKS ('fast', the default when numba imports, or
'reference': every object then runs the numpy / float code it ran before). Each object
decides once, at construction. ``warm_up()`` compiles (first time on a machine; the
on-disk cache then holds them) or loads the kernels; fast_hierarchy.warm_up calls it.
"""
import os
import time

import numpy as np

from ptc_controller.core.actuation import L as WHEEL_BASE, WHEEL_RADIUS
from ptc_controller.core.fast_linalg import HAVE_NUMBA, njit, smoothstep5 as _smoothstep5

IMPLS = ('fast', 'reference')


def impl():
    """'fast' or 'reference' (PTC_TASKS; 'fast' by default, 'reference' without numba)."""
    name = os.environ.get('PTC_TASKS') or 'fast'
    if name not in IMPLS:
        raise ValueError(f'PTC_TASKS must be one of {IMPLS}, got {name!r}')
    return name if HAVE_NUMBA else 'reference'


def fast():
    return impl() == 'fast'


# ---------------------------------------------------------------------------- pose task
# layout of PoseTask's buffer: e (6), e_dot (6), Jdot_qd (6), quaternion (4), relative (4),
# J_r (6 x nv, row-major)
E0, ED0, JD0, QC0, REL0, J0 = 0, 6, 12, 18, 22, 26


@njit(cache=True)
def _shepperd(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """rotations.quaternion_from_matrix (Shepperd's method), w >= 0."""
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        w = 0.5 * (1.0 + tr) ** 0.5
        f = 0.25 / w
        x, y, z = (r21 - r12) * f, (r02 - r20) * f, (r10 - r01) * f
    elif r00 >= r11 and r00 >= r22:
        x = 0.5 * (1.0 + r00 - r11 - r22) ** 0.5
        f = 0.25 / x
        w, y, z = (r21 - r12) * f, (r01 + r10) * f, (r02 + r20) * f
    elif r11 >= r22:
        y = 0.5 * (1.0 - r00 + r11 - r22) ** 0.5
        f = 0.25 / y
        w, x, z = (r02 - r20) * f, (r01 + r10) * f, (r12 + r21) * f
    else:
        z = 0.5 * (1.0 - r00 - r11 + r22) ** 0.5
        f = 0.25 / z
        w, x, y = (r10 - r01) * f, (r02 + r20) * f, (r12 + r21) * f
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    return w, x, y, z


@njit(cache=True)
def _relative(w, x, y, z, goal, hint, use_hint):
    """rotations.relative_quaternion (the corrected eq. 31), eta >= 0, then the cover nearest
    the hint (PoseTask "Cover")."""
    wd, xd, yd, zd = goal[3], goal[4], goal[5], goal[6]
    eta = wd * w + xd * x + yd * y + zd * z
    ex = wd * x - w * xd - (yd * z - zd * y)
    ey = wd * y - w * yd - (zd * x - xd * z)
    ez = wd * z - w * zd - (xd * y - yd * x)
    if eta < 0.0:
        eta, ex, ey, ez = -eta, -ex, -ey, -ez
    if use_hint and eta * hint[0] + ex * hint[1] + ey * hint[2] + ez * hint[3] < 0:
        eta, ex, ey, ez = -eta, -ex, -ey, -ez
    return eta, ex, ey, ez


@njit(cache=True)
def pose_update(R, p, J, Jdq, qd, goal, hint, use_hint, out):
    """PoseTask.update into ``out`` (layout above); goal = (p_d (3), Q_d (4)), hint = a Q_e
    to stay on the side of (``use_hint``)."""
    nv = J.shape[1]
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    w, x, y, z = _shepperd(r00, r01, r02, r10, r11, r12, r20, r21, r22)
    out[QC0], out[QC0 + 1], out[QC0 + 2], out[QC0 + 3] = w, x, y, z
    eta, ex, ey, ez = _relative(w, x, y, z, goal, hint, use_hint)
    out[REL0], out[REL0 + 1], out[REL0 + 2], out[REL0 + 3] = eta, ex, ey, ez
    h, hx, hy, hz = 0.5 * eta, 0.5 * ex, 0.5 * ey, 0.5 * ez
    e00, e01, e02 = h, -hz, hy
    e10, e11, e12 = hz, h, -hx
    e20, e21, e22 = -hy, hx, h
    # E R^T: k_ij = E_i . R_j (row j of R)
    k00 = e00 * r00 + e01 * r01 + e02 * r02
    k01 = e00 * r10 + e01 * r11 + e02 * r12
    k02 = e00 * r20 + e01 * r21 + e02 * r22
    k10 = e10 * r00 + e11 * r01 + e12 * r02
    k11 = e10 * r10 + e11 * r11 + e12 * r12
    k12 = e10 * r20 + e11 * r21 + e12 * r22
    k20 = e20 * r00 + e21 * r01 + e22 * r02
    k21 = e20 * r10 + e21 * r11 + e22 * r12
    k22 = e20 * r20 + e21 * r21 + e22 * r22
    wx = wy = wz = 0.0
    for c in range(nv):
        jx, jy, jz = J[3, c], J[4, c], J[5, c]
        out[J0 + c] = J[0, c]
        out[J0 + nv + c] = J[1, c]
        out[J0 + 2 * nv + c] = J[2, c]
        out[J0 + 3 * nv + c] = k00 * jx + k01 * jy + k02 * jz
        out[J0 + 4 * nv + c] = k10 * jx + k11 * jy + k12 * jz
        out[J0 + 5 * nv + c] = k20 * jx + k21 * jy + k22 * jz
        v = qd[c]
        wx += jx * v
        wy += jy * v
        wz += jz * v
    out[E0], out[E0 + 1], out[E0 + 2] = p[0] - goal[0], p[1] - goal[1], p[2] - goal[2]
    out[E0 + 3], out[E0 + 4], out[E0 + 5] = ex, ey, ez
    for i in range(6):
        s = 0.0
        for c in range(nv):
            s += out[J0 + i * nv + c] * qd[c]
        out[ED0 + i] = s
    bx = r00 * wx + r10 * wy + r20 * wz
    by = r01 * wx + r11 * wy + r21 * wz
    bz = r02 * wx + r12 * wy + r22 * wz
    dx = e00 * bx + e01 * by + e02 * bz
    dy = e10 * bx + e11 * by + e12 * bz
    dz = e20 * bx + e21 * by + e22 * bz
    hd = -0.25 * (ex * bx + ey * by + ez * bz)
    hdx, hdy, hdz = 0.5 * dx, 0.5 * dy, 0.5 * dz
    aax, aay, aaz = Jdq[3], Jdq[4], Jdq[5]
    out[JD0], out[JD0 + 1], out[JD0 + 2] = Jdq[0], Jdq[1], Jdq[2]
    out[JD0 + 3] = hd * bx - hdz * by + hdy * bz + k00 * aax + k01 * aay + k02 * aaz
    out[JD0 + 4] = hdz * bx + hd * by - hdx * bz + k10 * aax + k11 * aay + k12 * aaz
    out[JD0 + 5] = -hdy * bx + hdx * by + hd * bz + k20 * aax + k21 * aay + k22 * aaz


# ------------------------------------------------------------------- tracking + eq. 6
# rows of SuperTwisting's state buffer
K_FR, K1, K2, V, S, U, SIGN, DEFICIT, BOUNDED = range(9)


@njit(cache=True)
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x          # 0 (its own sign) or NaN, as np.sign


@njit(cache=True)
def track_stc(e1, e2, refs, initial, h, tbg, dt, aw_rate, st):
    """``tbg``: refs[:] = h (3 x 2) @ initial (2 x m) first (Theorem 1's references); then
    eq. 6 (SuperTwisting.update) with refs = [e^d; e^d'; e^d''] into the state rows st."""
    m = e1.shape[0]
    if tbg:
        for i in range(3):
            a, b = h[2 * i], h[2 * i + 1]
            for k in range(m):
                refs[i, k] = a * initial[0, k] + b * initial[1, k]
    for k in range(m):
        if st[BOUNDED, k] != 0.0:       # SuperTwisting.update's bounded back-calculation
            v0 = st[V, k] - dt * st[SIGN, k] * st[K2, k]
            v = v0
            if aw_rate != 0.0:
                v = v0 - dt * aw_rate * st[DEFICIT, k]
                if v * v0 < 0.0:
                    v = 0.0
                elif abs(v) > abs(v0):
                    v = v0
        else:                           # the unbounded one (the paper's reach)
            sg = st[SIGN, k] * st[K2, k]
            if aw_rate != 0.0:
                sg += aw_rate * st[DEFICIT, k]
            sg *= dt
            v = st[V, k] - sg
        st[V, k] = v
        tmp = e2[k] - refs[1, k]
        kfr = st[K_FR, k]
        s = (e1[k] - refs[0, k]) * kfr + tmp
        st[S, k] = s
        u = refs[2, k] - kfr * tmp
        sgn = _sign(s)
        st[SIGN, k] = sgn
        u -= np.sqrt(abs(s)) * sgn * st[K1, k]
        st[U, k] = u + v


# ------------------------------------------------------------------------ joint path
# rows of JointTBGReference's buffer
Q_STAR, DQ, QD_I, DELTA, QR, QDR, QDDR = range(7)


@njit(cache=True)
def joint_ref(buf, h1, h2, h1d, h2d, h1dd, h2dd, x, t_s):
    """JointTBGReference.evaluate (active path) into rows QR, QDR, QDDR of buf."""
    n = buf.shape[1]
    any_delta = False
    for k in range(n):
        dq, qdi = buf[DQ, k], buf[QD_I, k]
        buf[QR, k] = h1 * dq + h2 * qdi + buf[Q_STAR, k]
        buf[QDR, k] = h1d * dq + h2d * qdi
        buf[QDDR, k] = h1dd * dq + h2dd * qdi
        if buf[DELTA, k] != 0.0:
            any_delta = True
    if any_delta:
        x = min(max(x, 0.0), 1.0)
        u, v = x * (1.0 - x), 1.0 - 2.0 * x
        b = 64.0 * u ** 3
        bd = 192.0 * u * u * v / t_s
        bdd = 192.0 * (2.0 * u * v * v - 2.0 * u * u) / t_s ** 2
        for k in range(n):
            d = buf[DELTA, k]
            buf[QR, k] += b * d
            buf[QDR, k] += bd * d
            buf[QDDR, k] += bdd * d


@njit(cache=True)
def path_target(buf, q, qd, kp, kd, ki, dt, limit, integral, target):
    """JointPathPosture's target: qdd_ref - K_p (q - q_ref) - K_d (qd - qd_ref), then (ki > 0)
    integral += (q - q_ref) dt clamped to +-limit, target -= ki integral."""
    n = q.shape[0]
    for k in range(n):
        e = q[k] - buf[QR, k]
        target[k] = buf[QDDR, k] - kp * e - kd * (qd[k] - buf[QDR, k])
        if ki != 0.0:
            g = integral[k] + e * dt
            integral[k] = min(max(g, -limit), limit)
            target[k] = target[k] - ki * integral[k]


_WARM = []


def warm_up():
    """Compile or load every kernel of this module in this process (argument types of the
    controller's ticks, Pinocchio's Fortran-ordered J included); returns its seconds."""
    if _WARM or not HAVE_NUMBA:
        return 0.0
    t0 = time.perf_counter()
    nv = 8
    out = np.zeros(J0 + 6 * nv)
    R = np.eye(3)
    for Jm in (np.zeros((6, nv)), np.asfortranarray(np.zeros((6, nv)))):
        for Rm in (R, np.asfortranarray(R)):
            pose_update(Rm, np.zeros(3), Jm, np.zeros(6), np.zeros(nv),
                        np.array([0, 0, 0, 1.0, 0, 0, 0]), (0.0, 0.0, 0.0, 0.0), False, out)
    st = np.zeros((9, 6))
    # the hint and h are tuples at every call site (PoseTask.relative, evaluate_scalar): a
    # different type would compile a new specialization inside the first goal's ticks
    track_stc(out[E0:E0 + 6], out[ED0:ED0 + 6], np.zeros((3, 6)), np.zeros((2, 6)),
              (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), True, 0.002, 0.0, st)
    buf = np.zeros((7, nv))
    joint_ref(buf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    path_target(buf, np.zeros(nv), np.zeros(nv), 1.0, 1.0, 1.0, 0.002, 0.05, np.zeros(nv),
                np.zeros(nv))
    path_refs(out, buf[QDDR], np.zeros((3, 6)))
    idx = np.arange(3, 8)
    limit_integrate(np.zeros(nv), idx, np.zeros(10), np.zeros(5), np.zeros(5), np.ones(5),
                    np.zeros(5), np.zeros(5), 0.002, 1.0, 1.0, 1.0)
    limits_update(np.zeros(nv), np.zeros(nv), idx, np.zeros((3, 5)), np.zeros(10),
                  np.zeros(5), np.zeros(5), np.zeros(5), False, True, 0.002, 1.0, 1.0, 1.0,
                  1.0, 1.0)
    X = np.zeros((nv, 20))
    for U in (np.eye(6), np.asfortranarray(np.eye(6))):   # numpy's eigh gives F order
        realised(np.zeros(nv), X[:, 3:9], np.zeros(20)[3:9], U, True, np.zeros(6),
                 np.zeros(6), np.zeros(6))
    actuate(0.0, np.zeros(nv), 20.0, True, np.zeros(9))
    _WARM.append(time.perf_counter() - t0)
    return _WARM[0]


@njit(cache=True)
def path_refs(pose_buf, qdd, refs):
    """JointPathPoseReference.fill's last step: refs = [e; e_dot; J_r qdd + J_r' qd] of the
    path's pose task (its buffer, the layout of ``pose_update``)."""
    nv = qdd.shape[0]
    for i in range(6):
        refs[0, i] = pose_buf[E0 + i]
        refs[1, i] = pose_buf[ED0 + i]
        s = 0.0
        for c in range(nv):
            s += pose_buf[J0 + i * nv + c] * qdd[c]
        refs[2, i] = s + pose_buf[JD0 + i]


@njit(cache=True)
def limit_integrate(q, idx, side, act, q_lo, q_hi, v, target, dt, ki, leak, v_max):
    """tasks/joint_limits.JointLimits._integrate ('pid'): v_j' = -k_i a_j (q_j - q~_j), the
    leak while inactive, the outward-only clamp, target += v where a_j > 0."""
    for j in range(idx.shape[0]):
        a = act[j]
        up = side[2 * j + 1] > 0.0
        lo = side[2 * j] > 0.0
        edge = q_hi[j] if up else q_lo[j]
        x = v[j] - dt * ki * a * (q[idx[j]] - edge)
        x = x - dt * leak * (1.0 if a <= 0.0 else 0.0) * x
        if up:
            x = min(max(x, -v_max), 0.0)
        if lo:
            x = min(max(x, 0.0), v_max)
        v[j] = x
        target[j] += x if a > 0.0 else 0.0


@njit(cache=True)
def limits_update(q, qd, idx, lim, side, act, target, v, any_active, pid, dt, kp, kd, ki,
                  leak, v_max):
    """tasks/joint_limits.JointLimits.update (``_update_pd``, then ``_integrate`` in 'pid'
    mode while a row is active or an integral is non-zero); lim = [q~_lo; q~_hi; ramp].
    Returns any_active."""
    n = idx.shape[0]
    inside = True
    for j in range(n):
        x = q[idx[j]]
        if not (lim[0, j] <= x and x <= lim[1, j]):
            inside = False
            break
    if inside:
        if any_active:
            side[:] = 0.0
            act[:] = 0.0
            target[:] = 0.0
            any_active = False
    else:
        any_active = True
        for j in range(n):
            x = q[idx[j]]
            a_lo = _smoothstep5((lim[0, j] - x) / lim[2, j])
            a_hi = _smoothstep5((x - lim[1, j]) / lim[2, j])
            side[2 * j] = a_lo
            side[2 * j + 1] = a_hi
            act[j] = max(a_lo, a_hi)
            edge = lim[1, j] if a_hi > 0.0 else lim[0, j]
            target[j] = -kp * (x - edge)
            target[j] -= kd * qd[idx[j]]
    if pid:
        live = any_active
        for j in range(n):
            if v[j] != 0.0:
                live = True
        if live:
            limit_integrate(q, idx, side, act, lim[0], lim[1], v, target, dt, ki, leak,
                            v_max)
    return any_active


@njit(cache=True)
def realised(z, mt, mu, U, rotated, u, deficit, law_deficit):
    """PoseTask.observe's anti-windup input: achieved = z M^T + mu (LevelReport.achieved),
    rotated back by U (DirectionDemotion.to_task) if ``rotated``; deficit = u - achieved
    (PredefinedTimeTracking.realised), copied into the law's (back_calculate)."""
    m = mt.shape[1]
    ach = np.empty(m)
    for k in range(m):
        s = 0.0
        for i in range(z.shape[0]):
            s += z[i] * mt[i, k]
        ach[k] = s + mu[k]
    if rotated:
        out = np.empty(m)
        for i in range(m):
            s = 0.0
            for k in range(m):
                s += U[i, k] * ach[k]
            out[i] = s
        ach = out
    for k in range(m):
        d = u[k] - ach[k]
        deficit[k] = d
        law_deficit[k] = d


@njit(cache=True)
def actuate(yaw, tau8, limit, clamp, out):
    """actuation.actuators_from_generalized(yaw, tau8, out) (the same formulas in the same
    order: the minimum-norm wheel torques of eq. 26, the arm torques passed through), then,
    if ``clamp``, np.clip(out, -limit, limit, out=out)."""
    c, s = np.cos(yaw), np.sin(yaw)
    fx_w, fy_w, mz = tau8[0], tau8[1], tau8[2]
    fx = c * fx_w + s * fy_w
    fy = -s * fx_w + c * fy_w
    m = mz / WHEEL_BASE
    k = 0.25 * WHEEL_RADIUS
    out[0] = k * (fx - fy - m)
    out[1] = k * (fx + fy + m)
    out[2] = k * (fx + fy - m)
    out[3] = k * (fx - fy + m)
    for j in range(5):
        out[4 + j] = tau8[3 + j]
    if clamp:
        for j in range(9):
            out[j] = min(max(out[j], -limit), limit)


@njit(cache=True)
def speed_rows(qd, idx, v_on, v_max, k_v, k_i, dt, excess, act, target, bias, was_zero):
    """tasks/joint_speed.JointSpeedLimits.compute's rows (the same formulas elementwise,
    ``bias`` its perturbation estimate); returns its ``_zero`` flag."""
    n = idx.shape[0]
    over_any = False
    for j in range(n):
        if abs(qd[idx[j]]) > v_on[j]:
            over_any = True
    if not over_any:
        if not was_zero:
            act[:] = 0.0
            target[:] = 0.0
            excess[:] = 0.0
        return True
    for j in range(n):
        v = qd[idx[j]]
        speed = abs(v)
        act[j] = _smoothstep5((speed - v_on[j]) / (v_max[j] - v_on[j]))
        over = v - _sign(v) * v_on[j]
        excess[j] = excess[j] + over * dt if speed > v_on[j] else 0.0
        target[j] = -k_v * over
        if k_i != 0.0:
            target[j] -= k_i * excess[j]
        target[j] -= bias[j]
    return False
