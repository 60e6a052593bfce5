"""The robot's link tree from its URDF: static transforms and the moving joints' motion.

Each URDF joint places its child link in its parent link: T = T_origin · M(q), with
M(q) a rotation by q [rad] about the joint axis (revolute, continuous) or a translation
by q [m] along it (prismatic); a fixed joint is T_origin alone. The arm joints and the two
wheel joints move; every other joint is static: a fixed joint, or a joint that
:class:`~wmra.robot.MobileManipulator` holds locked, at its locked position (read from the
robot's Pinocchio model, where the locked joint is a fixed frame).

The URDF's root link (``base_footprint`` for the shipped robots) is the child of the
planar base: odom → root is (x, y, 0) turned by φ about z.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ModelError, choices
from ..robot import MobileManipulator

__all__ = ["WHEEL_JOINTS", "LinkTree", "UrdfJoint", "planar_transform", "urdf_joints"]

#: The wheel joint names of the shipped robots (REP-103 left at +y).
WHEEL_JOINTS = ("wheel_left_joint", "wheel_right_joint")


def _floats(text: str | None, default: tuple[float, float, float]) -> np.ndarray:
    if not text:
        return np.array(default, dtype=float)
    return np.array([float(v) for v in text.split()], dtype=float)


def planar_transform(x: float, y: float, phi: float, z: float = 0.0) -> np.ndarray:
    """4 × 4 transform of a planar pose (x, y [m], heading φ [rad]) at height z [m]."""
    c, s = math.cos(phi), math.sin(phi)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [x, y, z]
    return T


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint.

    Attributes:
        name: Joint name.
        kind: URDF type (fixed, revolute, continuous, prismatic, ...).
        parent: Parent link.
        child: Child link.
        origin: The child's frame in the parent's at q = 0 [4 × 4].
        axis: Unit joint axis in the child frame.
    """

    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray

    def transform(self, q: float) -> np.ndarray:
        """The child frame in the parent frame at position q [rad or m]."""
        M = np.eye(4)
        if self.kind in ("revolute", "continuous"):
            M[:3, :3] = pin.AngleAxis(float(q), self.axis).matrix()
        elif self.kind == "prismatic":
            M[:3, 3] = self.axis * float(q)
        out: np.ndarray = self.origin @ M
        return out


def urdf_joints(xml: str) -> list[UrdfJoint]:
    """The joints of a URDF text, in file order.

    Raises:
        ModelError: Malformed XML, or a joint without parent or child.
    """
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ModelError(f"malformed URDF: {exc}") from exc
    out = []
    for j in root.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            continue  # a transmission's <joint> reference, not a kinematic joint
        origin = j.find("origin")
        xyz = _floats(None if origin is None else origin.get("xyz"), (0.0, 0.0, 0.0))
        rpy = _floats(None if origin is None else origin.get("rpy"), (0.0, 0.0, 0.0))
        T = np.eye(4)
        T[:3, :3] = pin.rpy.rpyToMatrix(*rpy)
        T[:3, 3] = xyz
        axis_el = j.find("axis")
        axis = _floats(None if axis_el is None else axis_el.get("xyz"), (1.0, 0.0, 0.0))
        norm = float(np.linalg.norm(axis))
        out.append(
            UrdfJoint(
                name=str(j.get("name")),
                kind=str(j.get("type")),
                parent=str(parent.get("link")),
                child=str(child.get("link")),
                origin=T,
                axis=axis / norm if norm > 0 else np.array([1.0, 0.0, 0.0]),
            )
        )
    return out


class LinkTree:
    """The transforms of every link of a robot, for /tf_static and /tf.

    Args:
        robot: The robot (its URDF text and its locked joints' positions).
        wheel_joints: The (left, right) wheel joints; ignored where the URDF has none.

    Raises:
        ModelError: The robot has no URDF text.
    """

    def __init__(
        self, robot: MobileManipulator, wheel_joints: Sequence[str] = WHEEL_JOINTS
    ) -> None:
        if robot.urdf_xml is None:
            raise ModelError(f"robot {robot.name!r} has no URDF text to publish")
        self.xml = robot.urdf_xml
        joints = urdf_joints(self.xml)
        by_name = {j.name: j for j in joints}
        missing = [a for a in robot.arm_joints if a not in by_name]
        if missing:
            raise ModelError(
                f"arm joints {missing} are not in the URDF; its joints: {choices(by_name)}"
            )
        children = {j.child for j in joints}
        roots = sorted({j.parent for j in joints} - children)
        if len(roots) != 1:
            raise ModelError(f"the URDF has {len(roots)} root links ({roots}), not one")
        self.root = roots[0]
        self.arm = [by_name[a] for a in robot.arm_joints]
        self.wheels = [by_name[w] for w in wheel_joints if w in by_name]
        moving = {j.name for j in (*self.arm, *self.wheels)}
        model = robot.model
        data = model.createData()
        pin.framesForwardKinematics(model, data, robot.to_configuration(robot.state()))

        def placement(link: str) -> np.ndarray:
            if not model.existFrame(link):
                raise ModelError(f"link {link!r} is not a frame of the model of {robot.name!r}")
            return np.asarray(data.oMf[model.getFrameId(link)].homogeneous)

        self.static: list[tuple[str, str, np.ndarray]] = []
        for j in joints:
            if j.name in moving:
                continue
            T = (
                j.origin
                if j.kind == "fixed"
                else np.linalg.inv(placement(j.parent)) @ placement(j.child)
            )
            self.static.append((j.parent, j.child, T))

    def moving(self, positions: Mapping[str, float]) -> list[tuple[str, str, np.ndarray]]:
        """(parent, child, T) of the arm and wheel joints at the given positions.

        Args:
            positions: Joint name → position [rad or m]; every arm and wheel joint.
        """
        return [
            (j.parent, j.child, j.transform(positions[j.name])) for j in (*self.arm, *self.wheels)
        ]
