"""``ptc demo``: sim + controller + recorder as separate ROS 2 processes, one goal, plots.

Starts the three nodes on an isolated localhost graph, waits for the first state, sends
Table 1's goal, runs until t_i + t_s + 2 s of sim time, stops every node with SIGINT (by
pid), writes the MCAP and the figures beside it and prints a one-screen summary computed
from the recording.
"""
import argparse
import json
import math
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ptc_controller.tools import launcher as launch

CASE_DEFAULTS = {  # the paper's Section 5: case 3 carries the model error and disturbance
    1: dict(model_scale=1.0, disturbance=False),
    2: dict(model_scale=1.0, disturbance=False),
    3: dict(model_scale=0.8, disturbance=True),
}
AFTER_TF_S = 2.0
START_TIMEOUT_S = 90.0  # first state / first command, on a loaded 2-core machine


@dataclass
class Scenario:
    case: int = 3
    controller: str = 'stc'
    gains: str = 'derived'
    model_scale: float = None
    disturbance: bool = None
    t_s: float = None
    duration: float = None  # sim seconds after t_i (default t_s + 2)
    mode: str = 'lockstep'
    out: Path = Path('demo_out/demo.mcap')
    extra_meta: dict = field(default_factory=dict)

    def resolved(self):
        d = CASE_DEFAULTS[self.case]
        if self.model_scale is None:
            self.model_scale = d['model_scale']
        if self.disturbance is None:
            self.disturbance = d['disturbance']
        return self


def git_revision():
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True,
                             text=True, timeout=5, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or 'unknown'
    except Exception:
        return 'unknown'


def child_commands(sc, gains_t_s):
    ptc = launch.PTC
    sim = [ptc, 'sim', '--case', sc.case, f'--{sc.mode}']
    if sc.mode == 'lockstep':  # the reach starts at t = 0 from Table 1's configuration
        sim.append('--hold-until-goal')
    if sc.disturbance:
        sim.append('--disturbance')
    ctl = [ptc, 'controller', '--controller', sc.controller, '--gains', sc.gains,
           '--model-scale', sc.model_scale]
    if sc.t_s is not None:
        ctl += ['--t-s', sc.t_s]
    meta = dict(case=sc.case, controller=sc.controller, gains=sc.gains,
                model_scale=sc.model_scale, disturbance=sc.disturbance, t_s=gains_t_s,
                mode=sc.mode, git_revision=git_revision(), **sc.extra_meta)
    rec = [ptc, 'record', '-o', sc.out]
    for k, v in meta.items():
        rec += ['--meta', f'{k}={v}']
    return sim, ctl, rec, meta


def recorded(path, topic):
    """True once the (still open) recording holds a message of ``topic``."""
    from ptc_msgs_py.bag import recover
    try:
        return bool(recover(path, topics=[topic]).get(topic))
    except (OSError, ValueError):
        return False


def send_goal(probe, position, quat, alive=()):
    """Publish the goal until the controller opens its window; returns (t_i, t_f).

    A matched writer is not yet a matched reader, so a single volatile publish can be lost;
    a resend happens only while no window is open, so the goal is applied exactly once.
    """
    from ptc_msgs_py.conversions import fill_pose
    from ptc_msgs_py.topics import GOAL, message_class
    pub = probe.publisher(GOAL)
    launch.wait_for(lambda: pub.get_subscription_count() > 0, 30, 'the controller on /goal_pose')
    msg = fill_pose(message_class(GOAL.type)(), 0.0, position, quat)
    for _ in range(15):
        pub.publish(msg)
        try:
            return launch.wait_for(lambda: window_of(probe), 2.0, 'the goal window',
                                   alive=alive)
        except TimeoutError:
            continue
    raise TimeoutError('the controller never opened a window for the goal on /goal_pose')


def window_of(probe):
    msg = probe.latest('/ptc/window')
    if msg is None or not math.isfinite(msg.position[0]):
        return None
    return msg.position[0], msg.position[1]


