"""The embedded robots: PMM, WMRA (xacro files shipped with wmra) and TIAGo
(example-robot-data's ``tiago_no_hand.urdf``).

>>> import wmra
>>> robot = wmra.load_robot("wmra")
>>> robot.n, robot.nv
(7, 9)
"""

from __future__ import annotations

import importlib.metadata
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ModelError, UnknownRobotError, choices
from .robot import MobileManipulator

__all__ = ["ROBOTS", "RobotSpec", "description_dir", "load_robot", "robot_names", "tiago_urdf"]

logger = logging.getLogger(__name__)


def description_dir() -> Path:
    """Directory holding wmra's xacro robot descriptions.

    In an installed wheel it is ``wmra/urdf``; in a source checkout (editable install)
    the top-level ``urdf/`` next to the package.
    """
    here = Path(__file__).resolve().parent
    for candidate in (here / "urdf", here.parent / "urdf"):
        if (candidate / "diff_drive.xacro").is_file():
            return candidate
    raise ModelError(
        f"wmra's robot descriptions are missing: neither {here / 'urdf'} nor "
        f"{here.parent / 'urdf'} holds diff_drive.xacro (broken installation?)"
    )


def tiago_urdf() -> Path:
    """Path of example-robot-data's ``tiago_no_hand.urdf`` in its installed share dir."""
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelError(
            "example-robot-data is not installed (pip install example-robot-data)"
        ) from exc
    for f in files:
        if str(f).endswith("tiago_description/robots/tiago_no_hand.urdf"):
            path = Path(str(f.locate()))
            if path.is_file():
                return path
    raise ModelError("tiago_no_hand.urdf not found in the example-robot-data installation")


@dataclass(frozen=True)
class RobotSpec:
    """How to build one embedded robot with :meth:`MobileManipulator.from_urdf`."""

    description: str
    locate: Callable[[], Path]
    kwargs: dict[str, Any] = field(default_factory=dict)
    #: levels above the file of the directory that resolves its package:// meshes
    package_root_up: int | None = None


def _shipped(name: str) -> Callable[[], Path]:
    return lambda: description_dir() / f"{name}.urdf.xacro"


_DEG = math.pi / 180

ROBOTS: dict[str, RobotSpec] = {
    "pmm": RobotSpec(
        "planar mobile manipulator: 3R planar arm on a differential drive (SPEC section 3)",
        _shipped("pmm"),
        dict(
            ee_frame="ee_link",
            arm_joints=["joint_1", "joint_2", "joint_3"],
            wheel_joints=("wheel_left_joint", "wheel_right_joint"),
            platform_frame="base_link",
            arm_base_frame="arm_base_link",
            home=[0.0, 60 * _DEG, 100 * _DEG],
        ),
    ),
    "wmra": RobotSpec(
        "wheelchair-mounted 7-DoF robotic arm (USF WMRA, SPEC section 3)",
        _shipped("wmra"),
        dict(
            ee_frame="ee_link",
            arm_joints=[f"joint_{i}" for i in range(1, 8)],
            wheel_joints=("wheel_left_joint", "wheel_right_joint"),
            platform_frame="base_link",
            arm_base_frame="arm_base_link",
            home=[45 * _DEG, 90 * _DEG, 90 * _DEG, 90 * _DEG, 0.0, 0.0, 90 * _DEG],
        ),
    ),
    "tiago": RobotSpec(
        "PAL TIAGo (example-robot-data tiago_no_hand.urdf), torso and head locked",
        tiago_urdf,
        dict(
            ee_frame="arm_tool_link",
            arm_joints=[f"arm_{i}_joint" for i in range(1, 8)],
            wheel_joints=("wheel_left_joint", "wheel_right_joint"),
            locked_joints={"torso_lift_joint": 0.15, "head_1_joint": 0.0, "head_2_joint": 0.0},
            platform_frame="base_link",
            arm_base_frame="torso_lift_link",
            home=[0.2, -1.34, -0.2, 1.94, -1.57, 1.37, 0.0],
        ),
        # package://example-robot-data/robots/... resolves against the share directory
        package_root_up=4,
    ),
}


def robot_names() -> list[str]:
    """Names accepted by :func:`load_robot`."""
    return list(ROBOTS)


def load_robot(name: str, **overrides: Any) -> MobileManipulator:
    """Load an embedded robot by name.

    Args:
        name: One of :func:`robot_names` (``"pmm"``, ``"wmra"``, ``"tiago"``).
        **overrides: Keyword arguments of :meth:`MobileManipulator.from_urdf` replacing
            the robot's defaults (e.g. ``locked_joints={"torso_lift_joint": 0.3}``).

    Raises:
        UnknownRobotError: ``name`` is not an embedded robot.
    """
    spec = ROBOTS.get(name)
    if spec is None:
        raise UnknownRobotError(f"unknown robot {name!r}; valid robots: {choices(ROBOTS)}")
    kwargs = {**spec.kwargs, **overrides}
    kwargs.setdefault("name", name)
    path = spec.locate()
    if spec.package_root_up is not None and "package_dirs" not in kwargs:
        kwargs["package_dirs"] = [path.parents[spec.package_root_up]]
    return MobileManipulator.from_urdf(path, **kwargs)
