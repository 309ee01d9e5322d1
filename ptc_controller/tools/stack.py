"""The one launcher of the node stack (recorder + sim + controller as separate ROS 2 processes),
shared by ``ptc demo``, ``ptc bench paper`` (through the demo), ``ptc bench perf`` and the tests.

A :class:`Scenario` says what to run (Table 1 case, controller, gains, mode, recording, extra
node options); :class:`Stack` starts it on a fresh isolated localhost domain, waits for each
node on conditions (never sleeps), sends goals until the controller accepts them and stops
every node by its pid. The process primitives are in :mod:`ptc_controller.tools.launcher`.
"""
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from ptc_controller.tools import launcher as launch
from ptc_controller.tools.revision import git_revision
from ptc_msgs_py import topics as T
from ptc_msgs_py.bag import recover
from ptc_msgs_py.conversions import fill_pose
from ptc_sim.choices import ENGINES, PLANTS

# The paper's Section 5 per Table 1 case: case 3 carries the model error and the disturbance.
CASE_SETTINGS = {
    1: dict(model_scale=1.0, disturbance=False),
    2: dict(model_scale=1.0, disturbance=False),
    3: dict(model_scale=0.8, disturbance=True),
}
START_TIMEOUT_S = 90.0  # a node's first sign of life, on a loaded 2-core machine


@dataclass
class Scenario:
    """One run of the stack; None fields take the case's settings (CASE_SETTINGS)."""
    case: int = 3
    controller: str = 'stc'
    gains: str = 'derived'
    reach: str = None       # 'goal_aware' | 'paper'; None: the controller's controller.yaml
    model_scale: float = None
    disturbance: bool = None
    t_s: float = None
    duration: float = None  # sim seconds after t_i (default t_s + 2)
    mode: str = 'lockstep'
    engine: str = ENGINES[0]      # the simulator's (ptc sim --engine, --plant)
    plant: str = PLANTS[0]
    out: Path = Path('demo_out/demo.mcap')  # the recording; logs in <out stem>_logs/
    extra_meta: dict = field(default_factory=dict)
    recorder: bool = True
    hold_until_goal: bool = None  # sim --hold-until-goal (default: in lockstep)
    stats: bool = False           # sim and controller --stats files in the logs directory
    sim_extra: tuple = ()
    ctl_extra: tuple = ()

    def resolved(self):
        d = CASE_SETTINGS[self.case]
        if self.model_scale is None:
            self.model_scale = d['model_scale']
        if self.disturbance is None:
            self.disturbance = d['disturbance']
        if self.hold_until_goal is None:
            self.hold_until_goal = self.mode == 'lockstep'
        self.out = Path(self.out)
        return self

    @property
    def logs(self) -> Path:
        stem = self.out.with_suffix('')
        return stem.parent / (stem.name + '_logs')


def node_commands(sc: Scenario, gains_t_s=None):
    """(sim, controller, recorder) command lines and the recording's ``ptc`` metadata."""
    ptc = launch.PTC
    sim = [ptc, 'sim', '--case', sc.case, f'--{sc.mode}', '--engine', sc.engine,
           '--plant', sc.plant]
    if sc.hold_until_goal:  # the reach starts at t = 0 from Table 1's configuration
        sim.append('--hold-until-goal')
    if sc.disturbance:
        sim.append('--disturbance')
    ctl = [ptc, 'controller', '--controller', sc.controller, '--gains', sc.gains,
           '--model-scale', sc.model_scale]
    if sc.t_s is not None:
        ctl += ['--t-s', sc.t_s]
    if sc.reach is not None:
        ctl += ['--reach', sc.reach]
    if sc.stats:
        sim += ['--stats', sc.logs / 'sim_stats.json']
        ctl += ['--stats', sc.logs / 'controller_stats.json']
    meta = dict(case=sc.case, controller=sc.controller, gains=sc.gains,
                reach=sc.reach or 'controller.yaml', model_scale=sc.model_scale, disturbance=sc.disturbance,
                t_s=sc.t_s if gains_t_s is None else gains_t_s, mode=sc.mode,
                engine=sc.engine, plant=sc.plant,
                git_revision=git_revision(), **sc.extra_meta)
    rec = [ptc, 'record', '-o', sc.out]
    for k, v in meta.items():
        rec += ['--meta', f'{k}={v}']
    return sim + list(sc.sim_extra), ctl + list(sc.ctl_extra), rec, meta


def recorded(path, topic):
    """True once the (still open) recording holds a message of ``topic``."""
    try:
        return bool(recover(path, topics=[topic]).get(topic))
    except (OSError, ValueError):
        return False


