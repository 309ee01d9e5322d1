"""``ptc bench paper``'s figures: the sweep's errors and torques, the TSID peer's case-1 errors."""
import numpy as np

from ptc_controller.core import cases as C
from ptc_controller.core.robot import TORQUE_LIMIT_NM
from ptc_controller.tools import sweep
from ptc_controller.tools.bench_paper.runs import AFTER_S, T_S, peer_label
from ptc_controller.tools.metrics import ORIENTATION_BOUND, POSITION_BOUND_M

MODE_COLORS = (('independent', 'tab:blue'), ('chained', 'tab:orange'))


def sweep_figure(sweep_result, out_dir):
    """sweep_errors.png: |e_p(t_f)|, |e_Q(t_f)| and peak commanded torque per run, by t_s
    (independent reaches left of each tick, chained right)."""
    try:  # deferred: matplotlib, optional
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return None
    runs = [r for r in sweep_result['runs'] if 'error' not in r]
    conds = list(sweep_result['settings']['conditions'])
    t_s_values = sweep_result['settings']['t_s_values']
    fig = Figure(figsize=(12, 3.6 * len(conds)))
    FigureCanvasAgg(fig)
    keys = (('e_p_tf_m', '|e_p(t_f)| [m]', POSITION_BOUND_M),
            ('e_Q_tf', '|e_Q(t_f)|', ORIENTATION_BOUND),
            ('peak_commanded_torque_nm', 'peak commanded |tau| [N m]', TORQUE_LIMIT_NM))
    rng = np.random.default_rng(0)
    for i, cond in enumerate(conds):
        for j, (key, label, bound) in enumerate(keys):
            ax = fig.add_subplot(len(conds), 3, 3 * i + j + 1)
            for k, ts in enumerate(t_s_values):
                for m, (mode, color) in enumerate(MODE_COLORS):
                    y = np.array([r[key] for r in runs if r['condition'] == cond
                                  and r['t_s'] == ts and r.get('mode', 'independent') == mode])
                    y = np.maximum(y, 1e-9)
                    ax.scatter(k - 0.2 + 0.4 * m + rng.uniform(-0.12, 0.12, y.size), y, s=6,
                               alpha=0.5, color=color, label=mode if k == 0 else None)
            if i == 0 and j == 0:
                ax.legend(fontsize=7, loc='upper right')
            ax.axhline(bound, color='k', ls='--', lw=0.8)
            ax.set_yscale('log')
            ax.set_xticks(range(len(t_s_values)))
            ax.set_xticklabels([f't_s={ts:g}' for ts in t_s_values])
            ax.set_ylabel(label)
            ax.grid(True, which='major', alpha=0.3)
            if j == 0:
                ax.set_title(sweep_result['settings']['conditions'][cond].get('text', cond),
                             loc='left', fontsize=9)
    fig.tight_layout()
    path = out_dir / 'sweep_errors.png'
    fig.savefig(path, dpi=90)
    return path


def peer_figure(out_dir, case=1):
    """peer_case1.png: |e_p|, |e_Q| over time for stc, pd and TSID on Table 1 case 1."""
    try:  # deferred: matplotlib, optional
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return None
    fig = Figure(figsize=(11, 4))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for ctl, gains in (('stc', 'paper'), ('pd', 'paper'), ('tsid-constant', None),
                       ('tsid-minjerk', None)):
        try:
            r = sweep.simulate(C.start(case)[0], C.goal(), ctl, gains or 'paper', T_S, 1.0, False,
                               AFTER_S, trace=True)
        except ImportError:
            continue
        tr = r['trace']
        ax1.semilogy(tr['t'], np.maximum(tr['e_p'], 1e-9), label=peer_label(ctl, gains))
        ax2.semilogy(tr['t'], np.maximum(tr['e_Q'], 1e-9), label=peer_label(ctl, gains))
    for ax, label, bound in ((ax1, '|e_p| [m]', POSITION_BOUND_M),
                             (ax2, '|e_Q|', ORIENTATION_BOUND)):
        ax.axhline(bound, color='k', ls='--', lw=0.8)
        ax.axvline(T_S, color='k', ls='-.', lw=0.8)
        ax.set_xlabel('t - t_i [s]')
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    ax1.legend(fontsize=8)
    ax1.set_title(f'Table 1 case {case}, in-process, same World', loc='left', fontsize=9)
    fig.tight_layout()
    path = out_dir / f'peer_case{case}.png'
    fig.savefig(path, dpi=90)
    return path
