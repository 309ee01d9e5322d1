"""Shared helpers of the node tests in test/ros (real processes over DDS, and in-process).

- message builders and log helpers (``joint_state``, ``stamp``, ``lines``);
- the **independent judge** (:class:`UrdfJudge`, :func:`judge_recording`): forward kinematics
  and hard limits read straight from the installed URDF with ``xml.etree`` and numpy, no
  Pinocchio and no ptc model code, so an end-to-end verdict does not come from the code it
  judges; the controller's own ``/ptc/task_error`` is compared with it, never used instead;
- child-process helpers that end a process *by its process group* whatever way a test fails
  (:func:`run_cli`, :func:`end_group`, :func:`children_of`).
"""
import math
import os
import signal
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ptc_controller.core import paths
from ptc_controller.core.robot import JOINT_NAMES
from ptc_msgs_py.conversions import stamp_to_sec

ARM = tuple(f'arm_joint_{i}' for i in range(1, 6))
REPO = Path(__file__).resolve().parents[2]
# the real ros2 CLI (../shared/ros2cli, absent in a user's clone) and its cached venv
ROS2CLI_BUILD = REPO.parent / 'shared' / 'ros2cli' / 'build.sh'
ROS2CLI_VENV = Path(os.environ.get('PTC_ROS2CLI_VENV',
                                   Path.home() / '.cache/ptc/ros2cli-venv'))
EE_LINK = 'end_effector'


# ------------------------------------------------------------------ messages and logs
def stamp(msg):
    return stamp_to_sec(msg.header.stamp)


def lines(child, words):
    """Log lines of a child containing ``words`` (the file once it has stopped)."""
    log = child.log() if child.alive() else child.log_path.read_text(errors='replace')
    return [ln for ln in log.splitlines() if words in ln]


THROTTLE = 2.0      # s, the nodes' LOG_THROTTLE (wall time)


def assert_throttled(child, words, sent, elapsed):
    """The reason is logged, at most once per throttle period over the test's whole wall
    span ``elapsed`` (an upper bound that holds however slow the machine is: a slower run
    only loosens it), and fewer times than it was ``sent``."""
    n = len(lines(child, words))
    assert 1 <= n <= 1 + elapsed / THROTTLE and n < sent, (words, n, sent, child.tail(40))


# ------------------------------------------------------------------ the independent judge
def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _rodrigues(axis, th):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx


def _floats(text, default):
    return [float(v) for v in text.split()] if text else list(default)


class UrdfJudge:
    """End-effector pose and hard limits straight from the URDF text (the simulator's and the
    controller's one model file), by names: rows of q are mapped through the message's names."""

    def __init__(self, urdf=None):
        root = ET.parse(str(urdf or paths.urdf_path())).getroot()
        joints = {}
        for j in root.findall('joint'):
            o = j.find('origin')
            a = j.find('axis')
            lim = j.find('limit')
            joints[j.find('child').get('link')] = dict(
                name=j.get('name'), type=j.get('type'), parent=j.find('parent').get('link'),
                xyz=np.array(_floats(o.get('xyz') if o is not None else None, (0, 0, 0))),
                rpy=_floats(o.get('rpy') if o is not None else None, (0, 0, 0)),
                axis=np.array(_floats(a.get('xyz') if a is not None else None, (1, 0, 0))),
                lower=float(lim.get('lower')) if lim is not None else None,
                upper=float(lim.get('upper')) if lim is not None else None)
        chain, link = [], EE_LINK
        while link in joints:
            chain.append(joints[link])
            link = joints[link]['parent']
        self.chain = chain[::-1]
        self.limits = {j['name']: (j['lower'], j['upper']) for j in joints.values()
                       if j['lower'] is not None}

    def ee_pose(self, q_by_name):
        """(p, R) of the end_effector link in world for {joint name: position}."""
        p, R = np.zeros(3), np.eye(3)
        for j in self.chain:
            p = p + R @ j['xyz']
            R = R @ _rpy(*j['rpy'])
            if j['type'] in ('revolute', 'continuous'):
                R = R @ _rodrigues(j['axis'], q_by_name[j['name']])
            elif j['type'] == 'prismatic':
                p = p + R @ (j['axis'] * q_by_name[j['name']])
        return p, R

    def errors(self, names, q_rows, goal_p, goal_q):
        """Per row: |p - goal_p| [m] and |vector part of the relative quaternion| = sin(angle/2)."""
        gw, gx, gy, gz = np.asarray(goal_q, float) / np.linalg.norm(goal_q)
        Rg = np.array([[1 - 2 * (gy * gy + gz * gz), 2 * (gx * gy - gz * gw), 2 * (gx * gz + gy * gw)],
                       [2 * (gx * gy + gz * gw), 1 - 2 * (gx * gx + gz * gz), 2 * (gy * gz - gx * gw)],
                       [2 * (gx * gz - gy * gw), 2 * (gy * gz + gx * gw), 1 - 2 * (gx * gx + gy * gy)]])
        e_p, e_q = np.empty(len(q_rows)), np.empty(len(q_rows))
        for k, q in enumerate(q_rows):
            p, R = self.ee_pose(dict(zip(names, q)))
            e_p[k] = np.linalg.norm(p - np.asarray(goal_p, float))
            D = Rg.T @ R
            s = 0.5 * np.linalg.norm([D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1]])
            angle = math.atan2(s, 0.5 * (np.trace(D) - 1.0))
            e_q[k] = math.sin(angle / 2.0)
        return e_p, e_q

    def crossing(self, names, q_rows, joints=ARM):
        """{joint: how far beyond its hard limit it went [rad], 0 if never}."""
        q = np.asarray(q_rows, float)
        out = {}
        for name in joints:
            lo, hi = self.limits[name]
            col = q[:, list(names).index(name)]
            out[name] = float(max(np.max(lo - col), np.max(col - hi), 0.0))
        return out

    def margins(self, names, q_rows, joints=ARM):
        """(N, len(joints)) distance to the nearer hard limit (negative = beyond it)."""
        q = np.asarray(q_rows, float)
        cols = []
        for name in joints:
            lo, hi = self.limits[name]
            col = q[..., list(names).index(name)]
            cols.append(np.minimum(col - lo, hi - col))
        return np.stack(cols, axis=-1)


