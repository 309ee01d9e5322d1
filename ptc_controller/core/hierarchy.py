"""Hierarchical task-based inverse dynamics, eq. 15-16, 21-22 and 33 of the paper.

For p prioritised tasks e_i with e_i'' = J_i A^-1 tau + mu_i (eq. 14,
mu_i = -J_i A^-1 b + J_i' qd) the paper's recursion is

    tau_i = (J_i A^-1 N_{i-1})^#A (u_i - mu_i - J_i A^-1 sum_{k<i} tau_k),
    N_i   = N_{i-1} - (J_i A^-1 N_{i-1})^#A J_i A^-1 N_{i-1},   N_0 = I,      (eq. 16, 22)

with the A-weighted generalized inverse X^#A = A X^T (X A X^T)^-1 (for X = J A^-1 this is
eq. 15's J^T (J A^-1 J^T)^-1): each level takes the torque of least tau^T A^-1 tau
(= least acceleration energy) that realises its task in the null space of the levels above.
(Eq. 16 prints tau_{i-1}; the sum over all higher levels is what makes the recursion exact for
p > 2, and is what eq. 33 does for p = 2.)

Implementation: whitened coordinates. With the Cholesky factor A = L L^T (once per tick) and
z = L^-1 tau, tau^T A^-1 tau = |z|^2 and J_i A^-1 tau = M_i z with M_i = J_i L^-T. The
A-weighted recursion becomes the ordinary Euclidean one,

    z_i = (M_i P_{i-1})^+ (r_i - M_i z),   P_i = P_{i-1} - (M_i P_{i-1})^+ M_i P_{i-1},

with r_i = u_i - mu_i, and tau = L z. Everything needed is one triangular solve
L^-1 [b, J_1^T, ..., J_p^T]: mu_i = J_i' qd - M_i (L^-1 b), and no inverse is formed.
A lowest "posture" level may ask for a joint acceleration qdd* in the A-metric,
min |qdd - qdd*|_A, i.e. z* = L^T qdd* + L^-1 b: its solution is P_p (z* - z).

Damping near singularities: per level, G = M~ M~^T (= J A^-1 N J^T) is inverted through its
eigen-decomposition with 1/lambda replaced, for lambda below a threshold eps, by
1/(lambda + eps (1 - lambda/eps)^2): equal to 1/lambda and with the same slope at
lambda = eps (C1 switch-on), bounded by 4/(3 eps) as lambda -> 0. Above eps (every regular
configuration of cases 1-2) the inverse is exact, so the damping is off there. eps = 1e-3
(documented in gains.Gains.damping_threshold) handles case 3's start, where the tool axis is
vertical and arm_joint_1, arm_joint_5 and base_yaw are parallel.

Cost (the step runs at 500 Hz in Python; every numpy call costs ~1 us of overhead).
``solve`` keeps an orthonormal basis Z (n x d) of the null space of the levels placed so far
instead of the n x n projector P = Z Z^T while every level is regular. A level with
B = Z^T M_i^T (d x m) then needs one symmetric eigen-decomposition of K = B B^T (d x d):
its m largest eigenvalues are those of G = M~ M~^T (the other d - m are structural zeros), the
level's solution is z_i = Z U_1 f(Lambda_1) U_1^T B res (push-through of
M~^T (M~ M~^T)^+ with M~^T = Z B) and the next basis is Z U_0 (the eigenvectors of the
structural zeros). Identical to the projector recursion in exact arithmetic; a level whose
inverse is damped (or cut, eps = 0) switches to the projector form for the levels below, since
damping leaves part of its directions in play. Small solves call numpy's LAPACK gufuncs
directly (the same routines ``np.linalg`` wraps, without its per-call checks).
"""
import numpy as np

# The gufuncs behind np.linalg.{cholesky, solve, eigh}: the same LAPACK calls (bit-identical
# torques, checked) without np.linalg's per-call checks and wrapping; numpy has no public
# way to call them. Measured: 5000 controller steps on case-1 closed-loop states, same
# process, interleaved, median of 7 runs: the public np.linalg calls make the step 1.11-1.23x
# slower (e.g. 178 -> 211 us per step on a loaded machine). Falls back to the public calls
# if numpy moves them.
try:
    from numpy.linalg import _umath_linalg as _ul
    _cholesky, _lin_solve, _eigh = _ul.cholesky_lo, _ul.solve, _ul.eigh_lo
    _eigvalsh = _ul.eigvalsh_lo
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    _cholesky, _lin_solve, _eigh = np.linalg.cholesky, np.linalg.solve, np.linalg.eigh
    _eigvalsh = np.linalg.eigvalsh