def sim_time(probe):
    msg = probe.latest('/joint_states')
    return None if msg is None else msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def run(sc: Scenario, progress=print):
    """Run one scenario end to end; returns (metrics dict, list of figure paths)."""
    from ptc_controller.core import cases
    from ptc_controller.tools import metrics
    from ptc_controller.core import gains as params
    from ptc_msgs_py import topics as T
    sc.resolved()
    gains_t_s = sc.t_s if sc.t_s is not None else params.load_gains(sc.gains).t_s
    duration = sc.duration if sc.duration is not None else gains_t_s + AFTER_TF_S
    sc.out = Path(sc.out)
    sc.out.parent.mkdir(parents=True, exist_ok=True)
    if sc.out.exists():
        sc.out.unlink()
    logs = sc.out.with_suffix('')
    logs = logs.parent / (logs.name + '_logs')
    logs.mkdir(exist_ok=True)
    launch.isolate_environment(launch.choose_domain_id())
    sim_cmd, ctl_cmd, rec_cmd, meta = child_commands(sc, gains_t_s)
    probe = launch.TopicProbe('ptc_demo')
    for topic in (T.JOINT_STATES, T.WINDOW, T.TASK_ERROR, T.COMMANDS):
        probe.subscribe(topic, keep='last')
    children = []
    try:
        rec = launch.Child(rec_cmd, logs / 'record.log', name='recorder')
        children.append(rec)
        launch.wait_for(lambda: probe.node.count_subscribers(T.JOINT_STATES.name) >= 2,
                        START_TIMEOUT_S, 'the recorder to subscribe', alive=children)
        sim = launch.Child(sim_cmd, logs / 'sim.log', name='sim')
        children.append(sim)
        probe.wait_for_messages(T.JOINT_STATES.name, 1, START_TIMEOUT_S, alive=children)
        ctl = launch.Child(ctl_cmd, logs / 'controller.log', name='controller')
        children.append(ctl)
        probe.wait_for_messages(T.COMMANDS.name, 1, START_TIMEOUT_S, alive=children)
        # Graph discovery is not reader matching: wait until the controller's diagnostics
        # are actually in the file (the recorder flushes at least every 0.5 s).
        launch.wait_for(lambda: recorded(sc.out, T.TASK_ERROR.name), START_TIMEOUT_S,
                        'controller diagnostics in the recording', interval=0.1,
                        alive=children)
        position, quat = cases.goal()
        t_i, t_f = send_goal(probe, position, quat, alive=children)
        progress(f'goal accepted at t_i = {t_i:.3f} s, window ends at t_f = {t_f:.3f} s; '
                 f'running to t = {t_i + duration:.3f} s')
        watch(probe, t_i, t_i + duration, children, progress)
    finally:
        # controller and sim first, the recorder last so it sees everything
        stop_order = [c for c in children if c.name != 'recorder'] + \
                     [c for c in children if c.name == 'recorder']
        codes = {c.name: c.stop() for c in stop_order}
        probe.close()
    bad = {k: v for k, v in codes.items() if v != 0}
    if bad:
        raise RuntimeError(f'nodes did not exit cleanly: {bad} (logs in {logs})')
    result = metrics.run_metrics(sc.out)
    result['settings'] = meta
    figures = write_figures(sc.out)
    (sc.out.with_suffix('.json')).write_text(json.dumps(result, indent=2, default=float))
    return result, figures


def watch(probe, t_i, t_end, children, progress):
    """Wait until sim time reaches t_end, printing progress once per sim second."""
    next_report = math.floor(t_i) + 1.0
    wall0 = time.monotonic()
    while True:
        t = sim_time(probe)
        for child in children:
            if not child.alive():
                raise RuntimeError(f'{child.name} exited early:\n{child.tail()}')
        if t is not None and t >= t_end:
            return
        if t is not None and t >= next_report:
            err = probe.latest('/ptc/task_error')
            e_p = math.sqrt(sum(v * v for v in err.position[:3])) if err else math.nan
            e_q = math.sqrt(sum(v * v for v in err.position[3:6])) if err else math.nan
            rate = (t - t_i) / max(time.monotonic() - wall0, 1e-9)
            progress(f'  t - t_i = {t - t_i:5.2f} s   |e_p| = {e_p * 1e3:9.4f} mm   '
                     f'|e_Q| = {e_q:.2e}   ({rate:.2f}x real time)')
            next_report += 1.0
        time.sleep(0.02)


def write_figures(mcap_path):
    try:
        from ptc_controller.tools.figures import write_figures as write
    except ImportError as exc:
        print(f'(figures unavailable: {exc})', file=sys.stderr)
        return []
    out_dir = Path(mcap_path).with_suffix('')
    out_dir = out_dir.parent / (out_dir.name + '_figures')
    return write(mcap_path, out_dir)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='ptc demo', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--case', type=int, choices=(1, 2, 3), default=3,
                    help="Table 1 case (default 3: model scale 0.8 + 2 sin t N disturbance)")
    ap.add_argument('--controller', choices=('stc', 'pd'), default='stc')
    ap.add_argument('--gains', default='derived', help='gain set (derived, paper, or a name)')
    ap.add_argument('--model-scale', type=float, default=None,
                    help='override the case default (1.0 for cases 1-2, 0.8 for case 3)')
    dist = ap.add_mutually_exclusive_group()
    dist.add_argument('--disturbance', dest='disturbance', action='store_true', default=None)
    dist.add_argument('--no-disturbance', dest='disturbance', action='store_false')
    ap.add_argument('--t-s', type=float, default=None, help='override the gain set t_s [s]')
    ap.add_argument('--duration', type=float, default=None,
                    help='sim seconds after the goal (default t_s + 2)')
    ap.add_argument('--out', type=Path, default=Path('demo_out/demo.mcap'))
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', dest='mode', action='store_const', const='lockstep')
    mode.add_argument('--realtime', dest='mode', action='store_const', const='realtime')
    ap.set_defaults(mode='lockstep')
    return ap.parse_args(argv)


def main(argv=None) -> int:
    from ptc_controller.tools import metrics
    a = parse_args(sys.argv[1:] if argv is None else argv)
    sc = Scenario(case=a.case, controller=a.controller, gains=a.gains,
                  model_scale=a.model_scale, disturbance=a.disturbance, t_s=a.t_s,
                  duration=a.duration, mode=a.mode, out=a.out).resolved()
    print(f'ptc demo: case {sc.case}, {sc.controller} controller, gains {sc.gains}, model '
          f'scale {sc.model_scale}, disturbance {"on" if sc.disturbance else "off"}, {sc.mode}')
    try:
        result, figures = run(sc)
    except (RuntimeError, TimeoutError) as exc:
        print(f'ptc demo: failed: {exc}', file=sys.stderr)
        return 1
    print('\n'.join(metrics.summary_lines(result)))
    print(f'recording: {sc.out}  (open it in Foxglove; layout: share/ptc_controller/config/'
          'foxglove_layout.json)')
    for path in figures:
        print(f'figure: {path}')
    return 0
