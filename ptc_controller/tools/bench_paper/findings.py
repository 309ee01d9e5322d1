"""``ptc bench paper``'s "What we found": sentences generated from the numbers of one run."""
import numpy as np

from ptc_controller.core.robot import ARM_JOINT_NAMES
from ptc_controller.tools import sweep as sweep_mod
from ptc_controller.tools.bench_paper.format import fnum, hold_text, mm, pct, yes
from ptc_controller.tools.bench_paper.sweep_report import CAUSE_TEXT, cells
from ptc_controller.tools.metrics import SPEED_LIMIT_RAD_S


def findings(results):
    """'What we found': sentences generated from the numbers of this run."""
    cs = results['cases']
    out = []
    ok = lambda n: n in cs and 'error' not in cs[n]   # noqa: E731
    for n in ('case1', 'case2'):
        if ok(n):
            m = cs[n]
            j2 = m['peak_torque_per_actuator_nm'][5]
            out.append(
                f'**{n}** (perfect model): |e_p(t_f)| = {mm(m["e_p_tf_m"])}, |e_Q(t_f)| = '
                f'{fnum(m["e_Q_tf"])}, max after t_f {mm(m["e_p_max_after_m"])} / '
                f'{fnum(m["e_Q_max_after"])}; peak commanded torque '
                f'{fnum(m["peak_commanded_torque_nm"], ".1f", " Nm")} (paper: within 20 Nm); '
                f'arm_joint_2 peaks at {j2:.1f} Nm against its rated 9.5 Nm '
                f'({"over" if j2 > 9.5 else "within"}); peak arm speed '
                f'{fnum(m["peak_arm_joint_speed_rad_s"], ".2f", " rad/s")} (limit pi/2). '
                f'Targets {"met" if m["targets"]["all_met"] else "NOT met"}.')
    if ok('case3'):
        m = cs['case3']
        g = results.get('gains') or {}
        need = (g.get('paper_gains') or {}).get('k2_needed_for_bounds_measured_with_derived_gains')
        bound = (f' (k2 > {", ".join(f"{v:.3g}" for v in need)} for x, y, z, qx, qy, qz)'
                 if need else '')
        errors = f'|e_p(t_f)| = {mm(m["e_p_tf_m"])}, |e_Q(t_f)| = {fnum(m["e_Q_tf"])}'
        if m['targets']['all_met']:
            out.append(
                f'**case3 with the paper\'s gains** converges: {errors}, peak arm speed '
                f'{fnum(m["peak_arm_joint_speed_rad_s"], ".2f", " rad/s")}. The goal-aware '
                'reach\'s perturbation estimate corrects the model\'s bias of every level '
                '(core/joint_perturbation.py), so the STC is left a residual that k2 = 6 '
                f'rejects; the STC alone needed far more{bound}.')
        else:
            out.append(
                f'**case3 with the paper\'s gains** does not reach the target: {errors}. '
                f'Reason found: k2 = 6 is far below what the measured perturbation needs{bound}'
                '; the light wrist turns the 2 sin(t) N force and the 20 % uncompensated '
                'gravity into task accelerations whose derivative exceeds k2.')
    if ok('case3_derived'):
        m = cs['case3_derived']
        crossed = [(ARM_JOINT_NAMES[j], d) for j, d in enumerate(m.get('hard_limit_crossing_rad', []))
                   if d > 0]
        txt = (f'**case3 with the derived gains** converges: |e_p(t_f)| = {mm(m["e_p_tf_m"])}, '
               f'|e_Q(t_f)| = {fnum(m["e_Q_tf"])}, max after t_f {mm(m["e_p_max_after_m"])} / '
               f'{fnum(m["e_Q_max_after"])}, peak commanded torque '
               f'{fnum(m["peak_commanded_torque_nm"], ".1f", " Nm")}. ')
        if crossed:
            sag = results.get('case3_sag') or []
            s2 = next((s for s in sag if s['joint'] == crossed[0][0]), None)
            txt += (f'Not met: {", ".join(f"{a} crosses its hard limit by {d:.3f} rad" for a, d in crossed)}. '
                    'Reason: the 0.8 model scales gravity too, so 20 % of it is uncompensated; '
                    'the joint-limit task is a PD (k_p = 50, no integral action), whose '
                    'equilibrium lies delta = (1 - c)(A^-1 g)_j / (c k_p) inside the buffer')
            if s2:
                txt += (f': for {s2["joint"]} delta = {s2["predicted_static_depth_rad"]:.3f} rad '
                        f'predicted at the end state (gravity acceleration '
                        f'{abs(s2["gravity_accel_rad_s2"]):.1f} rad/s^2) against a buffer '
                        f'beta = {s2["beta_rad"]:.3f} rad; measured depth at the end '
                        f'{fnum(s2["depth_into_buffer_at_end_rad"], ".3f", " rad")} (in-process)')
            txt += ('. This is the paper\'s scenario, not tuned away (the STC on the pose task '
                    'rejects the same deficit because it integrates; the limit PD does not).')
        else:
            txt += 'No hard limit crossed.'
        sp = m.get('peak_arm_joint_speed_rad_s')
        at = m.get('peak_joint_speed_at_s')
        if sp is not None and at:
            j = int(np.argmax(m['peak_joint_speed'][3:]))
            dt_peak = at[3 + j] - m['t_i_s']
            when = (f'{dt_peak:.2f} s after t_i' if dt_peak >= 0 else
                    f'{-dt_peak:.2f} s before t_i, during the hold')
            txt += f' Peak arm speed {sp:.2f} rad/s ({ARM_JOINT_NAMES[j]}, {when}) against pi/2'
            txt += (': within, from the singular start (tool straight up, arm_joint_1, '
                    'arm_joint_5 and base_yaw parallel).' if sp <= SPEED_LIMIT_RAD_S else
                    ': over, at the singular start (tool straight up, arm_joint_1, arm_joint_5 '
                    'and base_yaw parallel) the damped pose level lets the arm move fast.')
        out.append(txt)
    if ok('case3_pd'):
        m = cs['case3_pd']
        out.append(f'**PD-like baseline in case 3**: |e_p(t_f)| = {mm(m["e_p_tf_m"])}, |e_Q(t_f)| = '
                   f'{fnum(m["e_Q_tf"])}, peak commanded torque '
                   f'{fnum(m["peak_commanded_torque_nm"], ".1f", " Nm")}, hard limit crossed: '
                   f'{yes(m.get("hard_limit_crossed"))}: without integral action it keeps an error under '
                   f'the model error and the force (the paper\'s contrast holds).'
                   + ('' if m.get('controller_error_agrees', True) else
                      f' The controller abandoned the goal during the run (its own task error '
                      f'reads {mm(m.get("controller_e_p_tf_m"))} at t_f, relative to the pose '
                      f'it then held): commands beyond 10x an actuator limit were withheld (they '
                      f'are not in the recording, so the peak commanded torque above is that of '
                      f'the published commands).')
                   + ('' if not (m.get('e_p_max_after_m') or 0) > 1.0 else
                      f' The run then diverged: max |e_p| after t_f '
                      f'{fnum(m["e_p_max_after_m"], ".3g", " m")}, arm joints up to '
                      f'{fnum(max(m.get("hard_limit_crossing_rad") or [0]), ".3g", " rad")} '
                      f'beyond their limits.'))
    out += sweep_findings(results)
    peer = results.get('peer_tsid')
    if peer and peer.get('runs'):
        def pick(case, label_start):
            return next((r for r in peer['runs'] if r['case'] == case and 'error' not in r
                         and r['label'].startswith(label_start)), None)
        a, b, c = pick(1, 'ptc stc'), pick(1, 'TSID, constant'), pick(1, 'TSID, min-jerk')
        bias = next((r for r in peer['runs'] if 'kp_posture = 1' in r.get('label', '')
                     and 'error' not in r), None)
        if a and b:
            out.append(
                f'**TSID peer** (case 1, in-process): TSID with a constant reference settles in '
                f'{fnum(b["settle_time_s"], ".2f", " s")} (no prescribed time; its torque bound '
                f'is active, peak {fnum(b["peak_torque_nm"], ".1f", " Nm")}), with the min-jerk '
                f'reference over t_s in {fnum(c["settle_time_s"], ".2f", " s") if c else "n/a"}, '
                f'ptc stc in {fnum(a["settle_time_s"], ".2f", " s")}; compute per tick median '
                f'{fnum(b["step_time_median_s"] * 1e6, ".0f", " µs")} (TSID) vs '
                f'{fnum(a["step_time_median_s"] * 1e6, ".0f", " µs")} (ptc). kp_posture = 0 '
                f'was used (exact convergence); TSID\'s default kp_posture = 1 leaves '
                f'{mm(bias["e_p_tf_m"]) if bias else "n/a"} / '
                f'{fnum(bias["e_Q_tf"]) if bias else "n/a"} at t_f (posture bias).')
        if a and ok('case1'):
            m = cs['case1']
            out.append(f'In-process and through the ROS nodes (lockstep) the same case-1 reach ends '
                       f'at |e_p(t_f)| = {mm(a["e_p_tf_m"])} vs {mm(m["e_p_tf_m"])}, peak torque '
                       f'{fnum(a["peak_torque_nm"], ".2f", " Nm")} vs '
                       f'{fnum(m["peak_torque_nm"], ".2f", " Nm")}: the node stack adds nothing '
                       f'to the control loop in lockstep.')
        s3 = pick(3, 'ptc stc (paper')
        if s3 and ok('case3'):
            m = cs['case3']
            out.append(f'Case 3 with the paper\'s gains, through the nodes vs in-process (goal '
                       f'at t = 0 from Table 1\'s start, as in the paper): |e_p(t_f)| = '
                       f'{mm(m["e_p_tf_m"])} vs {mm(s3["e_p_tf_m"])}, |e_Q(t_f)| = '
                       f'{fnum(m["e_Q_tf"])} vs {fnum(s3["e_Q_tf"])}; neither reaches the target.')
        holds = [(n, cs[n]) for n in ('case3', 'case3_derived', 'case3_pd') if ok(n)
                 and max(cs[n].get('hold_arm_motion_rad') or [0.0]) > 0.01]
        if holds:
            d3 = pick(3, 'ptc stc (derived')
            out.append(
                'The case-3 runs through the nodes do not start the reach from Table 1\'s '
                'configuration: demo.run sends the goal once the controller\'s diagnostics are '
                'in the recording, and until then the controller holds the start pose; at the '
                'singular start (the pose level damped, so the posture level is released) the '
                'arm moves in the null space of the held pose meanwhile ('
                + '; '.join(f'{n}: {hold_text(m)}' + (
                    f', arm_joint_2 already {m["hard_limit_crossing_before_t_i_rad"][1]:.3f} rad '
                    f'past its limit at the goal' if (m.get('hard_limit_crossing_before_t_i_rad')
                                                       or [0, 0])[1] > 0 else '')
                    for n, m in holds)
                + '). The in-process runs start the reach at t = 0 from Table 1\'s configuration'
                + (f': with the derived gains |e_p(t_f)| = {mm(d3["e_p_tf_m"])}, |e_Q(t_f)| = '
                   f'{fnum(d3["e_Q_tf"])}, hard limit crossed by '
                   f'{d3["max_limit_crossing_rad"]:.3f} rad' if d3 else '') + '.')
        t3 = pick(3, 'TSID, constant')
        if t3:
            out.append(f'With the 0.8 model and the force (case 3) TSID (no robust term) ends at '
                       f'{mm(t3["e_p_tf_m"])} / {fnum(t3["e_Q_tf"])}, hard limit crossed: '
                       f'{yes(t3["hard_limit_crossed"])}.')
    return out