JUDGE = None


def judge():
    global JUDGE
    if JUDGE is None:
        JUDGE = UrdfJudge()
    return JUDGE


def arm_margins(q, names=JOINT_NAMES):
    return judge().margins(names, q)


def judge_recording(path, goal, after_s=2.0, ns=''):
    """The independent verdict of a recorded reach towards ``goal`` = (p, Q wxyz) as sent.

    From the MCAP: /joint_states (positions by name) -> the judge's FK errors; t_i, t_f from
    /ptc/window (the controller's window: *when* to judge, not *what*); the recorded
    /goal_pose (must be the goal sent); the controller's /ptc/task_error at the same stamps,
    for comparison only. ``ns``: the namespace the robot ran in ('/robot1': its topics are
    /robot1/joint_states, ...), read under the root names below.
    """
    from ptc_msgs_py.bag import read_topics
    names = ['/joint_states', '/ptc/window', '/ptc/task_error', '/goal_pose',
             '/ptc/applied_torque']
    recorded = read_topics(path, [ns + n for n in names])
    topics = {n: recorded.get(ns + n, []) for n in names}
    js = [m for _, _, m in topics['/joint_states']]
    names = list(js[0].name)
    t = np.array([stamp(m) for m in js])
    q = np.array([list(m.position)[:len(names)] for m in js])
    qd = np.array([list(m.velocity)[:len(names)] for m in js])
    windows = [(m.position[0], m.position[1]) for _, _, m in topics['/ptc/window']
               if math.isfinite(m.position[0])]
    t_i, t_f = windows[-1]
    e_p, e_q = judge().errors(names, q, *goal)
    at = int(np.searchsorted(t, t_f - 1e-9))
    after = (t >= t_f - 1e-9) & (t <= t_f + after_s + 1e-9)
    ctl = {round(stamp(m), 6): np.array(m.position) for _, _, m in topics['/ptc/task_error']}
    both = [k for k, tk in enumerate(t) if round(tk, 6) in ctl and tk >= t_i]
    ctl_e_p = np.array([np.linalg.norm(ctl[round(t[k], 6)][:3]) for k in both])
    ctl_e_q = np.array([np.linalg.norm(ctl[round(t[k], 6)][3:6]) for k in both])
    sent = [m.pose for _, _, m in topics['/goal_pose']]
    applied = np.array([m.effort for _, _, m in topics['/ptc/applied_torque']])
    return dict(names=names, t=t, q=q, qd=qd, t_i=t_i, t_f=t_f, e_p=e_p, e_q=e_q,
                e_p_tf=float(e_p[at]), e_q_tf=float(e_q[at]),
                e_p_max_after=float(e_p[after].max()), e_q_max_after=float(e_q[after].max()),
                crossing=judge().crossing(names, q), ctl_rows=np.array(both, int),
                ctl_e_p=ctl_e_p, ctl_e_q=ctl_e_q, goals_recorded=sent, applied=applied,
                windows=windows)


# ------------------------------------------------------------------ child processes
def end_group(proc, grace=20.0):
    """End ``proc`` (started with start_new_session=True) by its process group: SIGTERM to
    the group, then SIGKILL to the group if the leader has not exited after ``grace`` s, and
    SIGKILL to whatever is left in the group once it has. The group is signalled only while
    the leader is unreaped (its id cannot be reused meanwhile); a leader reaped already is
    left alone."""
    from ptc_controller.tools.launcher import kill_group, wait_unreaped
    if proc.returncode is None:
        if not wait_unreaped(proc.pid, 0.0):
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            wait_unreaped(proc.pid, grace)
        kill_group(proc.pid)
        proc.wait(10)
    return proc.returncode


def run_cli(args, timeout, env=None, grace=60.0):
    """Run a command in its own session; (returncode, stdout, stderr). On TimeoutExpired (or
    any other way out) the process group is ended (end_group: SIGTERM, which ``ptc demo``
    answers by stopping its nodes, then SIGKILL after ``grace`` s) before the error
    propagates."""
    proc = subprocess.Popen([str(a) for a in args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except BaseException:
        end_group(proc, grace)
        proc.communicate()
        raise
    return proc.returncode, out, err


def children_of(pid):
    """pids whose parent is ``pid`` (from /proc/*/stat)."""
    found = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(entry))
    return found


def pid_exists(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            state = f.read().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'
