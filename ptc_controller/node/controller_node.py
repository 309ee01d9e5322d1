"""``ptc controller``: the predefined-time controller as a ROS 2 node (a thin adapter).

On each valid /joint_states it runs one step of ``controller.PredefinedTimeController``,
publishes the 9 actuator torques first (latency matters) and then the stamped
diagnostics. Each valid /goal_pose restarts the TBG window at the sim time of the next
state. Invalid states or goals are rejected with a throttled log line and change nothing:
no command is published for a rejected state, so the simulator's command timeout brakes.

Safety rules (README "Safety and bad input"):
- a state is rejected when its names, lengths or values are bad, when its stamp goes back
  (jitter), or when it is stale: more than STALE_STATE of sim time behind the latest /clock;
- a stamp going back by more than RESTART_JUMP, or going back at all after RESTART_SILENCE
  wall seconds without a valid state, is a new simulator run: the controller resets and
  holds the pose it finds (a goal still pending is dropped);
- a goal whose position is out of reach (PredefinedTimeController.goal_problem) is rejected;
- a torque the simulator would reject (non-finite, or beyond REJECT_FACTOR x --torque-limit)
  is never published: the command is withheld (the simulator brakes) and the controller
  drops to holding the pose of the next state, so it recovers by itself;
- no callback lets an exception escape (a failing step is handled like a withheld command).
"""
import argparse
import sys
import time

import numpy as np

from ptc_controller.node.diagnostics import Diagnostics
from ptc_controller.node.settings import load_settings
from ptc_msgs_py.loop import WaitLoop, add_loop_arguments, apply_scheduling, settle_before_loop
from ptc_msgs_py.rosnode import StopFlag, Throttle, ros_context
from ptc_msgs_py.conversions import InvalidMessage

STALE_STATE = 0.02  # s of sim time on /clock without a valid state -> stale
RESTART_JUMP = 1.0      # s of sim time: a larger backwards stamp jump is a new sim run
RESTART_SILENCE = 0.5   # wall s without a valid state, then any backwards stamp is one too
TORQUE_LIMIT = 20.0     # N m, the actuator limit the simulator clamps to (its default)
REJECT_FACTOR = 10.0    # the simulator rejects a command beyond 10x that limit


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='ptc controller', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--controller', choices=('stc', 'pd'), default=None,
                    help='stc = TBG + super-twisting (the paper), pd = the PD-like baseline')
    ap.add_argument('--gains', default=None,
                    help='gain set name: config/gains_<NAME>.yaml (paper, derived, ...) or a path')
    ap.add_argument('--model-scale', type=float, default=None,
                    help="scale of the controller model's inertial parameters (paper: 0.8)")
    ap.add_argument('--t-s', type=float, default=None, help='predefined convergence time [s]')
    ap.add_argument('--params', default=None,
                    help='controller YAML (default: the installed config/controller.yaml)')
    ap.add_argument('--torque-limit', type=float, default=TORQUE_LIMIT,
                    help="the simulator's actuator limit [N m] (default 20): a command beyond "
                         f'{REJECT_FACTOR:g}x it is withheld, never published')
    ap.add_argument('--no-posture', action='store_true',
                    help="drop the null-space posture/damping level (the paper's two levels only)")
    ap.add_argument('--diagnostics-every', type=int, default=1,
                    help='publish diagnostics every N control ticks (default 1 = every tick)')
    add_loop_arguments(ap, 'cdr = pre-serialized command/diagnostics and a raw /joint_states '
                           'parser (default); rclpy = message objects converted by rclpy')
    args, ros_args = ap.parse_known_args(argv)
    return args, ros_args