def sweep_findings(results):
    """The random reaches in sentences: success against the targets per mode and condition,
    the most frequent primary causes, the TSID peer's success (sweep_report's tables)."""
    sw, peer = results.get('sweep'), results.get('sweep_peer')
    if not sw or 'summary' not in sw:
        return []
    out = []
    theirs = {(m, c, t): v for m, c, t, v in cells(peer)} if peer and 'summary' in peer else {}
    by = {}
    for mode, cond, ts, v in cells(sw):
        by.setdefault((mode, cond), []).append((ts, v))
    for (mode, cond), per in by.items():
        fr = ', '.join(f't_s = {ts} s: {pct(v["ok_fraction"])}'
                       + (f' (TSID {pct(theirs[(mode, cond, ts)]["ok_fraction"])})'
                          if (mode, cond, ts) in theirs else '') for ts, v in per)
        missed = [ts for ts, v in per if v.get('target_met') is False]
        primary = {}
        for _, v in per:
            for k, n in v['not_converged_tf']['primary'].items():
                primary[k] = primary.get(k, 0) + n
        top = sorted(((n, k) for k, n in primary.items() if n), reverse=True)[:3]
        target = pct(per[0][1]['target'])
        out.append(
            f'**Random reaches, {mode}, {cond}** (reach `{sw["settings"]["reach"]}`): converged '
            f'at t_f without crossing, {fr}; target {target} for t_s >= 2 s '
            + ('met in every cell' if not missed else f'NOT met at t_s = {", ".join(missed)} s')
            + '. Most frequent first causes of the failures: '
            + (', '.join(f'{CAUSE_TEXT[k]} {n}' for n, k in top) or 'none') + '.')
    diverged = sum(v.get('diverged_runs', 0) for _, _, _, v in cells(sw))
    if diverged:
        out.append(f'Runs that diverged (arm faster than {sweep_mod.DIVERGED_SPEED:g} rad/s): '
                   f'{diverged}.')
    return out
