"""Goal-aware reach (issue 13) in the node: ``controller.plan_goal`` off the control path.

``plan_goal`` (IK + path + feasibility, core/goal_plan.py) takes 30-500 ms; the 500 Hz state
callback must never wait for it. Two planners with one interface (``make_planner``):

- ``ProcessGoalPlanner`` (the node's default, ``--planner process``): a worker **process**
  (node/goal_worker.py) started once with the node, holding its own RobotModel and GoalIK built
  from the controller's model settings (checked by a model fingerprint). It shares no GIL with
  the control thread; results come back as pickled GoalPlans on a pipe that ``take()`` polls
  without blocking (``poll(0)``, ~1 us per tick).
- ``GoalPlanner`` (``--planner thread``, the fallback): one daemon worker thread in the node's
  interpreter. It shares the GIL: the node's ``main`` lowers the switch interval (GIL_SWITCH_S)
  so the worker yields to the control thread within a fraction of a tick, but a tick can still
  wait for it (measured by ``ptc bench perf --sections planner``).

Both: ``submit(job, position, quat, q, qd)`` queues a plan from the state the node saw last; a
newer submit replaces a queued one (only the latest goal is planned), and a result of a job that
a newer submit superseded while it was being planned is dropped; ``take()`` (called by the
control thread once per tick) returns the latest job's finished ``(job, plan, error)`` or None
and never blocks; ``cancel()`` drops the queued job and any result still to come (simulator
restart); ``pending``; ``wait_idle(timeout)`` (tests, tools); ``close()``.

A worker process that dies (crash, killed) is reported through ``report`` (at most one line per
REPORT_PERIOD_S), the goal it was planning comes back with a ``PlannerFailure`` error naming it,
and the worker is restarted once: one that dies again before it delivered a plan is not
restarted, and every later goal is rejected with that reason. The node never goes down with it.
"""
import os
import select
import signal
import subprocess
import sys
import sysconfig
import threading
import time
from pathlib import Path

from ptc_controller.node.goal_worker import (MODULE, FrameReader, fingerprint, worker_spec,
                                             write_frame)

GIL_SWITCH_S = 2e-4   # s, sys.setswitchinterval with the thread planner (Python's default: 5 ms)
PLANNERS = ('process', 'thread')
REPORT_PERIOD_S = 2.0  # s between two reports of the worker process's failures
END_WAIT_S = 1.0       # s a worker process gets after SIGTERM before SIGKILL


class PlannerFailure(RuntimeError):
    """The goal planner (its worker process) failed: the goal could not be planned."""


def make_planner(controller, kind='process', report=None):
    """The planner ``kind`` ('process' | 'thread') for ``controller`` (reach 'goal_aware')."""
    if kind == 'process':
        return ProcessGoalPlanner(controller, report=report)
    if kind == 'thread':
        return GoalPlanner(controller)
    raise ValueError(f'planner must be one of {PLANNERS}, got {kind!r}')


class GoalPlanner:
    """The thread planner (module docstring)."""

    kind = 'thread'

    def __init__(self, controller, name='ptc-goal-planner'):
        self.controller = controller
        self._cv = threading.Condition()
        self._queued = None      # (seq, job, args) waiting for the worker
        self._result = None      # (seq, job, plan, error) finished, not yet taken
        self._seq = 0            # the latest submitted job's number
        self._busy = False
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # ---- control thread ----------------------------------------------------------------
    def submit(self, job, position, quat, q, qd):
        with self._cv:
            self._seq += 1
            self._queued = (self._seq, job, (position, quat, q.copy(), qd.copy()))
            self._result = None
            self._cv.notify()

    def take(self):
        """The latest job's ``(job, plan, error)`` once planned, else None (never blocks)."""
        if self._result is None:          # the common tick: no lock at all
            return None
        with self._cv:
            result, self._result = self._result, None
        if result is None or result[0] != self._seq:
            return None
        return result[1:]

    def cancel(self):
        with self._cv:
            self._seq += 1
            self._queued, self._result = None, None

    @property
    def pending(self):
        """A goal queued, being planned or planned but not taken."""
        with self._cv:
            return self._queued is not None or self._busy or self._result is not None

    def wait_idle(self, timeout=10.0):
        """Tests/tools: wait until nothing is queued or being planned."""
        with self._cv:
            return self._cv.wait_for(lambda: self._queued is None and not self._busy, timeout)

    def close(self):
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        self._thread.join(timeout=2.0)

    # ---- worker ------------------------------------------------------------------------
    def _run(self):
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._queued is not None or self._closed)
                if self._closed:
                    return
                (seq, job, args), self._queued = self._queued, None
                self._busy = True
            plan = error = None
            try:
                plan = self.controller.plan_goal(*args)
            except Exception as exc:  # noqa: BLE001 - reported by the control thread
                error = exc
            with self._cv:
                self._busy = False
                if seq == self._seq:      # not superseded meanwhile
                    self._result = (seq, job, plan, error)
                self._cv.notify_all()


