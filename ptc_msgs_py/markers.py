"""The 3-D view: visualization_msgs/MarkerArray of the robot, the goal and the end-effector trail.

- the robot: one marker per URDF ``<visual>`` with a box / cylinder / sphere (or mesh) geometry,
  placed at ``pose(link) * visual origin``; colours from the URDF materials;
- the goal: a sphere and three axis arrows (x red, y green, z blue);
- the end-effector trail: a LINE_STRIP of the last ``trail_length`` end-effector positions
  (a new point only after a move of ``trail_min_step``).

All markers are in frame ``world``, stamped with the given (sim) time. Poses are a dict
``link name -> (position (3,), rotation)`` with the rotation either a 3x3 matrix or a unit
quaternion ``(w, x, y, z)`` (what ``ptc_sim.world.World.link_poses()`` returns). Links without
a pose are not drawn.

Cheap by construction (published at 20-30 Hz): the URDF is parsed once, every Marker object is
created once and only its pose/stamp is rewritten; :meth:`RobotMarkers.robot` returns the same
MarkerArray object each call (publish it, or copy it, before the next call).
Needs only the rclpy message classes (visualization_msgs, geometry_msgs, std_msgs).
"""
from __future__ import annotations

import collections
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from ptc_controller.core.rotations import as_matrix, matrix_from_rpy, quaternion_from_matrix

FRAME = 'world'
DEFAULT_COLOR = (0.6, 0.6, 0.6, 1.0)
TRAIL_LENGTH = 1000         # points kept
TRAIL_MIN_STEP = 0.002      # m between trail points
TRAIL_WIDTH = 0.006         # m
TRAIL_COLOR = (0.1, 0.7, 1.0, 1.0)
GOAL_RADIUS = 0.025         # m
GOAL_COLOR = (0.1, 0.9, 0.2, 0.6)
AXIS_LENGTH = 0.12          # m
AXIS_WIDTH = 0.008          # m


# -- geometry helpers -------------------------------------------------------------------------


# -- URDF visuals ----------------------------------------------------------------------------

@dataclass
class Visual:
    link: str
    kind: str                      # 'box' | 'cylinder' | 'sphere' | 'mesh'
    scale: tuple                   # marker scale (x, y, z) [m]
    xyz: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    color: tuple = DEFAULT_COLOR
    mesh: str = ''


def _floats(text, n, default):
    if text is None:
        return tuple(default)
    values = tuple(float(v) for v in text.split())
    if len(values) != n:
        raise ValueError(f'expected {n} numbers, got {text!r}')
    return values


def _material_color(material, named):
    if material is None:
        return None
    color = material.find('color')
    if color is not None and color.get('rgba'):
        return _floats(color.get('rgba'), 4, DEFAULT_COLOR)
    return named.get(material.get('name', ''))


def parse_visuals(urdf_text: str) -> list[Visual]:
    """Every ``<visual>`` of every link, in document order (unknown geometries skipped)."""
    root = ET.fromstring(urdf_text)
    named = {}
    for material in root.iter('material'):  # top-level and inline named materials
        color = material.find('color')
        if material.get('name') and color is not None and color.get('rgba'):
            named.setdefault(material.get('name'), _floats(color.get('rgba'), 4, DEFAULT_COLOR))
    visuals = []
    for link in root.findall('link'):
        for visual in link.findall('visual'):
            geometry = visual.find('geometry')
            if geometry is None or not len(geometry):
                continue
            shape = geometry[0]
            mesh = ''
            if shape.tag == 'box':
                scale = _floats(shape.get('size'), 3, (0, 0, 0))
            elif shape.tag == 'cylinder':
                r, length = float(shape.get('radius')), float(shape.get('length'))
                scale = (2 * r, 2 * r, length)
            elif shape.tag == 'sphere':
                d = 2 * float(shape.get('radius'))
                scale = (d, d, d)
            elif shape.tag == 'mesh':
                scale = _floats(shape.get('scale'), 3, (1, 1, 1))
                mesh = shape.get('filename', '')
            else:
                continue
            origin = visual.find('origin')
            xyz = _floats(origin.get('xyz') if origin is not None else None, 3, (0, 0, 0))
            rpy = _floats(origin.get('rpy') if origin is not None else None, 3, (0, 0, 0))
            color = _material_color(visual.find('material'), named) or DEFAULT_COLOR
            visuals.append(Visual(link.get('name'), shape.tag, scale, np.array(xyz),
                                  matrix_from_rpy(*rpy), color, mesh))
    return visuals