class TickStats:
    """``--stats FILE``: per handled state, ``time.monotonic_ns()`` (CLOCK_MONOTONIC, the
    time base of the simulator's ``--stats``) at the start of the state callback
    (``recv_ns``), the state's stamp (``stamp_ns``), the time from there to the step's
    result (``step_ns``: message read and validation + controller step) and the step's parts
    (``model_ns`` ... ``mapping_ns``, from StepResult.timings), when the command was handed
    to publish (``cmd_ready_ns``) and when that returned (``cmd_ns``), the time spent on diagnostics
    (``diag_build_ns`` filling the messages, ``diag_publish_ns`` publishing them; 0 on ticks
    without diagnostics). Written as JSON at exit."""

    PARTS = ('model', 'tasks', 'hierarchy', 'mapping')

    def __init__(self, path):
        self.path = path
        self.recv_ns, self.stamp_ns, self.step_ns, self.cmd_ns = [], [], [], []
        self.cmd_ready_ns = []
        self.diag_build_ns, self.diag_publish_ns = [], []
        self.parts = {k: [] for k in self.PARTS}
        self.cpu0 = time.process_time()
        self.wall0 = time.monotonic_ns()

    def write(self, extra=None):
        import json
        import os
        out = dict(node='controller', pid=os.getpid(), wall_start_ns=self.wall0,
                   wall_end_ns=time.monotonic_ns(), cpu_s=time.process_time() - self.cpu0,
                   recv_ns=self.recv_ns, stamp_ns=self.stamp_ns, step_ns=self.step_ns,
                   cmd_ns=self.cmd_ns, cmd_ready_ns=self.cmd_ready_ns, diag_build_ns=self.diag_build_ns,
                   diag_publish_ns=self.diag_publish_ns,
                   **{f'{k}_ns': v for k, v in self.parts.items()})
        out.update(extra or {})
        with open(self.path, 'w') as fh:
            json.dump(out, fh)


