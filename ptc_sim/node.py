"""``ptc sim``: the PyBullet youBot as a ROS 2 node (torque mode, 500 Hz).

Two stepping modes:
- lockstep (demo, bench, tests): publish the state, wait for the command that answers it
  (or ``--lockstep-timeout`` wall seconds, with a warning), apply it, step. Deterministic
  and as fast as the CPU allows. Before the first command the sim does not advance; it
  re-publishes its initial state so late joiners see it.
- realtime (interactive default): step on wall-clock time at the physics rate and apply
  the latest command.
No command for ``--command-timeout`` seconds of sim time after the first one switches to
a safe brake until commands return: :class:`HoldingBrake` holds the pose where braking
began (also before the first command). Insane commands (interface.md) are rejected whole;
values between the limit and 10x it are clamped, counted (``clamped_steps``) and logged.
"""
import argparse
import os
import sys
import time

import numpy as np

from ptc_msgs_py.loop import WaitLoop, add_loop_arguments, apply_scheduling, settle_before_loop
from ptc_msgs_py.rosnode import StopFlag, Throttle, ros_context

MARKER_PERIOD = 0.04      # s of sim time: 25 Hz 3-D view
STATUS_PERIOD = 0.1       # s of sim time
IDLE_REPUBLISH = 0.2      # s of wall time between re-publications while waiting


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='ptc sim', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--case', type=int, choices=(1, 2, 3), default=1,
                    help="start in Table 1's case N (default 1)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', dest='mode', action='store_const', const='lockstep')
    mode.add_argument('--realtime', dest='mode', action='store_const', const='realtime')
    ap.set_defaults(mode='realtime')
    ap.add_argument('--disturbance', action='store_true',
                    help="apply the paper's 2 sin(t) N force at the end effector "
                         '(each world-axis component, see ptc_sim.world.PaperDisturbance)')
    ap.add_argument('--gui', action='store_true', help='open the PyBullet GUI')
    ap.add_argument('--rate', type=float, default=500.0, help='physics and state rate [Hz]')
    ap.add_argument('--torque-limit', type=float, default=20.0,
                    help='actuator torque limit [Nm] applied to all 9 actuators (paper: 20)')
    ap.add_argument('--command-timeout', type=float, default=0.05,
                    help='sim seconds without a command before braking')
    ap.add_argument('--lockstep-timeout', type=float, default=0.1,
                    help='wall seconds to wait for the answering command in lockstep')
    ap.add_argument('--hold-until-goal', action='store_true',
                    help='lockstep: do not advance time before the controller accepted a goal '
                         "(the reach then starts at t = 0 from the case's start, as in the paper)")
    ap.add_argument('--duration', type=float, default=float('inf'),
                    help='stop after this many sim seconds (default: run until signalled)')
    add_loop_arguments(ap, 'cdr = /clock, /joint_states, /ptc/applied_torque published as '
                           'pre-serialized templates (default); rclpy = message objects')
    return ap.parse_args(argv)


class TickStats:
    """``--stats FILE``: wall-clock instrumentation, written as JSON at exit.

    Times are ``time.monotonic_ns()`` (CLOCK_MONOTONIC, one time base for every process on
    the machine, so they join with the controller's ``--stats``). Per published state k:
    ``state_pub_ns`` (just before /joint_states is published), ``state_stamp_ns`` (its sim
    stamp), ``scheduled_ns`` (realtime: when the tick was due), ``publish_ns`` (time spent
    publishing all of the tick's sim topics) and ``step_ns`` (command application + PyBullet
    step + state read). Per received command: ``cmd_arrival_ns`` (start of its callback),
    ``cmd_state`` (index of the latest state published before it arrived), ``cmd_answers_ns``
    (the state stamp the command says it answers, -1 if it does not say) and
    ``cmd_handle_ns`` (validation + mapping). Cost: a few list appends per tick.
    """

    def __init__(self, path, mode, dt):
        self.path, self.mode, self.dt = path, mode, dt
        self.state_pub_ns, self.state_stamp_ns, self.scheduled_ns = [], [], []
        self.publish_ns, self.step_ns = [], []
        self.cmd_arrival_ns, self.cmd_state, self.cmd_handle_ns = [], [], []
        self.cmd_answers_ns = []
        self.cpu0 = time.process_time()
        self.wall0 = time.monotonic_ns()

    def write(self, extra=None):
        import json
        out = dict(node='sim', mode=self.mode, dt=self.dt, pid=os.getpid(),
                   wall_start_ns=self.wall0, wall_end_ns=time.monotonic_ns(),
                   cpu_s=time.process_time() - self.cpu0,
                   state_pub_ns=self.state_pub_ns, state_stamp_ns=self.state_stamp_ns,
                   scheduled_ns=self.scheduled_ns, publish_ns=self.publish_ns,
                   step_ns=self.step_ns, cmd_arrival_ns=self.cmd_arrival_ns,
                   cmd_state=self.cmd_state, cmd_handle_ns=self.cmd_handle_ns,
                   cmd_answers_ns=self.cmd_answers_ns)
        out.update(extra or {})
        with open(self.path, 'w') as fh:
            json.dump(out, fh)


