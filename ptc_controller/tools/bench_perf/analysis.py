"""``ptc bench perf``'s analysis of the nodes' ``--stats`` records: the per-state join of sim and
controller, the real-time figures and the lockstep figures."""
import numpy as np

from ptc_controller.core.robot import PERIOD_S
from ptc_controller.tools.bench_perf.stats import distribution, histogram


def join_ticks(sim, ctl):
    """Join the sim's and the controller's ``--stats`` records per published state.

    Returns a dict of per-state arrays (sim state index order): ``pub`` (sim publish time),
    ``recv`` (controller callback start, NaN if never handled), ``cmd`` (controller command
    handed to publish), ``arrival`` (command arrived at the sim) -- monotonic ns -- and ``join``:
    'stamp' when every command names the state it answers (ptc controller's command layout
    label, recorded by the sim as ``cmd_answers_ns``); otherwise 'sequence' when the n-th
    published command is the n-th arrival (counts agree and no arrival precedes its
    publication), else 'time' (each arrival matched to the latest command published
    before it).
    """
    pub = np.asarray(sim['state_pub_ns'], dtype=float)
    stamps = np.asarray(sim['state_stamp_ns'], dtype=np.int64)
    arrival = np.asarray(sim['cmd_arrival_ns'], dtype=float)
    c_stamp = np.asarray(ctl['stamp_ns'], dtype=np.int64)
    c_recv = np.asarray(ctl['recv_ns'], dtype=float)
    c_cmd = np.asarray(ctl['cmd_ns'], dtype=float)
    # the command exists from the moment it is handed to publish (the sim may get it before
    # publish() returns in the controller)
    c_ready = np.asarray(ctl.get('cmd_ready_ns') or ctl['cmd_ns'], dtype=float)
    n = pub.size
    out = dict(pub=pub, recv=np.full(n, np.nan), cmd=np.full(n, np.nan),
               arrival=np.full(n, np.nan), stamps=stamps)
    # the sim may re-publish the same stamp (lockstep before the first command): the last one
    index = {int(s): k for k, s in enumerate(stamps)}
    answers = np.asarray(sim.get('cmd_answers_ns') or [], dtype=np.int64)
    if answers.size == arrival.size and answers.size and (answers >= 0).all():
        return _join_by_stamp(out, index, arrival, answers, c_stamp, c_recv, c_ready)
    if c_cmd.size and arrival.size and c_cmd.size == arrival.size and \
            np.all(arrival >= c_ready):
        out['join'] = 'sequence'
        match = np.arange(c_cmd.size)
        arr = arrival
    else:
        out['join'] = 'time'
        j = np.searchsorted(c_ready, arrival, side='right') - 1
        ok = j >= 0
        match, arr = j[ok], arrival[ok]
        # several arrivals matched to one command (should not happen): keep the first
        match, first = np.unique(match, return_index=True)
        arr = arr[first]
    for i, a in zip(match, arr):
        k = index.get(int(c_stamp[i]))
        if k is None:
            continue
        out['recv'][k] = c_recv[i]
        out['cmd'][k] = c_ready[i]
        if np.isnan(out['arrival'][k]):
            out['arrival'][k] = a
    return out


def _join_by_stamp(out, index, arrival, answers, c_stamp, c_recv, c_ready):
    """join_ticks when each command names the state stamp it answers (command_cdr's label)."""
    out['join'] = 'stamp'
    by_stamp = {int(s): i for i, s in enumerate(c_stamp)}
    for a, s in zip(arrival, answers):
        k = index.get(int(s))
        if k is not None and np.isnan(out['arrival'][k]):
            out['arrival'][k] = a             # the first answer to state k
    for s, k in index.items():
        i = by_stamp.get(s)
        if i is not None:
            out['recv'][k], out['cmd'][k] = c_recv[i], c_ready[i]
    return out


