"""Time base generators (TBG), eq. 2-4 of the paper.

Two polynomials h1, h2 on the window [t_i, t_f] (t_s = t_f - t_i) with the boundary
conditions of eq. 3,

    h1(t_i) = 1, h1'(t_i) = 0, h1''(t_i) = 0,   h1 = h1' = h1'' = 0 at t_f,
    h2(t_i) = 0, h2'(t_i) = 1, h2''(t_i) = 0,   h2 = h2' = h2'' = 0 at t_f,

(the second-derivative rows come from the 3x2 blocks [I; 0] of eq. 4), and h1 = h2 = 0
outside the window (eq. 2).

Eq. 4 written in absolute time t (g(t) = [t^r ... t 1]) is badly conditioned when the goal
arrives late (t_i = 500 s makes G(t_i) contain 500^5), so the polynomials are solved once in
the normalised local time x = (t - t_i) / t_s in [0, 1] and scaled:

    h1(t) = p1(x),            h1' = p1'(x) / t_s,   h1'' = p1''(x) / t_s^2
    h2(t) = t_s p2(x),        h2' = p2'(x),         h2'' = p2''(x) / t_s

For r = 5 the six conditions fix the six coefficients (closed form):
    p1 = 1 - 10 x^3 + 15 x^4 - 6 x^5,      p2 = x - 6 x^3 + 8 x^4 - 3 x^5.
For r > 5 (Becerra et al. 2017 allow it) the extra freedom is used by the convex
equality-constrained QP

    minimise  integral_0^1 (p^(k)(x))^2 dx   (k = 3, ``criterion='jerk'``, the default;
                                              k = 2, ``criterion='acceleration'``)
    subject to the six conditions of eq. 3,

solved exactly through its KKT system. For r = 5 the feasible set is a single point, so the
KKT solution reproduces the closed form (tested). The least-jerk profile of any r IS the
quintic (its Euler-Lagrange equation p^(6) = 0 makes it one), so r > 5 with 'jerk' changes
nothing; the least-acceleration profile of r = 7 (closed form, tested against the KKT),

    p1 = 1 - 21 x^3 + 70 x^4 - 105 x^5 + 77 x^6 - 22 x^7,
    p2 = x - 13 x^3 + 40 x^4 - 57 x^5 + 40 x^6 - 11 x^7,

is flatter: max |p1'| = 49/32 = 1.531 (the quintic's 15/8 = 1.875: 18 % less) for max |p1''|
6.20 (5.77: 7 % more). The goal-aware reach's joint path uses it (tasks/joint_path.py
``PATH_TBG``): a joint carried over a distance d within t_s at the rated speed needs
t_s >= 1.531 d / v_max instead of 1.875 d / v_max.
"""
from functools import lru_cache

import numpy as np

N_CONDITIONS = 6  # value, first and second derivative at both ends of the window
CRITERIA = {'jerk': 3, 'acceleration': 2}   # the derivative whose squared integral r > 5
#                                            minimises (module docstring)


def _basis_rows(x, r):
    """Rows [x^k], [k x^(k-1)], [k(k-1) x^(k-2)] for k = 0..r (ascending powers)."""
    k = np.arange(r + 1, dtype=float)
    g0 = x ** k
    g1 = k * x ** np.maximum(k - 1, 0)  # k = 0 row is 0 * x^0 = 0
    g2 = k * (k - 1) * x ** np.maximum(k - 2, 0)
    return np.vstack((g0, g1, g2))


def _constraints(r):
    """Eq. 3 (with eq. 4's second-derivative rows) in normalised time: C c = d."""
    C = np.vstack((_basis_rows(0.0, r), _basis_rows(1.0, r)))
    d = np.zeros((N_CONDITIONS, 2))
    d[0, 0] = 1.0  # p1(0) = 1
    d[1, 1] = 1.0  # p2'(0) = 1
    return C, d


def _gram(r, order=3):
    """Q with c^T Q c = integral_0^1 (p^(order))^2 dx for p = sum c_k x^k."""
    k = np.arange(r + 1, dtype=float)
    a = np.ones(r + 1)
    for i in range(order):      # x^k -> a_k x^(k - order); zero for k < order
        a *= k - i
    Q = np.zeros((r + 1, r + 1))
    hi = np.arange(order, r + 1)
    if hi.size:
        jj, kk = np.meshgrid(hi, hi, indexing='ij')
        Q[order:, order:] = np.outer(a[order:], a[order:]) / (jj + kk - 2 * order + 1)
    return Q