class ControllerNode:
    """``fast_io``: /joint_states taken raw and parsed without a message object, command and
    diagnostics published as CDR templates (the node's default); off, rclpy messages. The
    command names the stamp of the state it answers in its layout (``command_cdr``), so the
    simulator's lockstep pairs each state with its own answer."""

    def __init__(self, node, controller, settings, diagnostics_every=1, stats=None,
                 fast_io=False):
        from geometry_msgs.msg import PoseStamped
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from ptc_msgs_py import topics as T
        from ptc_msgs_py.conversions import JointStateReader
        self.node, self.controller, self.settings = node, controller, settings
        self.log = Throttle(node.get_logger())
        self.reader = JointStateReader(settings.joint_names)
        self.t_s = settings.gains.t_s
        topics = settings.topics
        self.pub_cmd = node.create_publisher(Float64MultiArray, topics['commands'],
                                             T.qos(T.COMMANDS))
        self.pub_goal = node.create_publisher(PoseStamped, T.ACTIVE_GOAL.name,
                                              T.qos(T.ACTIVE_GOAL))
        self.fast_io = bool(fast_io)
        self.diag = Diagnostics(node, list(settings.joint_names), list(settings.actuator_names),
                                fast=self.fast_io)
        from std_msgs.msg import MultiArrayDimension

        from ptc_msgs_py.conversions import JointStateBytesParser, command_cdr
        self.cmd = Float64MultiArray()
        self._cmd_dim = MultiArrayDimension(size=len(settings.actuator_names),
                                            stride=len(settings.actuator_names))
        self.cmd.layout.dim = [self._cmd_dim]
        self.cmd_cdr = command_cdr(len(settings.actuator_names)) if self.fast_io else None
        self.parser = JointStateBytesParser()
        if self.fast_io:
            node.create_subscription(JointState, topics['joint_states'], self.on_state,
                                     T.qos(T.JOINT_STATES), raw=True)
        else:
            node.create_subscription(JointState, topics['joint_states'], self.on_state,
                                     T.qos(T.JOINT_STATES))
        node.create_subscription(PoseStamped, topics['goal'], self.on_goal, T.qos(T.GOAL))
        node.create_subscription(Clock, T.CLOCK.name, self.on_clock, T.qos(T.CLOCK))
        self.pending_goal = None
        self.last_t = None
        self.ticks = 0
        self.every = max(1, int(diagnostics_every))
        self.rejected_states = 0
        self.clock_t = None             # latest /clock [s]
        self.last_wall = None           # monotonic wall time of the last valid state
        self.command_ceiling = REJECT_FACTOR * TORQUE_LIMIT
        self.withheld = 0
        self.restarts = 0
        self.stats = TickStats(stats) if stats else None

    def on_clock(self, msg):
        from ptc_msgs_py.conversions import stamp_to_sec
        t = stamp_to_sec(msg.clock)
        self.clock_t = t
        if self.last_t is not None and t - self.last_t > STALE_STATE:
            self.log.warn('stale', f'state is stale: no valid /joint_states for '
                          f'{(t - self.last_t) * 1e3:.0f} ms of sim time (last at '
                          f't={self.last_t:.3f} s); no commands sent until one arrives')

    def on_goal(self, msg):
        from ptc_msgs_py.conversions import goal_from_msg
        try:
            position, quat = goal_from_msg(msg)
        except ValueError as exc:
            self.log.warn(f'goal:{getattr(exc, "kind", "other")}', f'rejected goal: {exc}')
            return
        self.pending_goal = (position, quat, msg)

    def on_state(self, msg):
        t0 = time.monotonic_ns() if self.stats is not None else 0
        if isinstance(msg, bytes):           # raw subscription (fast_io)
            msg = self.parser.parse(msg)
        try:
            t, q, qd = self.reader.read(msg)
            if self.last_t is not None and t < self.last_t and not self.restarted(t):
                raise InvalidMessage('stamp', f'stamp went backwards ({t:.6f} s < '
                                     f'{self.last_t:.6f} s)')
            if self.clock_t is not None and self.clock_t - t > STALE_STATE:
                raise InvalidMessage('stale', f'stale: stamp t={t:.3f} s is '
                                     f'{(self.clock_t - t) * 1e3:.0f} ms behind /clock')
        except ValueError as exc:
            self.rejected_states += 1
            self.log.warn(f'state:{getattr(exc, "kind", "other")}',
                          f'rejected joint state ({self.rejected_states} so far): {exc}')
            return
        self.last_t, self.last_wall = t, time.monotonic()
        try:
            if self.pending_goal is not None:
                self.start_window(t, q)
            result = self.controller.step(t, q, qd)
        except Exception as exc:  # noqa: BLE001 - a callback must not raise: no command
            self.withhold(t, f'controller step failed: {exc!r}', 'step')
            return
        t1 = time.monotonic_ns() if self.stats is not None else 0
        torque = result.actuator_torque
        if not (np.abs(torque) <= self.command_ceiling).all():  # also false for NaN
            self.withhold(t, 'controller produced non-finite torques' if not
                          np.isfinite(torque).all() else
                          f'controller produced |tau| = {np.abs(torque).max():.4g} N m, beyond '
                          f'the {self.command_ceiling:g} N m the simulator rejects', 'torque')
            return
        stamp = msg.header.stamp
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        cmd = self.cmd_cdr
        if cmd is not None:
            cmd.data[:] = torque
            payload = cmd.set_answered(stamp_ns).payload()
        else:
            from ptc_msgs_py.conversions import STAMP_LABEL, doubles
            sec, nsec = divmod(stamp_ns, 1_000_000_000)
            self._cmd_dim.label = f'{STAMP_LABEL}{sec:010d}.{nsec:09d}'
            self.cmd.data = doubles(torque)
            payload = self.cmd
        t_ready = time.monotonic_ns() if self.stats is not None else 0
        self.pub_cmd.publish(payload)
        self.ticks += 1
        stats = self.stats
        if stats is None:
            if self.ticks % self.every == 0:
                self.diag.publish(t, result, self.t_s)
            return
        t2 = t3 = t4 = time.monotonic_ns()
        if self.ticks % self.every == 0:
            filled = self.diag.fill(t, result, self.t_s)
            t3 = time.monotonic_ns()
            self.diag.send(filled)
            t4 = time.monotonic_ns()
        stats.recv_ns.append(t0)
        stats.stamp_ns.append(int(round(t * 1e9)))
        stats.step_ns.append(t1 - t0)
        stats.cmd_ready_ns.append(t_ready)
        stats.cmd_ns.append(t2)
        stats.diag_build_ns.append(t3 - t2)
        stats.diag_publish_ns.append(t4 - t3)
        for key, values in stats.parts.items():
            values.append(int(result.timings[key] * 1e9))

    def restarted(self, t):
        """Is a backwards stamp ``t`` a new simulator run? If so, reset and hold."""
        back, silent = self.last_t - t, time.monotonic() - self.last_wall
        if back <= RESTART_JUMP and silent < RESTART_SILENCE:
            return False  # jitter: rejected by the caller
        self.restarts += 1
        dropped = '; pending goal dropped' if self.pending_goal is not None else ''
        self.node.get_logger().warning(
            f'/joint_states time went back from t={self.last_t:.3f} s to t={t:.3f} s after '
            f'{silent:.2f} s without a state: simulator restarted (restart {self.restarts}); '
            f'holding the pose found{dropped}')
        self.controller.hold()
        self.pending_goal, self.clock_t = None, None
        return True

    def withhold(self, t, why, kind):
        """No command for this state (the simulator brakes after its timeout); the
        controller drops to holding the pose of the next state, abandoning its goal."""
        self.withheld += 1
        self.log.warn(f'withheld:{kind}', f'{why} at t={t:.3f} s: command withheld ({self.withheld} '
                      'so far; the simulator brakes); goal abandoned, holding the next pose')
        try:
            self.controller.hold()
        except Exception as exc:  # noqa: BLE001
            self.log.warn('hold', f'controller hold() failed: {exc!r}')

    def start_window(self, t, q):
        position, quat, msg = self.pending_goal
        self.pending_goal = None
        problem = self.controller.goal_problem(position, q)
        if problem is not None:
            self.log.warn('goal:workspace', f'rejected goal: {problem}')
            return
        t_f = self.controller.set_goal(t, position, quat)
        echo = type(msg)()
        from ptc_msgs_py.conversions import fill_pose
        self.pub_goal.publish(fill_pose(echo, t, position, quat))
        self.node.get_logger().info(
            f'goal accepted at t={t:.3f} s: p=({position[0]:.4f}, {position[1]:.4f}, '
            f'{position[2]:.4f}) Q=({quat[0]:.4f}, {quat[1]:.4f}, {quat[2]:.4f}, '
            f'{quat[3]:.4f}); window ends at t_f={t_f:.3f} s')


