"""``ptc bench paper|perf --out DIR``: the benchmark suites (``make bench`` runs both)."""
import importlib
import sys

SUITES = {
    'paper': ('ptc_controller.tools.bench_paper', "the paper's Section 5 runs, gains from the "
              'disturbance, a seeded sweep and the TSID peer'),
    'perf': ('ptc_controller.tools.bench_perf', 'control tick cost, real-time loop quality over '
             'DDS, lockstep speed, side by side with TSID'),
}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help') or argv[0] not in SUITES:
        lines = ['usage: ptc bench <suite> --out DIR [options]', '']
        lines += [f'  {name:<6} {text}' for name, (_, text) in SUITES.items()]
        print('\n'.join(lines), file=sys.stdout if argv and argv[0] in ('-h', '--help')
              else sys.stderr)
        return 0 if argv and argv[0] in ('-h', '--help') else 2
    module = importlib.import_module(SUITES[argv[0]][0])
    return int(module.main(argv[1:]) or 0)
