"""A joint-space estimate of the acceleration perturbation, and its use: the model's bias of
every level corrected by it (session 12), or the rated-speed rows' targets only
(tasks/joint_speed.py; sessions 10-11); the goal-aware reach, issue 13.

The inverse dynamics commands tau = A qdd* + b with the controller's model; the robot then
achieves qdd = qdd* + rho. With a perfect model and no force rho = 0; under the Section 5
model (every inertial parameter x 0.8) rho = -0.2 qdd* - 0.2 A^-1 b (+ the force's share),
tens to hundreds of rad/s^2 on the light wrist joints. The pose task's super-twisting
integrator (eq. 6) estimates this perturbation in task space, and the joint-limit rows
have their own integral; a rated-speed row that comes on takes its joint away from the pose
level, and with it that joint's share of the estimate, while its own PI integral starts
from zero. Traced (session 10, seeded sweep problem 47, t_s = 2 s, 0.8 model + 2 sin(t) N):
arm_joint_4's row came on at 1.29 s asking -13 rad/s^2, the joint accelerated at about
+90 rad/s^2 and peaked at 3.71 rad/s (1.52 rad/s with no speed rows at all).

The estimate (a first-order disturbance observer):

    rho_hat <- rho_hat + a (qdd_meas - qdd*_prev - rho_hat),   a = dt / (T + dt),
    qdd_meas = (qd_k - qd_(k-1)) / dt,   qdd*_prev = A^-1 (tau - b) of the previous tick,

A, b the controller's model terms of that tick, tau the generalized forces of the actuator
torques it sent (after its 20 N m clamp, eq. 26: a clamped command is not a perturbation;
with the clamp's deficit counted, infeasible goals at t_s = 2 s ran faster: 2.3 -> 7.1
rad/s in one sweep reach). The
speed rows subtract rho_hat_j from their targets, so a row that is on achieves its own
target: qdd*_j = -k_v (qd_j - sign(qd_j) v_on) - k_i int(...) - rho_hat_j. rho depends on
qdd* itself (-0.2 qdd* above): the loop through the filter has gain 0.2, so it settles.
T = 10 ms (5 ticks at 500 Hz): fast against the row's double pole at -20 rad/s, slow
against the tick. A gap (dt <= 0 or > MAX_DT) skips the update; the estimate is kept across
goals (the perturbation belongs to the robot, not to the goal).

Its use (``observed_terms``, the controller's ``observer``). 'all_levels' (default since
session 12): the hierarchy solves with the model's bias corrected, b_hat = b - A rho_hat, so
tau = A qdd* + b - A rho_hat and the robot achieves qdd = qdd* + rho - rho_hat at every level
(a disturbance observer under the inverse dynamics: the joint-limit rows, the speed rows,
the pose and path levels alike; the speed rows then subtract nothing themselves). The
estimate stays unbiased: qdd*_prev = A^-1 (tau - b) of the torque sent includes -rho_hat,
so qdd_meas - qdd*_prev is rho whatever rho_hat was. The super-twisting integrator (eq. 6)
is left the residual rho - rho_hat, which varies far more slowly than rho. Measured
in-process (tools/gain_derivation.closed_loop, Table 1 case 3, model x 0.8, 2 sin(t) N, the
paper's gains k1 = 8, k2 = 6, goal-aware reach): |e_p(t_f)| 13.3 mm, |e_Q(t_f)| 0.146 with the
speed rows' use only; 0.00117 mm, 2.1e-6 with 'all_levels', peak arm speed 1.47 -> 0.41 rad/s:
the paper's gains then meet the paper's case 3, where the STC alone needed k2 > 147 on one
coordinate (README "Results"). 'speed_rows': the rows subtract rho_hat_j from their
targets, the rest of the hierarchy is the model's (sessions 10-11).

Two implementations: ``JointPerturbation`` (numpy, the reference) and
``FastJointPerturbation`` (two numba kernels, the same formulas with A^-1 by Cholesky and the
eq. 26 mapping as the kernel ``generalized``; agree to 1e-12, test/core/test_joint_perturbation.py): the numpy one
costs ~15 us per tick (mostly np.linalg.solve and the mapping), ~a fifth of the goal-aware
step, the kernels ~3.5 us (timeit, both calls, on the shared machine). ``make_estimate`` picks by PTC_TASKS (core/fast_tasks.impl).
"""
import math

import numpy as np

from ptc_controller.core import actuation, fast_tasks
from ptc_controller.core.actuation import L as WHEEL_BASE, WHEEL_RADIUS
from ptc_controller.core.fast_linalg import backward, cholesky, forward, njit
from ptc_controller.core.robot import MAX_DT

TIME_CONSTANT_S = 0.01
OBSERVER_USES = ('all_levels', 'speed_rows')     # the estimate's use (module docstring)


def observed_terms(estimate, use, t, qd, terms, speed):
    """The tick's estimate (``estimate.measure``) put to ``use``: model terms with the bias
    b - A rho_hat ('all_levels'; a new ModelTerms, ``terms`` untouched: the estimate's own
    record needs the model's b), or ``terms`` with the speed rows' ``bias`` set
    ('speed_rows')."""
    rho = estimate.measure(t, qd)
    if use == 'speed_rows':
        speed.bias[:] = rho[speed.index]
        return terms
    return terms.with_bias(terms.b - terms.A @ rho)


