"""``ptc bench paper``'s random-reach tables (issue 13): success against the targets per mode,
condition and t_s, ours beside the TSID peer, the causes of the failures, the worst reaches."""
from ptc_controller.tools import sweep_causes as SC
from ptc_controller.tools.bench_paper.format import fnum, pct

MODES = (('independent', 'summary'), ('chained', 'chained_summary'))
CAUSE_TEXT = {'run_error': 'run error', 'start_diverged': 'started diverged',
              'start_beyond_limit': 'started beyond a limit', 'rejected_at_goal_time': 'rejected at goal time',
              'infeasible_at_goal_time': 'infeasible at goal time',
              'commands_rejected': 'command > 10x limit', 'hard_limit_crossed': 'hard limit crossed',
              'pose_level_damped_at_tf': 'pose level damped at t_f',
              'limit_row_active_at_tf': 'limit row active at t_f',
              'torque_clamped': 'torque clamped', 'over_speed': 'over pi/2 rad/s',
              'qp_failed': 'QP failed', SC.NONE: 'none of these'}


def cells(sw):
    """(mode, condition, t_s text, cell) for every summary cell of a sweep result."""
    for mode, key in MODES:
        for cond, per in (sw.get(key) or {}).items():
            for ts, v in per.items():
                yield mode, cond, ts, v


def ok_text(v):
    """'97 % (target 95 %: met)'; t_s below the targets' range: 'n/a (t_s < 2 s)'."""
    if not v['runs']:
        return 'n/a'
    if not v.get('target_applies'):
        return f'{pct(v["ok_fraction"])} (no target)'
    return (f'{pct(v["ok_fraction"])} (target {pct(v["target"])}: '
            f'{"met" if v["target_met"] else "NOT met"})')


def goal_time_text(v):
    """'12 (3 ok); 95 % of the feasible ok' from the goal-time verdicts."""
    g = v.get('goal_time') or {}
    if not g.get('planned'):
        return 'no plan'
    txt = f'{g["infeasible"]} ({g["infeasible_ok"]} ok)'
    if g.get('rejected'):
        txt += f', {g["rejected"]} rejected'
    if g.get('ok_fraction_feasible') is None:
        return txt + '; none feasible'
    return txt + f'; {pct(g["ok_fraction_feasible"])} of the feasible ok'


