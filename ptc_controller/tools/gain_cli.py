"""``ptc gains``: derive super-twisting gains (``gain_derivation``) and write them as a gain set."""
import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

from ptc_controller.core import gains as params
from ptc_controller.core import paths
from ptc_controller.core.controller import REACH_MODES
from ptc_controller.tools import gain_derivation as G
from ptc_controller.tools import gain_reaches
from ptc_controller.tools.revision import git_revision


def default_out_dir():
    """./config of a source checkout when run from one, else the installed config dir."""
    local = Path.cwd() / 'config'
    if (local / 'controller.yaml').is_file():
        return local
    return paths.config_path('controller.yaml').parent


def write_gain_set(path, name, base, k1, k2, provenance, derivation):
    """config/gains_<name>.yaml: the base set's other gains, derived k1/k2, provenance."""
    values = base.as_dict()
    values.pop('t_s', None)
    values['k1'] = [round(float(v), 6) for v in k1]
    values['k2'] = [round(float(v), 6) for v in k2]
    doc = {'name': name, 'provenance': provenance, 'derivation': derivation}
    doc.update(values)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w') as fh:
        fh.write(f'# Gain set "{name}", written by `ptc gains` (ptc_controller/gains.py).\n')
        yaml.safe_dump(doc, fh, sort_keys=False, width=100)
    return path


def _vec(values, name):
    if values is None:
        return None
    if len(values) not in (1, 6):
        raise ValueError(f'--{name} takes 1 or 6 values (x, y, z, qx, qy, qz)')
    return np.broadcast_to(np.asarray(values, float), (6,)).copy()


def _from_run(args, base):
    case = int(str(args.from_run).removeprefix('case'))
    res = G.derive_from_run(case, base, margin=args.margin, b_min=args.b_min,
                          model_scale=args.model_scale, disturbance=not args.no_disturbance,
                          smooth=args.smooth, max_iterations=args.iterations,
                          k1=_vec(args.k1, 'k1'))
    last = res['kept']
    print(f'ptc gains: bounds covered by the gains in the run made with them (margin '
          f'{args.margin}): {res["covered"]} after {len(res["history"]) - 1} derivation(s)')
    source = {
        'run': f'case {case}, in-process World + controller (goal at t = 0, t_s = '
               f'{base.t_s:g} s, {base.t_s + 2:g} s recorded), model scale {args.model_scale}, '
               f'disturbance '
               f'{"none" if args.no_disturbance else "PaperDisturbance(2.0, (1,1,1))"}, '
               f'base gains {args.base}',
        'measurement': 'psi_k = (e\'_{k+1} - e\'_k)/dt - b_min a_k + (1 - b_min)(k_fr eps2_k - '
                       f'ff_k); moving average of {args.smooth} sample(s) (1 = none), then '
                       'finite difference for psi\'; max over the regular periods (pose level not '
                       f'damped, |u - a| <= {G.DEFICIT_TOL:g}, no torque clamped)',
    }
    return _result(res, last, source)


def _result(res, last, source):
    """(L, M, k1, k2, b_min, source with the fixed point's verdicts, covered)."""
    source.update({
        'iterations': res['history'],
        'bounds_covered': res['covered'],
        'stopped': res.get('stopped'),
        'b_identified_min': round(res['b_identified_min'], 4),
        'covered_with_identified_b_no_margin': res['covered_with_identified_b'],
        'achieved_margin_final': list(last.get('achieved_margin') or []),
    })
    return res['L'], res['M'], res['k1'], res['k2'], res['b_min'], source, res['covered']


