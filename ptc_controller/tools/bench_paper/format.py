"""Formatting for ``ptc bench paper``'s report: JSON-safe values, numbers, units, short texts."""
import math
from pathlib import Path

import numpy as np

from ptc_controller.core.robot import ARM_JOINT_NAMES


def clean(x):
    """JSON-safe: numpy -> Python, non-finite floats -> None."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


def fnum(v, fmt='.3g', unit=''):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return 'n/a'
    return f'{v:{fmt}}{unit}'


def mm(v):
    return fnum(None if v is None else v * 1e3, '.3g', ' mm')


def yes(flag):
    return 'yes' if flag else 'no'


def hold_text(m):
    """'0.26 s (arm moved 0.88 rad)': the sim time the controller held the start pose before
    the goal arrived (demo.run), and the largest arm joint motion meanwhile."""
    if m.get('hold_s') is None:
        return 'n/a'
    motion = max(m.get('hold_arm_motion_rad') or [0.0])
    return f'{m["hold_s"]:.2f} s' + (f' (arm moved {motion:.2f} rad)' if motion > 0.01 else '')


def pct(x):
    return 'n/a' if x is None or (isinstance(x, float) and not math.isfinite(x)) else f'{100 * x:.0f} %'


def crossing_text(depth):
    if not depth:
        return 'no'
    return (f'touches ({depth:.1g} rad)' if depth < 1e-6 else f'yes, {depth:.2g} rad')


def joints_text(values):
    if values is None:
        return 'n/a'
    txt = ', '.join(f'{ARM_JOINT_NAMES[j]} {d:.3f} rad' for j, d in enumerate(values) if d and d > 0)
    return txt or 'none'
