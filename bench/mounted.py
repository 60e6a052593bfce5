"""Arms of example-robot-data on a differential drive: robots nobody tuned for.

``python -m bench.robustness --robots panda,ur5,xarm7,kinova,z1`` runs them (they are not
in its default set). Each arm's URDF, as example-robot-data ships it, is cut below its root
link (any world link and joint above it dropped, visuals and collisions too: the runs need
the kinematics only) and mounted by a fixed joint on a synthetic base: a 0.15 m wheel
radius, 0.55 m track differential drive whose wheels are capped at 10 rad/s. The mounts
are offset and yawed as a user might mount them (:data:`MOUNTS`). The arms keep their own
joint limits and velocity limits; nothing here is tuned to the scenarios.

They run TIAGo's spherical and track scenarios and the WMRA's pick-and-place (its paths
are the WMRA's; with ``robot=`` a run keeps the robot's own joint limits). Their start
(the ``nominal`` set, and the centre of the perturbed sets) is not anyone's choice
either: the first random start of bench.robustness's rules (margin, tool height,
manipulability) drawn from a generator of its own (:func:`mounted_home`).
"""

from __future__ import annotations

import functools
import importlib.metadata
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from wmra.robot import MobileManipulator

__all__ = ["MOUNTS", "WHEEL", "Mount", "mounted_robot", "mounted_urdf"]

#: wheel radius, separation [m] and wheel speed cap [rad/s] of the synthetic base
WHEEL = (0.15, 0.55, 10.0)


@dataclass(frozen=True)
class Mount:
    """One arm of example-robot-data and where it sits on the base.

    Attributes:
        urdf: The URDF's path inside example-robot-data's ``robots`` directory.
        root: The arm's root link (mounted on the base).
        ee_frame: The tool frame.
        arm_joints: The controlled joints, in order (a gripper's are locked).
        xyz: The root's position on the base link [m] ("x y z").
        rpy: Its orientation [rad] ("r p y").
    """

    urdf: str
    root: str
    ee_frame: str
    arm_joints: tuple[str, ...]
    xyz: str
    rpy: str


MOUNTS: dict[str, Mount] = {
    "panda": Mount("panda_description/urdf/panda.urdf", "panda_link0", "panda_link8",
                   tuple(f"panda_joint{i}" for i in range(1, 8)), "0.15 0 0.45", "0 0 0"),
    "ur5": Mount("ur_description/urdf/ur5_joint_limited_robot.urdf", "base_link", "tool0",
                 ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                  "wrist_2_joint", "wrist_3_joint"), "0.1 0 0.5", "0 0 3.1416"),
    "xarm7": Mount("xarm_description/urdf/xarm7.urdf", "link_base", "link7",
                   tuple(f"joint{i}" for i in range(1, 8)), "0.1 -0.1 0.45", "0 0 -0.4"),
    "kinova": Mount("kinova_description/robots/kinova.urdf", "j2s6s200_link_base",
                    "j2s6s200_end_effector", tuple(f"j2s6s200_joint_{i}" for i in range(1, 7)),
                    "0.2 0.1 0.5", "0 0 0.3"),
    "z1": Mount("z1_description/urdf/z1.urdf", "link00", "link06",
                tuple(f"joint{i}" for i in range(1, 7)), "0.2 0 0.5", "0 0 0"),
}  # fmt: skip

_BASE = "mounted_base"  # not base_link: the UR5's own root is called that


def _robots_dir() -> Path:
    """example-robot-data's ``robots`` directory (a dependency of wmra)."""
    for f in importlib.metadata.files("example-robot-data") or []:
        path = str(f)
        if path.endswith("robots/panda_description/urdf/panda.urdf"):
            return Path(str(f.locate())).parents[2]
    raise FileNotFoundError("example-robot-data's robots directory was not found")


def _inertial(mass: float) -> ET.Element:
    return ET.fromstring(
        f'<inertial><mass value="{mass}"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
        'ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def mounted_urdf(name: str) -> str:
    """URDF text of arm ``name`` (a key of :data:`MOUNTS`) on the synthetic base."""
    m = MOUNTS[name]
    tree = ET.parse(_robots_dir() / m.urdf).getroot()
    children: dict[str, list[str]] = {}
    for j in tree.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))  # type: ignore[union-attr]
    keep, todo = set(), [m.root]
    while todo:  # the root and every link below it
        link = todo.pop()
        keep.add(link)
        todo += children.get(link, [])
    for j in list(tree.findall("joint")):
        if j.find("child").get("link") not in keep - {m.root}:  # type: ignore[union-attr]
            tree.remove(j)
    for el in list(tree):
        if (el.tag != "link" and el.tag != "joint") or (
            el.tag == "link" and el.get("name") not in keep
        ):
            tree.remove(el)
    for link in tree.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
        if link.find("inertial") is None:
            link.append(_inertial(0.1))
    radius, separation, cap = WHEEL
    parts = [
        '<link name="base_footprint"/>',
        f'<link name="{_BASE}"/>',
        f'<joint name="base_joint" type="fixed"><parent link="base_footprint"/>'
        f'<child link="{_BASE}"/><origin xyz="0 0 {radius}"/></joint>',
        f'<joint name="arm_mount" type="fixed"><parent link="{_BASE}"/><child link="{m.root}"/>'
        f'<origin xyz="{m.xyz}" rpy="{m.rpy}"/></joint>',
    ]
    for side, y in (("left", separation / 2), ("right", -separation / 2)):
        parts.append(f'<link name="wheel_{side}_link"/>')
        parts.append(
            f'<joint name="wheel_{side}_joint" type="continuous"><parent link="base_footprint"/>'
            f'<child link="wheel_{side}_link"/><origin xyz="0 {y} {radius}"/><axis xyz="0 1 0"/>'
            f'<limit effort="10" velocity="{cap}"/></joint>'
        )
    for k, text in enumerate(parts):
        el = ET.fromstring(text)
        if el.tag == "link":
            el.append(_inertial(20.0 if el.get("name") == _BASE else 1.0))
        tree.insert(k, el)
    return ET.tostring(tree, encoding="unicode")


@functools.cache
def mounted_robot(name: str) -> MobileManipulator:
    """Load arm ``name`` on the synthetic base (once per process)."""
    m = MOUNTS[name]
    radius, separation, _ = WHEEL
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.urdf"
        path.write_text(mounted_urdf(name), encoding="utf-8")
        return MobileManipulator.from_urdf(
            path,
            ee_frame=m.ee_frame,
            arm_joints=list(m.arm_joints),
            wheel_radius=radius,
            wheel_separation=separation,
            wheel_joints=("wheel_left_joint", "wheel_right_joint"),  # their speed cap
            platform_frame=_BASE,
            arm_base_frame=m.root,
            name=name,
        )