def analyse_realtime(sim, ctl, window=None, dt=PERIOD_S):
    """Real-time figures from the joined records; ``window`` = (t0, t1) monotonic ns."""
    j = join_ticks(sim, ctl)
    pub, arrival = j['pub'], j['arrival']
    sched = np.asarray(sim.get('scheduled_ns') or [], dtype=float)
    if window is None:
        answered = np.flatnonzero(~np.isnan(arrival))
        lo = pub[answered[0]] if answered.size else pub[0]
        window = (lo, pub[-1])
    t0, t1 = window
    sel = np.flatnonzero((pub >= t0) & (pub <= t1))
    n = sel.size
    span = (pub[sel[-1]] - pub[sel[0]]) if n > 1 else float('nan')
    latency = arrival[sel] - pub[sel]
    answered = ~np.isnan(latency)
    nxt = np.append(pub[1:], np.inf)[sel]
    before_next = (arrival[sel] < nxt) & answered
    recv = np.asarray(ctl['recv_ns'], dtype=float)
    recv = recv[(recv >= t0) & (recv <= t1)]
    inter = np.diff(recv)
    out = dict(
        join=j['join'], states=int(n), window_s=(t1 - t0) * 1e-9,
        rate_hz=(n - 1) / (span * 1e-9) if n > 1 else None,
        inter_arrival_ms=distribution(inter, 1e-6),
        jitter_ms=distribution(np.abs(inter - dt * 1e9), 1e-6),
        latency_ms=distribution(latency[answered], 1e-6),
        latency_histogram_us=histogram(latency[answered] * 1e-3,
                                       [0, 100, 200, 300, 400, 500, 750, 1000, 1500, 2000,
                                        5000, 10000]),
        answered_fraction=float(answered.mean()) if n else None,
        answered_before_next_fraction=float(before_next.mean()) if n else None,
        unanswered_before_next=int(n - before_next.sum()),
        controller_recv_to_cmd_ms=distribution((j['cmd'] - j['recv'])[sel][answered], 1e-6),
        sim_to_controller_ms=distribution((j['recv'] - pub)[sel][answered], 1e-6),
        controller_to_sim_ms=distribution((arrival - j['cmd'])[sel][answered], 1e-6),
    )
    if sched.size == pub.size:
        late = (pub - sched)[sel]
        expected = int(round((t1 - t0) / (dt * 1e9)))
        out.update(
            lateness_ms=distribution(late, 1e-6),
            missed_ticks=int((late > dt * 1e9).sum()),
            skipped_slots=max(expected - int(n), 0),
        )
        out['missed_tick_fraction'] = (out['missed_ticks'] + out['skipped_slots']) / max(
            expected, 1)
    return out


def analyse_lockstep(sim, ctl, t_start=None, t_end=None):
    """Lockstep figures: sim seconds per wall second over the states stamped in
    [t_start, t_end] [s] (after the first command)."""
    pub = np.asarray(sim['state_pub_ns'], dtype=float)
    stamp = np.asarray(sim['state_stamp_ns'], dtype=float)
    arrival = np.asarray(sim['cmd_arrival_ns'], dtype=float)
    first = float(arrival[0]) if arrival.size else pub[0]
    sel = pub >= first
    if t_start is not None:
        sel &= stamp >= t_start * 1e9
    if t_end is not None:
        sel &= stamp <= t_end * 1e9
    idx = np.flatnonzero(sel)
    if idx.size < 2:
        return dict(states=int(idx.size), real_time_factor=None)
    wall = (pub[idx[-1]] - pub[idx[0]]) * 1e-9
    simt = (stamp[idx[-1]] - stamp[idx[0]]) * 1e-9
    j = join_ticks(sim, ctl)
    lat = (j['arrival'] - j['pub'])[idx]
    lat = lat[~np.isnan(lat)]
    tick = np.diff(pub[idx])
    step = np.asarray(sim['step_ns'], dtype=float)
    publish = np.asarray(sim['publish_ns'], dtype=float)
    out = dict(states=int(idx.size), wall_s=wall, sim_s=simt,
               real_time_factor=simt / wall if wall > 0 else None,
               tick_ms=distribution(tick, 1e-6),
               latency_ms=distribution(lat, 1e-6),
               sim_step_us=distribution(step, 1e-3),
               sim_publish_us=distribution(publish[idx] if publish.size == pub.size
                                           else publish, 1e-3))
    for key, x in (('controller_recv_to_cmd_us', j['cmd'] - j['recv']),
                   ('sim_to_controller_us', j['recv'] - j['pub']),
                   ('controller_to_sim_us', j['arrival'] - j['cmd'])):
        x = x[idx]
        out[key] = distribution(x[~np.isnan(x)], 1e-3)
    diag = np.asarray(ctl.get('diag_build_ns', []), dtype=float) + \
        np.asarray(ctl.get('diag_publish_ns', []), dtype=float)
    c_stamp = np.asarray(ctl.get('stamp_ns', []), dtype=float)
    c_sel = (c_stamp >= stamp[idx[0]]) & (c_stamp <= stamp[idx[-1]])
    if diag.size == c_stamp.size:
        out['controller_diagnostics_us'] = distribution(diag[c_sel], 1e-3)
    c_step = np.asarray(ctl.get('step_ns', []), dtype=float)
    if c_step.size == c_stamp.size:
        out['controller_step_us'] = distribution(c_step[c_sel], 1e-3)
    return out