def kkt_coefficients(r, criterion='jerk'):
    """Coefficients (2, r+1), ascending powers, least ``criterion`` (CRITERIA), by the KKT
    system of the QP."""
    C, d = _constraints(r)
    Q = _gram(r, CRITERIA[criterion])
    n = r + 1
    K = np.zeros((n + N_CONDITIONS, n + N_CONDITIONS))
    K[:n, :n] = 2.0 * Q
    K[:n, n:] = C.T
    K[n:, :n] = C
    rhs = np.vstack((np.zeros((n, 2)), d))
    sol = np.linalg.solve(K, rhs)
    return np.ascontiguousarray(sol[:n].T)


def closed_form_coefficients():
    """r = 5: the unique solution of eq. 4, ascending powers x^0..x^5."""
    return np.array([[1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
                     [0.0, 1.0, 0.0, -6.0, 8.0, -3.0]])


def least_acceleration_7():
    """r = 7, criterion 'acceleration': the closed form of the module docstring."""
    return np.array([[1.0, 0.0, 0.0, -21.0, 70.0, -105.0, 77.0, -22.0],
                     [0.0, 1.0, 0.0, -13.0, 40.0, -57.0, 40.0, -11.0]])


@lru_cache(maxsize=32)
def normalized_coefficients(r=5, criterion='jerk'):
    """Cached (2, r+1) coefficients of p1, p2 in x = tau / t_s (read-only array)."""
    if int(r) != r or r < 5:
        raise ValueError(f'TBG degree r must be an integer >= 5 (eq. 2), got {r!r}')
    if r > 15:
        raise ValueError(f'TBG degree r = {r} is too high for the monomial basis (use <= 15)')
    if criterion not in CRITERIA:
        raise ValueError(f'TBG criterion must be one of {tuple(CRITERIA)}, got {criterion!r}')
    if r == 5:
        c = closed_form_coefficients()
    elif (r, criterion) == (7, 'acceleration'):
        c = least_acceleration_7()
    else:
        c = kkt_coefficients(int(r), criterion)
    c.setflags(write=False)
    return c


@lru_cache(maxsize=32)
def rate_peak(r=5, criterion='jerk'):
    """max over x of |p1'(x)| (15/8 for r = 5): a joint carried by h1 over a distance d
    peaks at rate_peak d / t_s (goal_ik's speed box, feasibility's closed form). Sampled on
    10^4 + 1 points (the peak of a symmetric profile is at x = 1/2, on the grid)."""
    c = normalized_coefficients(r, criterion)[0]
    x = np.linspace(0.0, 1.0, 10001)
    return float(np.abs(np.polynomial.polynomial.polyval(x, c[1:] * np.arange(1, r + 1))).max())


H1_RATE_PEAK = rate_peak(5)      # the paper's r = 5 profile: 1.875


class TimeBaseGenerator:
    """h1, h2 and their first two derivatives on one window [t_i, t_i + t_s] (eq. 2-4).

    ``evaluate(t)`` accepts a scalar or an array of times and returns (h, hd, hdd), each of
    shape t.shape + (2,) with [..., 0] = h1 and [..., 1] = h2; everything is zero outside the
    window (eq. 2). At t = t_f all three vanish, so the profile is continuous there.
    """

    def __init__(self, t_s, r=5, t_i=0.0, criterion='jerk'):
        self.r = int(r)
        c = normalized_coefficients(self.r, criterion)
        self._la7 = (self.r, criterion) == (7, 'acceleration')
        powers = np.arange(self.r + 1)
        # derivative coefficients in x, so one Horner-free power evaluation serves all three
        self._c0 = c
        self._c1 = (c * powers)[:, 1:]
        self._c2 = (c * powers * (powers - 1))[:, 2:]
        # evaluate_scalar's Horner coefficients (highest power first) as Python floats
        self._horner = tuple(tuple(float(v) for v in row[::-1]) for row in (
            c[0], c[1], self._c1[0], self._c1[1], self._c2[0], self._c2[1]))
        self._set_duration(t_s)
        self.restart(t_i)

    def _set_duration(self, t_s):
        if not np.isfinite(t_s) or t_s <= 0.0:
            raise ValueError(f'TBG settling time t_s must be > 0, got {t_s!r}')
        self.t_s = ts = float(t_s)
        # scale factors turning p-derivatives in x into h-derivatives in t (see module doc)
        self._s0 = np.array([1.0, ts])
        self._s1 = np.array([1.0 / ts, 1.0])
        self._s2 = np.array([1.0 / ts ** 2, 1.0 / ts])

    def restart(self, t_i, t_s=None):
        """Start a new window at t_i (any absolute time: only t - t_i is ever used), of
        length ``t_s`` if given (it stays for the next windows), else the current one."""
        if t_s is not None and float(t_s) != self.t_s:
            self._set_duration(t_s)
        self.t_i = float(t_i)
        self.t_f = self.t_i + self.t_s

    def active(self, t):
        return self.t_i <= t <= self.t_f

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        x = (t - self.t_i) / self.t_s
        inside = (x >= 0.0) & (x <= 1.0)
        xc = np.clip(x, 0.0, 1.0)[..., None]
        pw = xc ** np.arange(self.r + 1)  # (..., r+1)
        h = (pw @ self._c0.T) * self._s0
        hd = (pw[..., :-1] @ self._c1.T) * self._s1
        hdd = (pw[..., :-2] @ self._c2.T) * self._s2
        mask = inside[..., None]
        return h * mask, hd * mask, hdd * mask

    def evaluate_scalar(self, t):
        """Fast path for the control loop: floats (h1, h2, h1', h2', h1'', h2'')."""
        x = (t - self.t_i) / self.t_s
        if x < 0.0 or x > 1.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if self.r == 5:  # closed form, no array overhead
            x2 = x * x
            x3 = x2 * x
            ts = self.t_s
            h1 = 1.0 - 10.0 * x3 + 15.0 * x3 * x - 6.0 * x3 * x2
            h2 = ts * (x - 6.0 * x3 + 8.0 * x3 * x - 3.0 * x3 * x2)
            h1d = (-30.0 * x2 + 60.0 * x3 - 30.0 * x2 * x2) / ts
            h2d = 1.0 - 18.0 * x2 + 32.0 * x3 - 15.0 * x2 * x2
            h1dd = (-60.0 * x + 180.0 * x2 - 120.0 * x3) / ts ** 2
            h2dd = (-36.0 * x + 96.0 * x2 - 60.0 * x3) / ts
            return h1, h2, h1d, h2d, h1dd, h2dd
        if self._la7:  # r = 7, least acceleration: closed form (the joint path's, per tick)
            x2 = x * x
            x3 = x2 * x
            x4, x5 = x2 * x2, x3 * x2
            ts = self.t_s
            h1 = 1.0 - 21.0 * x3 + 70.0 * x4 - 105.0 * x5 + 77.0 * x3 * x3 - 22.0 * x4 * x3
            h2 = ts * (x - 13.0 * x3 + 40.0 * x4 - 57.0 * x5 + 40.0 * x3 * x3 - 11.0 * x4 * x3)
            h1d = (-63.0 * x2 + 280.0 * x3 - 525.0 * x4 + 462.0 * x5 - 154.0 * x3 * x3) / ts
            h2d = 1.0 - 39.0 * x2 + 160.0 * x3 - 285.0 * x4 + 240.0 * x5 - 77.0 * x3 * x3
            h1dd = (-126.0 * x + 840.0 * x2 - 2100.0 * x3 + 2310.0 * x4 - 924.0 * x5) / ts ** 2
            h2dd = (-78.0 * x + 480.0 * x2 - 1140.0 * x3 + 1200.0 * x4 - 462.0 * x5) / ts
            return h1, h2, h1d, h2d, h1dd, h2dd
        p1, p2, d1, d2, a1, a2 = (_horner(c, x) for c in self._horner)
        ts = self.t_s
        return p1, ts * p2, d1 / ts, d2, a1 / ts ** 2, a2 / ts


def _horner(coefficients, x):
    """sum c_k x^k with ``coefficients`` highest power first (Python floats)."""
    out = 0.0
    for c in coefficients:
        out = out * x + c
    return out
