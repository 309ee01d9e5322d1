"""The robust predefined-time law of Theorem 1 (eq. 5-6) and the PD-like baseline.

For each task coordinate k (all m coordinates at once, numpy arrays):

    e1^d = h1 e1i + h2 e2i,   e2^d = h1' e1i + h2' e2i                       (Theorem 1)
    s    = k_fr (e1 - e1^d) + (e2 - e2^d)                                     (eq. 6)
    u    = h1'' e1i + h2'' e2i - k_fr (e2 - e2^d) - k1 |s|^(1/2) sign(s) + v  (eq. 6)
    v'   = -k2 sign(s)                                                        (eq. 6)

so that on the perturbed double integrator e1' = e2, e2' = u + rho (eq. 1) the sliding
variable obeys eq. 9 and, once s = s' = 0, eps1' = -k_fr eps1 (eq. 5, 7).

Discretisation: u is held over each control period and v is integrated by explicit Euler
over the period that actually elapsed, with the sign that was held during it:
v_k = v_{k-1} - (t_k - t_{k-1}) k2 sign(s_{k-1}); then u_k uses v_k and s_k. (For a constant
period this is v_{k+1} = v_k - dt k2 sign(s_k); u_k depends only on measurements up to t_k.)
v is reset to zero when a new TBG window starts: at t_i the references equal the measured
errors, s(t_i) = 0, and the integrator starts estimating -rho afresh for the new motion.
"""
import numpy as np

from ptc_controller.core import fast_tasks

