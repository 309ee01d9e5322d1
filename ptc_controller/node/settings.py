"""The controller node's settings: config/controller.yaml merged with command-line overrides,
validated before the node joins the graph."""
import math
from dataclasses import dataclass, field
from pathlib import Path

from ptc_controller.core import paths
from ptc_controller.core.robot import ACTUATOR_NAMES
from ptc_controller.core.controller import REACH_MODES
from ptc_controller.core.gains import CONTROLLER_KINDS, Gains, read_yaml, load_gain_set
from ptc_controller.core.robot import JOINT_NAMES

TOPIC_KEYS = ('joint_states', 'commands', 'goal')
# goal-aware reach: 'rated' = the arm joints' rated-speed rows (core/tasks/joint_speed.py; a
# goal infeasible within t_s then arrives late), 'unlimited' = none (on time, above the
# rating; not 'off': YAML reads that as false)
SPEED_LIMITS = ('rated', 'unlimited')


@dataclass(frozen=True)
class Settings:
    controller: str
    gains_name: str
    gains: Gains
    model_scale: float
    topics: dict
    joint_names: tuple
    actuator_names: tuple
    gains_path: Path = None
    gains_provenance: object = None
    params_path: Path = None
    reach: str = 'goal_aware'
    speed_limit: str = 'rated'
    extra: dict = field(default_factory=dict)

    @property
    def t_s(self):
        return self.gains.t_s


def _check_names(key, value, expected):
    if not isinstance(value, (list, tuple)) or tuple(value) != tuple(expected):
        raise ValueError(f'controller.yaml: {key} must be exactly {list(expected)} '
                         f'(this order), got {value!r}')
    return tuple(value)


def load_settings(params_file=None, controller=None, gains=None, model_scale=None, t_s=None,
                  reach=None, speed_limit=None):
    """controller.yaml merged with command-line overrides (None = keep the file's value)."""
    path = Path(params_file) if params_file is not None else paths.config_path('controller.yaml')
    data = read_yaml(path)
    allowed = {'controller', 'gains', 't_s', 'model_scale', 'topics', 'joint_names',
               'actuator_names', 'reach', 'speed_limit'}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f'{path}: unknown key(s) {unknown}; allowed: {sorted(allowed)}')
    kind = controller if controller is not None else data.get('controller', 'stc')
    if kind not in CONTROLLER_KINDS:
        raise ValueError(f'controller must be one of {CONTROLLER_KINDS}, got {kind!r}')
    reach = reach if reach is not None else data.get('reach', 'goal_aware')
    if reach not in REACH_MODES:
        raise ValueError(f'reach must be one of {REACH_MODES}, got {reach!r}')
    speed = speed_limit if speed_limit is not None else data.get('speed_limit', 'rated')
    if speed not in SPEED_LIMITS:
        raise ValueError(f'speed_limit must be one of {SPEED_LIMITS}, got {speed!r}')
    scale = model_scale if model_scale is not None else data.get('model_scale', 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (
            math.isfinite(scale) and scale > 0.0):
        raise ValueError(f'model_scale must be a finite number > 0, got {scale!r}')
    t_s = t_s if t_s is not None else data.get('t_s', Gains.t_s)
    gains_name = gains if gains is not None else data.get('gains', 'paper')
    gain_set = load_gain_set(gains_name, t_s=t_s, params_file=path)
    topics = data.get('topics', {})
    if not isinstance(topics, dict) or sorted(topics) != sorted(TOPIC_KEYS):
        raise ValueError(f'{path}: topics must give exactly {list(TOPIC_KEYS)}, got {topics!r}')
    for key, name in topics.items():
        if not isinstance(name, str) or not name.startswith('/'):
            raise ValueError(f'{path}: topics.{key} must be an absolute topic name, got {name!r}')
    joints = _check_names('joint_names', data.get('joint_names', list(JOINT_NAMES)), JOINT_NAMES)
    acts = _check_names('actuator_names', data.get('actuator_names', list(ACTUATOR_NAMES)),
                        ACTUATOR_NAMES)
    return Settings(kind, str(gains_name), gain_set.gains, float(scale), dict(topics), joints,
                    acts, gain_set.path, gain_set.provenance, path, reach, speed)