# for the tasks' own small symmetric problems (tasks/singular_phase.KinematicDemotion)
sym_eigh, sym_eigvalsh = _eigh, _eigvalsh


def damped_reciprocal(lam, eps):
    """1/lambda above eps; 1/(lambda + eps (1 - lambda/eps)^2) below (C1 at eps, bounded)."""
    if eps > 0.0 and lam.min() >= eps:  # regular: the exact inverse
        return 1.0 / lam
    lam = np.maximum(lam, 0.0)  # rounding can make a PSD matrix's eigenvalue slightly < 0
    if eps <= 0.0:  # undamped: the exact pseudo-inverse (rank cut at rounding level)
        keep = lam > 1e-12 * max(float(lam[-1]), 1e-300)
        return np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
    short = np.maximum(1.0 - lam / eps, 0.0)
    return 1.0 / (lam + eps * short * short)


def _small_level(B, res, d, eps):
    """Closed form of a regular level with d <= 2 free directions and m >= d rows:
    (y, smallest eigenvalue of K = B B^T) with y = K^-1 B res, or None when K has an
    eigenvalue below eps (then the general path damps it)."""
    g = (B @ res).tolist()
    K = (B @ B.T).tolist()
    if d == 1:
        kappa = K[0][0]
        if not kappa >= eps > 0.0:
            return None
        return [g[0] / kappa], kappa
    (a, c), (_, e) = K
    det = a * e - c * c
    mean = 0.5 * (a + e)
    half = 0.5 * (a - e)
    lam_max = mean + (half * half + c * c) ** 0.5
    lam_min = det / lam_max if lam_max > 0.0 else 0.0
    if not lam_min >= eps > 0.0:
        return None
    g0, g1 = g                                      # K^-1 g by the 2x2 adjugate
    return [(e * g0 - c * g1) / det, (a * g1 - c * g0) / det], lam_min