def _worker_env():
    """The node's environment; when the node runs from a source tree (or a test's sys.path),
    that tree first on PYTHONPATH: the worker must run the same code. (An installed package
    is found by the same interpreter anyway, and site-packages must not precede the stdlib.)"""
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    installed = {str(Path(sysconfig.get_paths()[k]).resolve()) for k in ('purelib', 'platlib')}
    if root not in installed:
        env['PYTHONPATH'] = os.pathsep.join(
            [root] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p and p != root])
    return env


def _exit_text(code):
    if code is None:
        return 'exit status not yet known'
    if code < 0:
        return f'killed by signal {-code} ({signal.Signals(-code).name})'
    return f'exit code {code}'


def end_process(proc, wait_s=END_WAIT_S):
    """End a worker process by its pid: SIGTERM, then SIGKILL after ``wait_s``; reaped."""
    if proc.poll() is None:
        try:
            os.kill(proc.pid, signal.SIGTERM)
            proc.wait(wait_s)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    for pipe in (proc.stdin, proc.stdout):
        if pipe is not None:
            pipe.close()


class ProcessGoalPlanner:
    """The process planner (module docstring); ``report(text)``: where failures are said.

    The control thread owns all its state (no lock): at most one job is in the worker at a
    time (``_inflight``), the latest submitted one waits in ``_queued`` and is sent when the
    worker answers, so the pipe never holds more than one small job and a write never blocks.
    """

    kind = 'process'

    def __init__(self, controller, report=None, restarts=1):
        self._spec = worker_spec(controller)
        self._fingerprint = fingerprint(controller.model)
        self._report = report or (lambda text: None)
        self._reported = -float('inf')
        self._seq = 0
        self._queued = None        # (seq, job, args) waiting for the worker to be free
        self._inflight = None      # (seq, job) sent to the worker, not answered yet
        self._result = None        # (seq, job, plan, error) finished, not yet taken
        self._restarts = self._restarts_left = restarts
        self.failures = 0          # worker processes that died
        self.answers = 0           # plans the workers delivered (superseded ones too)
        self.broken = None         # why there is no worker any more (goals then rejected)
        self.ready = False         # the worker built its model (and it is the controller's)
        self.worker = None         # the subprocess.Popen of the worker
        self._dead = []            # ended workers, reaped by close()
        self._start()

    @property
    def pid(self):
        return None if self.worker is None else self.worker.pid

    def _start(self):
        proc = subprocess.Popen([sys.executable, '-m', MODULE], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, bufsize=0, env=_worker_env())
        os.set_blocking(proc.stdout.fileno(), False)
        self._poller = select.poll()
        self._poller.register(proc.stdout.fileno(), select.POLLIN)
        self._frames = FrameReader()
        self.worker, self.ready = proc, False
        self._write(('init', self._spec))

    def _write(self, msg):
        """Send ``msg``; a dead worker (EPIPE) is handled like one found dead by ``_poll``."""
        try:
            write_frame(self.worker.stdin.fileno(), msg)
        except OSError as exc:
            self._died(f'its pipe failed: {exc!r}')

    # ---- control thread ----------------------------------------------------------------
    def submit(self, job, position, quat, q, qd):
        self._seq += 1
        self._result = None
        if self.broken is not None:
            self._result = (self._seq, job, None, PlannerFailure(self.broken))
            return
        self._queued = (self._seq, job, (position, quat, q.copy(), qd.copy()))
        self._send_next()

    def take(self):
        """The latest job's ``(job, plan, error)`` once planned, else None (never blocks)."""
        self._poll()
        result, self._result = self._result, None
        if result is None or result[0] != self._seq:
            return None
        return result[1:]

    def cancel(self):
        self._seq += 1
        self._queued, self._result = None, None

    @property
    def pending(self):
        """A goal queued, being planned or planned but not taken."""
        return self._queued is not None or self._inflight is not None or self._result is not None

    def wait_idle(self, timeout=10.0):
        """Tests/tools: wait until nothing is queued or being planned (answers are kept)."""
        deadline = time.monotonic() + timeout
        while self._queued is not None or self._inflight is not None:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            self._poll(int(left * 1e3) + 1)
        return True

    def close(self):
        """Stop the worker (by its pid) and reap every worker this planner started."""
        proc, self.worker = self.worker, None
        if proc is not None:
            try:
                write_frame(proc.stdin.fileno(), ('stop',))
            except OSError:
                pass
            self._dead.append(proc)
        for proc in self._dead:
            end_process(proc)
        self._dead = []

    # ---- the pipe ----------------------------------------------------------------------
    def _send_next(self):
        if self._inflight is None and self._queued is not None and self.worker is not None:
            seq, job, args = self._queued
            self._queued, self._inflight = None, (seq, job)
            self._write(('plan', seq) + args)

    def _poll(self, timeout_ms=0):
        """Read what the worker sent (nothing waiting: one poll(2) call, no read)."""
        if self.worker is None or not self._poller.poll(timeout_ms):
            return
        messages, eof = [], False
        while True:
            try:
                chunk = os.read(self.worker.stdout.fileno(), 1 << 16)
            except BlockingIOError:
                break
            if not chunk:
                eof = True
                break
            messages.extend(self._frames.feed(chunk))
        for msg in messages:
            self._on_message(msg)
        if eof and self.worker is not None:
            self._died('its pipe closed')

    def _on_message(self, msg):
        if msg[0] == 'ready':
            if msg[2] != self._fingerprint:
                self._give_up(f'goal planner process (pid {msg[1]}) built a model that differs '
                              "from the controller's")
            self.ready = self.worker is not None
        elif msg[0] == 'done' and self._inflight is not None and msg[1] == self._inflight[0]:
            (seq, job), self._inflight = self._inflight, None
            self.answers += 1
            self._restarts_left = self._restarts      # this worker works
            if seq == self._seq:                      # not superseded meanwhile
                self._result = (seq, job, msg[2], msg[3])
            self._send_next()

    # ---- failures ----------------------------------------------------------------------
    def _died(self, how):
        """The worker is gone: reject its job, restart it once, report."""
        proc, self.worker = self.worker, None
        self._dead.append(proc)
        self.failures += 1
        code = proc.poll()
        if code is None:                 # the pipe failed, the process may still run
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        what = f'goal planner process (pid {proc.pid}) died ({_exit_text(code)}; {how})'
        if self._inflight is not None:
            (seq, job), self._inflight = self._inflight, None
            if seq == self._seq:
                self._result = (seq, job, None, PlannerFailure(f'{what} while planning it'))
        if self._restarts_left <= 0:
            self._give_up(f'{what}; not restarted again: it died again before delivering a '
                          'plan')
            return
        self._restarts_left -= 1
        try:
            self._start()
        except OSError as exc:
            self._give_up(f'{what}; restarting it failed: {exc!r}')
            return
        self._say(f'{what}; restarted it (pid {self.worker.pid})')
        self._send_next()

    def _give_up(self, why):
        """No worker any more: every goal from now on is rejected with ``why``."""
        proc, self.worker = self.worker, None
        if proc is not None:             # alive but unusable: ended now, reaped by close()
            self._dead.append(proc)
            os.kill(proc.pid, signal.SIGKILL)
        self.broken, self.ready = why, False
        for entry in (self._inflight, self._queued):
            if entry is not None and entry[0] == self._seq:
                self._result = (entry[0], entry[1], None, PlannerFailure(why))
        self._inflight = self._queued = None
        self._say(why, force=True)                    # said once: never throttled away

    def _say(self, text, force=False):
        now = time.monotonic()
        if force or now - self._reported >= REPORT_PERIOD_S:
            self._reported = now
            self._report(text)
