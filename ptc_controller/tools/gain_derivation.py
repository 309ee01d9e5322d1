"""Super-twisting gains from measured disturbance bounds, self-consistently (``ptc gains``:
``gain_cli``).

The closed loop of one task coordinate (paper eq. 1, 6, 9, 19, 23)
--------------------------------------------------------------------
With the controller's model Ã = c A, b̃ = c b (the paper's case 3 scales *every* inertial
parameter by c = 0.8), whatever torque tau the hierarchy computes, the plant's task
acceleration is

    e'' = c a + rho0,    a = J q''_model + J' q'  (the acceleration the controller's own model
                         predicts for tau: ``hierarchy.achieved``; a = u where the hierarchy
                         realises u),     rho0 = (1 - c) mu + J A^-1 J^T f  (exogenous),

because q''_true = A^-1 (tau - b + J^T f) = c q''_model - (1 - c) A^-1 b + A^-1 J^T f. This is the
multiplicative term of the paper's eq. 23: a control coefficient b = c on u (uniform scaling
makes it a scalar, constant, the same for every task coordinate and every level). Measuring
"rho = e'' - u" as if b were 1 puts -(1 - c) u into rho: it grows with the gains, so gains
derived from it are never covered by the bounds measured with them (the problem of the first
version of this module).

Write u = ff - k_fr eps2 + w with w = -k1 |s|^1/2 sign(s) + v the super-twisting part and
ff = h1'' e1i + h2'' e2i (eq. 6). Where the hierarchy realises u (a = u), the sliding variable
s = k_fr eps1 + eps2 obeys

    s' = b w + psi,     psi = rho0 - (1 - b) (ff - k_fr eps2),                        (P)

psi being everything that does not scale with the super-twisting gains (the exogenous part, the
TBG feed-forward and the tracking error). With x2 = b (v + psi / b), (P) is exactly the
super-twisting system of eq. 9 with gains (b k1, b k2) and perturbation derivative psi'. For a
constant b in [b_min, 1] and |psi'| <= M, Moreno & Osorio (2012, "Strict Lyapunov functions
for the super-twisting algorithm", IEEE TAC 57(4):1035-1040; first channel unperturbed,
delta1 = 0, delta2 = M) give finite-time convergence of s = s' = 0 if

    b k2 > 3 M + 2 M^2 / (b k1)^2   for every b in [b_min, 1]
    <=>  k2 > (3 M + 2 M^2 / (b_min k1)^2) / b_min                                   (C)

(the right-hand side decreases in b: b_min is the worst case). The bound L on |psi| does not
enter (C); as a separate, labelled heuristic of ours the integrator must be able to build
|v| = L / b_min within a quarter of the window: k2 >= 4 L / (b_min t_s). k1 is left free by
(C): Levant's k1 = 1.5 sqrt(M) scale on the effective gain, k1 = 1.5 sqrt(M) / b_min, never
below the base set's k1. Then k2 = margin * max((C), heuristic), per task coordinate.

b_min. For a model whose inertial parameters are c times the real ones, b = c exactly (above),
so b_min = min(c, 1) (``--b-min`` overrides it, e.g. for a non-uniform model error). The
derivation also *identifies* b from the run, as a check: over the regular interval, the
high-pass parts (minus a 51-sample moving average) of s' and of the realised super-twisting
part a - ff + k_fr eps2 are regressed per coordinate (the chattering of w is what excites it;
psi is slow); b_hat and the fit's R^2 are reported. The sampled eps2 echoes the chattering of
w one period later, so b_hat is biased low by about (1 - b) k_fr b dt / 2 (0.005 here;
reproduced on an exact double integrator in test_gains.py).

Measuring psi (``measure_disturbance``). Along an in-process closed loop, per control period k
(u_k held): e''_k = (e'_{k+1} - e'_k) / dt, psi_k = e''_k - b a_k + (1 - b)(k_fr eps2_k - ff_k).
psi' is the plain finite difference of psi (``smooth`` > 1 first applies a centred moving
average; the default 1 uses none: over the regular interval the raw psi is clean, measured
1-10 % above an 11-sample average, so the bounds need no filter to defend). The bounds are
taken over the *regular interval*: the periods where (P) is the closed loop, i.e.
the pose level is not damped (not near-singular), the hierarchy realises u (deficit u - a
below 1e-6) and no actuator torque is clamped. Outside it (case 3's singular start, where the
damped inverse cannot realise u, or torque saturation) eq. 9 does not hold for any gains: no
gain condition can cover it, the theorem gives finite-time convergence from the state in which
the regular interval begins. The bounds over the whole run are reported beside them.

Self-consistency (fixed point, ``derive_from_run``). Run with the base gains, measure (L, M),
derive; re-run with the derived gains, re-measure; accept when the gains satisfy (C) *with the
margin* for the bounds measured in the run made with those very gains (``bounds_covered``);
otherwise take the element-wise maximum of all bounds measured so far and derive again. With
the decomposition (P) psi hardly depends on the gains and one round suffices (measured; the
iterations are written to the gain set's provenance).
"""
import math

