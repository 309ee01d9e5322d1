"""The control loop of the 500 Hz nodes: a lean wait-set loop and the scheduling options
(real-time priority, CPU pinning, a frozen heap) that sim and controller share."""
import gc
import os
import time

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy


def pin_cpu(cpu):
    """Pin this thread and the threads it starts later to CPU ``cpu`` (None: any); a
    line for the log. Sim and controller on one CPU alternate in lockstep without
    cross-CPU wake-ups and share that CPU's caches."""
    if cpu is None:
        return None
    try:
        os.sched_setaffinity(0, {int(cpu)})
    except (AttributeError, OSError, ValueError) as exc:
        return f'--cpu {cpu}: not applied ({exc})'
    return f'pinned to CPU {cpu}'



def apply_scheduling(args):
    """``--rt-priority`` and ``--cpu`` of either node; returns a note to log (or '')."""
    return '; '.join(filter(None, (set_rt_priority(args.rt_priority), pin_cpu(args.cpu))))



def settle_before_loop(logger, rt_note):
    """Log the scheduling note, then freeze the start-up objects out of the collector's
    generations so the control loop sees no long GC pauses."""
    if rt_note:
        logger.info(rt_note)
    gc.collect()
    gc.freeze()



def set_rt_priority(priority):
    """SCHED_FIFO at ``priority`` for the calling thread and every thread it starts later
    (0: leave the scheduler alone); returns a line for the log, or None.

    Call it before rclpy is initialised: the DDS threads that receive and deliver the
    messages then inherit the priority (a FIFO main thread alone leaves the transport
    waiting behind other processes). Why: on a loaded machine a woken node waits for a CPU
    behind other processes (ms), which is what limits the state->command latency and the
    lockstep round trip (README "Performance"). The nodes block in their wait between
    ticks, so a FIFO priority costs no CPU; the kernel's RT throttling (95 % by default)
    still leaves time to the rest of the machine."""
    if not priority:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (AttributeError, OSError, ValueError) as exc:
        return f'--rt-priority {priority}: not applied ({exc}); normal scheduling'
    return f'SCHED_FIFO priority {priority} (main thread and the DDS threads)'



class WaitLoop:
    """A lean stand-in for ``SingleThreadedExecutor.spin_once`` on the 500 Hz paths.

    rclpy's ``spin_once`` rebuilds its wait set, creates a timeout timer and walks every
    entity of the node on each call, and runs a single callback per call (measured by
    ``ptc bench perf``: the largest per-tick cost of the lockstep loop). This keeps one
    wait set on the node's subscriptions and, per wake-up, runs every ready one: first
    ``priority`` topics, with ``latest`` ones drained to their newest message (a controller
    answers the newest state, not a backlog), then the others. ``deferred`` topics never
    wake the loop; their queues are drained after each wake-up or timeout (the controller's
    /clock feeds: on_clock and the node's sim-time source). Everything else of the node
    (parameter services, timers, QoS events) is served by the ordinary ``executor`` on
    every timeout and at least every ``service_period`` wall seconds.
    """

    def __init__(self, node, executor, priority=(), latest=(), deferred=(),
                 service_period=0.1):
        self.node, self.executor = node, executor
        subs = list(node.subscriptions)
        rank = {name: i for i, name in enumerate(priority)}
        subs.sort(key=lambda sub: rank.get(sub.topic_name, len(rank)))
        entry = lambda sub: (sub.handle.pointer, sub.handle, sub.msg_type, sub.raw,  # noqa
                             sub.callback, sub.topic_name in latest)
        self._wake = [entry(sub) for sub in subs if sub.topic_name not in deferred]
        self._deferred = [entry(sub) for sub in subs if sub.topic_name in deferred]
        self._ws = _rclpy.WaitSet(len(self._wake), 0, 0, 0, 0, 0, node.context.handle)
        self.service_period = float(service_period)
        self._next_service = time.monotonic() + self.service_period
        self.skipped = 0              # stale messages dropped by ``latest`` draining

    def spin_once(self, timeout_sec):
        """Wait up to ``timeout_sec`` for a message; run what is ready. Returns the count."""
        ws = self._ws
        ws.clear_entities()
        for e in self._wake:
            ws.add_subscription(e[1])
        ws.wait(max(int(timeout_sec * 1e9), 0))
        ready = ws.get_ready_entities('subscription')
        n = 0
        for ptr, handle, msg_type, raw, callback, latest in self._wake:
            if ptr not in ready:
                continue
            got = handle.take_message(msg_type, raw)
            if got is None:
                continue
            if latest:
                while True:
                    newer = handle.take_message(msg_type, raw)
                    if newer is None:
                        break
                    got = newer
                    self.skipped += 1
            callback(got[0])
            n += 1
        for _, handle, msg_type, raw, callback, _ in self._deferred:
            while True:
                got = handle.take_message(msg_type, raw)
                if got is None:
                    break
                callback(got[0])
        now = time.monotonic()
        if not n or now >= self._next_service:
            self._next_service = now + self.service_period
            self.executor.spin_once(timeout_sec=0)
        return n


def add_loop_arguments(ap, messages_help):
    """The options both nodes share: timing statistics, loop, message path, scheduling."""
    ap.add_argument('--stats', default=None, metavar='FILE',
                    help='write wall-clock timing statistics (JSON, see TickStats) at exit')
    ap.add_argument('--executor', choices=('waitset', 'rclpy'), default='waitset',
                    help="waitset = ptc_msgs_py.loop.WaitLoop (default); rclpy = rclpy's "
                         'SingleThreadedExecutor.spin_once (slower; for comparison)')
    ap.add_argument('--messages', choices=('cdr', 'rclpy'), default='cdr', help=messages_help)
    ap.add_argument('--rt-priority', type=int, default=0, metavar='N',
                    help='run under SCHED_FIFO priority N (1-99; needs CAP_SYS_NICE; '
                         'default 0 = the normal scheduler), see README "Performance"')
    ap.add_argument('--cpu', type=int, default=None, metavar='N',
                    help='pin the node (and its DDS threads) to CPU N (default: any)')
