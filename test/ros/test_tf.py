"""/tf and /tf_static in recordings: the hand-written CDR, the link tree against Pinocchio, the
decimation, and a real `ptc demo` recording (README "Recordings in Foxglove")."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1]))
from support import JOINT_NAMES  # noqa: E402

from ptc_msgs_py import definitions, tf_cdr  # noqa: E402
from ptc_msgs_py.bag_writer import BagWriter  # noqa: E402
from ptc_msgs_py.link_tf import ROOT, LinkTree, Transform, compose_to_root  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
URDF_LINKS = None   # filled from the URDF text, independently of Pinocchio
TOL = 1e-6


def urdf_links():
    import xml.etree.ElementTree as ET
    root = ET.parse(REPO / 'urdf' / 'youbot.urdf').getroot()
    return {link.get('name') for link in root.findall('link')}


@pytest.fixture(scope='module')
def model():
    from ptc_controller.core.model import RobotModel
    return RobotModel()


def decoder():
    from mcap_ros2._dynamic import generate_dynamic
    return generate_dynamic(tf_cdr.TYPE, definitions.full_definition(tf_cdr.TYPE))[tf_cdr.TYPE]


def as_transforms(msg):
    return [Transform(t.header.frame_id, t.child_frame_id,
                      (t.transform.translation.x, t.transform.translation.y,
                       t.transform.translation.z),
                      (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
                       t.transform.rotation.w)) for t in msg.transforms]


def assert_matches_pinocchio(model, transforms, q):
    placed = compose_to_root(transforms)
    for link in urdf_links() - {ROOT}:
        p, r = model.frame_pose(q, link)
        assert np.abs(placed[link].translation - p).max() < TOL, link
        assert np.abs(placed[link].rotation - r).max() < TOL, link


# -- the encoding ---------------------------------------------------------------------------

def test_schema_is_the_full_tfmessage_definition():
    text = definitions.full_definition(tf_cdr.TYPE)
    assert text.startswith('geometry_msgs/TransformStamped[] transforms\n')
    for dep in ('geometry_msgs/TransformStamped', 'geometry_msgs/Transform',
                'geometry_msgs/Vector3', 'geometry_msgs/Quaternion', 'std_msgs/Header',
                'builtin_interfaces/Time'):
        assert text.count(f'\n{"=" * 80}\nMSG: {dep}\n') == 1, dep


def test_cdr_round_trips_through_mcap_ros2():
    # string lengths 1..4 (with the NUL) exercise every padding before the float64s
    sample = [Transform('w', 'ab', (1.5, -2.25, 3e-9), (0.0, 0.0, 0.6, 0.8)),
              Transform('abc', 'abcd', (-1e3, 0.0, 7.0), (0.5, -0.5, 0.5, 0.5)),
              Transform('world', 'arm_link_10', (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0))]
    stamp = 1234 * 1_000_000_000 + 567_890_123
    data = tf_cdr.encode(stamp, sample)
    assert data[:4] == b'\x00\x01\x00\x00'
    msg = decoder()(data)
    assert as_transforms(msg) == sample
    for t in msg.transforms:
        assert (t.header.stamp.sec, t.header.stamp.nanosec) == (1234, 567_890_123)
    assert decoder()(tf_cdr.encode(5, [])).transforms == []
    # byte for byte what mcap_ros2's encoder makes of the decoded message (same schema)
    from mcap_ros2._dynamic import serialize_dynamic
    encode = serialize_dynamic(tf_cdr.TYPE, definitions.full_definition(tf_cdr.TYPE))
    assert encode[tf_cdr.TYPE](msg) == data


# -- the tree -------------------------------------------------------------------------------

def test_every_urdf_link_chains_to_world_and_matches_pinocchio(model):
    tree = LinkTree(model.model)
    assert set(tree.links) == urdf_links() - {ROOT}
    q = np.array([0.7, -1.2, 2.5, 0.3, -0.9, 1.1, -0.4, 2.0])
    transforms = tree.moving(q) + tree.static
    assert len({t.child for t in transforms}) == len(transforms)   # one parent per frame
    assert {t.child for t in tree.static} == {'wheel_fl', 'wheel_fr', 'wheel_bl', 'wheel_br',
                                              'arm_link_0', 'gripper_palm_link',
                                              'end_effector'}
    assert_matches_pinocchio(model, transforms, q)


def test_tf_channels_decimate_and_place_the_links(tmp_path, model):
    """500 Hz joint states -> /tf at 100 Hz stamped like the state, /tf_static once."""
    from mcap_ros2.reader import read_ros2_messages
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from ptc_msgs_py.tf_record import TfChannels
    path, t0, dt = tmp_path / 'tf.mcap', 1_000_000_000_000, 2_000_000
    qs = {}
    with BagWriter(path) as writer:
        channels = TfChannels(writer, LinkTree(model.model))
        for i in range(50):
            msg = JointState(name=list(reversed(JOINT_NAMES)))   # map by name, not order
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t0 + i * dt, 10**9)
            q = np.sin(0.1 * i + np.arange(8))
            msg.position = list(reversed(q.tolist()))
            qs[t0 + i * dt] = q
            channels.on_joint_state(t0 + i * dt + 7, serialize_message(msg))
    got = {}
    for m in read_ros2_messages(str(path)):
        got.setdefault(m.channel.topic, []).append(m)
    assert len(got['/tf_static']) == 1 and len(got['/tf']) == 10
    static = as_transforms(got['/tf_static'][0].ros_msg)
    assert [m.publish_time_ns for m in got['/tf']] == [t0 + i * dt for i in range(0, 50, 5)]
    for m in got['/tf']:
        assert m.log_time_ns == m.publish_time_ns + 7
        stamp = m.ros_msg.transforms[0].header.stamp
        assert stamp.sec * 10**9 + stamp.nanosec == m.publish_time_ns
        assert_matches_pinocchio(model, as_transforms(m.ros_msg) + static,
                                 qs[m.publish_time_ns])


def test_tf_is_on_by_default_and_no_tf_turns_it_off():
    from ptc_msgs_py.recorder import parse_args
    assert parse_args(['-o', 'x.mcap']).tf is True
    assert parse_args(['-o', 'x.mcap', '--no-tf']).tf is False


# -- a real recording -----------------------------------------------------------------------

@pytest.fixture(scope='module')
def demo_recording(tmp_path_factory):
    out = tmp_path_factory.mktemp('tf_demo') / 'demo.mcap'
    proc = subprocess.run([sys.executable, '-m', 'ptc_controller.tools.cli', 'demo',
                           '--duration', '0.3', '--out', str(out)],
                          capture_output=True, text=True, timeout=300, cwd=str(REPO))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_demo_recording_has_tf_that_matches_pinocchio(demo_recording, model):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages
    with open(demo_recording, 'rb') as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    for topic in ('/tf', '/tf_static'):
        schema = summary.schemas[channels[topic].schema_id]
        assert (schema.name, schema.encoding) == (tf_cdr.TYPE, 'ros2msg')
        assert schema.data.decode() == definitions.full_definition(tf_cdr.TYPE)
    assert 'transient_local' in channels['/tf_static'].metadata['offered_qos_profiles']
    tf, static, states = [], [], {}
    for m in read_ros2_messages(str(demo_recording),
                                topics=['/tf', '/tf_static', '/joint_states']):
        if m.channel.topic == '/joint_states':
            states.setdefault(m.publish_time_ns, m.ros_msg)   # the first: the one /tf used
        else:
            (tf if m.channel.topic == '/tf' else static).append(m)
    assert len(static) == 1 and len(tf) >= 3
    assert len(tf) <= len(states) // 4          # decimated (500 Hz -> 100 Hz)
    static_t = as_transforms(static[0].ros_msg)
    tree = LinkTree(model.model)
    for m in (tf[0], tf[len(tf) // 2], tf[-1]):
        state = states[m.publish_time_ns]       # each /tf carries a recorded state's stamp
        q = tree.q_from(state.name, state.position)
        assert_matches_pinocchio(model, as_transforms(m.ros_msg) + static_t, q)