def _from_reaches(args, base):
    # deferred: the sweep (pybullet) is needed only for this source of bounds
    from ptc_controller.tools.sweep import make_problems
    problems = make_problems(args.from_reaches, args.seed)
    res = gain_reaches.derive_from_reaches(problems, base, margin=args.margin, b_min=args.b_min,
                                model_scale=args.model_scale,
                                disturbance=not args.no_disturbance, smooth=args.smooth,
                                max_iterations=args.iterations, k1=_vec(args.k1, 'k1'),
                                reach=args.reach)
    last = res['kept']
    print(f'ptc gains: bounds of {len(problems)} reaches covered by the gains in the runs made '
          f'with them (margin {args.margin}): {res["covered"]} after '
          f'{len(res["history"]) - 1} derivation(s); {last["converged_tf"]}/{len(problems)} '
          f'converged at t_f with the gains kept')
    source = {
        'reaches': f'{len(problems)} seeded random reaches (tools/sweep.make_problems, seed '
                   f'{args.seed}: start and goal configurations with the arm outside its '
                   f'buffers, goal = FK), in-process World + controller (reach {args.reach}, '
                   f'goal at t = 0, t_s = {base.t_s:g} s, {base.t_s + 2:g} s recorded), model '
                   f'scale {args.model_scale}, disturbance '
                   f'{"none" if args.no_disturbance else "PaperDisturbance(2.0, (1,1,1))"}, '
                   f'base gains {args.base}',
        'measurement': 'as for a single run, per reach; the bounds of a round are the maxima '
                       'over the reaches that converged in it (bounds_from_reaches; '
                       'M_all_reaches: over every reach)',
    }
    return _result(res, last, source)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='ptc gains', description=G.__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--L', type=float, nargs='+', help='|psi| bound(s): 1 or 6 values')
    ap.add_argument('--M', type=float, nargs='+', help="|psi'| bound(s): 1 or 6 values")
    ap.add_argument('--from-run', metavar='caseN',
                    help='measure the bounds in in-process closed loops (e.g. case3) until '
                         'self-consistent')
    ap.add_argument('--from-reaches', type=int, metavar='N',
                    help='measure the bounds over N seeded random reaches (tools/sweep.py '
                         'problems, --seed) until self-consistent for all of them')
    ap.add_argument('--seed', type=int, default=1000,
                    help='seed of the --from-reaches problems (default 1000; the sweep of '
                         '`ptc bench paper` uses 0, so the gains are not fitted to it)')
    ap.add_argument('--reach', choices=REACH_MODES, default='goal_aware',
                    help="the controller's reach in the --from-reaches runs (default "
                         "goal_aware)")
    ap.add_argument('--margin', type=float, default=1.1, help='multiplier > 1 (default 1.1)')
    ap.add_argument('--b-min', type=float, default=None,
                    help='lower bound of the control coefficient b in (0, 1] (default: '
                         'min(model scale, 1) with --from-run, 1 with --L/--M)')
    ap.add_argument('--k1', type=float, nargs='+', help='fix k1 (1 or 6 values)')
    ap.add_argument('--name', default='derived', help='writes config/gains_<NAME>.yaml')
    ap.add_argument('--base', default='paper', help='gain set for the other gains/first run')
    ap.add_argument('--model-scale', type=float, default=0.8)
    ap.add_argument('--no-disturbance', action='store_true')
    ap.add_argument('--iterations', type=int, default=6,
                    help='maximum number of derive/re-measure rounds (default 6)')
    ap.add_argument('--smooth', type=int, default=G.DEFAULT_SMOOTH,
                    help='centred moving-average samples before differentiating psi '
                         f'(default {G.DEFAULT_SMOOTH})')
    ap.add_argument('--out-dir', default=None, help='default: ./config or the installed one')
    args = ap.parse_args(argv)
    if args.from_run and args.from_reaches:
        ap.error('give --from-run or --from-reaches, not both')
    if not (args.from_run or args.from_reaches) and (args.L is None or args.M is None):
        ap.error('give --L and --M, --from-run caseN or --from-reaches N')
    return args


def derivation_record(args, argv, base, L, M, k1, b_min, source):
    """The gain set's ``derivation`` block: condition, bounds, inputs and provenance."""
    return {'condition': G.CONDITION, 'margin': float(args.margin),
           'b_min': float(b_min),
           'b_min_reason': ('controller model = model_scale x every inertial parameter '
                            '-> b = model_scale exactly (gains.py docstring)'
                            if (args.from_run or args.from_reaches) and args.b_min is None else
                            'given' if args.b_min is not None else
                            'default 1 (no control-coefficient uncertainty)'),
           'k1_rule': G.K1_RULE if args.k1 is None else 'given',
           'L': [round(float(v), 6) for v in L], 'M': [round(float(v), 6) for v in M],
           'k2_lower_bound': [round(float(v), 6) for v in
                              np.maximum(G.k2_lower_bound(k1, M, b_min),
                                         G.heuristic_k2(L, base.t_s, b_min))],
           'coordinates': list(G.TASK_COORDS), 'source': source,
           'command': 'ptc gains ' + ' '.join(argv if argv is not None
                                              else sys.argv[1:]),
           'git_revision': git_revision()}


def main(argv=None):
    args = parse_args(argv)
    covered = None
    try:
        base = params.load_gains(args.base)
        if args.from_run or args.from_reaches:
            derive_fn = _from_run if args.from_run else _from_reaches
            L, M, k1, k2, b_min, source, covered = derive_fn(args, base)
            if k1 is None:
                raise ValueError('no derivation was made (--iterations 0?)')
        else:
            b_min = G._check_b_min(1.0 if args.b_min is None else args.b_min)
            L, M = _vec(args.L, 'L'), _vec(args.M, 'M')
            k1, k2 = G.derive(L, M, args.margin, base.t_s, k1_min=min(base.k1),
                              k1=_vec(args.k1, 'k1'), b_min=b_min)
            source = {'bounds': 'given on the command line'}
    except ValueError as exc:
        print(f'ptc gains: {exc}', file=sys.stderr)
        return 2
    derivation = derivation_record(args, argv, base, L, M, k1, b_min, source)
    provenance = (f'derived by `ptc gains` from |psi| <= L, |psi\'| <= M per coordinate, '
                  f'b in [{b_min:g}, 1], margin {args.margin}; other gains from the '
                  f'"{args.base}" set' + ('' if covered is None else
                                          f'; bounds covered: {covered}'))
    out_dir = Path(args.out_dir) if args.out_dir else default_out_dir()
    path = write_gain_set(out_dir / f'gains_{args.name}.yaml', args.name, base, k1, k2,
                          provenance, derivation)
    print(f'ptc gains: k1 = {np.round(k1, 3).tolist()}')
    print(f'ptc gains: k2 = {np.round(k2, 3).tolist()}')
    print(f'ptc gains: wrote {path}')
    return 0 if covered is not False else 1


if __name__ == '__main__':
    sys.exit(main())