# -- marker construction -----------------------------------------------------------------------

def _stamp(t: float, header, frame: str):
    ns = int(round(t * 1e9))
    header.stamp.sec, header.stamp.nanosec = divmod(ns, 1_000_000_000)
    header.frame_id = frame


def _set_pose(pose, p, R):
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p)
    w, x, y, z = quaternion_from_matrix(R)
    o = pose.orientation
    o.w, o.x, o.y, o.z = w, x, y, z


def _new_marker(ns: str, marker_id: int, kind: int, scale, color, frame: str):
    # deferred: message classes only when markers are built (pure tools import this module)
    from visualization_msgs.msg import Marker
    m = Marker()
    m.header.frame_id = frame
    m.ns, m.id, m.type, m.action = ns, marker_id, kind, Marker.ADD
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in color)
    m.pose.orientation.w = 1.0
    return m


def _marker_type(kind: str) -> int:
    # deferred: message classes only when markers are built (pure tools import this module)
    from visualization_msgs.msg import Marker
    return {'box': Marker.CUBE, 'cylinder': Marker.CYLINDER, 'sphere': Marker.SPHERE,
            'mesh': Marker.MESH_RESOURCE}[kind]


def link_markers(visuals: list[Visual], poses: dict, t: float = 0.0, frame: str = FRAME,
                 ns: str = 'robot') -> list:
    """New Marker objects for ``visuals`` placed by ``poses`` (links without pose skipped)."""
    out = []
    for i, v in enumerate(visuals):
        if v.link not in poses:
            continue
        m = _new_marker(ns, i, _marker_type(v.kind), v.scale, v.color, frame)
        if v.mesh:
            m.mesh_resource = v.mesh
        p, R = poses[v.link]
        R = as_matrix(R)
        _stamp(t, m.header, frame)
        _set_pose(m.pose, np.asarray(p, dtype=float) + R @ v.xyz, R @ v.R)
        out.append(m)
    return out


_AXES = (  # arrow marker points along its local +x: rotations taking +x to the goal's x, y, z
    ('x', np.eye(3), (0.9, 0.1, 0.1, 1.0)),
    ('y', np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), (0.1, 0.8, 0.1, 1.0)),
    ('z', np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]), (0.1, 0.3, 0.9, 1.0)),
)


def goal_markers(position, rotation=None, t: float = 0.0, frame: str = FRAME,
                 ns: str = 'goal') -> list:
    """A sphere at the goal and, when ``rotation`` is given, its x/y/z axes as arrows."""
    # deferred: message classes only when markers are built (pure tools import this module)
    from visualization_msgs.msg import Marker
    p = np.asarray(position, dtype=float)
    sphere = _new_marker(ns, 0, Marker.SPHERE, (2 * GOAL_RADIUS,) * 3, GOAL_COLOR, frame)
    _stamp(t, sphere.header, frame)
    _set_pose(sphere.pose, p, np.eye(3))
    out = [sphere]
    if rotation is not None:
        R = as_matrix(rotation)
        for k, (_, axis_R, color) in enumerate(_AXES):
            arrow = _new_marker(ns, 1 + k, Marker.ARROW, (AXIS_LENGTH, AXIS_WIDTH, AXIS_WIDTH),
                                color, frame)
            _stamp(t, arrow.header, frame)
            _set_pose(arrow.pose, p, R @ axis_R)
            out.append(arrow)
    return out


def trail_marker(points, t: float = 0.0, frame: str = FRAME, ns: str = 'trail'):
    """A LINE_STRIP through ``points`` (N x 3)."""
    # deferred: message classes only when markers are built (pure tools import this module)
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker
    m = _new_marker(ns, 0, Marker.LINE_STRIP, (TRAIL_WIDTH, 0.0, 0.0), TRAIL_COLOR, frame)
    _stamp(t, m.header, frame)
    m.points = [Point(x=float(a), y=float(b), z=float(c)) for a, b, c in points]
    return m


