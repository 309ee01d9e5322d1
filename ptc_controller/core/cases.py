"""Table 1 of the paper: the three start configurations and the common goal.

Read from the installed ``config/cases.yaml`` (generated once by ``python -m
ptc_controller.tools.ik --write config/cases.yaml``). Quaternions are scalar first (w, x, y, z);
q is in ``model.JOINT_NAMES`` order.
"""
from functools import lru_cache

import numpy as np
import yaml

from ptc_controller.core import paths

CASES = (1, 2, 3)


@lru_cache(maxsize=4)
def _load(path: str) -> dict:
    with open(path) as fh:
        return yaml.safe_load(fh)


def load_cases(path=None) -> dict:
    """The parsed cases.yaml: {'goal': {...}, 'cases': {1: {...}, 2: {...}, 3: {...}}}."""
    return _load(str(path if path is not None else paths.config_path('cases')))


def goal(path=None):
    """Table 1's desired pose: (p (3,), Q (4,) scalar first)."""
    g = load_cases(path)['goal']
    return np.array(g['position'], dtype=float), np.array(g['quaternion_wxyz'], dtype=float)


def start(case: int, path=None):
    """Start of Table 1's case 1, 2 or 3: (q (8,), p (3,), Q (4,) scalar first), where
    (p, Q) is the table's end-effector pose and q a configuration reaching it."""
    case = int(case)
    if case not in CASES:
        raise ValueError(f'case must be one of {CASES}, got {case}')
    c = load_cases(path)['cases'][case]
    return (np.array(c['q'], dtype=float), np.array(c['position'], dtype=float),
            np.array(c['quaternion_wxyz'], dtype=float))