class HierarchicalInverseDynamics:
    """Eq. 16 in whitened coordinates for one tick; see the module docstring.

    Usage per tick:  Mts = hid.factor(A, b, J_1.T, J_2.T, ...)   (L^-1 J_i^T blocks, n x m_i)
                     r_i = u_i - hid.drift(Mt_i, Jdot_qd_i)
                     tau = hid.solve([(Mt_1, r_1), (Mt_2, r_2)], z_star=hid.posture(qdd*))
    After solve: ``min_eigenvalue[i]`` and ``damped[i]`` describe each level.
    """

    def __init__(self, nv, damping_threshold=1e-3):
        if not damping_threshold >= 0.0:
            raise ValueError(f'damping_threshold must be >= 0, got {damping_threshold!r}')
        self.nv = int(nv)
        self.eps = float(damping_threshold)
        self.L = np.eye(self.nv)
        self.Lb = np.zeros(self.nv)  # L^-1 b
        self.min_eigenvalue = []
        self.damped = []
        self.z = np.zeros(self.nv)   # whitened solution of the last solve (tau = L z)
        self._eye = np.eye(self.nv)

    def factor(self, A, b, *jacobian_transposes):
        """Cholesky of A and one solve L^-1 [b, J_1^T, ...]; returns the whitened blocks."""
        L = _cholesky(A)
        if not L[-1, -1] > 0.0:       # the gufunc returns NaN where np.linalg raises
            L = np.linalg.cholesky(A)  # LinAlgError (A not positive definite) or NaN input
        self.L = L
        blocks = (b[:, None],) + jacobian_transposes
        X = _lin_solve(L, np.concatenate(blocks, axis=1))
        self.Lb = X[:, 0]
        out, k = [], 1
        for Jt in jacobian_transposes:
            out.append(X[:, k:k + Jt.shape[1]])
            k += Jt.shape[1]
        return out

    def whiten(self, Jt):
        """L^-1 J^T for a Jacobian not given to factor() (same factor, one more solve)."""
        return np.linalg.solve(self.L, Jt)

    def drift(self, Mt, Jdot_qd):
        """mu = J' qd - J A^-1 b = J' qd - M (L^-1 b)   (eq. 14)."""
        return Jdot_qd - self.Lb @ Mt

    def achieved(self, Mt, z, mu):
        """Task acceleration the controller's model predicts for tau = L z: M z + mu."""
        return z @ Mt + mu

    def posture(self, qdd_star):
        """z* for a lowest level min |qdd - qdd*|_A: z* = L^T qdd* + L^-1 b."""
        return qdd_star @ self.L + self.Lb

    def solve(self, levels, z_star=None):
        """tau = L z for levels [(Mt_i, r_i), ...] in priority order (eq. 16 / 21-22)."""
        levels = [lv for lv in levels if lv[0].shape[1]]
        eps = self.eps
        z = None
        Z = None       # orthonormal null-space basis of the placed levels; None = identity
        mins, damped = [], []
        last = len(levels) - 1
        for i, (Mt, r) in enumerate(levels):
            m = Mt.shape[1]
            if Z is None:
                B, res, d = Mt, r, self.nv            # first level: nothing placed
            else:
                d = Z.shape[1]
                if d == 0:                            # no freedom left for this level
                    mins.append(0.0)
                    damped.append(0.0 < eps)
                    continue
                B = Z.T @ Mt                          # (d x m)
                res = r - z @ Mt                      # r_i - M_i z
                if d <= 2 and m >= d:                 # e.g. the posture level below the pose
                    small = _small_level(B, res, d, eps)
                    if small is not None:
                        y, lam = small
                        z = z + Z @ y
                        mins.append(lam if d == m else 0.0)
                        damped.append(mins[-1] < eps)
                        Z = Z[:, :0]                  # d <= m: no freedom left
                        continue
            k = min(d, m)
            lam, U = _eigh(B @ B.T)                   # K = B B^T, ascending
            top = lam[d - k:]                         # = eigenvalues of G (+ m - k zeros)
            lam_top = float(top[0])
            lam0 = lam_top if k == m else 0.0
            regular = lam_top >= eps > 0.0
            inv = 1.0 / top if regular else damped_reciprocal(top, eps)
            U1 = U[:, d - k:]
            y = U1 @ (inv * ((B @ res) @ U1))         # f(K) B res in the basis
            dz = y if Z is None else Z @ y
            z = dz if z is None else z + dz
            mins.append(lam0)
            damped.append(lam0 < eps)
            if i == last and z_star is None:          # the last level needs no basis
                break
            if regular:
                U0 = U[:, :d - k]
                Z = U0 if Z is None else Z @ U0
            else:  # damped: part of its directions stay free -> projector form below
                inner = np.eye(d) - (U1 * (top * inv)) @ U1.T
                P = inner if Z is None else Z @ inner @ Z.T
                return self._solve_projected(levels[i + 1:], z, P, z_star, mins, damped)
        return self._finish(z, Z, z_star, mins, damped)

    def _finish(self, z, Z, z_star, mins, damped):
        """The A-metric posture z* in the remaining null space (basis Z; None = identity)."""
        if z is None:
            z = np.zeros(self.nv)
        if z_star is not None:
            if Z is None:
                z = z_star.copy()
            elif Z.shape[1]:
                z = z + Z @ ((z_star - z) @ Z)
        self.min_eigenvalue, self.damped = mins, damped
        self.z = z
        return self.L @ z

    def _solve_projected(self, levels, z, P, z_star, mins, damped):
        """The projector recursion of the module docstring for the remaining levels."""
        last = len(levels) - 1
        for i, (Mt, r) in enumerate(levels):
            Mtp = P @ Mt                              # (M_i P_{i-1})^T
            res = r - z @ Mt                          # r_i - M_i z
            lam, U = _eigh(Mtp.T @ Mtp)               # G = J A^-1 N J^T, ascending
            lam0 = float(lam[0])
            inv = 1.0 / lam if lam0 >= self.eps > 0.0 else damped_reciprocal(lam, self.eps)
            W = Mtp @ U                               # (n x m)
            Ws = W * inv
            z = z + Ws @ (res @ U)                    # z_i = M~^+ res
            if i < last or z_star is not None:        # the last level needs no projector
                P = P - Ws @ W.T
            mins.append(lam0)
            damped.append(lam0 < self.eps)
        if z_star is not None:
            z = z + P @ (z_star - z)
        self.min_eigenvalue, self.damped = mins, damped
        self.z = z
        return self.L @ z


def solve_hierarchy(A, b, tasks, qdd_posture=None, damping_threshold=1e-3):
    """Convenience form: tasks = [(J_i, Jdot_qd_i, u_i), ...] -> (tau, solver).

    Returns tau of eq. 16/21-22 (plus the optional A-metric posture level) and the solver
    (for its diagnostics).
    """
    hid = HierarchicalInverseDynamics(A.shape[0], damping_threshold)
    Mts = hid.factor(A, b, *[J.T for J, _, _ in tasks])
    levels = [(Mt, u - hid.drift(Mt, Jdq)) for Mt, (_, Jdq, u) in zip(Mts, tasks)]
    z_star = None if qdd_posture is None else hid.posture(qdd_posture)
    return hid.solve(levels, z_star), hid
