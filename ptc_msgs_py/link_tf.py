"""The URDF's link transforms for ``/tf`` and ``/tf_static``, from joint positions (no ROS).

The tree is the one robot_state_publisher publishes from ``/robot_description`` and
``/joint_states``, so a recording looks the same to Foxglove as a live ROS graph would:
- ``/tf``: every link whose joint moves, relative to its parent link (base_x_link in
  ``world``, base_y_link in base_x_link, base_link in base_y_link, arm_link_k in
  arm_link_(k-1)); stamped with the joint state's stamp;
- ``/tf_static``: every link on a fixed joint relative to its parent link (wheels,
  arm_link_0, gripper_palm_link, end_effector): constant, written once.
Every URDF link chains up to ``world`` (the URDF's root link), so Foxglove can place every
link of the URDF. Parent-relative transforms rather than "every link in world" because then
a fixed part is never re-sent and each message carries only the 8 moving links.

The placements come from Pinocchio: ``oMf[parent]^-1 * oMf[child]`` of the BODY frames after
:func:`pinocchio.framesForwardKinematics`, the parent link read from Pinocchio's frame tree
(a link's BODY frame -> its joint's frame -> the parent link's BODY frame).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

ROOT = 'world'


@dataclass(frozen=True, slots=True)
class Transform:
    """``child`` in ``parent``: translation (x, y, z) [m], rotation quaternion (x, y, z, w)."""
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class _Edge:
    parent_frame: int
    child_frame: int
    fixed: bool


class LinkTree:
    """The parent-child link edges of a Pinocchio model and their transforms at q."""

    def __init__(self, model: pin.Model):
        self.model, self.data = model, model.createData()
        self.joint_names = list(model.names[1:])   # q order (one coordinate per joint)
        self.edges = [self._edge(i) for i, frame in enumerate(model.frames)
                      if frame.type == pin.FrameType.BODY and frame.name != ROOT]
        self.static = self._transforms([e for e in self.edges if e.fixed],
                                       pin.neutral(model))

    def _edge(self, body: int) -> _Edge:
        frames = self.model.frames
        joint = frames[body].parentFrame             # the JOINT / FIXED_JOINT frame
        parent = frames[joint].parentFrame           # the parent link's BODY frame
        assert frames[parent].type == pin.FrameType.BODY, frames[body].name
        return _Edge(parent, body, frames[joint].type == pin.FrameType.FIXED_JOINT)

    @property
    def links(self) -> list[str]:
        """Every child link (every URDF link but the root)."""
        return [self.model.frames[e.child_frame].name for e in self.edges]

    def q_from(self, names, positions) -> np.ndarray:
        """q in model order from a joint state's (name, position); KeyError on a missing one."""
        by_name = dict(zip(names, positions))
        return np.array([by_name[n] for n in self.joint_names], dtype=float)

    def moving(self, q) -> list[Transform]:
        """The /tf transforms (links on moving joints, parent-relative) at q."""
        return self._transforms([e for e in self.edges if not e.fixed], q)

    def _transforms(self, edges, q) -> list[Transform]:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        frames, placements = self.model.frames, self.data.oMf
        out = []
        for e in edges:
            relative = placements[e.parent_frame].actInv(placements[e.child_frame])
            x, y, z, w = pin.Quaternion(relative.rotation).coeffs()   # Eigen order: x y z w
            out.append(Transform(frames[e.parent_frame].name, frames[e.child_frame].name,
                                 tuple(float(v) for v in relative.translation),
                                 (float(x), float(y), float(z), float(w))))
        return out


def compose_to_root(transforms) -> dict[str, pin.SE3]:
    """Placement in ROOT of every child frame of ``transforms`` (for checks and tests)."""
    by_child = {t.child: t for t in transforms}
    placed = {ROOT: pin.SE3.Identity()}

    def place(frame, depth=0):
        if frame not in placed:
            if depth > len(by_child):
                raise ValueError(f'cycle at {frame}')
            t = by_child[frame]                     # KeyError: frame not chained to ROOT
            x, y, z, w = t.rotation
            local = pin.SE3(pin.Quaternion(w, x, y, z).matrix(), np.array(t.translation))
            placed[frame] = place(t.parent, depth + 1) * local
        return placed[frame]

    for child in by_child:
        place(child)
    return placed
