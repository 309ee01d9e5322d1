"""The goal planner's worker process (issue 13): ``controller.plan_goal`` in its own interpreter.

Started by node/goal_planner.ProcessGoalPlanner as ``python -m ptc_controller.node.goal_worker``
(subprocess: fork + exec at once, never a bare fork of a process with DDS threads). It holds
no GIL of the node's: the 500 Hz loop never waits for it. Protocol on its stdin/stdout pipes,
frames of a 4-byte little-endian length + a pickle:

  parent -> worker: ``('init', spec)`` once, then ``('plan', seq, position, quat, q, qd)`` one
                    at a time (the parent sends the next job only after the previous answer),
                    ``('stop',)``;
  worker -> parent: ``('ready', pid, fingerprint)`` once its model is built, then
                    ``('done', seq, plan, error)`` per job (plan: a core.goal_plan.GoalPlan,
                    which pickles as it is; error: the exception plan_goal raised, or None).

``spec`` = worker_spec(controller): the controller's URDF path, inertia scale, gains and kind;
the worker builds its own RobotModel and PredefinedTimeController from it and calls only its
``plan_goal`` (the same GoalIK and goal_plan.plan_goal as in-process, so the same plan).
``fingerprint(model)`` (a digest of the inertias, joint placements, end-effector frame and
limits) lets the parent check that the worker's model is the controller's.

The worker ends on 'stop', at EOF of its stdin (the parent died or closed it), when its parent
changes (os.getppid() polled every PARENT_POLL_S, for a parent that died while another process
still holds the pipe), or by a signal (the node ends it by its pid). It ignores SIGINT: a
terminal's Ctrl-C reaches the whole process group, and the node decides when it ends. Its
stdout is the protocol's: anything a library prints goes to stderr (the node's log) instead.
It runs at niceness NICE: planning is background work, and on a machine with fewer free cores
than busy processes the scheduler then prefers the control loop's threads to it.
"""
import hashlib
import os
import pickle
import signal
import struct
import sys
import threading
import time

import numpy as np

HEADER = struct.Struct('<I')
PARENT_POLL_S = 0.25
NICE = 10   # the worker's niceness: the 500 Hz loop (and the simulator) win a contended CPU
MODULE = 'ptc_controller.node.goal_worker'


def write_frame(fd, obj):
    """One frame on ``fd`` (the whole frame is built first: a pickling error writes nothing)."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


class FrameReader:
    """Frames from a byte stream read in pieces: ``feed(chunk)`` -> the completed messages."""

    def __init__(self):
        self.buf = bytearray()

    def feed(self, chunk):
        self.buf += chunk
        out = []
        while len(self.buf) >= HEADER.size:
            (n,) = HEADER.unpack_from(self.buf)
            if len(self.buf) < HEADER.size + n:
                break
            out.append(pickle.loads(bytes(self.buf[HEADER.size:HEADER.size + n])))
            del self.buf[:HEADER.size + n]
        return out


class FrameStream:
    """Messages from a blocking ``fd`` in order: ``next()`` -> the next one, None at EOF."""

    def __init__(self, fd):
        self.fd, self.reader, self.ready = fd, FrameReader(), []

    def next(self):
        while not self.ready:
            chunk = os.read(self.fd, 1 << 16)
            if not chunk:
                return None
            self.ready.extend(self.reader.feed(chunk))
        return self.ready.pop(0)


def worker_spec(controller):
    """What the worker needs to build the controller's planning model: plain, picklable."""
    model = controller.model
    return dict(urdf_path=str(model.urdf_path), inertia_scale=float(model.inertia_scale),
                gains=controller.gains, kind=controller.kind)


def fingerprint(model):
    """A digest of a RobotModel's dynamics and kinematics (two equal models: equal digests)."""
    m, h = model.model, hashlib.sha256()
    for inertia in m.inertias:
        h.update(np.asarray(inertia.toDynamicParameters(), float).tobytes())
    for placement in m.jointPlacements:
        h.update(np.asarray(placement.homogeneous, float).tobytes())
    h.update(np.asarray(m.frames[model.ee_frame_id].placement.homogeneous, float).tobytes())
    for limits in (model.lower, model.upper, model.velocity_limit, model.effort_limit):
        h.update(np.asarray(limits, float).tobytes())
    return h.hexdigest()


def build(spec):
    """The worker's own controller (only its plan_goal is used) from worker_spec()."""
    # heavy (Pinocchio) and only needed in the worker: not at the node's import
    from ptc_controller.core.controller import PredefinedTimeController
    from ptc_controller.core.model import RobotModel
    model = RobotModel(spec['urdf_path'], inertia_scale=spec['inertia_scale'])
    return PredefinedTimeController(model, spec['gains'], kind=spec['kind'], reach='goal_aware')


def portable(exc):
    """``exc`` if it pickles, else a RuntimeError naming it (the parent must get a reason)."""
    if exc is None:
        return None
    try:
        pickle.dumps(exc)
        return exc
    except Exception:  # noqa: BLE001 - any pickling failure
        return RuntimeError(repr(exc))


def answer(fd_out, seq, plan, error):
    try:
        write_frame(fd_out, ('done', seq, plan, portable(error)))
    except (pickle.PicklingError, TypeError, AttributeError) as exc:
        write_frame(fd_out, ('done', seq, None, RuntimeError(f'plan not picklable: {exc!r}')))


def serve(fd_in, fd_out):
    """The worker's loop: init, ready, then one plan per 'plan' message until stop/EOF."""
    stream = FrameStream(fd_in)
    msg = stream.next()
    if msg is None or msg[0] != 'init':
        return 0
    controller = build(msg[1])
    write_frame(fd_out, ('ready', os.getpid(), fingerprint(controller.model)))
    while True:
        msg = stream.next()
        if msg is None or msg[0] == 'stop':
            return 0
        _, seq, *args = msg
        plan = error = None
        try:
            plan = controller.plan_goal(*args)
        except Exception as exc:  # noqa: BLE001 - the parent reports it with the goal
            error = exc
        answer(fd_out, seq, plan, error)


def watch_parent(parent, period=PARENT_POLL_S):
    """Exit at once when the parent is gone (this process was re-parented)."""
    while True:
        time.sleep(period)
        if os.getppid() != parent:
            os._exit(0)


def main():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.nice(NICE)
    parent = os.getppid()
    threading.Thread(target=watch_parent, args=(parent,), daemon=True).start()
    fd_out = os.dup(1)          # the protocol's stdout ...
    os.dup2(2, 1)               # ... and whatever else is printed goes to stderr
    try:
        return serve(0, fd_out)
    except BrokenPipeError:     # the parent closed its end
        return 0


if __name__ == '__main__':
    sys.exit(main())