import numpy as np

from ptc_controller.core import cases
from ptc_controller.core import gains as params
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.model import RobotModel
from ptc_controller.core.robot import PERIOD_S
from ptc_controller.tools import closed_loop as loop

TASK_COORDS = ('x', 'y', 'z', 'qx', 'qy', 'qz')
CONDITION = ('Moreno & Osorio 2012 (IEEE TAC 57(4)) for s\' = b w + psi, b in [b_min, 1] '
             'constant, delta1 = 0, delta2 = M = max|psi\'|: k2 > (3 M + 2 M^2 / (b_min k1)^2) '
             '/ b_min; plus (heuristic, ours) k2 >= 4 L / (b_min t_s)')
K1_RULE = 'max(1.5 sqrt(M) / b_min, base k1)'
DEFICIT_TOL = 1e-6      # |u - a| below this: the hierarchy realises u
IDENT_SMOOTH = 51       # high-pass window of the b identification
DEFAULT_SMOOTH = 1      # no filter: the regular-interval bounds do not need one


def moreno_osorio_k2_min(k1, M, delta1=0.0):
    """Right-hand side of the Moreno-Osorio condition on k2 for x1' = -k1 phi1 + x2 + rho1,
    x2' = -k2 sign(x1) + rho2, |rho1| <= delta1 |x1|^1/2, |rho2| <= M (needs k1 > 2 delta1)."""
    k1 = np.asarray(k1, float)
    M = np.asarray(M, float)
    if np.any(k1 <= 2.0 * delta1):
        raise ValueError('Moreno-Osorio condition needs k1 > 2 delta1')
    return k1 * (5 * delta1 * k1 + 6 * M + 4 * (delta1 + M / k1) ** 2) / (2 * (k1 - 2 * delta1))


def _check_b_min(b_min):
    b_min = float(b_min)
    if not 0.0 < b_min <= 1.0:
        raise ValueError(f'b_min must be in (0, 1], got {b_min!r}')
    return b_min


def k2_lower_bound(k1, M, b_min=1.0):
    """(C): the k2 every b in [b_min, 1] needs, (3 M + 2 M^2 / (b_min k1)^2) / b_min."""
    b_min = _check_b_min(b_min)
    return moreno_osorio_k2_min(b_min * np.asarray(k1, float), M) / b_min


def heuristic_k2(L, t_s, b_min=1.0):
    """Ours: the integrator reaches |v| = L / b_min within t_s / 4."""
    return 4.0 * np.asarray(L, float) / (_check_b_min(b_min) * t_s)


def satisfies(k1, k2, M, L=0.0, t_s=None, b_min=1.0, margin=1.0):
    """True per coordinate where (k1, k2) meet (C) strictly, with ``margin`` (k2 >= margin
    times the bound), and the L heuristic if t_s is given."""
    k2 = np.asarray(k2, float)
    rhs = k2_lower_bound(k1, M, b_min)
    if t_s is not None:
        rhs = np.maximum(rhs, heuristic_k2(L, t_s, b_min))
    tight = 1.0 - 1e-6      # the gain files round to 6 decimals
    return (k2 > k2_lower_bound(k1, M, b_min)) & (k2 >= margin * rhs * tight) & \
        (k2 >= rhs * tight)