BRAKE_KP, BRAKE_KD = 400.0, 40.0  # holding brake: qdd = -KP (q - q_b) - KD qd [1/s^2, 1/s]


class HoldingBrake:
    """The simulator's safe stop: a servo hold of the pose q_b where braking began,
    tau = g(q) + A(q) (-KP (q - q_b) - KD qd) in the simulator's own model (PyBullet), mapped
    to the 9 actuators (eq. 26 inverse) and clipped to their limits (a brake's saturation is
    not counted as a clamped command). Critically damped, omega = 20 rad/s: stiff enough
    that the case-3 disturbance moves the wrist < 0.1 rad, soft enough for dt = 2 ms.

    Why not World.brake() (-D qd only): measured in-process, it does not hold against
    gravity (arm_joint_2 sags 1.4 rad past its lower limit within 3 s) and it is numerically
    unstable on the light wrist (D dt / I > 2 for arm_joint_5: it spins up to ~90 rad/s).
    This hold stops a moving robot (cases 1-3 cut at t = 0..3 s, arm joints up to 1.6 rad/s)
    inside every arm limit and at rest within ~0.5 s.
    """

    def __init__(self, world, kp=BRAKE_KP, kd=BRAKE_KD):
        self.world, self.kp, self.kd = world, float(kp), float(kd)
        self.q_b = None
        self._zero = np.zeros(len(world.joint_names))

    def engage(self):
        self.q_b = self.world.state()[0]

    def torques(self):
        from ptc_controller.core.actuation import actuators_from_generalized
        w = self.world
        if self.q_b is None:
            self.engage()
        q, qd = w.state()
        qdd = -self.kp * (q - self.q_b) - self.kd * qd
        tau = w.inverse_dynamics(q, qd, qdd)   # A qdd + b (gravity, Coriolis)
        act = actuators_from_generalized(float(q[2]), tau)
        return np.clip(act, -w.torque_limit, w.torque_limit, out=act)

    def apply(self):
        self.world.command_actuators(self.torques())


