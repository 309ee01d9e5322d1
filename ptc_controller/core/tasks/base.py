"""The one task interface: every task hands the hierarchy its priority level as a ``Level``.

A task is anything with ``compute(t, q, qd, terms) -> Level`` (terms: the tick's
model.ModelTerms). The level asks, in the controller's model, for the task acceleration

    e'' = J qdd + J' qd = target        (eq. 14: e'' = J A^-1 tau + mu, mu = -J A^-1 b + J' qd)

and the controller solves the ordered list of levels by eq. 16 / 33 (core/level_stack.py). Two
general mechanisms make a level soft without a special case in the hierarchy:

- per-row ``activation`` a_j in [0, 1] (None: every row 1): rows at 0 are absent, rows at 1
  are strict, rows in between enter through Mansard's continuous inverse (core/level_stack.py),
  e.g. the joint-limit rows of eq. 28 with a smooth alpha_j;
- a level ``weight`` w in [0, 1]: tau = w tau(with the level) + (1 - w) tau(without it),
  e.g. the posture level released near a pose singularity.

After the solve every task's ``observe(report)`` receives its ``LevelReport`` (conditioning
of the level, the task acceleration the model predicts for the torque): the pose task feeds
it to the anti-windup of its law. ``capture(q)`` tells a task that a new motion starts at q.
"""
from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(slots=True)
class Level:
    """One priority level: the rows J (given as J^T, n x m) and e''* = ``target`` (m,)."""
    jacobian_t: np.ndarray
    target: np.ndarray
    drift: np.ndarray = None         # (m,) J' qd; None: constant rows (J' = 0)
    activation: np.ndarray = None    # (m,) per-row activation in [0, 1]; None: all rows 1
    weight: float = 1.0              # blend of the solutions with and without this level


@dataclass(slots=True)
class LevelReport:
    """What the hierarchy did with one level in one tick (worst case over its solves)."""
    min_eigenvalue: float = float('inf')  # smallest eigenvalue of J A^-1 N J^T (0: no freedom)
    damped: bool = False                  # its inverse was damped (near-singular)
    _mt: np.ndarray = None                # whitened rows M^T = L^-1 J^T (all m rows)
    _mu: np.ndarray = None                # drift mu of eq. 14 (all m rows)
    _z: np.ndarray = None                 # the tick's whitened solution (tau = L z)

    def achieved(self):
        """e'' = M z + mu: the task acceleration the controller's model predicts for tau."""
        return self._z @ self._mt + self._mu


class Task:
    """Base class of the tasks (the interface; the defaults do nothing)."""

    name = 'task'
    report = None                    # the last LevelReport (None before the first solve)

    def compute(self, t, q, qd, terms) -> Level:
        raise NotImplementedError

    def capture(self, q):
        """A new motion (goal window, hold) starts at configuration q."""

    def observe(self, report):
        """The hierarchy's report on this task's level of this tick."""
        self.report = report


@lru_cache(maxsize=16)
def _unit_rows(nv, index):
    rows = np.eye(nv)[:, list(index)]
    rows.flags.writeable = False
    return rows


def unit_rows_t(nv, index):
    """J^T (nv x k) of the joint rows e_j^T, j in ``index``; one shared read-only array per
    (nv, index), so levels on the same joints share one whitening solve."""
    return _unit_rows(int(nv), tuple(int(i) for i in index))


def index_view(index):
    """A contiguous index range as a slice (a view, no fancy-indexing copy per tick)."""
    index = np.asarray(index, dtype=int)
    n = index.size
    i0 = int(index[0]) if n else 0
    contiguous = n and np.array_equal(index, np.arange(i0, i0 + n))
    return slice(i0, i0 + n) if contiguous else index


def smoothstep5(s):
    """Quintic smoothstep on [0, 1]: 0 and 1 with zero first and second derivatives."""
    s = np.minimum(np.maximum(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def smoothstep5_scalar(s):
    """smoothstep5 of one float (no numpy call)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
