"""The pose level's desired acceleration u_r: TBG references (eq. 2-4, Theorem 1) and eq. 6.

``PredefinedTimeTracking`` is the ``law`` of tasks/pose.PoseTask. ``start(t_i)`` opens a TBG
window [t_i, t_i + t_s] (and restarts the STC integrator); the initial errors e_1i, e_2i are
captured from the next errors it is given (``capture``), extrapolated back to t_i when that
is later: e_1i = e(t_k) - (t_k - t_i) e'(t_k), e_2i = e'(t_k). ``stop()`` leaves no window:
the references are identically zero and eq. 6 regulates the error. Between ticks the
integrator advances by the measured period (at most MAX_DT; PERIOD_S before any).
Anti-windup (super_twisting.py): ``realised(achieved)`` hands the law u - u_achieved.

Option (issue 13, off by default): ``path`` = a tasks/joint_path.JointPathPoseReference. While
it is active the references are e^d = e(q_ref(t)) of the joint TBG path instead of Theorem 1's
h1 e_1i + h2 e_2i (a documented deviation; reason and argument in tasks/joint_path.py).
"""
import numpy as np

from ptc_controller.core import fast_tasks
from ptc_controller.core.robot import MAX_DT, PERIOD_S
from ptc_controller.core.super_twisting import PDLike, SuperTwisting
from ptc_controller.core.tbg import TimeBaseGenerator

_NO_H = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class PredefinedTimeTracking:
    """``PredefinedTimeTracking(gains, kind='stc'|'pd', m=6)``: u_r for m task coordinates;
    ``bounded``: the STC's bounded back-calculation (super_twisting.py; the goal-aware reach)."""

    def __init__(self, gains, kind='stc', m=6, bounded=False):
        self.tbg = TimeBaseGenerator(gains.t_s, r=gains.tbg_degree)
        if kind == 'stc':
            self.law = SuperTwisting(m, gains.k_fr, gains.k1, gains.k2, gains.antiwindup_time,
                                     bounded=bounded)
        else:
            self.law = PDLike(m, gains.pd_kp, gains.pd_kd)
        # [e_1i; e_2i] and the references [e^d; e^d'; e^d''] as rows of two buffers, so the
        # TBG references are one (3 x 2) @ (2 x m) product per tick
        self._initial = np.zeros((2, m))
        self.e1i, self.e2i = self._initial
        self._refs = np.zeros((3, m))
        self.e1d, self.e2d, self.ff = self._refs
        self._h = np.zeros((3, 2))                 # [[h1, h2], [h1', h2'], [h1'', h2'']]
        self._h_flat = self._h.ravel()
        self._deficit = np.zeros(m)
        self.u = np.zeros(m)
        self.window = False          # a TBG window has been started (t_i, t_f valid)
        self.capture_pending = False  # e_1i, e_2i still to be captured
        self.t_i = self.t_f = None
        self._t_prev = None
        self.path = None             # option: joint-path references (tasks/joint_path.py)
        self._carried = None         # start(carried=...): the integrator's initial value
        # the STC law's references and eq. 6 in one kernel call (fast_tasks.track_stc);
        # PTC_TASKS=reference: the numpy code of ``_desired_reference``
        self.fast = fast_tasks.fast() and isinstance(self.law, SuperTwisting)

    def start(self, t, carried=None, t_s=None):
        """New TBG window [t, t + t_s] (``t_s``: this window's length, default the last
        one's); returns t_f. Restarts the STC integrator, from zero or, with ``carried`` (a
        callable -> v (m,)), from ``carried()`` evaluated at the capture of e_1i, e_2i, i.e.
        with the new goal's errors (core/goal_switch.py)."""
        self.t_i = float(t)
        self.tbg.restart(self.t_i, t_s)
        self.t_f = self.tbg.t_f
        self.window, self.capture_pending = True, True
        self.law.reset()
        self._carried = carried
        return self.t_f

    def stop(self):
        """No window: references identically zero; the integrator restarts."""
        self.window, self.capture_pending = False, False
        self.t_i = self.t_f = None
        self._carried = None
        for arr in (self.e1i, self.e2i, self.e1d, self.e2d, self.ff):
            arr.fill(0.0)
        self.law.reset()

    def capture(self, t, e, e_dot):
        """e_1i, e_2i from the errors at time t >= t_i (first order back to t_i)."""
        lag = max(t - self.t_i, 0.0)
        np.multiply(e_dot, -lag, out=self.e1i)
        self.e1i += e                              # back to t_i (first order)
        self.e2i[:] = e_dot
        self.capture_pending = False
        if self._carried is not None:            # bumpless goal switch (goal_switch.py)
            self.law.v[:] = self._carried()
            self._carried = None

    def desired(self, t, e, e_dot):
        """u_r (eq. 6 or the PD-like law) at time t; a time before t_i evaluates the TBG at
        t_i. The returned array is owned by the law (overwritten by the next call)."""
        if self.capture_pending:
            self.capture(t, e, e_dot)
        if self.fast:
            return self._desired_fast(t, e, e_dot)
        return self._desired_reference(t, e, e_dot)

    def _desired_fast(self, t, e, e_dot):
        tbg, h = False, _NO_H
        if self.window and self.path is not None and self.path.active:
            self.path.fill_refs(max(t, self.t_i), self._refs)
        elif self.window:
            tbg, h = True, self.tbg.evaluate_scalar(max(t, self.t_i))
        dt = PERIOD_S if self._t_prev is None else min(max(t - self._t_prev, 0.0), MAX_DT)
        self._t_prev = t
        law = self.law
        fast_tasks.track_stc(e, e_dot, self._refs, self._initial, h, tbg, dt, law._aw_rate,
                             law._state)
        self.u = law.u
        return self.u

    def _desired_reference(self, t, e, e_dot):
        if self.window and self.path is not None and self.path.active:
            self.path.fill(max(t, self.t_i), self.e1d, self.e2d, self.ff)
        elif self.window:
            # [e^d; e^d'; e^d''] = [[h1, h2], [h1', h2'], [h1'', h2'']] @ [e_1i; e_2i]
            self._h_flat[:] = self.tbg.evaluate_scalar(max(t, self.t_i))
            np.matmul(self._h, self._initial, out=self._refs)
        dt = PERIOD_S if self._t_prev is None else min(max(t - self._t_prev, 0.0), MAX_DT)
        self._t_prev = t
        self.u = self.law.update(e, e_dot, self.e1d, self.e2d, self.ff, dt)
        return self.u

    def realised(self, achieved):
        """Anti-windup (back-calculation): the part of u the hierarchy could not realise."""
        np.subtract(self.u, achieved, out=self._deficit)
        self.law.back_calculate(self._deficit)