def delete_markers(ns: str, ids, t: float = 0.0, frame: str = FRAME) -> list:
    # deferred: message classes only when markers are built (pure tools import this module)
    from visualization_msgs.msg import Marker
    out = []
    for i in ids:
        m = Marker()
        _stamp(t, m.header, frame)
        m.ns, m.id, m.action = ns, i, Marker.DELETE
        out.append(m)
    return out


class Trail:
    """The last ``length`` positions, a new one only after a move of ``min_step``."""

    def __init__(self, length: int = TRAIL_LENGTH, min_step: float = TRAIL_MIN_STEP):
        self.points = collections.deque(maxlen=length)
        self.min_step2 = min_step * min_step

    def add(self, p) -> bool:
        p = (float(p[0]), float(p[1]), float(p[2]))
        if self.points:
            q = self.points[-1]
            if (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2 < self.min_step2:
                return False
        self.points.append(p)
        return True

    def clear(self):
        self.points.clear()

    def __len__(self):
        return len(self.points)


class RobotMarkers:
    """Robot + goal + trail markers, with the Marker objects kept between calls."""

    def __init__(self, urdf_text: str, frame: str = FRAME, ee_link: str = 'end_effector',
                 trail_length: int = TRAIL_LENGTH, trail_min_step: float = TRAIL_MIN_STEP):
        # deferred: message classes only when markers are built (pure tools import this module)
        from geometry_msgs.msg import Point
        from visualization_msgs.msg import MarkerArray
        self._Point = Point
        self.frame, self.ee_link = frame, ee_link
        self.visuals = parse_visuals(urdf_text)
        self._robot = [_new_marker('robot', i, _marker_type(v.kind), v.scale, v.color, frame)
                       for i, v in enumerate(self.visuals)]
        for v, m in zip(self.visuals, self._robot):
            if v.mesh:
                m.mesh_resource = v.mesh
        self.trail = Trail(trail_length, trail_min_step)
        self._trail = trail_marker([], 0.0, frame)
        self._goal: list = []
        self._pending_delete: list = []
        self.array = MarkerArray()

    def set_goal(self, position, rotation=None, t: float = 0.0) -> None:
        """Show a goal (sphere + axes) from now on; ``position=None`` removes it."""
        if position is None:
            if self._goal:
                self._pending_delete = delete_markers('goal', [m.id for m in self._goal], t,
                                                      self.frame)
            self._goal = []
            return
        self._goal = goal_markers(position, rotation, t, self.frame)

    def clear_trail(self) -> None:
        self.trail.clear()
        self._trail.points = []

    def robot(self, poses: dict, t: float = 0.0, goal=None):
        """The MarkerArray for link ``poses`` at time ``t`` (goal = (position, rotation))."""
        if goal is not None:
            self.set_goal(*goal, t=t)
        markers = []
        for v, m in zip(self.visuals, self._robot):
            pose = poses.get(v.link)
            if pose is None:
                continue
            p, R = pose
            R = as_matrix(R)
            _stamp(t, m.header, self.frame)
            _set_pose(m.pose, np.asarray(p, dtype=float) + R @ v.xyz, R @ v.R)
            markers.append(m)
        ee = poses.get(self.ee_link)
        if ee is not None and self.trail.add(ee[0]):
            self._trail.points.append(self._Point(x=self.trail.points[-1][0],
                                                  y=self.trail.points[-1][1],
                                                  z=self.trail.points[-1][2]))
            if len(self._trail.points) > self.trail.points.maxlen:
                del self._trail.points[0]
        if len(self.trail) >= 2:
            _stamp(t, self._trail.header, self.frame)
            markers.append(self._trail)
        for m in self._goal:
            _stamp(t, m.header, self.frame)
        markers += self._goal + self._pending_delete
        self._pending_delete = []
        self.array.markers = markers
        return self.array