def build_controller(args):
    """Settings from YAML + command line -> (settings, PredefinedTimeController)."""
    from ptc_controller.core.controller import PredefinedTimeController
    from ptc_controller.core.model import RobotModel
    settings = load_settings(params_file=args.params, controller=args.controller,
                                    gains=args.gains, model_scale=args.model_scale,
                                    t_s=args.t_s)
    model = RobotModel(inertia_scale=settings.model_scale)
    controller = PredefinedTimeController(model, settings.gains, kind=settings.controller,
                                          posture=not args.no_posture)
    return settings, controller


def main(argv=None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    stop = StopFlag().install()
    try:
        if not (np.isfinite(args.torque_limit) and args.torque_limit > 0.0):
            raise ValueError(f'--torque-limit must be a finite number > 0 N m, got '
                             f'{args.torque_limit!r}')
        settings, controller = build_controller(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f'ptc controller: refusing to start: {exc}', file=sys.stderr)
        return 2
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    rt_note = apply_scheduling(args)
    with ros_context('ptc_controller', args=['ptc_controller'] + ros_args,
                     parameter_overrides=[Parameter('use_sim_time', value=True)]) as node:
        ctl = ControllerNode(node, controller, settings, args.diagnostics_every, args.stats,
                             fast_io=args.messages == 'cdr')
        ctl.command_ceiling = REJECT_FACTOR * args.torque_limit
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        from ptc_msgs_py import topics as T
        spin = executor.spin_once
        if args.executor == 'waitset':
            spin = WaitLoop(node, executor, priority=(settings.topics['joint_states'],),
                            latest=(settings.topics['joint_states'],),
                            deferred=(T.CLOCK.name,)).spin_once
        settle_before_loop(node.get_logger(), rt_note)
        node.get_logger().info(
            f'ptc controller: {settings.controller}, gains {settings.gains_name} '
            f'(t_s={settings.gains.t_s} s, k_fr={settings.gains.k_fr}, k1={settings.gains.k1}, '
            f'k2={settings.gains.k2}), model scale {settings.model_scale}; holding the start '
            'pose until a goal arrives')
        while not stop:
            spin(timeout_sec=0.1)
        node.get_logger().info(f'ptc controller: stopped ({stop.signal_name}); {ctl.ticks} ticks, '
                               f'{ctl.rejected_states} rejected states, {ctl.withheld} withheld '
                               f'commands, {ctl.restarts} simulator restarts')
        if ctl.stats is not None:
            ctl.stats.write(dict(ticks=ctl.ticks, rejected_states=ctl.rejected_states,
                                 diagnostics_every=ctl.every))
        executor.shutdown(timeout_sec=1.0)
    return 0
