"""ptc_msgs_py.markers: URDF visuals placed by given poses, goal and trail markers."""
import math

import numpy as np
import pytest

from ptc_controller.core.paths import ensure_ament_prefix

ensure_ament_prefix()

from ptc_msgs_py import markers  # noqa: E402
from ptc_msgs_py.markers import RobotMarkers, goal_markers, parse_visuals  # noqa: E402
from ptc_controller.core.rotations import as_matrix, matrix_from_quaternion, matrix_from_rpy, quaternion_from_matrix

SMALL_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <material name="red"><color rgba="1 0 0 1"/></material>
  <link name="base">
    <visual><origin xyz="0.1 0 0.05"/><geometry><box size="0.4 0.2 0.1"/></geometry>
      <material name="red"/></visual>
    <visual><geometry><sphere radius="0.03"/></geometry></visual>
  </link>
  <link name="arm">
    <visual><origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.02" length="0.4"/></geometry>
      <material name="blue"><color rgba="0 0 1 0.5"/></material></visual>
    <collision><geometry><box size="1 1 1"/></geometry></collision>
  </link>
  <link name="end_effector"/>
  <link name="nothing"><visual><geometry><capsule radius="1" length="1"/></geometry></visual></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/></joint>
</robot>
"""


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_of(marker):
    o = marker.pose.orientation
    return np.array([o.w, o.x, o.y, o.z])


def pos_of(marker):
    p = marker.pose.position
    return np.array([p.x, p.y, p.z])


def test_rotation_helpers_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q *= np.sign(q[0])
        R = matrix_from_quaternion(q)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.allclose(quaternion_from_matrix(R), q, atol=1e-9)
    for R in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        assert np.allclose(matrix_from_quaternion(quaternion_from_matrix(R)), R, atol=1e-12)
    assert np.allclose(matrix_from_rpy(0, 0, 0.3), rot_z(0.3))
    assert np.allclose(matrix_from_rpy(0.1, 0.2, 0.3),
                       rot_z(0.3) @ matrix_from_quaternion([math.cos(0.1), 0, math.sin(0.1), 0])
                       @ matrix_from_quaternion([math.cos(0.05), math.sin(0.05), 0, 0]))
    with pytest.raises(ValueError):
        as_matrix([1.0, 0.0])


def test_parse_visuals():
    vis = parse_visuals(SMALL_URDF)
    assert [(v.link, v.kind) for v in vis] == [('base', 'box'), ('base', 'sphere'),
                                               ('arm', 'cylinder')]
    box, sphere, cyl = vis
    assert box.scale == (0.4, 0.2, 0.1) and np.allclose(box.xyz, [0.1, 0, 0.05])
    assert box.color == (1.0, 0.0, 0.0, 1.0)
    assert sphere.scale == (0.06, 0.06, 0.06) and sphere.color == markers.DEFAULT_COLOR
    assert cyl.scale == (0.04, 0.04, 0.4) and cyl.color == (0.0, 0.0, 1.0, 0.5)
    assert np.allclose(cyl.R @ [0, 0, 1], [0, -1, 0])  # rpy roll +90 deg: z -> -y


def test_robot_markers_follow_poses():
    rm = RobotMarkers(SMALL_URDF)
    p_base, R_base = np.array([1.0, 2.0, 0.0]), rot_z(math.pi / 2)
    p_arm, R_arm = np.array([1.0, 2.0, 0.3]), rot_z(math.pi / 2) @ matrix_from_rpy(0, 0.4, 0)
    poses = {'base': (p_base, R_base), 'arm': (p_arm, R_arm),
             'end_effector': (np.array([1.0, 2.0, 0.7]), np.eye(3))}
    arr = rm.robot(poses, t=12.5)
    robot = [m for m in arr.markers if m.ns == 'robot']
    assert len(robot) == 3
    from visualization_msgs.msg import Marker
    box, sphere, cyl = robot
    assert (box.type, sphere.type, cyl.type) == (Marker.CUBE, Marker.SPHERE, Marker.CYLINDER)
    assert len({m.id for m in robot}) == 3
    for m in arr.markers:
        assert m.header.frame_id == 'world'
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 500_000_000)
    assert np.allclose(pos_of(box), p_base + R_base @ [0.1, 0, 0.05])   # = (1, 2.1, 0.05)
    assert np.allclose(matrix_from_quaternion(quat_of(box)), R_base)
    assert np.allclose(pos_of(cyl), p_arm + R_arm @ [0, 0, 0.2])
    assert np.allclose(matrix_from_quaternion(quat_of(cyl)), R_arm @ matrix_from_rpy(math.pi / 2, 0, 0))
    assert (cyl.scale.x, cyl.scale.y, cyl.scale.z) == (0.04, 0.04, 0.4)
    assert (box.color.r, box.color.g, box.color.b) == (1.0, 0.0, 0.0)
    # quaternion (w, x, y, z) poses give the same markers
    q_poses = {k: (p, quaternion_from_matrix(R)) for k, (p, R) in poses.items()}
    arr2 = RobotMarkers(SMALL_URDF).robot(q_poses, t=12.5)
    for a, b in zip(robot, [m for m in arr2.markers if m.ns == 'robot']):
        assert np.allclose(pos_of(a), pos_of(b)) and np.allclose(quat_of(a), quat_of(b))
    # links without a pose are not drawn
    assert len(rm.robot({'base': (p_base, R_base)}).markers) == 2


def test_goal_markers_axes():
    R = rot_z(0.7) @ matrix_from_rpy(0.3, -0.2, 0.0)
    ms = goal_markers([0.5, 0.1, 0.8], R, t=3.0)
    from visualization_msgs.msg import Marker
    assert [m.type for m in ms] == [Marker.SPHERE] + [Marker.ARROW] * 3
    assert all(np.allclose(pos_of(m), [0.5, 0.1, 0.8]) for m in ms)
    for k, m in enumerate(ms[1:]):     # each arrow's +x is the goal's k-th axis
        assert np.allclose(matrix_from_quaternion(quat_of(m))[:, 0], R[:, k], atol=1e-12)
        assert m.scale.x == markers.AXIS_LENGTH
    assert len({(m.ns, m.id) for m in ms}) == 4
    assert len(goal_markers([0, 0, 0])) == 1


def test_trail_and_goal_in_robot_array():
    rm = RobotMarkers(SMALL_URDF, trail_length=5, trail_min_step=0.01)
    rm.set_goal([0.3, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0])
    from visualization_msgs.msg import Marker
    for i in range(12):
        ee = np.array([0.001 * (i % 2), 0.0, 0.0]) if i < 4 else np.array([0.02 * i, 0, 0])
        arr = rm.robot({'end_effector': (ee, np.eye(3))}, t=0.01 * i)
    trail = [m for m in arr.markers if m.ns == 'trail']
    assert len(trail) == 1 and trail[0].type == Marker.LINE_STRIP
    xs = [p.x for p in trail[0].points]
    assert len(xs) == 5 and np.allclose(xs, [0.02 * i for i in range(7, 12)])   # bounded
    assert len([m for m in arr.markers if m.ns == 'goal']) == 4
    rm.set_goal(None)
    arr = rm.robot({'end_effector': (np.array([1.0, 0, 0]), np.eye(3))}, t=1.0)
    deleted = [m for m in arr.markers if m.ns == 'goal']
    assert len(deleted) == 4 and all(m.action == Marker.DELETE for m in deleted)
    arr = rm.robot({'end_effector': (np.array([1.1, 0, 0]), np.eye(3))}, t=1.1)
    assert not [m for m in arr.markers if m.ns == 'goal']
    rm.clear_trail()
    arr = rm.robot({'end_effector': (np.array([1.2, 0, 0]), np.eye(3))}, t=1.2)
    assert not [m for m in arr.markers if m.ns == 'trail']   # one point: no strip yet


def test_serializes():
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray
    rm = RobotMarkers(SMALL_URDF)
    rm.set_goal([0.3, 0.0, 0.5], np.eye(3))
    for x in (0.0, 0.1):
        arr = rm.robot({'base': (np.zeros(3), np.eye(3)), 'arm': (np.zeros(3), np.eye(3)),
                        'end_effector': (np.array([x, 0, 0]), np.eye(3))}, t=1.0)
    back = deserialize_message(serialize_message(arr), MarkerArray)
    assert len(back.markers) == len(arr.markers) == 3 + 1 + 4
    for a, b in zip(arr.markers, back.markers):   # (colors are float32 on the wire)
        assert (a.ns, a.id, a.type, a.pose, a.scale, a.points) == \
            (b.ns, b.id, b.type, b.pose, b.scale, b.points)


def test_real_urdf_with_sim_poses():
    from ptc_controller.core import paths
    urdf = paths.urdf_path().read_text()
    vis = parse_visuals(urdf)
    assert len(vis) >= 10
    assert {v.kind for v in vis} <= {'box', 'cylinder', 'sphere', 'mesh'}
    pytest.importorskip('pybullet')
    from ptc_sim.world import World
    world = World(dt=0.002)
    try:
        poses = world.link_poses()
    finally:
        world.close()
    rm = RobotMarkers(urdf)
    arr = rm.robot(poses, t=0.0)
    robot = [m for m in arr.markers if m.ns == 'robot']
    assert len(robot) == len(vis)          # every visual's link has a pose
    for m in robot:
        assert all(math.isfinite(v) for v in (m.pose.position.x, m.pose.position.y,
                                              m.pose.position.z))
        assert abs(np.linalg.norm(quat_of(m)) - 1) < 1e-9
    z = [m.pose.position.z for m in robot]
    xs = [m.pose.position.x for m in robot]
    assert min(z) > -0.2 and max(z) < 1.5            # a robot standing on the floor
    # cheap by construction (the docstring's mechanism; its cost is not a test's business):
    # every call returns the same MarkerArray with the same robot Marker objects, only the
    # poses and stamps rewritten
    first = [id(m) for m in robot]
    moved = {name: (p + np.array([1.0, 0.0, 0.0]), r) for name, (p, r) in poses.items()}
    again = rm.robot(moved, t=0.04)
    again_robot = [m for m in again.markers if m.ns == 'robot']
    assert again is arr and [id(m) for m in again_robot] == first
    assert [m.pose.position.x for m in again_robot] == pytest.approx([x + 1.0 for x in xs])
    assert {(m.header.stamp.sec, m.header.stamp.nanosec) for m in again_robot} == {(0, 40_000_000)}
