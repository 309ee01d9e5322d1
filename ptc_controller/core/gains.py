"""Controller parameters: the ``Gains`` dataclass and loading/validation of the YAML files.

Files (installed under share/ptc_controller/config/, see paths.py):
- ``controller.yaml``: controller kind (stc | pd), gain-set name, t_s, model scale, topic
  names, joint and actuator names;
- ``gains_<name>.yaml``: one gain set with its provenance (``gains_paper.yaml`` = the paper's
  Section 5, ``gains_derived.yaml`` = written by ``ptc gains``). A gain set may give any
  subset of the Gains fields except t_s (a scenario setting, taken from controller.yaml or the
  command line); the rest keep the defaults below.

Every problem is a ValueError naming the field (negative gain, t_s <= 0, wrong joint list,
unknown key, ...), so nodes can refuse to start with a clear message.
"""
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import yaml

from ptc_controller.core import paths

CONTROLLER_KINDS = ('stc', 'pd')
TASK_DIM = 6  # pose task coordinates x, y, z, qx, qy, qz
PER_COORDINATE = ('k_fr', 'k1', 'k2', 'pd_kp', 'pd_kd')
META_KEYS = ('name', 'provenance', 'derivation')


@dataclass(frozen=True)
class Gains:
    """All gains of the controller. Defaults: the paper's Section 5 plus documented additions.

    t_s                 predefined convergence time [s] (paper: 4)
    k_fr, k1, k2        eq. 6 (paper: 30, 8, 6); scalar or 6 values (x, y, z, qx, qy, qz)
    tbg_degree          r of eq. 2 (paper: 5), the pose TBG's (the goal-aware joint path has its own,
                        tasks/joint_path.PATH_TBG)
    kp_limit, kd_limit  eq. 29 (paper: 50, 40)
    buffer_fraction     beta / joint range (paper: 0.1)
    ramp_fraction       depth of the activation ramp / beta (ours: the row is fully active
                        over the inner half of the buffer; see tasks/joint_limits.py)
    pd_kp, pd_kd        the PD-like baseline u = -K_p e - K_d e' (ours: critically damped
                        K_d ~ 2 sqrt(K_p); K_p = 5, K_d = 4.5 reaches ~1 mm at 4 s with a
                        perfect model, findings.md; the paper does not give its PD gains)
    posture_kp/kd       null-space arm posture level (ours; tasks/posture.py), critically
                        damped K_d = 2 sqrt(K_p)
    posture_reference   'start' (arm shape at the goal's start) or 'mid' (mid-range)
    path_kp/kd/ki       the goal-aware reach's joint-path level (ours; tasks/joint_path.py):
                        a PID with a triple pole at -20 rad/s (1200 / 60 / 8000): under the
                        0.8 model this level alone holds the 2-D self-motion on the path and,
                        in a singular phase, carries the whole motion (the pose level is
                        demoted); measured reasons in tasks/joint_path.py. Sessions 2-3 used
                        a PD 100/20 (K_d = 2 sqrt(K_p)), with the path released instead.
    damping_threshold   eps: each level releases its directions of eigenvalue below 2 eps, fully
                        at eps (hierarchy.py); also the pose level's demotion band [eps, 2 eps]
    antiwindup_time     T_aw of the STC integrator's back-calculation (super_twisting.py);
                        0 disables it. It acts only where the hierarchy cannot realise u.
    """
    t_s: float = 4.0
    k_fr: object = 30.0
    k1: object = 8.0
    k2: object = 6.0
    tbg_degree: int = 5
    kp_limit: float = 50.0
    kd_limit: float = 40.0
    buffer_fraction: float = 0.1
    ramp_fraction: float = 0.5
    pd_kp: object = 5.0
    pd_kd: object = 4.5
    posture_kp: float = 25.0
    posture_kd: float = 10.0
    posture_reference: str = 'start'
    path_kp: float = 1200.0
    path_kd: float = 60.0
    path_ki: float = 8000.0
    damping_threshold: float = 1e-3
    antiwindup_time: float = 0.05

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in PER_COORDINATE:
                object.__setattr__(self, f.name, _gain_vector(f.name, value))
            elif f.name == 'posture_reference':
                if value not in ('start', 'mid'):
                    raise ValueError(f"gains.posture_reference must be 'start' or 'mid', "
                                     f'got {value!r}')
            elif f.name == 'tbg_degree':
                if isinstance(value, bool) or not isinstance(value, int) or not 5 <= value <= 15:
                    raise ValueError(f'gains.tbg_degree must be an integer in [5, 15], '
                                     f'got {value!r}')
            else:
                object.__setattr__(self, f.name, _nonnegative(f.name, value))
        if self.t_s <= 0.0:
            raise ValueError(f'gains.t_s must be > 0 s, got {self.t_s!r}')
        if not 0.0 < self.buffer_fraction < 0.5:
            raise ValueError(f'gains.buffer_fraction must be in (0, 0.5), got '
                             f'{self.buffer_fraction!r}')
        if not 0.0 < self.ramp_fraction <= 1.0:
            raise ValueError(f'gains.ramp_fraction must be in (0, 1], got {self.ramp_fraction!r}')

    def as_dict(self):
        """Plain YAML/JSON-able values (per-coordinate gains as lists when they differ)."""
        out = {}
        for key, value in asdict(self).items():
            if isinstance(value, tuple):
                value = value[0] if len(set(value)) == 1 else list(value)
            out[key] = value
        return out


