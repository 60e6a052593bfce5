"""Synthetic mobile manipulators for the scaling curve: an n-joint chain on a diff drive.

``chain_urdf(n)`` writes a URDF whose root link ``base_footprint`` carries a box body, two
driving wheels (continuous joints on cylinders, so wmra reads the wheel geometry) and an
n-joint revolute chain with axes cycling z, y, y, x (links of 0.6/n m, so every chain
reaches about as far), ending in ``ee_link``. wmra's velocity vector then has nv = n + 2
entries.
"""

from __future__ import annotations

from pathlib import Path

import wmra

__all__ = ["AXES", "chain_robot", "chain_urdf"]

AXES = ("0 0 1", "0 1 0", "0 1 0", "1 0 0")
WHEEL_RADIUS = 0.1  # [m]
WHEEL_SEPARATION = 0.5  # [m]


def _link(name: str, length: float = 0.0, radius: float = 0.03) -> str:
    geom = (
        f'<visual><origin xyz="0 0 {length / 2}"/><geometry><cylinder radius="{radius}" '
        f'length="{length}"/></geometry></visual>'
        if length > 0
        else ""
    )
    return (
        f'<link name="{name}">{geom}<inertial><mass value="1"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    )


def chain_urdf(n: int) -> str:
    """URDF text of the n-joint chain on a differential drive."""
    if not 1 <= n <= 60:
        raise ValueError(f"n must be in 1..60, got {n}")
    seg = 0.6 / n
    parts = ['<?xml version="1.0"?>', f'<robot name="chain{n}">']
    parts.append(_link("base_footprint"))
    parts.append(
        '<link name="base_link"><visual><geometry><box size="0.6 0.4 0.2"/></geometry>'
        '</visual><inertial><mass value="10"/><inertia ixx="1" iyy="1" izz="1" ixy="0" '
        'ixz="0" iyz="0"/></inertial></link>'
    )
    parts.append(
        '<joint name="base_joint" type="fixed"><parent link="base_footprint"/>'
        f'<child link="base_link"/><origin xyz="0 0 {WHEEL_RADIUS + 0.1}"/></joint>'
    )
    for side, y in (("left", WHEEL_SEPARATION / 2), ("right", -WHEEL_SEPARATION / 2)):
        parts.append(
            f'<link name="wheel_{side}_link"><collision><origin rpy="1.5708 0 0"/><geometry>'
            f'<cylinder radius="{WHEEL_RADIUS}" length="0.05"/></geometry></collision>'
            '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
            'ixz="0" iyz="0"/></inertial></link>'
        )
        parts.append(
            f'<joint name="wheel_{side}_joint" type="continuous"><parent link="base_footprint"/>'
            f'<child link="wheel_{side}_link"/><origin xyz="0 {y} {WHEEL_RADIUS}"/>'
            '<axis xyz="0 1 0"/><limit effort="10" velocity="20"/></joint>'
        )
    parent = "base_link"
    for i in range(1, n + 1):
        parts.append(_link(f"link_{i}", seg))
        z = 0.1 if i == 1 else seg
        parts.append(
            f'<joint name="joint_{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link_{i}"/><origin xyz="0 0 {z}"/><axis xyz="{AXES[(i - 1) % 4]}"/>'
            '<limit lower="-2.8" upper="2.8" effort="10" velocity="2"/></joint>'
        )
        parent = f"link_{i}"
    parts.append(_link("ee_link"))
    parts.append(
        f'<joint name="ee_joint" type="fixed"><parent link="{parent}"/><child link="ee_link"/>'
        f'<origin xyz="0 0 {seg}"/></joint>'
    )
    parts.append("</robot>")
    return "\n".join(parts)


def chain_robot(n: int, directory: Path) -> tuple[wmra.MobileManipulator, Path]:
    """Write the n-joint chain's URDF into ``directory`` and load it; (robot, urdf path)."""
    path = Path(directory) / f"chain{n}.urdf"
    path.write_text(chain_urdf(n), encoding="utf-8")
    robot = wmra.MobileManipulator.from_urdf(
        path,
        ee_frame="ee_link",
        arm_joints=[f"joint_{i}" for i in range(1, n + 1)],
        wheel_joints=("wheel_left_joint", "wheel_right_joint"),
        name=f"chain{n}",
        home=[0.3 * (-1) ** i for i in range(n)],
    )
    return robot, path