def stamp_seconds(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class Stack:
    """recorder (optional) + sim + controller of a Scenario, on a fresh isolated domain.

    ``watch``: topics the probe keeps the latest message of (then the start also waits for
    the first message of /joint_states and of the commands when watched, not only for
    their publishers). /ptc/goal (the goals the controller accepted) is always kept.
    """

    def __init__(self, sc: Scenario, watch=(), probe_name='ptc_stack', gains_t_s=None):
        self.sc = sc.resolved()
        self.watch = tuple(watch)
        self.probe_name = probe_name
        self.sim_cmd, self.ctl_cmd, self.rec_cmd, self.meta = node_commands(self.sc, gains_t_s)
        self.logs = self.sc.logs
        self.sim_stats = self.logs / 'sim_stats.json'
        self.ctl_stats = self.logs / 'controller_stats.json'
        self.mcap = self.sc.out
        self.children = {}
        self.probe = None
        self.goal_pub = None

    def alive(self):
        return list(self.children.values())

    def _watched(self, topic):
        return any(t.name == topic.name for t in self.watch)

    def _start_child(self, name, args, log):
        self.children[name] = launch.Child(args, self.logs / log, name=name)

    def _wait(self, predicate, what):
        launch.wait_for(predicate, START_TIMEOUT_S, what, alive=self.alive())

    def start(self):
        """Start the nodes in order, each once the previous one is up; returns self."""
        sc = self.sc
        self.logs.mkdir(parents=True, exist_ok=True)
        for f in (self.sim_stats, self.ctl_stats, *([self.mcap] if sc.recorder else [])):
            f.unlink(missing_ok=True)
        launch.isolate_environment(launch.choose_domain_id())
        self.probe = launch.TopicProbe(self.probe_name)
        self.probe.subscribe(T.ACTIVE_GOAL, keep='all')     # one message per accepted goal
        for topic in self.watch:
            self.probe.subscribe(topic, keep='last')
        node = self.probe.node
        own = int(self._watched(T.JOINT_STATES))
        if sc.recorder:
            self._start_child('recorder', self.rec_cmd, 'record.log')
            self._wait(lambda: node.count_subscribers(T.JOINT_STATES.name) > own,
                       'the recorder to subscribe')
        self._start_child('sim', self.sim_cmd, 'sim.log')
        self._wait_for_topic(T.JOINT_STATES, 'the simulator')
        self._start_child('controller', self.ctl_cmd, 'controller.log')
        self._wait_for_topic(T.COMMANDS, 'the controller')
        if sc.recorder:
            # Graph discovery is not reader matching: wait until the controller's diagnostics
            # are actually in the file (the recorder flushes at least every 0.5 s).
            launch.wait_for(lambda: recorded(self.mcap, T.TASK_ERROR.name), START_TIMEOUT_S,
                            'controller diagnostics in the recording', interval=0.1,
                            alive=self.alive())
        self.goal_pub = self.probe.publisher(T.GOAL)
        self._wait(lambda: self.goal_pub.get_subscription_count() > 0,
                   'the controller on /goal_pose')
        return self

    def _wait_for_topic(self, topic, who):
        if self._watched(topic):
            self.probe.wait_for_messages(topic.name, 1, START_TIMEOUT_S, alive=self.alive())
        else:
            self._wait(lambda: self.probe.node.count_publishers(topic.name) >= 1, who)

    def sim_time(self):
        """The latest sim time the probe saw (/joint_states, else /ptc/sim_status, when
        watched), else 0.0 (a lockstep sim holding its start)."""
        for topic in (T.JOINT_STATES, T.SIM_STATUS):
            msg = self.probe.latest(topic.name) if self._watched(topic) else None
            if msg is not None:
                return stamp_seconds(msg)
        return 0.0

    def goal_message(self, position, quat):
        """A goal PoseStamped stamped with the sim time it is sent at (``sim_time``), so a
        recording shows when it was sent whatever its receive (log) time."""
        return fill_pose(T.message_class(T.GOAL.type)(), self.sim_time(), position, quat)

    def send_goal(self, position, quat, timeout=30.0, resend=10.0):
        """Publish the goal, again every ``resend`` s until the controller echoes it on
        /ptc/goal; returns its t_i from the echo.

        The controller's reader has matched the probe's writer (``start`` waits for it): a
        volatile message sent before that is lost, one sent after it is delivered
        (reliable). The resend is the fallback for a match seen on one side only; it is long
        because the echo comes after the goal-aware plan, which a loaded host can stretch
        past 2 s (a copy the controller ignores, but the recording would hold the goal
        twice)."""
        name = T.ACTIVE_GOAL.name
        n = self.probe.count(name)
        deadline = time.monotonic() + timeout
        while True:
            self.goal_pub.publish(self.goal_message(position, quat))
            left = max(deadline - time.monotonic(), 0.01)
            try:
                launch.wait_for(lambda: self.probe.count(name) > n, min(resend, left),
                                'the controller to accept the goal', alive=self.alive())
                break
            except TimeoutError:
                if time.monotonic() >= deadline:   # its log says whether it saw the goal
                    raise TimeoutError('the controller never accepted the goal sent on '
                                       '/goal_pose; its log ends:\n'
                                       + self.children['controller'].tail()) from None
        return stamp_seconds(self.probe.received(name)[-1])

    def check_alive(self):
        for child in self.children.values():
            if not child.alive():
                raise RuntimeError(f'{child.name} exited early:\n{child.tail()}')

    def stop(self, order=('controller', 'sim', 'recorder')):
        """Stop the nodes by pid in ``order`` (the recorder last: it sees everything);
        returns {name: exit code} of those started."""
        codes, errors = {}, []
        try:
            for name in [*order, *(n for n in self.children if n not in order)]:
                if name in self.children:
                    try:  # one failing stop must not leave the others running
                        codes[name] = self.children[name].stop()
                    except Exception as exc:  # noqa: BLE001 - re-raised below
                        errors.append(exc)
        finally:
            if self.probe is not None:
                self.probe.close()
                self.probe = None
        if errors:
            raise errors[0]
        return codes

    def load_stats(self, codes):
        """The two nodes' --stats files (written at exit); RuntimeError if one is missing."""
        if not (self.sim_stats.exists() and self.ctl_stats.exists()):
            raise RuntimeError(f'{self.mcap.stem}: stats files missing (exit codes {codes}); '
                               f'logs in {self.logs}')
        return json.loads(self.sim_stats.read_text()), json.loads(self.ctl_stats.read_text())