def _nonnegative(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'gains.{name} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f'gains.{name} must be finite and >= 0, got {value!r}')
    return value


def _gain_vector(name, value):
    """Scalar -> 6 equal values; list -> exactly 6 values; all finite and >= 0."""
    if isinstance(value, (list, tuple)):
        if len(value) != TASK_DIM:
            raise ValueError(f'gains.{name} needs 1 or {TASK_DIM} values (x, y, z, qx, qy, qz), '
                             f'got {len(value)}')
        return tuple(_nonnegative(name, v) for v in value)
    return (_nonnegative(name, value),) * TASK_DIM


# ------------------------------------------------------------------------------ files
def read_yaml(path):
    path = Path(path)
    if not path.is_file():
        raise ValueError(f'parameter file not found: {path}')
    with open(path) as fh:
        try:
            data = yaml.safe_load(fh) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f'{path}: not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected a mapping at the top level')
    return data


def gains_path(name):
    """config/gains_<name>.yaml, or ``name`` itself when it is a path to a YAML file."""
    name = str(name)
    if name.endswith(('.yaml', '.yml')) or '/' in name:
        return Path(name)
    if not name or not all(c.isalnum() or c in '_-' for c in name):
        raise ValueError(f'gains: invalid gain-set name {name!r} (letters, digits, _ and -)')
    return paths.config_path(f'gains_{name}.yaml')


@dataclass(frozen=True)
class GainSet:
    name: str
    path: Path
    gains: Gains
    provenance: object = None
    derivation: object = None


def load_gain_set(name, t_s=None, params_file=None):
    """Read one gain set; t_s from the argument, else controller.yaml, else Gains' default."""
    path = gains_path(name)
    try:
        data = read_yaml(path)
    except ValueError as exc:    # name the setting: the file came from 'gains' (or --gains)
        raise ValueError(f'gains {str(name)!r}: {exc}') from None
    known = {f.name for f in fields(Gains)} - {'t_s'}
    unknown = sorted(set(data) - known - set(META_KEYS))
    if unknown:
        raise ValueError(f'{path}: unknown key(s) {unknown}; allowed: {sorted(known)} and '
                         f'{list(META_KEYS)}')
    if t_s is None:
        t_s = _controller_yaml(params_file).get('t_s', Gains.t_s)
    values = {k: v for k, v in data.items() if k in known}
    try:
        gains = Gains(t_s=t_s, **values)
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from None
    return GainSet(str(data.get('name', name)), path, gains, data.get('provenance'),
                   data.get('derivation'))


def load_gains(name, t_s=None, params_file=None) -> Gains:
    return load_gain_set(name, t_s, params_file).gains


def with_gains(gains: Gains, **changes) -> Gains:
    """A copy of ``gains`` with some fields changed (validated again)."""
    return replace(gains, **changes)


def _controller_yaml(params_file=None):
    """The controller's parameters in controller.yaml (a ROS 2 parameter file:
    ``ptc_controller: {ros__parameters: {...}}``; a flat file is read as it is)."""
    path = Path(params_file) if params_file is not None else paths.config_path('controller.yaml')
    data = read_yaml(path)
    node = data.get('ptc_controller') if isinstance(data, dict) else None
    if isinstance(node, dict) and isinstance(node.get('ros__parameters'), dict):
        return node['ros__parameters']
    return data
