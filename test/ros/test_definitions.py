"""ptc_msgs_py.definitions: rosbag2-style ros2msg schema text, checked with mcap_ros2's parser."""
import math
import os

import pytest

from ptc_controller.core.paths import ensure_ament_prefix

ensure_ament_prefix()

from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic  # noqa: E402

from ptc_msgs_py import definitions  # noqa: E402
from ptc_msgs_py.definitions import SEPARATOR, full_definition  # noqa: E402


def _decoder(type_name):
    return generate_dynamic(type_name, full_definition(type_name))[type_name]


def _encoder(type_name):
    return serialize_dynamic(type_name, full_definition(type_name))[type_name]


def test_joint_state_layout_matches_rosbag2():
    text = full_definition('sensor_msgs/msg/JointState')
    root = definitions.msg_text('sensor_msgs/msg/JointState')
    header = definitions.msg_text('std_msgs/msg/Header')
    time = definitions.msg_text('builtin_interfaces/msg/Time')
    expected = (root + '\n' + SEPARATOR + '\nMSG: std_msgs/Header\n' + header
                + '\n' + SEPARATOR + '\nMSG: builtin_interfaces/Time\n' + time)
    assert text == expected
    assert '# This is a message that holds data' in text  # comments kept verbatim


def test_marker_array_dependencies_once_sorted_depth_first():
    text = full_definition('visualization_msgs/msg/MarkerArray')
    names = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert len(names) == len(set(names))
    assert names == [
        'visualization_msgs/Marker', 'builtin_interfaces/Duration', 'geometry_msgs/Point',
        'geometry_msgs/Pose', 'geometry_msgs/Quaternion', 'geometry_msgs/Vector3',
        'sensor_msgs/CompressedImage', 'std_msgs/Header', 'builtin_interfaces/Time',
        'std_msgs/ColorRGBA', 'visualization_msgs/MeshFile', 'visualization_msgs/UVCoordinate']
    assert text.count(SEPARATOR) == len(names)


@pytest.mark.parametrize('type_name', [
    'sensor_msgs/msg/JointState', 'visualization_msgs/msg/MarkerArray',
    'std_msgs/msg/Float64MultiArray', 'rosgraph_msgs/msg/Clock', 'geometry_msgs/msg/PoseStamped',
    'geometry_msgs/msg/WrenchStamped', 'std_msgs/msg/String'])
def test_every_ptc_type_parses(type_name):
    assert type_name in generate_dynamic(type_name, full_definition(type_name))


def test_all_topic_types_resolve():
    from ptc_msgs_py import topics
    for topic in topics.ALL:
        assert full_definition(topic.type)


def test_joint_state_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_678_901
    msg.header.frame_id = 'world'
    msg.name = ['base_x', 'arm_joint_1']
    msg.position, msg.velocity, msg.effort = [1.5, -2.25], [0.1, 0.2], [math.pi, -1e-9]
    decoded = _decoder('sensor_msgs/msg/JointState')(serialize_message(msg))
    assert decoded.header.stamp.sec == 12 and decoded.header.stamp.nanosec == 345_678_901
    assert decoded.header.frame_id == 'world'
    assert list(decoded.name) == msg.name
    assert list(decoded.position) == [1.5, -2.25]
    assert list(decoded.effort) == [math.pi, -1e-9]
    # and back: mcap_ros2's encoder from our text yields bytes rclpy reads
    again = deserialize_message(_encoder('sensor_msgs/msg/JointState')(decoded), JointState)
    assert again == msg


def test_marker_array_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray
    m = Marker()
    m.header.frame_id = 'world'
    m.ns, m.id, m.type = 'trail', 7, Marker.LINE_STRIP
    m.pose.orientation.w = 1.0
    m.scale.x = 0.01
    m.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0)
    m.points = [Point(x=0.1 * i, y=0.0, z=1.0) for i in range(5)]
    m.lifetime.sec = 3
    arr = MarkerArray(markers=[m, Marker(ns='x', id=1, type=Marker.SPHERE)])
    decoded = _decoder('visualization_msgs/msg/MarkerArray')(serialize_message(arr))
    assert len(decoded.markers) == 2
    d0 = decoded.markers[0]
    assert (d0.ns, d0.id, d0.type, d0.lifetime.sec) == ('trail', 7, Marker.LINE_STRIP, 3)
    assert [p.x for p in d0.points] == [0.1 * i for i in range(5)]
    assert d0.color.g == 0.5
    again = deserialize_message(_encoder('visualization_msgs/msg/MarkerArray')(decoded),
                                MarkerArray)
    assert again == arr


