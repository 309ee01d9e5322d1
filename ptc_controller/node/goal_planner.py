"""Goal-aware reach (issue 13) in the node: ``controller.plan_goal`` off the control path.

``plan_goal`` (IK + path + feasibility, core/goal_plan.py) takes 30-500 ms; the 500 Hz state
callback must never wait for it. ``GoalPlanner`` runs it on one daemon worker thread:

- ``submit(job, position, quat, q, qd)`` queues a plan from the state the node saw last; a
  newer submit replaces a queued one (only the latest goal is planned), and a result of a job
  that a newer submit superseded while it was being planned is dropped;
- ``take()`` (called by the control thread once per tick) returns the latest job's finished
  ``(job, plan, error)`` or None; it never blocks (a lock held only to swap two references);
- ``cancel()`` drops the queued job and any result still to come (simulator restart).

The worker calls only ``controller.plan_goal``, which uses its own Pinocchio data and GoalIK
(no state shared with ``step``). Python threads share the GIL: the node's ``main`` lowers the
interpreter's switch interval (GIL_SWITCH_S) so the worker yields to the control thread within
a fraction of a tick.
"""
import threading

GIL_SWITCH_S = 2e-4   # s, sys.setswitchinterval in goal-aware runs (Python's default: 5 ms)


class GoalPlanner:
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
