"""The lockstep simulator while time stands still (before the first command and, with
``--hold-until-goal``, before the controller accepted a goal).

Repeated identical stamps are an error to tf2 / robot_state_publisher (TF_REPEATED_DATA) and
cost every node a callback, so the held state is not republished at the loop's rate (issue 20:
2,600-2,900 copies of the t = 0 state per ``ptc bench paper`` run before). It is published
once on entering the hold; once promptly for each newly matched /joint_states or /clock
subscriber or /effort_controller/commands publisher (a controller or recorder that starts late
gets its first state at once, and a controller's command writer that matches late gets a state
to answer); once promptly for each goal seen on /goal_pose (the controller starts a window,
or rejects a goal out of reach, on the next state) and once more, AWAIT_REPUBLISH after that,
if the controller answered that state but not yet the goal (it saw the state before the goal;
waited for at most AWAIT_MAX); otherwise once per HELD_REPUBLISH of wall time.
"""
import time


HELD_REPUBLISH = 1.0      # s of wall time between re-publications of the held state
AWAIT_REPUBLISH = 0.02    # s of wall time, while a goal waits for the controller's answer
AWAIT_MAX = 5.0           # s of wall time a goal on /goal_pose is waited for at most
HOLD_POLL = 0.02          # s of wall time between checks of the matched endpoints


class HeldState:
    """Publishes ``sim``'s (a SimNode's) held state only when someone needs it (module
    docstring); ``wait`` serves callbacks until time may run."""

    def __init__(self, sim):
        self.sim = sim
        self.endpoints = None      # matched counts at the last check
        self.last = None           # wall time of the last publication
        self.followed = True       # the follow-up state of the last goal seen was sent

    def matched(self):
        sim = self.sim
        commands = sim.command_sub.get_publisher_count() if sim.command_sub else 0
        return (sim.state_out.publisher.get_subscription_count(),
                sim.clock_out.publisher.get_subscription_count(), commands)

    def due(self, now):
        """Should the held state be published now?"""
        sim, counts = self.sim, self.matched()
        grew = self.endpoints is not None and any(
            c > e for c, e in zip(counts, self.endpoints))
        self.endpoints = counts
        if self.last is None or grew or now - self.last >= HELD_REPUBLISH:
            return True
        sent = sim.goal_sent_at
        if sent is not None and now - sent > AWAIT_MAX:
            sim.goal_sent_at = sent = None
        if sent is None:
            return False
        if sent > self.last:       # a goal arrived since the last publication
            self.followed = False
            return True
        if not self.followed and sim.answered and now - self.last >= AWAIT_REPUBLISH:
            self.followed = True   # answered without the goal: it came after the state
            return True
        return False

    def wait(self, executor, stop):
        """Serve callbacks, publishing the held state when due, until time may run and the
        last published state is answered; False if stopped."""
        sim = self.sim
        while not stop:
            now = time.monotonic()
            if sim.state_stamp_ns is not None and not sim.holding_time() and sim.answered:
                return True
            if self.due(now):
                sim.answered = False
                sim.publish_state()
                sim.held_publishes += 1
                self.last = now
            executor.spin_once(timeout_sec=HOLD_POLL)
        return False