def make_estimate(nv, time_constant=TIME_CONSTANT_S):
    """The fast estimate when the fast task kernels are selected, else the reference."""
    cls = FastJointPerturbation if fast_tasks.fast() else JointPerturbation
    return cls(nv, time_constant)


def _check(time_constant):
    if not time_constant > 0.0:
        raise ValueError(f'perturbation filter time constant must be > 0, got '
                         f'{time_constant!r}')
    return float(time_constant)


class JointPerturbation:
    """rho_hat (module docstring) of an nv-joint robot; ``measure`` at the start of a tick,
    ``command`` once its torque is known (the reference implementation)."""

    def __init__(self, nv, time_constant=TIME_CONSTANT_S):
        self.time_constant = _check(time_constant)
        self.rho = np.zeros(nv)            # rho_hat [rad/s^2 or m/s^2 per joint]
        self._qd = np.zeros(nv)            # the previous tick's qd
        self._qdd = np.zeros(nv)           # and its commanded qdd*
        self._t = None                     # its time (None: no previous command)
        self._innovation = np.zeros(nv)

    def measure(self, t, qd):
        """Update rho_hat with the acceleration achieved since the previous command."""
        if self._t is None:
            return self.rho
        dt = t - self._t
        if not 0.0 < dt <= MAX_DT:
            self._t = None                 # a gap: start over from the next command
            return self.rho
        inn = self._innovation
        np.subtract(qd, self._qd, out=inn)
        inn /= dt                          # qdd measured over the period
        inn -= self._qdd
        inn -= self.rho
        inn *= dt / (self.time_constant + dt)
        self.rho += inn
        return self.rho

    def command(self, t, qd, A, b, yaw, tau9):
        """Remember this tick's state and commanded acceleration A^-1 (tau - b), tau the
        generalized forces of the actuator torques ``tau9`` sent at base yaw ``yaw``."""
        tau = actuation.generalized_from_actuators(yaw, tau9)
        self._qd[:] = qd
        self._qdd[:] = np.linalg.solve(A, tau - b)
        self._t = t


class FastJointPerturbation:
    """JointPerturbation's arithmetic in two kernels on one buffer: rows rho, qd_prev,
    qdd*_prev, meta = [t_prev, has_prev, T]."""

    def __init__(self, nv, time_constant=TIME_CONSTANT_S):
        self.time_constant = _check(time_constant)
        self._buf = np.zeros((3, nv))
        self.rho = self._buf[0]
        self._meta = np.array([0.0, 0.0, self.time_constant])
        self._L = np.zeros((nv, nv))

    def measure(self, t, qd):
        _measure(float(t), qd, self._buf, self._meta)
        return self.rho

    def command(self, t, qd, A, b, yaw, tau9):
        _command(float(t), qd, A, b, float(yaw), tau9, self._buf, self._meta, self._L)


@njit(cache=True)
def _measure(t, qd, buf, meta):
    """JointPerturbation.measure on FastJointPerturbation's buffers."""
    if meta[1] == 0.0:
        return
    dt = t - meta[0]
    if not (dt > 0.0 and dt <= MAX_DT):
        meta[1] = 0.0
        return
    a = dt / (meta[2] + dt)
    for j in range(qd.shape[0]):
        inn = (qd[j] - buf[1, j]) / dt - buf[2, j]
        buf[0, j] += a * (inn - buf[0, j])


@njit(cache=True)
def generalized(yaw, tau9, out):
    """actuation.generalized_from_actuators(yaw, tau9, out): eq. 26, the 8 generalized forces
    of the 9 actuator torques (the same formulas in the same order; fast_tasks.actuate is
    its converse)."""
    ir = 1.0 / WHEEL_RADIUS
    fx = (tau9[0] + tau9[1] + tau9[2] + tau9[3]) * ir
    fy = (-tau9[0] + tau9[1] + tau9[2] - tau9[3]) * ir
    c, s = math.cos(yaw), math.sin(yaw)
    out[0] = c * fx - s * fy
    out[1] = s * fx + c * fy
    out[2] = WHEEL_BASE * (-tau9[0] + tau9[1] - tau9[2] + tau9[3]) * ir
    for j in range(5):
        out[3 + j] = tau9[4 + j]


@njit(cache=True)
def _command(t, qd, A, b, yaw, tau9, buf, meta, L):
    """JointPerturbation.command: eq. 26 (``generalized``), then A^-1 (tau - b) by
    Cholesky; an A that is not positive definite drops the record."""
    n = qd.shape[0]
    x = buf[2]
    generalized(yaw, tau9, x)
    for j in range(n):
        x[j] -= b[j]
    if not cholesky(A, L):
        meta[1] = 0.0
        return
    X = buf[2:3].T                         # x as a column (n x 1 view)
    forward(L, X)                          # L y = x
    backward(L, X)                         # L^T qdd = y
    for j in range(n):
        buf[1, j] = qd[j]
    meta[0] = t
    meta[1] = 1.0


def warm_up():
    """Compile or load both kernels for the controller's argument types (its model's own
    arrays); fast_hierarchy.warm_up calls it."""
    from ptc_controller.core.model import RobotModel      # deferred: loads the URDF
    model = RobotModel()
    q = np.zeros(model.nv)
    terms = model.compute(q, q)
    est = FastJointPerturbation(model.nv)
    est.command(0.0, q, terms.A, terms.b, q[2], np.zeros(9))
    est.measure(0.002, q)
