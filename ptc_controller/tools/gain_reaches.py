"""Gains for a class of reaches (issue 13, item 5; ``ptc gains --from-reaches N``): the
fixed point of gain_derivation.py (measure the perturbation bounds, derive, re-measure with the
derived gains) over a seeded set of random reaches instead of one Table 1 case.

The class: ``tools/sweep.make_problems(N, seed)`` -- start and goal configurations with the
arm outside its 10 % buffers, the goal pose their forward kinematics (reachable), run with the
goal-aware reach (core/controller.py) under the 0.8 model and the 2 sin(t) N force. The
default seed (1000, gain_cli) differs from the sweep's (0), so the gains are not fitted to the
reaches they are judged on.
"""

import numpy as np

from ptc_controller.tools.gain_derivation import (DEFAULT_SMOOTH, _check_b_min, _r,
                                                  closed_loop, fixed_point, measure_run,
                                                  run_entry)
from ptc_controller.tools.metrics import ORIENTATION_BOUND, POSITION_BOUND_M


def derive_from_reaches(problems, base, margin=1.1, b_min=None, model_scale=0.8,
                        disturbance=True, smooth=DEFAULT_SMOOTH, max_iterations=6, k1=None,
                        reach='goal_aware', progress=print):
    """The same fixed point over a *class* of reaches (issue 13, item 5): every problem
    (dicts with q0, goal_p, goal_q: tools/sweep.make_problems) is run with the gains of the
    round, and the bounds of the round are the element-wise maxima over the reaches that
    converged in it (``combine_reaches``), so the accepted gains cover every such reach
    measured with them; the counts are in the provenance."""
    b_min = _check_b_min(min(model_scale, 1.0) if b_min is None else b_min)

    def measure(gains, it):
        metas = []
        for p in problems:
            run = closed_loop(None, gains, model_scale=model_scale, disturbance=disturbance,
                              q0=np.asarray(p['q0'], float), reach=reach,
                              goal=(np.asarray(p['goal_p'], float),
                                    np.asarray(p['goal_q'], float)))
            meas = measure_run(run, gains, b_min, smooth)
            metas.append((meas, run_entry(it, run, gains, meas)))
        return combine_reaches(metas, it, gains)
    return fixed_point(measure, base, margin, b_min, max_iterations, k1, progress,
                       no_gain_stop=True)


def combine_reaches(metas, it, gains):
    """(bounds, entry) of one round over several reaches: max L, M over the reaches that
    converged at t_f in the round (all of them if none did), per coordinate the smallest
    well-fitted identified b, errors and counts.

    Why only the converged ones: a reach that fails visits states (far from its reference,
    near a singularity, saturating) that the closed loop with sufficient gains does not
    visit, and its psi' there (measured: up to 1e5 against <= 1e2 in converged runs) would
    set gains far beyond what the reaches need; the fixed point re-runs every reach with the
    new gains, so a reach that converges later contributes its bounds then.
    """
    entries = [e for _, e in metas]
    conv = [e['e_p_tf_m'] < POSITION_BOUND_M and e['e_Q_tf'] < ORIENTATION_BOUND
            for e in entries]
    used = [m for m, ok in zip(metas, conv) if ok] or metas
    L = np.max([m['L'] for m, _ in used], axis=0)
    M = np.max([m['M'] for m, _ in used], axis=0)
    b = np.array([m['b_hat'] for m, _ in used], float)
    r2 = np.array([m['b_fit_r2'] for m, _ in used], float)
    fitted = np.where(r2 >= 0.9, b, np.inf)
    pick = np.argmin(fitted, axis=0)                  # the reach with the smallest b_hat
    cols = np.arange(b.shape[1])
    b_ok, r2_ok = fitted[pick, cols], r2[pick, cols]
    entry = {'iteration': it, 'k1': _r(gains.k1, 6), 'k2': _r(gains.k2, 6),
             'reaches': len(entries), 'converged_tf': int(sum(conv)),
             'bounds_from_reaches': [i for i, ok in enumerate(conv) if ok or not any(conv)],
             'e_p_tf_m': max(e['e_p_tf_m'] for e in entries),
             'e_Q_tf': max(e['e_Q_tf'] for e in entries),
             'clamped_periods': int(sum(e['clamped_periods'] for e in entries)),
             'regular_fraction_min': min(e['regular_fraction'] for e in entries),
             'L_measured': _r(L), 'M_measured': _r(M),
             'M_all_reaches': _r(np.max([m['M'] for m, _ in metas], axis=0)),
             'b_identified': _r(np.where(np.isfinite(b_ok), b_ok, np.nan)),
             'b_fit_r2': _r(np.where(np.isfinite(b_ok), r2_ok, np.nan))}
    return {'L': L, 'M': M, 'b_hat': b_ok}, entry