_NO_H = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _per_coordinate(value, m, name):
    arr = np.broadcast_to(np.asarray(value, dtype=float), (m,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(f'super-twisting gain {name} must be finite and >= 0, got {value!r}')
    return arr


class SuperTwisting:
    """Eq. 6 for m decoupled coordinates; gains scalar or per coordinate (shape (m,)).

    Anti-windup (beyond the paper): ``back_calculate(deficit)`` stores d = u - u_achieved,
    the part of the last u that the inverse dynamics could not realise (near a singularity
    where the inverse is damped, or against an active joint limit); the next advance then
    integrates v' = -k2 sign(s) - d / T_aw (Astrom's back-calculation, T_aw = ``t_aw``).
    d is computed with the controller's own model, so it is exactly 0 whenever the hierarchy
    realises u -- model error and disturbances do not enter it and eq. 6 is unchanged there.
    Bounded (``bounded``, the goal-aware reach's; the paper's reach keeps the unbounded one,
    test_goal_default_unchanged.py): the back-calculation moves v toward zero and stops
    there; it never moves v away from zero. Why: unbounded, a long phase in which u is not realised
    (a rated-speed row holding a joint the pose level needs, the pose level near-singular)
    made v absorb the whole -k1 |s|^1/2 sign(s) term, and after the phase the wound v
    cancelled the correction: sweep problem 12 at t_s = 2 s (seed 0, nominal) had v = -18
    on e_Qz when the row released, e_Q(t_f) = 0.15 and it settled 2.2 s after t_f while v
    unwound at k2 = 6 per second.
    """

    def __init__(self, m, k_fr, k1, k2, t_aw=0.0, bounded=False):
        self.m = int(m)
        # gains and state as rows of one buffer (fast_tasks.track_stc's layout: k_fr, k1, k2,
        # v, s, u, sign, deficit, bounded); the attributes are views of its rows
        self._state = st = np.zeros((9, self.m))
        st[8] = 1.0 if bounded else 0.0             # the bounded back-calculation, per row
        st[0] = _per_coordinate(k_fr, self.m, 'k_fr')
        st[1] = _per_coordinate(k1, self.m, 'k1')
        st[2] = _per_coordinate(k2, self.m, 'k2')
        self.k_fr, self.k1, self.k2, self.v, self.s, self.u = st[:6]
        self._sign = st[6]               # sign(s) held since the previous update
        self._tmp = np.zeros(self.m)
        if not (t_aw >= 0.0):
            raise ValueError(f'anti-windup time constant must be >= 0, got {t_aw!r}')
        self._aw_rate = 0.0 if t_aw == 0.0 else 1.0 / float(t_aw)  # 0 = no anti-windup
        self._deficit = st[7]

    def back_calculate(self, deficit):
        """Remember u - u_achieved of this tick for the next integrator advance."""
        self._deficit[:] = deficit

    def reset(self):
        """New window: the integrator restarts from zero (see module docstring)."""
        self.v.fill(0.0)
        self._sign.fill(0.0)
        self._deficit.fill(0.0)

    def update_refs(self, e1, e2, refs, dt):
        """``update`` with refs = [e^d; e^d'; e^d''] (3 x m) by one fast_tasks.track_stc call
        (the controller's fast path; ``update`` is the reference)."""
        fast_tasks.track_stc(e1, e2, refs, refs[:2], _NO_H, False, dt, self._aw_rate,
                             self._state)
        return self.u

    def update(self, e1, e2, e1d, e2d, ff, dt):
        """One control tick, dt after the previous one: advance v, return u (eq. 6).

        e1, e2: task error and rate; e1d, e2d: TBG references; ff = h1'' e1i + h2'' e2i.
        After the call ``v`` and ``s`` hold the values used in u. The returned array is owned
        by this object (overwritten by the next call).
        """
        s, u, sg, tmp = self.s, self.u, self._sign, self._tmp
        bounded = self._state[8] != 0.0
        if self._aw_rate and bounded.any():           # bounded back-calculation: toward
            v0 = self.v - dt * self.k2 * sg           # zero, never past it
            v1 = v0 - dt * self._aw_rate * self._deficit
            v1[v1 * v0 < 0.0] = 0.0
            away = np.abs(v1) > np.abs(v0)
            v1[away] = v0[away]
        sg *= self.k2
        if self._aw_rate:
            sg += self._aw_rate * self._deficit       # back-calculation (anti-windup)
        sg *= dt
        self.v -= sg                                  # v_k = v_{k-1} - dt k2 sign(s_{k-1})
        if self._aw_rate and bounded.any():
            self.v[bounded] = v1[bounded]
        np.subtract(e2, e2d, out=tmp)                 # e2 - e2^d
        np.subtract(e1, e1d, out=s)
        s *= self.k_fr
        s += tmp                                      # s = k_fr (e1 - e1^d) + e2 - e2^d
        np.multiply(self.k_fr, tmp, out=u)
        np.subtract(ff, u, out=u)                     # ff - k_fr (e2 - e2^d)
        np.sign(s, out=sg)
        np.abs(s, out=tmp)
        np.sqrt(tmp, out=tmp)
        tmp *= sg
        tmp *= self.k1
        u -= tmp                                      # - k1 |s|^1/2 sign(s)
        u += self.v                                   # + v_k
        return u


class PDLike:
    """The paper's PD-like comparison law, u = -K_p e - K_d e' per coordinate.

    It shares the interface of SuperTwisting so the controller can swap them; the TBG
    references are ignored (the baseline regulates the error to zero exponentially).
    """

    def __init__(self, m, kp, kd):
        self.m = int(m)
        self.kp = _per_coordinate(kp, self.m, 'pd_kp')
        self.kd = _per_coordinate(kd, self.m, 'pd_kd')
        self.v = np.zeros(self.m)  # no integrator; kept for uniform diagnostics
        self.s = np.zeros(self.m)
        self.u = np.zeros(self.m)
        self._tmp = np.zeros(self.m)

    def reset(self):
        pass

    def back_calculate(self, deficit):
        pass  # no integrator, nothing to wind up

    def update(self, e1, e2, e1d, e2d, ff, dt):
        np.multiply(self.kp, e1, out=self.u)
        np.multiply(self.kd, e2, out=self._tmp)
        self.u += self._tmp
        np.negative(self.u, out=self.u)
        # report the same surface as eq. 6 would, with k_fr = K_p / K_d, for plotting only
        np.divide(self.u, -np.maximum(self.kd, 1e-12), out=self.s)
        return self.u


def pd_law(e, e_dot, kp, kd):
    """u = -K_p e - K_d e' (the PD-like law), functional form."""
    return -np.asarray(kp) * e - np.asarray(kd) * e_dot
