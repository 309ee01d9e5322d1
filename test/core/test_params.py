"""Parameters: the committed gain sets load, Gains and the controller settings validate each
field and name the one that is wrong (what `ptc controller` prints before exit 2)."""
import pytest

from ptc_controller.core import gains as params
from ptc_controller.core.gains import Gains
from ptc_controller.node import settings as node_settings


def test_gain_sets_load():
    paper = params.load_gain_set('paper')
    assert paper.gains.k_fr == (30.0,) * 6 and paper.gains.k1 == (8.0,) * 6
    assert paper.gains.k2 == (6.0,) * 6 and paper.gains.t_s == 4.0
    assert 'Section 5' in paper.provenance
    derived = params.load_gain_set('derived')
    assert len(derived.gains.k2) == 6 and derived.derivation['margin'] > 1.0
    s = node_settings.load_settings(gains='paper', controller='pd', model_scale=0.8, t_s=3.0)
    assert (s.controller, s.model_scale, s.gains.t_s, s.gains_name) == ('pd', 0.8, 3.0, 'paper')
    # relative (issue 14): /joint_states, ... in the root namespace, moved by -r __ns:=
    assert s.topics == {'joint_states': 'joint_states', 'commands': 'effort_controller/commands',
                        'goal': 'goal_pose'}


@pytest.mark.parametrize('kw,field', [({'k2': -1.0}, 'k2'), ({'t_s': 0.0}, 't_s'),
                                      ({'t_s': -4.0}, 't_s'), ({'kp_limit': float('nan')},
                                                               'kp_limit'),
                                      ({'k1': [1.0, 2.0]}, 'k1'), ({'tbg_degree': 4},
                                                                   'tbg_degree'),
                                      ({'buffer_fraction': 0.6}, 'buffer_fraction'),
                                      ({'posture_reference': 'home'}, 'posture_reference')])
def test_gains_validation_names_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        Gains(**kw)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_settings_validation(tmp_path):
    base = params.paths.config_path('controller.yaml').read_text()
    bad_joints = base.replace('arm_joint_5]', 'arm_joint_6]', 1)
    with pytest.raises(ValueError, match='joint_names'):
        node_settings.load_settings(params_file=write(tmp_path, 'c1.yaml', bad_joints))
    with pytest.raises(ValueError, match='controller'):
        node_settings.load_settings(controller='lqr')
    with pytest.raises(ValueError, match='model_scale'):
        node_settings.load_settings(model_scale=-0.8)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['gain'\]"):
        node_settings.load_settings(params_file=write(tmp_path, 'c2.yaml', base + '    gain: 3\n'))
    with pytest.raises(ValueError, match="entry '/gain' must be "):   # not a node entry
        node_settings.load_settings(params_file=write(tmp_path, 'c4.yaml', base + 'gain: 3\n'))
    with pytest.raises(ValueError, match='no ros__parameters for /ptc_controller'):
        node_settings.load_settings(params_file=write(tmp_path, 'c5.yaml', base.replace(
            'ptc_controller:', 'ptc_sim:')))
    g = write(tmp_path, 'gains_x.yaml', 'name: x\nk2: -6\n')
    with pytest.raises(ValueError, match='k2'):
        params.load_gains(str(g))
    g = write(tmp_path, 'gains_y.yaml', 'name: y\nk3: 6\n')
    with pytest.raises(ValueError, match='unknown key'):
        params.load_gains(str(g))
    with pytest.raises(ValueError, match='not found'):
        params.load_gains('no_such_set')


def test_speed_limit_setting(tmp_path):
    """controller.yaml's speed_limit (rated by default) and its override; bad values named."""
    from ptc_controller.node.controller_cli import build_controller, parse_args
    assert node_settings.load_settings().speed_limit == 'rated'
    assert node_settings.load_settings(speed_limit='unlimited').speed_limit == 'unlimited'
    base = params.paths.config_path('controller.yaml').read_text()
    off = write(tmp_path, "c3.yaml",
                base.replace("speed_limit: rated", "speed_limit: unlimited", 1))
    assert node_settings.load_settings(params_file=off).speed_limit == 'unlimited'
    with pytest.raises(ValueError, match='speed_limit'):
        node_settings.load_settings(speed_limit='fast')
    args, _ = parse_args([])
    assert build_controller(args)[1].speed is not None            # goal-aware, rated
    args, _ = parse_args(['--speed-limit', 'unlimited'])
    assert build_controller(args)[1].speed is None
    args, _ = parse_args(['--reach', 'paper'])
    assert build_controller(args)[1].speed is None                # the paper's reach: none


def test_gain_sets_take_t_s_from_the_ros_parameter_file(tmp_path):
    """core/gains reads t_s from controller.yaml's ``ptc_controller: ros__parameters`` (the
    file's format since issue 14), not a top-level key that is no longer there."""
    f = tmp_path / 'controller.yaml'
    f.write_text('ptc_controller:\n  ros__parameters:\n    t_s: 3.5\n')
    assert params.load_gains('paper', params_file=f).t_s == 3.5
    assert params.load_gains('paper').t_s == 4.0        # the installed file's value