def achieved_margin(k1, k2, M, L=0.0, t_s=4.0, b_min=1.0):
    """k2 / max((C), heuristic) per coordinate (> 1: covered)."""
    rhs = np.maximum(k2_lower_bound(k1, M, b_min), heuristic_k2(L, t_s, b_min))
    return np.asarray(k2, float) / np.maximum(rhs, 1e-300)


def derive(L, M, margin=1.1, t_s=4.0, k1_min=0.0, k1=None, b_min=1.0):
    """Per-coordinate (k1, k2) from |psi| <= L, |psi'| <= M, b in [b_min, 1], margin > 1."""
    L = np.broadcast_to(np.asarray(L, float), (6,)).copy()
    M = np.broadcast_to(np.asarray(M, float), (6,)).copy()
    if np.any(~np.isfinite(L)) or np.any(L < 0) or np.any(~np.isfinite(M)) or np.any(M < 0):
        raise ValueError('disturbance bounds L, M must be finite and >= 0')
    if not margin > 1.0:
        raise ValueError(f'margin must be > 1 (strict inequalities), got {margin!r}')
    b_min = _check_b_min(b_min)
    if k1 is None:
        k1 = np.maximum(1.5 * np.sqrt(M) / b_min, k1_min)
    k1 = np.broadcast_to(np.asarray(k1, float), (6,)).copy()
    if np.any(k1 <= 0):
        raise ValueError('k1 must be > 0 (give --k1 or a non-zero M)')
    k2 = margin * np.maximum(k2_lower_bound(k1, M, b_min), heuristic_k2(L, t_s, b_min))
    return k1, k2


# ---------------------------------------------------------------------- measurement
def moving_average(x, n):
    if n <= 1:
        return x.copy()
    kernel = np.ones(n) / n
    pad = n // 2
    xp = np.pad(x, ((pad, n - 1 - pad), (0, 0)), mode='edge')
    return np.stack([np.convolve(xp[:, j], kernel, mode='valid') for j in range(x.shape[1])],
                    axis=1)


def _erode(mask, half):
    """mask[k] and all of mask[k - half .. k + half] (ends count as False)."""
    if half <= 0:
        return mask.copy()
    bad = np.convolve((~mask).astype(float), np.ones(2 * half + 1), mode='same') > 0
    bad[:half] = True
    bad[len(bad) - half:] = True
    return mask & ~bad


def _max_abs(x, mask):
    return np.abs(x[mask]).max(axis=0) if mask.any() else np.full(x.shape[1], np.nan)


def psi_series(e_dot, u, dt, achieved=None, ff=None, e_dot_ref=None, k_fr=0.0, b=1.0):
    """psi_k = e''_k - b a_k + (1 - b)(k_fr eps2_k - ff_k) per control period (N-1, 6), and
    the two regressands of the b identification (s'_k, w_k)."""
    e_dot = np.asarray(e_dot, float)
    a = np.asarray(u if achieved is None else achieved, float)[:-1]
    n = e_dot.shape[0] - 1
    ff = np.zeros((n, e_dot.shape[1])) if ff is None else np.asarray(ff, float)[:-1]
    eps2 = e_dot[:-1] - (0.0 if e_dot_ref is None else np.asarray(e_dot_ref, float)[:-1])
    k_fr = np.broadcast_to(np.asarray(k_fr, float), (e_dot.shape[1],))
    edd = np.diff(e_dot, axis=0) / dt
    drift = k_fr * eps2 - ff
    psi = edd - b * a + (1.0 - b) * drift
    return psi, edd + drift, a + drift     # psi, s', realised super-twisting part w


def identify_b(sdot, w, mask, smooth=IDENT_SMOOTH):
    """Per-coordinate least squares of high-pass s' on high-pass w over ``mask``: (b, R^2)."""
    hs = (sdot - moving_average(sdot, smooth))[mask]
    hw = (w - moving_average(w, smooth))[mask]
    den = (hw * hw).sum(axis=0)
    b = np.where(den > 0, (hs * hw).sum(axis=0) / np.maximum(den, 1e-300), np.nan)
    res = ((hs - b * hw) ** 2).sum(axis=0)
    tot = (hs * hs).sum(axis=0)
    r2 = np.where(tot > 0, 1.0 - res / np.maximum(tot, 1e-300), np.nan)
    return b, r2