class SimNode:
    """Publishes the world's state and applies the commands it receives.

    ``fast_io``: /clock, /joint_states and /ptc/applied_torque are CDR templates patched
    in place and published as bytes (ptc_msgs_py.conversions), the same messages without
    rclpy's message conversion. Lockstep pairing: a command that names the state stamp it
    answers (ptc_msgs_py.conversions.command_cdr, what ptc controller sends) answers only
    that state; a late answer to an earlier state is applied but the sim keeps waiting for
    the current one (otherwise one late answer would shift every later command by a tick).
    Commands without that label answer whatever state is current.
    """

    def __init__(self, node, world, args, fast_io=False):
        from geometry_msgs.msg import WrenchStamped
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String
        from visualization_msgs.msg import MarkerArray

        from ptc_msgs_py import topics as T
        self.node, self.world, self.args = node, world, args
        self.log = Throttle(node.get_logger())
        pub = lambda topic, cls: node.create_publisher(cls, topic.name, T.qos(topic))  # noqa: E731
        self.pub_state = pub(T.JOINT_STATES, JointState)
        self.pub_clock = pub(T.CLOCK, Clock)
        self.pub_applied = pub(T.APPLIED_TORQUE, JointState)
        self.pub_status = pub(T.SIM_STATUS, JointState)
        self.pub_disturbance = pub(T.DISTURBANCE, WrenchStamped) if args.disturbance else None
        self.pub_markers = pub(T.MARKERS, MarkerArray)
        self.pub_description = pub(T.ROBOT_DESCRIPTION, String)
        self.pub_description.publish(String(data=world.urdf_text))
        node.create_subscription(Float64MultiArray, T.COMMANDS.name, self.on_command,
                                 T.qos(T.COMMANDS))
        self._msgs = {'state': JointState(), 'clock': Clock(), 'applied': JointState(),
                      'status': JointState(), 'wrench': WrenchStamped()}
        self._msgs['state'].name = list(world.joint_names)
        self.command = None            # latest valid command (9,)
        self.last_command_time = None  # sim time of its arrival
        self.answered = False          # a command arrived since the last published state
        self.braking = False
        self.rejected = 0
        self.timeouts = 0
        self.next_marker_time = 0.0
        self.next_status_time = 0.0
        self.markers = None
        self.goal = None               # (position, quaternion wxyz) the controller accepted
        self.goal_seen = False
        from geometry_msgs.msg import PoseStamped
        node.create_subscription(PoseStamped, T.ACTIVE_GOAL.name, self.on_goal,
                                 T.qos(T.ACTIVE_GOAL))
        self.hold = HoldingBrake(world)
        self.stats = TickStats(args.stats, args.mode, world.dt) if args.stats else None
        self.state_stamp_ns = None     # stamp of the last published state [ns]
        self.late_answers = 0          # commands answering an earlier state (counted)
        self._cdr = None
        if fast_io:
            from ptc_msgs_py.conversions import clock_cdr, joint_state_cdr
            n, m = len(world.joint_names), len(world.actuator_names)
            self._cdr = (clock_cdr(), joint_state_cdr(list(world.joint_names), n, n, n),
                         joint_state_cdr(list(world.actuator_names), m, 0, m))

    # ---- input -------------------------------------------------------------------------
    def on_goal(self, msg):
        """The controller's accepted goal, shown in the 3-D view (a finite pose only)."""
        p, o = msg.pose.position, msg.pose.orientation
        goal = (np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z]))
        if np.isfinite(goal[0]).all() and np.isfinite(goal[1]).all():
            self.goal = goal
            self.goal_seen = True

    def holding_time(self):
        """Lockstep only: time stands still until commands (and, if asked, a goal) come."""
        return self.command is None or (self.args.hold_until_goal and not self.goal_seen)

    def on_command(self, msg):
        from ptc_msgs_py.conversions import answered_stamp_ns
        stats = self.stats
        if stats is not None:
            t0 = time.monotonic_ns()
            stats.cmd_arrival_ns.append(t0)
            stats.cmd_state.append(len(stats.state_pub_ns) - 1)
        answers = answered_stamp_ns(msg)
        current = answers is None or answers == self.state_stamp_ns
        if not current:
            self.late_answers += 1
        self._on_command(msg)
        if not current:
            self.answered = False      # applied, but the current state is still unanswered
        if stats is not None:
            stats.cmd_answers_ns.append(-1 if answers is None else answers)
            stats.cmd_handle_ns.append(time.monotonic_ns() - t0)

    def _on_command(self, msg):
        from ptc_msgs_py.conversions import command_from_msg
        try:
            tau, clamped = command_from_msg(msg, self.world.torque_limit)
        except ValueError as exc:
            self.rejected += 1
            keep = ('the brake' if self.command is None or self.braking
                    else 'the last valid command')
            self.log.warn(f'reject:{getattr(exc, "kind", "other")}',
                          f'rejected command ({self.rejected} so far; keeping {keep}): {exc}')
            self.answered = True  # it did answer; it just was not sane
            return
        if clamped.any():
            self.log.warn('clamp', f'command clamped to the actuator limits at '
                          f'{np.flatnonzero(clamped).tolist()} (values '
                          f'{np.asarray(msg.data)[clamped].tolist()}; '
                          f'{self.world.clamped_steps} clamped steps so far)')
        # the validated, unclamped values: World.command_actuators clamps them and counts
        # the clamped steps (storing the clipped tau would hide every clamp from the count)
        self.command = np.array(msg.data, dtype=np.float64)
        self.last_command_time = self.world.time
        self.answered = True
        if self.braking:
            self.braking = False
            self.node.get_logger().info(f'commands resumed at t={self.world.time:.3f} s')

    # ---- output ------------------------------------------------------------------------
    def publish_state(self, extras=True):
        """/joint_states, /clock, /ptc/applied_torque; with ``extras`` also the slower
        diagnostics (publish_extras; the realtime loop sends them once the tick's command
        is in, so a 25 Hz MarkerArray never delays a command callback)."""
        from ptc_msgs_py.conversions import named_vector, sec_to_stamp
        w, t = self.world, self.world.time
        stats = self.stats
        if stats is not None:
            t0 = time.monotonic_ns()
        ns = self.state_stamp_ns = int(round(t * 1e9))
        if self._cdr is not None:
            # /joint_states first: it is what the controller waits for (the /clock publish
            # costs a DDS write to every node, tens of us, on the state->command path)
            clock, state, applied = self._cdr
            state.stamp_ns(ns)
            state.position[:], state.velocity[:] = w.state()
            state.effort[:] = w.applied_generalized_force
            if stats is not None:
                stats.state_pub_ns.append(time.monotonic_ns())
                stats.state_stamp_ns.append(ns)
            self.pub_state.publish(state.payload())
            self.pub_clock.publish(clock.stamp_ns(ns).payload())
            applied.stamp_ns(ns)
            applied.position[:] = w.last_clamped
            applied.effort[:] = w.applied_actuator_torque
            self.pub_applied.publish(applied.payload())
        else:
            q, qd = w.state()
            sec_to_stamp(t, self._msgs['clock'].clock)
            self.pub_clock.publish(self._msgs['clock'])
            state = named_vector(self._msgs['state'], t, position=q, velocity=qd,
                                 effort=w.applied_generalized_force)
            if stats is not None:
                stats.state_pub_ns.append(time.monotonic_ns())
                stats.state_stamp_ns.append(ns)
            self.pub_state.publish(state)
            self.pub_applied.publish(named_vector(
                self._msgs['applied'], t, names=w.actuator_names,
                position=w.last_clamped.astype(np.float64), effort=w.applied_actuator_torque))
        if extras:
            self.publish_extras()
        if stats is not None:
            stats.publish_ns.append(time.monotonic_ns() - t0)

    def publish_extras(self):
        """/ptc/disturbance, /ptc/sim_status (10 Hz), /ptc/markers (25 Hz) of this tick."""
        from ptc_msgs_py.conversions import named_vector
        w, t = self.world, self.world.time
        if self.pub_disturbance is not None:
            self.publish_disturbance(t)
        if t >= self.next_status_time:
            self.next_status_time = t + STATUS_PERIOD
            self.pub_status.publish(named_vector(
                self._msgs['status'], t,
                names=['braking', 'clamped_steps', 'rejected_commands', 'timeouts'],
                position=[float(self.braking), w.clamped_steps, self.rejected, self.timeouts]))
        if t >= self.next_marker_time:
            self.next_marker_time = t + MARKER_PERIOD
            self.publish_markers(t)

    def publish_disturbance(self, t):
        from ptc_msgs_py.conversions import sec_to_stamp
        msg = self._msgs['wrench']
        sec_to_stamp(t, msg.header.stamp)
        msg.header.frame_id = 'world'
        f = self.world.last_disturbance_force
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(v) for v in f)
        self.pub_disturbance.publish(msg)

    def publish_markers(self, t):
        from ptc_msgs_py import markers
        if self.markers is None:
            self.markers = markers.RobotMarkers(self.world.urdf_text)
        goal, self.goal = self.goal, None  # set once; RobotMarkers keeps showing it
        self.pub_markers.publish(self.markers.robot(self.world.link_poses(), t, goal=goal))

    # ---- stepping ----------------------------------------------------------------------
    def apply_command(self):
        w = self.world
        if self.command is None:
            self.hold.apply()
            return
        if w.time - self.last_command_time > self.args.command_timeout:
            if not self.braking:
                self.braking = True
                self.timeouts += 1
                self.hold.engage()
                self.node.get_logger().warning(
                    f'no command for {self.args.command_timeout * 1e3:.0f} ms of sim time at '
                    f't={w.time:.3f} s (last at t={self.last_command_time:.3f} s): braking '
                    '(holding this pose) until commands return')
            self.hold.apply()
            return
        w.command_actuators(self.command)

    def step(self):
        if self.stats is not None:
            t0 = time.monotonic_ns()
            self.apply_command()
            self.world.step()
            self.stats.step_ns.append(time.monotonic_ns() - t0)
            return
        self.apply_command()
        self.world.step()