def reach_table(sw):
    """Ours, per mode x condition x t_s: the issue's figures of merit beside the targets."""
    lines = ['| mode | condition | t_s | runs | converged at t_f, no crossing (target) | converged '
             'at t_f | stays converged | hard limit crossed | over pi/2 rad/s | peak arm speed '
             'median / max | peak applied torque median / max | torque at 20 N m | flagged '
             'infeasible at goal time (ok); ok among feasible |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for mode, cond, ts, v in cells(sw):
        sp, tq = v['peak_arm_joint_speed_rad_s'], v['peak_torque_nm']
        lines.append(
            f'| {mode} | {cond} | {ts} s | {v["runs"]}'
            + (f' ({v["failed_runs"]} errors)' if v['failed_runs'] else '')
            + f' | {ok_text(v)} | {pct(v["converged_tf_fraction"])} | '
            f'{pct(v["converged_after_fraction"])} | {pct(v["hard_limit_crossed_fraction"])} | '
            f'{pct(v["over_speed_limit_fraction"])} | {fnum(sp["median"], ".2f")} / '
            f'{fnum(sp["max"], ".3g")} rad/s | {fnum(tq["median"], ".1f")} / '
            f'{fnum(tq["max"], ".1f")} N m | {pct(v["clamped_fraction"])} | '
            f'{goal_time_text(v)} |')
    return '\n'.join(lines)


def peer_compare_table(sw, peer):
    """Ours vs the TSID peer on the same problems and conditions."""
    lines = ['| mode | condition | t_s | converged at t_f, no crossing: ours / TSID | converged at '
             't_f: ours / TSID | stays converged: ours / TSID | hard limit crossed: ours / TSID '
             '| over pi/2 rad/s: ours / TSID | peak applied torque max: ours / TSID |',
             '|---|---|---|---|---|---|---|---|---|']
    theirs = {(m, c, t): v for m, c, t, v in cells(peer)}
    for mode, cond, ts, v in cells(sw):
        p = theirs.get((mode, cond, ts))
        if p is None:
            continue

        def two(key):
            return f'{pct(v[key])} / {pct(p[key])}'
        lines.append(f'| {mode} | {cond} | {ts} s | {two("ok_fraction")} | '
                     f'{two("converged_tf_fraction")} | {two("converged_after_fraction")} | '
                     f'{two("hard_limit_crossed_fraction")} | {two("over_speed_limit_fraction")} | '
                     f'{fnum(v["peak_torque_nm"]["max"], ".1f")} / '
                     f'{fnum(p["peak_torque_nm"]["max"], ".1f")} N m |')
    return '\n'.join(lines)


def causes_table(sw):
    """Failures per cell: primary cause counts (adding up to the failures) and, in brackets,
    every run that shows the cause (not exclusive)."""
    used = [c for c in SC.CAUSES + (SC.NONE,)
            if any(v['not_converged_tf']['primary'].get(c) or
                   v['not_converged_tf']['flags'].get(c) for _, _, _, v in cells(sw))]
    lines = ['| mode | condition | t_s | failures | ' + ' | '.join(CAUSE_TEXT[c] for c in used)
             + ' |', '|---|---|---|---|' + '---|' * len(used)]
    for mode, cond, ts, v in cells(sw):
        f = v['not_converged_tf']
        vals = [f'{f["primary"].get(c, 0)}' + (f' ({f["flags"][c]})' if c in f['flags'] else '')
                for c in used]
        lines.append(f'| {mode} | {cond} | {ts} s | {f["runs"]} | ' + ' | '.join(vals) + ' |')
    return '\n'.join(lines)


def headline_tables(results):
    """The README's random-reach table: success per mode x condition x t_s, ours / TSID."""
    sw, peer = results.get('sweep'), results.get('sweep_peer')
    if not sw or 'summary' not in sw:
        return []
    st = sw['settings']
    has_peer = bool(peer and 'summary' in peer)
    theirs = {(m, c, t): v for m, c, t, v in cells(peer)} if has_peer else {}
    t_s = [f'{t:g}' for t in st['t_s_values']]
    lines = [f'Random reaches ({st["n_starts"]} independent and {st["chains"]} chains x '
             f'{st["chain_length"]} chained goals per condition and t_s, seed {st["seed"]}, '
             f'reach `{st["reach"]}`, in-process, no ROS): converged at t_f (1 mm / 1e-3) without '
             f'a hard-limit crossing, ours' + (' / TSID (' + peer['settings']['controller'] + ')'
                                               if has_peer else '')
             + '; targets >= 95 % nominal and >= 90 % uncertain for t_s >= 2 s; t_s = 1 s with '
             'the number of runs the goal plan flagged infeasible at goal time', '',
             '| mode | condition | target | ' + ' | '.join(f't_s = {t} s' for t in t_s)
             + ' | t_s = 1 s flagged infeasible (ok) |', '|---|---|---|' + '---|' * (len(t_s) + 1)]
    rows = {}
    for mode, cond, ts, v in cells(sw):
        p = theirs.get((mode, cond, ts))
        txt = pct(v['ok_fraction']) + (f' / {pct(p["ok_fraction"])}' if p else '')
        if v.get('target_applies') and v['target_met'] is False:
            txt = f'**{txt}**'
        rows.setdefault((mode, cond), {'target': v['target'], 'cells': {}})['cells'][ts] = (txt, v)
    for (mode, cond), r in rows.items():
        one = r['cells'].get('1', (None, None))[1]
        g = (one or {}).get('goal_time') or {}
        inf = f'{g["infeasible"]} of {one["runs"]} ({g["infeasible_ok"]})' if g.get('planned') \
            else 'n/a'
        lines.append(f'| {mode} | {cond} | {pct(r["target"])} | '
                     + ' | '.join(r['cells'].get(t, ('n/a',))[0] for t in t_s) + f' | {inf} |')
    lines += ['', '(bold: target not met)']
    return lines


def _settings_text(st, est):
    """The sweep's set-up, in words, with its measured and estimated wall time."""
    conds = '; '.join(f'`{c}` = {v["text"]}' for c, v in st['conditions'].items())
    txt = (f'{st["n_starts"]} seeded (seed {st["seed"]}) independent reaches: start and goal '
           f'configurations drawn independently, arm joints uniform inside their limits outside '
           f'the 10 % buffers, base x, y in +-{st["base_range_m"]:g} m, yaw in +-pi, goal = '
           f'forward kinematics of the goal configuration (reachable), from rest. '
           f'{st["chains"]} chains of {st["chain_length"]} goals drawn the same way, each reach '
           f'starting from the previous reach\'s end state (q, qd) exactly, at its end time (a '
           f'fresh controller per goal; the disturbance carries on in phase). Each at t_s in '
           f'{{{", ".join(f"{t:g}" for t in st["t_s_values"])}}} s, run to t_f + '
           f'{st["after_s"]:g} s, reach `{st["reach"]}`, under: {conds}. **In-process** '
           f'({st["in_process"]}), {st["workers"]} worker process(es): our sweep {st["runs"]} '
           f'runs in {st["wall_s"]:.0f} s (estimated '
           f'{fnum(((est or {}).get("ours_s") or st.get("estimated_wall_s") or 0) / 60, ".1f")} '
           f'min before it ran)')
    if est:
        txt += (f'; {est["simulated_s"]:.0f} simulated s per controller, measured '
                f'{est["ours_wall_per_sim_s"]:.2f} (ours) and '
                f'{fnum(est.get("peer_wall_per_sim_s"), ".2f")} (TSID) wall s per simulated s')
    return txt + '.'


def sweep_section(results):
    """report.md's random-reach section: set-up, targets, tables, causes, the worst reaches."""
    sw, peer = results.get('sweep'), results.get('sweep_peer')
    if not sw or 'summary' not in sw:
        return []
    st = sw['settings']
    lines = ['## Random reaches (issue 13)', '', _settings_text(st, results.get('sweep_estimate')),
             '', 'A run **succeeds** when it is within 1 mm / 1e-3 at t_f and crosses no hard '
             'joint limit (targets: >= 95 % of the nominal runs and >= 90 % of the runs under '
             'model error + disturbance, for t_s >= 2 s). Runs the goal plan flagged infeasible '
             '(predicted peak speed or torque beyond the bounds within t_s) are counted in every '
             'fraction, and also separately. Peak arm speed is against the real robot\'s '
             'pi/2 rad/s; "torque at 20 N m": some command at the clamp.', '',
             '### Ours', '', reach_table(sw), '']
    if peer and 'summary' in peer:
        ps = peer['settings']
        lines += [f'### Ours beside the TSID peer ({ps["controller"]}, same problems and '
                  f'conditions, {ps["runs"]} runs in {ps["wall_s"]:.0f} s)', '',
                  'A chained TSID reach starts from TSID\'s own previous end state (same goals).',
                  '', peer_compare_table(sw, peer), '']
    elif peer and 'error' in peer:
        lines += [f'TSID peer sweep not run: `{peer["error"]}`', '']
    lines += ['### Causes of the failures (from each run\'s own data)', '',
              'Per cell: the failures, and per cause the runs for which it is the first cause '
              'shown in the order of the columns (these add up to the failures) and, in '
              'brackets, every failure that shows it (sweep_causes.py).', '', '**Ours**', '',
              causes_table(sw), '']
    if peer and 'summary' in peer:
        lines += ['**TSID**', '', causes_table(peer), '']
    lines += worst_section(results.get('worst') or {})
    return lines


def worst_section(worst):
    """The worst reach per condition and mode: its key figures and its figure."""
    if not worst:
        return []
    lines = ['### The worst reaches', '', 'Largest error at t_f (in units of the bounds) per '
             'condition and mode, run again from its row\'s own inputs for the figures (errors '
             'with t_f, joint positions with limits and buffers, speeds with +-pi/2, applied '
             'torques with +-20 N m).', '']
    for cond, per in worst.items():
        for mode, w in per.items():
            r = w['row']
            where = (f'problem {r["problem"]}' if mode == 'independent'
                     else f'chain {r["chain"]}, goal {r["link"]}')
            lines += [f'**{cond}, {mode}** ({where}, t_s = {r["t_s"]:g} s): |e_p(t_f)| = '
                      f'{fnum(1e3 * r["e_p_tf_m"], ".3g", " mm")}, |e_Q(t_f)| = '
                      f'{fnum(r["e_Q_tf"])}, hard limit crossed by '
                      f'{fnum(r["max_limit_crossing_rad"], ".3g", " rad")}, peak arm speed '
                      f'{fnum(r["peak_arm_joint_speed_rad_s"], ".3g", " rad/s")}, peak torque '
                      f'{fnum(r["peak_torque_nm"], ".1f", " N m")}; causes: '
                      f'{", ".join(CAUSE_TEXT[c] for c in r["causes"]) or "none"}; rerun '
                      f'{"agrees" if w["rerun_agrees"] else "DIFFERS: " + fnum(w["rerun_e_p_tf_m"])}.',
                      '']
            if w.get('figure'):
                lines += [f'![worst {cond} {mode}]({w["figure"]})', '']
    return lines