def measure_disturbance(e_dot, u, dt, smooth=DEFAULT_SMOOTH, achieved=None, ff=None,
                        e_dot_ref=None, k_fr=0.0, b=1.0, regular=None):
    """Bounds of psi (module docstring) from recorded e' (N, 6), u (N, 6) and optionally the
    realised acceleration ``achieved`` = u - deficit, the feed-forward ``ff``, the reference
    rate ``e_dot_ref`` (eps2 = e' - e'^d), k_fr and the control coefficient b (default 1 and
    no feed-forward: psi = e'' - u, eq. 1). ``regular`` (N-1,) bool: the periods over which
    the bounds hold (default all).

    Returns a dict: psi (N-1, 6); L, M: max |psi_smoothed|, max |psi_smoothed'| over the
    regular periods (the smoothing window wholly inside them); M_unsmoothed (same periods);
    L_all, M_all: smoothed, over the whole run; b_hat, b_fit_r2 (identification);
    regular_fraction; smooth_samples.
    """
    psi, sdot, w = psi_series(e_dot, u, dt, achieved, ff, e_dot_ref, k_fr, b)
    n = psi.shape[0]
    regular = np.ones(n, bool) if regular is None else np.asarray(regular, bool)[:n]
    half = smooth // 2
    psi_s = moving_average(psi, smooth)
    dpsi_s = np.diff(psi_s, axis=0) / dt
    dpsi = np.diff(psi, axis=0) / dt
    reg_s = _erode(regular, half)
    reg_d = reg_s[:-1] & reg_s[1:]
    reg_d_raw = regular[:-1] & regular[1:]
    b_hat, r2 = identify_b(sdot, w, _erode(regular, IDENT_SMOOTH // 2) if regular.sum() >
                           4 * IDENT_SMOOTH else regular)
    return {'psi': psi, 'L': _max_abs(psi_s, reg_s), 'M': _max_abs(dpsi_s, reg_d),
            'M_unsmoothed': _max_abs(dpsi, reg_d_raw),
            'L_all': np.abs(psi_s).max(axis=0), 'M_all': np.abs(dpsi_s).max(axis=0),
            'M_all_unsmoothed': np.abs(dpsi).max(axis=0),
            'b_hat': b_hat, 'b_fit_r2': r2, 'regular_fraction': float(regular.mean()),
            'smooth_samples': int(smooth)}


def regular_periods(run, tol=DEFICIT_TOL):
    """(N-1,) bool: period k -> k+1 where eq. 9 is the closed loop (module docstring)."""
    damped = np.asarray(run['damped'], bool)
    ok = ~damped[:-1] & ~damped[1:]
    ok &= np.abs(run['deficit'][:-1]).max(axis=1) <= tol
    ok &= ~np.asarray(run['clamped'], bool)[:len(ok)]
    return ok


def measure_run(run, gains, b, smooth=DEFAULT_SMOOTH, dt=PERIOD_S):
    """measure_disturbance on a closed_loop() recording with the run's own k_fr."""
    regular = regular_periods(run)
    m = measure_disturbance(run['e_dot'], run['u'], dt, smooth, achieved=run['u'] -
                            run['deficit'], ff=run['ff'], e_dot_ref=run['e_ref_dot'],
                            k_fr=np.asarray(gains.k_fr), b=b, regular=regular)
    t = run['t'][:-1]
    m['regular_from_s'] = float(t[regular][0]) if regular.any() else math.nan
    # the last irregular period before t_f (the singular start ends here)
    irregular = np.flatnonzero(~regular & (t < gains.t_s))
    m['irregular_until_s'] = float(t[irregular[-1]] + dt) if irregular.size else 0.0
    return m


def closed_loop(case, gains, model_scale=0.8, disturbance=True, duration=None, kind='stc',
                posture=True, dt=PERIOD_S, record=None, q0=None, goal=None, reach='paper'):
    """In-process closed loop (``closed_loop.run``: World + controller), goal at t = 0.

    ``case`` 1-3 selects Table 1's start and goal; ``q0`` (8,) and ``goal`` (p, Q wxyz)
    override them; ``reach``: the controller's reach ('paper' | 'goal_aware', whose goal plan
    closed_loop.set_goal computes at tick 0). Recorded per tick: t, q, qd, e, e_dot, u, tau9 (commanded), lim, damped,
    total (step seconds), s, v, e_ref, e_ref_dot, ff (eq. 6 feed-forward), deficit (u minus
    the acceleration the controller's model realises); per period: applied (9,), clamped.
    ``record(k, step_result)`` is called every tick.
    """
    q0 = cases.start(case)[0] if q0 is None else q0
    goal = cases.goal() if goal is None else goal
    ctl = PredefinedTimeController(RobotModel(inertia_scale=model_scale), gains, kind=kind,
                                   posture=posture, reach=reach)
    ticks = {k: [] for k in _TICK_FIELDS}

    def on_tick(k, t, q, qd, r):
        for key, attr in _TICK_FIELDS.items():
            if attr is not None:
                ticks[key].append(getattr(r, attr))
        ticks['total'].append(r.timings['total'])
        ticks['deficit'].append(ctl.deficit.copy())
        if record is not None:
            record(k, r)
    n = int(round((duration if duration is not None else gains.t_s + 2.0) / dt))
    result = loop.run(ctl, q0, goal, n, disturbance, on_tick, dt=dt)
    result.update({k: np.asarray(v) for k, v in ticks.items()})
    return result


# StepResult attribute per recorded key ('total' and 'deficit' are filled apart)
_TICK_FIELDS = {'e': 'task_error', 'e_dot': 'task_error_rate', 'u': 'task_input',
                'lim': 'limit_activation', 'damped': 'damping_active', 's': 'sliding_surface',
                'v': 'integrator', 'e_ref': 'reference', 'e_ref_dot': 'reference_rate',
                'ff': 'reference_accel', 'total': None, 'deficit': None}


def errors_at(run, t_f):
    """(|e_p(t_f)|, |e_Q(t_f)|, max |e_p| after, max |e_Q| after) of a recorded run."""
    k = int(np.argmin(np.abs(run['t'] - t_f)))
    e = run['e']
    return (float(np.linalg.norm(e[k, :3])), float(np.linalg.norm(e[k, 3:])),
            float(np.linalg.norm(e[k:, :3], axis=1).max()),
            float(np.linalg.norm(e[k:, 3:], axis=1).max()))


# ---------------------------------------------------------------------- the fixed point
def _r(x, n=4):
    return [round(float(v), n) if math.isfinite(float(v)) else None for v in np.ravel(x)]


def run_entry(it, run, gains, meas):
    """The provenance record of one measured run (errors, torques, bounds, b identified)."""
    errs = errors_at(run, gains.t_s)
    return {'iteration': it, 'k1': _r(gains.k1, 6), 'k2': _r(gains.k2, 6),
            'e_p_tf_m': errs[0], 'e_Q_tf': errs[1], 'e_p_max_after_m': errs[2],
            'e_Q_max_after': errs[3],
            'peak_commanded_torque_nm': float(np.abs(run['tau9']).max()),
            'clamped_periods': int(np.sum(run['clamped'])),
            'regular_from_s': meas['regular_from_s'],
            'irregular_until_s': meas['irregular_until_s'],
            'regular_fraction': round(meas['regular_fraction'], 4),
            'L_measured': _r(meas['L']), 'M_measured': _r(meas['M']),
            'M_unsmoothed': _r(meas['M_unsmoothed']),
            'M_whole_run_incl_irregular': _r(meas['M_all']),
            'b_identified': _r(meas['b_hat']), 'b_fit_r2': _r(meas['b_fit_r2'])}


def derive_from_run(case, base, margin=1.1, b_min=None, model_scale=0.8, disturbance=True,
                    smooth=DEFAULT_SMOOTH, max_iterations=6, k1=None, progress=print):
    """Measure-derive-remeasure on Table 1 case ``case`` until the derived gains cover the
    bounds measured with them (``fixed_point``)."""
    b_min = _check_b_min(min(model_scale, 1.0) if b_min is None else b_min)

    def measure(gains, it):
        run = closed_loop(case, gains, model_scale=model_scale, disturbance=disturbance)
        meas = measure_run(run, gains, b_min, smooth)
        return meas, run_entry(it, run, gains, meas)
    return fixed_point(measure, base, margin, b_min, max_iterations, k1, progress)


def fixed_point(measure, base, margin, b_min, max_iterations, k1, progress, no_gain_stop=False):
    """Measure-derive-remeasure until the derived gains cover the bounds measured with them.

    ``measure(gains, iteration)`` -> (bounds dict with L, M, b_hat; provenance entry).
    ``no_gain_stop`` (entries with 'converged_tf', gain_reaches.py): stop as soon as a round
    converges no more reaches than the one before and keep that earlier round's gains (larger
    gains that buy nothing only chatter more; measured over 12 reaches: 11 converged from round
    1 on while k2 kept growing, to divergence in round 8).
    Returns a dict: L, M (the bounds the final gains were derived from), k1, k2, b_min,
    covered (bool), history (one entry per round), gains, stopped (why, or None), kept (the
    entry of the round that ran with the returned gains).
    """
    gains, history = base, []
    L = np.zeros(6)
    M = np.zeros(6)
    k1_d = k2_d = None
    covered, stopped, prev = False, None, None
    for it in range(max_iterations + 1):
        meas, entry = measure(gains, it)
        if (no_gain_stop and it >= 2 and
                entry['converged_tf'] <= history[-1]['converged_tf']):
            history.append(entry)
            L, M, k1_d, k2_d, gains = prev
            stopped = (f'round {it} converged {entry["converged_tf"]} reaches, no more than '
                       f'round {it - 1}: round {it - 1}\'s gains kept')
            progress(f'ptc gains: {stopped}')
            break
        if k1_d is not None:
            ok = satisfies(k1_d, k2_d, meas['M'], meas['L'], base.t_s, b_min, margin)
            entry['covered_with_margin'] = [bool(v) for v in ok]
            entry['achieved_margin'] = _r(achieved_margin(k1_d, k2_d, meas['M'], meas['L'],
                                                          base.t_s, b_min), 3)
            covered = bool(ok.all())
        history.append(entry)
        progress(f'ptc gains: round {it} (k2 = {np.round(gains.k2, 1).tolist()}): |e_p(t_f)| = '
                 f'{entry["e_p_tf_m"]:.2e} m, |e_Q(t_f)| = {entry["e_Q_tf"]:.2e}; measured L = '
                 f'{np.round(meas["L"], 2).tolist()}, M = {np.round(meas["M"], 2).tolist()}, '
                 f'b_hat = {np.round(meas["b_hat"], 3).tolist()}'
                 + (f'; covered: {covered}' if k1_d is not None else ''))
        if covered or it == max_iterations:
            break
        # bounds only grow: every run so far must be covered by the next gains
        prev = (L, M, k1_d, k2_d, gains)
        L, M = np.maximum(L, meas['L']), np.maximum(M, meas['M'])
        k1_d, k2_d = derive(L, M, margin, base.t_s, k1_min=min(base.k1), k1=k1, b_min=b_min)
        gains = params.with_gains(base, k1=tuple(k1_d), k2=tuple(k2_d))
    kept = history[-2] if stopped else history[-1]     # the round run with the gains
    out = _identified_check(kept, k1_d, k2_d, base, b_min, L, M, covered, gains)
    out.update(history=history, stopped=stopped, kept=kept)
    return out


def _identified_check(final, k1_d, k2_d, base, b_min, L, M, covered, gains):
    """Second check: the condition also holds for the smallest *identified* b (no margin),
    in ``final``, the entry of the round run with the gains."""
    b_id = min([b for b, r2 in zip(final['b_identified'], final['b_fit_r2'])
                if b is not None and r2 is not None and r2 >= 0.9] or [b_min])
    covered_id = bool(k1_d is not None and np.all(satisfies(
        k1_d, k2_d, final['M_measured'], final['L_measured'], base.t_s,
        min(b_id, 1.0))))
    return {'L': L, 'M': M, 'k1': k1_d, 'k2': k2_d, 'b_min': b_min, 'covered': covered,
            'b_identified_min': float(b_id), 'covered_with_identified_b': covered_id,
            'gains': gains}