def run_lockstep(sim, executor, stop, duration):
    first_wait_logged = False
    while not stop and sim.world.time < duration:
        sim.answered = False
        sim.publish_state()
        if sim.holding_time():  # hold time, re-publish periodically
            if not first_wait_logged:
                sim.node.get_logger().info(
                    'lockstep: waiting for the first command' +
                    (' and an accepted goal (--hold-until-goal)' if sim.args.hold_until_goal
                     else ''))
                first_wait_logged = True
            deadline = time.monotonic() + IDLE_REPUBLISH
            while not stop and not sim.answered and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
            if sim.holding_time():
                continue
        else:
            deadline = time.monotonic() + sim.args.lockstep_timeout
            while not stop and not sim.answered:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    sim.log.warn('lockstep', f'lockstep: no command within '
                                 f'{sim.args.lockstep_timeout:.3f} s wall at t={sim.world.time:.3f}'
                                 ' s; stepping on')
                    break
                executor.spin_once(timeout_sec=remaining)
        sim.step()


def run_realtime(sim, executor, stop, duration):
    dt = sim.world.dt
    next_tick = time.monotonic()
    while not stop and sim.world.time < duration:
        if sim.stats is not None:
            sim.stats.scheduled_ns.append(int(next_tick * 1e9))
        sim.answered = False
        sim.publish_state(extras=False)
        extras_at = next_tick + 0.5 * dt   # the extras once answered, at the latest mid-tick
        next_tick += dt
        extras = True
        while True:  # serve callbacks until the next tick is due
            now = time.monotonic()
            if extras and (sim.answered or now >= extras_at):
                sim.publish_extras()
                extras = False
                continue
            remaining = (next_tick if not extras else min(next_tick, extras_at)) - now
            if remaining <= 0 and not extras:
                break
            executor.spin_once(timeout_sec=max(remaining, 0.0))
        if -remaining > 10 * dt:  # fell far behind (suspended?): do not try to catch up
            sim.log.warn('late', f'realtime: {-remaining * 1e3:.1f} ms late; resynchronising')
            next_tick = time.monotonic()
        sim.step()


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stop = StopFlag().install()
    from rclpy.executors import SingleThreadedExecutor

    from ptc_controller.core import cases
    from ptc_sim.world import PaperDisturbance, World

    disturbance = PaperDisturbance() if args.disturbance else None
    world = World(dt=1.0 / args.rate, gui=args.gui, torque_limit=args.torque_limit,
                  disturbance=disturbance)
    q0, _, _ = cases.start(args.case)
    world.reset(q0)
    rt_note = apply_scheduling(args)
    with ros_context('ptc_sim') as node:
        sim = SimNode(node, world, args, fast_io=args.messages == 'cdr')
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        waiter = executor
        if args.executor == 'waitset':
            waiter = WaitLoop(node, executor)
        settle_before_loop(node.get_logger(), rt_note)
        node.get_logger().info(
            f'ptc sim: case {args.case}, {args.mode}, {args.rate:.0f} Hz, torque limit '
            f'{args.torque_limit} Nm, disturbance {"on" if disturbance else "off"}')
        runner = run_lockstep if args.mode == 'lockstep' else run_realtime
        runner(sim, waiter, stop, args.duration)
        node.get_logger().info(
            f'ptc sim: stopped at t={world.time:.3f} s ({stop.signal_name or "duration"}); '
            f'clamped steps {world.clamped_steps}, rejected commands {sim.rejected}, '
            f'brake episodes {sim.timeouts}, late answers {sim.late_answers}')
        if sim.stats is not None:
            sim.stats.write(dict(clamped_steps=world.clamped_steps, rejected=sim.rejected,
                                 brake_episodes=sim.timeouts, sim_time_s=world.time))
        executor.shutdown(timeout_sec=1.0)
    world.close()
    return 0
