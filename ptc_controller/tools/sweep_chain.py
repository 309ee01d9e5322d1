"""Chained reaches of the sweep: each goal from wherever the previous reach left the robot.

A chain (``make_chains``, seeded) is a start configuration and ``length`` goals, each the
forward kinematics of a random configuration drawn like ``sweep.make_problems`` draws its
goals (arm joints outside their buffers, base x, y in +-base_range, yaw in +-pi). ``run_chain``
runs its reaches in order: reach 0 starts from rest at the start configuration at t = 0;
reach k + 1 starts from reach k's end state (q, qd) *exactly* (the World is reset to it) at
the World time where reach k ended (t0 = its t_end: the 2 sin(t) N disturbance carries on in
phase); every reach gets a fresh controller whose goal arrives at that t0 (the controller's
integrators restart with each goal in the node too; the joint-limit PID's integral is the
one state that a node would carry over and this does not). A chain is sequential, so chains
are what runs in parallel (``sweep.run_sweep``).

A reach that raises stops its chain: that row carries the ``error`` and the remaining goals
get rows with ``error = 'chain stopped ...'`` (counted as failures, never dropped).
"""
import numpy as np

from ptc_controller.core.rotations import quaternion_from_matrix
from ptc_controller.tools.sweep_sim import simulate, true_model

CHAIN_SEED_OFFSET = 7919      # chains draw from their own stream, not make_problems'


def goal_of(q, model=None):
    """(p, Q wxyz with w >= 0) of configuration q (true model's FK)."""
    p, R = (model or true_model()).ee_pose(np.asarray(q, float))
    Q = np.array(quaternion_from_matrix(R))
    return p, (Q if Q[0] >= 0 else -Q)


def make_chains(n_chains, length, seed=0, base_range=0.5, sampler=None):
    """n seeded chains: {'index', 'q0', 'goals': [{'link', 'q_goal', 'goal_p', 'goal_q'}]}.
    ``sampler(rng, base_range)``: sweep.sample_configuration (passed in: no import cycle)."""
    chains = []
    for c in range(n_chains):
        rng = np.random.default_rng([seed, CHAIN_SEED_OFFSET, c])
        q0 = sampler(rng, base_range)
        goals = []
        for k in range(length):
            qg = sampler(rng, base_range)
            p, Q = goal_of(qg)
            goals.append({'link': k, 'q_goal': qg.tolist(), 'goal_p': p.tolist(),
                          'goal_q': Q.tolist()})
        chains.append({'index': c, 'q0': q0.tolist(), 'goals': goals})
    return chains


def run_chain(chain, controller, gains, t_s, model_scale, disturbance, after_s, reach,
              label=None, singular_phase=None):
    """The chain's reaches in order (module docstring); one row per goal, with 'chain',
    'link', 'q_goal' and ``label`` (dict) merged in."""
    rows = []
    q, qd, t0, stopped = chain['q0'], None, 0.0, None
    for g in chain['goals']:
        row = {'chain': chain['index'], 'link': g['link'], 'q_goal': g['q_goal'],
               'goal_p': g['goal_p'], 'goal_q': g['goal_q'], **(label or {})}
        if stopped is not None:
            row['error'] = (f'chain stopped at link {stopped} (that reach raised or '
                            'ended in a non-finite state)')
            rows.append(row)
            continue
        try:
            r = simulate(q, (g['goal_p'], g['goal_q']), controller, gains, t_s, model_scale,
                         disturbance, after_s, reach=reach, qd0=qd, t0=t0,
                         singular_phase=singular_phase)
            q, qd, t0 = r['q_end'], r['qd_end'], r['t_end']
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                stopped = g['link']
            r.update(row)
            row = r
        except Exception as exc:     # a run that fails is reported, not hidden
            row['error'] = f'{type(exc).__name__}: {exc}'
            stopped = g['link']
        rows.append(row)
    return rows
