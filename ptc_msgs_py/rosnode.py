"""Small rclpy plumbing shared by every ptc node: init/shutdown and clean signal handling.

Nodes started in the background by a shell ignore SIGINT unless it is reset, so both
SIGINT and SIGTERM are handled explicitly: they stop the spin loop, and the node closes
its files and exits 0.
"""
import contextlib
import signal
import threading
import time

import rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.utilities import remove_ros_args

LOG_THROTTLE = 2.0  # wall seconds between repeated warnings of one kind
CLOCK_RULE = '/clock:=clock'   # rclpy's time source follows the namespace (ros_context)


class StopFlag:
    """Set by SIGINT/SIGTERM; nodes poll it in their loops."""

    def __init__(self):
        self.event = threading.Event()
        self.signal_name = None

    def install(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame):
        self.signal_name = signal.Signals(signum).name
        self.event.set()

    def __bool__(self):
        return self.event.is_set()


def non_ros_args(argv):
    """``argv`` without the standard ROS arguments (``--ros-args ... [--]``, anywhere on the
    line: launch_ros appends ``--ros-args -r __node:=NAME``), for the node's own argparse;
    rcl takes those from the whole line (``ros_context(args=[name] + argv)``). Malformed
    ROS arguments raise ValueError with rcl's reason (a node refuses to start with it)."""
    try:
        return remove_ros_args(['ptc'] + list(argv))[1:]
    except _rclpy.RCLInvalidROSArgsError as exc:
        raise ValueError(str(exc).split(', at /')[0]) from None


@contextlib.contextmanager
def ros_context(node_name, args=None, **node_kwargs):
    """rclpy initialised in its own context, with one node; shut down on exit.

    rclpy's own signal handlers are disabled (``signal_handler_options=NO``) so the
    StopFlag above decides how a node stops.

    Sim time follows the node's namespace: rclpy's time source (``use_sim_time``)
    subscribes to the absolute ``/clock``, which ``-r __ns:=/robot1`` does not move, while
    each simulator publishes its own ``clock`` beside its ``joint_states``. The rule
    ``/clock:=clock`` (a replacement is resolved in the node's namespace) points it at
    ``/robot1/clock``; in the root namespace it is a no-op. It comes after the caller's own
    arguments, so a user's ``-r /clock:=...`` (the first matching rule wins) still decides.
    """
    if args is not None:
        args = list(args) + ['--ros-args', '-r', CLOCK_RULE]
    context = rclpy.Context()
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(node_name, context=context, **node_kwargs)
    try:
        yield node
    finally:
        node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)


class Throttle:
    """At most one log line per ``period`` wall seconds per key."""

    def __init__(self, logger, period=LOG_THROTTLE):
        self.logger, self.period, self._last = logger, period, {}

    def warn(self, key, text):
        now = time.monotonic()
        if now - self._last.get(key, -1e9) >= self.period:
            self._last[key] = now
            self.logger.warning(text)


