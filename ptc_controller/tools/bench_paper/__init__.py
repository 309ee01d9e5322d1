"""``ptc bench paper --out DIR``: does Section 5 of the paper hold, and how far past it?

1. The paper's runs, end to end through the real nodes (``demo.run``: sim, controller and
   recorder as separate ROS 2 processes, lockstep), every figure of merit computed from the
   recording (``metrics.run_metrics``): case1, case2 (perfect model, no disturbance), case3
   (model x 0.8, 2 sin(t) N force; stc, the paper's gains), case3_derived (gains derived from
   the measured disturbance, config/gains_derived.yaml), case3_pd (the PD-like baseline).
   t_s = 4 s; DIR/<name>.mcap, DIR/<name>_figures/*.png.
2. The gain derivation, re-checked in-process (``gains.derive_from_run`` and a check run with
   the committed gain set): measured bounds, condition, margin, coverage.
3. A seeded sweep of random reaches (``sweep.py``; in-process, no ROS).
4. The TSID peer on the same URDF and World (in-process), side by side with stc and pd.

Writes DIR/results.json (interface.md's schema plus more keys), DIR/report.md and
DIR/headline.md (the table pasted into the README).

Modules: ``cli`` (options, main), ``runs`` (the runs and checks, results.json's parts),
``figures``, ``report`` (report.md, headline.md), ``findings`` (its "What we found"),
``format`` (numbers and JSON-safe values).
"""
from ptc_controller.tools.bench_paper.cli import main, parse_args  # noqa: F401
from ptc_controller.tools.bench_paper.findings import findings  # noqa: F401
from ptc_controller.tools.bench_paper.format import clean, fnum, mm  # noqa: F401
from ptc_controller.tools.bench_paper.report import headline_table, write_report  # noqa: F401
from ptc_controller.tools.bench_paper.runs import (RUNS, case3_sag, gains_check,  # noqa: F401
                                                  peer_runs, run_ros, targets,
                                                  use_goal_errors)