def test_float64_multiarray_and_clock_round_trip():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    cmd = Float64MultiArray(data=[float(i) for i in range(9)])
    cmd.layout.dim = [MultiArrayDimension(label='actuators', size=9, stride=9)]
    decoded = _decoder('std_msgs/msg/Float64MultiArray')(serialize_message(cmd))
    assert list(decoded.data) == list(range(9))
    assert decoded.layout.dim[0].label == 'actuators'
    clk = Clock()
    clk.clock.sec, clk.clock.nanosec = 3, 2_000_000
    decoded = _decoder('rosgraph_msgs/msg/Clock')(serialize_message(clk))
    assert (decoded.clock.sec, decoded.clock.nanosec) == (3, 2_000_000)


FAKE_THING = """\
# A message with every feature of the .msg grammar.
int32 LIMIT=5   # a constant with a comment
string GREETING="hi # not a comment"

  # indented comment line
fake_msgs/Inner inner        # fully qualified, same package
Inner[<=3] bounded_inners    # package-relative, bounded array
Inner[2] fixed_inners
std_msgs/Header header
string<=8 short_name
string<=4[<=2] short_names
float64 gain 1.5             # default value
int16[] samples [1, 2, 3]
bool flag true
"""
FAKE_INNER = """\
uint8 a
float32[3] v
"""


@pytest.fixture
def fake_package(tmp_path, monkeypatch):
    prefix = tmp_path / 'prefix'
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'fake_msgs').touch()
    msg_dir = prefix / 'share' / 'fake_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Thing.msg').write_text(FAKE_THING)
    (msg_dir / 'Inner.msg').write_text(FAKE_INNER)
    monkeypatch.setenv('AMENT_PREFIX_PATH',
                       os.pathsep.join([str(prefix), os.environ['AMENT_PREFIX_PATH']]))
    definitions.msg_text.cache_clear()
    definitions.full_definition.cache_clear()
    yield 'fake_msgs/msg/Thing'
    definitions.msg_text.cache_clear()
    definitions.full_definition.cache_clear()


def test_grammar_features(fake_package):
    text = full_definition(fake_package)
    assert text.startswith(FAKE_THING)
    names = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    # constants / bounded strings / primitives are not dependencies; relative name resolved
    assert names == ['fake_msgs/Inner', 'std_msgs/Header', 'builtin_interfaces/Time']
    assert definitions.starts_with_stamp(fake_package) is False
    assert definitions.first_field_type(fake_package) == 'fake_msgs/Inner'
    decoder = generate_dynamic(fake_package, text)[fake_package]
    # mcap_ros2 0.6.0's *encoder* rejects array default values ("Default value for primitive
    # types cannot be an array"); the decoder parses them. Encode with that default dropped.
    encoder = serialize_dynamic(fake_package, text.replace(' [1, 2, 3]', ''))[fake_package]
    value = {
        'inner': {'a': 7, 'v': [1.0, 2.0, 3.0]},
        'bounded_inners': [{'a': 1, 'v': [0.0, 0.0, 1.0]}],
        'fixed_inners': [{'a': 2, 'v': [1.0, 0.0, 0.0]}, {'a': 3, 'v': [0.0, 1.0, 0.0]}],
        'header': {'stamp': {'sec': 4, 'nanosec': 5}, 'frame_id': 'world'},
        'short_name': 'abc', 'short_names': ['ab', 'cd'], 'gain': 2.5, 'samples': [4, 5],
        'flag': False,
    }
    decoded = decoder(encoder(value))
    assert decoded.inner.a == 7 and list(decoded.inner.v) == [1.0, 2.0, 3.0]
    assert [i.a for i in decoded.fixed_inners] == [2, 3]
    assert decoded.header.frame_id == 'world' and decoded.header.stamp.nanosec == 5
    assert decoded.short_name == 'abc' and list(decoded.short_names) == ['ab', 'cd']
    assert decoded.gain == 2.5 and list(decoded.samples) == [4, 5] and decoded.flag is False


def test_missing_type_raises():
    with pytest.raises(definitions.DefinitionNotFoundError):
        full_definition('std_msgs/msg/NoSuchThing')
    with pytest.raises(ValueError):
        full_definition('not a type')
