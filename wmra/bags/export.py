"""A run log (simulated or hardware) as a ROS 2 bag: the robot, its motion and the solver.

Topics (frames after REP-103/105: ``odom`` is the run's ground frame G, the URDF's root
link, ``base_footprint``, the planar base on the floor, ``base_link`` the platform frame
P):

- ``/robot_description`` (std_msgs/String, latched, once): the URDF, ``package://`` meshes
  rewritten to ``file://`` paths where they resolve here;
- ``/tf_static`` (tf2_msgs/TFMessage, latched, once): every joint that does not move;
- ``/tf``: odom → base_footprint (the planar base), and the arm and wheel joints;
- ``/joint_states`` (sensor_msgs/JointState): the arm joints, then the left and right
  wheels, positions [rad] and velocities [rad/s] (wheel angles integrated from the wheel
  speeds, 0 at the start);
- ``/odom`` (nav_msgs/Odometry): the base's pose, its twist in base_footprint (v_x = Ṡ,
  ω_z = φ̇);
- ``/wmra/ee/desired``, ``/wmra/ee/actual`` (geometry_msgs/PoseStamped in odom) and their
  paths ``/wmra/ee/desired_path`` (once, first stamp) and ``/wmra/ee/actual_path`` (once,
  last stamp) (nav_msgs/Path); ``/wmra/platform/desired`` and
  ``/wmra/platform/desired_path`` likewise for base_footprint;
- ``/wmra/solver/levels`` (std_msgs/Float64MultiArray, levels × 5: met, residual,
  damping, task scale, the manipulability the damping read), ``/wmra/solver/held``
  (std_msgs/Float64MultiArray, levels × (n + 6): what held each level, the log's
  ``held``, its second dimension labelled with the slots: the arm joints, then
  :data:`wmra.solver.report.ROW_ORDER`) and ``/wmra/solver/step``
  (std_msgs/Float64MultiArray, :data:`STEP_FIELDS`);
- ``/wmra/meta`` (std_msgs/String, latched, once): the log's metadata as JSON.

Every message of row k is stamped t_k, the log's own clock.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UnknownRobotError
from ..models import load_robot, robot_names
from ..robot import MobileManipulator
from ..scenarios.log import RunLog
from ..solver.report import ROW_ORDER
from .errors import BagError
from .links import WHEEL_JOINTS, LinkTree, planar_transform
from .messages import (
    TYPESTORE,
    float64_array,
    header,
    joint_state,
    pose,
    pose_stamped,
    string,
    transform,
)
from .writer import BagWriter

__all__ = ["LEVEL_FIELDS", "STEP_FIELDS", "TOPICS", "export_log", "resolve_meshes"]

logger = logging.getLogger(__name__)

_T = TYPESTORE.types

#: The columns of /wmra/solver/levels (one row per active level).
LEVEL_FIELDS = ("met", "residual", "damping", "scale", "manipulability")

#: The values of /wmra/solver/step, in order: (name, log field, index or None).
STEP_FIELDS: tuple[tuple[str, str, int | None], ...] = (
    ("progress", "progress", None),  # [m]
    ("track_s", "track_s", None),  # [m]
    ("scale", "scale", None),
    ("singular", "singular", None),
    ("manip_arm", "manip_arm", None),
    ("manip_ee", "manip_ee", None),
    ("manip_stack", "manip_stack", None),
    ("limit_margin", "limit_margin", None),  # [rad]
    ("spherical_des_D", "spherical_des", 0),  # [m]
    ("spherical_des_alpha", "spherical_des", 1),  # [rad]
    ("spherical_des_beta", "spherical_des", 2),  # [rad]
    ("spherical_D", "spherical", 0),  # [m]
    ("spherical_alpha", "spherical", 1),  # [rad]
    ("spherical_beta", "spherical", 2),  # [rad]
)

#: Topic → message type of an exported run.
TOPICS = {
    "/robot_description": "std_msgs/msg/String",
    "/wmra/meta": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/odom": "nav_msgs/msg/Odometry",
    "/wmra/ee/desired": "geometry_msgs/msg/PoseStamped",
    "/wmra/ee/actual": "geometry_msgs/msg/PoseStamped",
    "/wmra/ee/desired_path": "nav_msgs/msg/Path",
    "/wmra/ee/actual_path": "nav_msgs/msg/Path",
    "/wmra/platform/desired": "geometry_msgs/msg/PoseStamped",
    "/wmra/platform/desired_path": "nav_msgs/msg/Path",
    "/wmra/solver/levels": "std_msgs/msg/Float64MultiArray",
    "/wmra/solver/held": "std_msgs/msg/Float64MultiArray",
    "/wmra/solver/step": "std_msgs/msg/Float64MultiArray",
}
_LATCHED = {"/robot_description", "/wmra/meta", "/tf_static"}

_ODOM = "odom"


def resolve_meshes(xml: str, package_dirs: Sequence[str | Path]) -> str:
    """The URDF with each ``package://PKG/...`` mesh that exists under one of
    ``package_dirs`` rewritten as an absolute ``file://`` URI (left as it is otherwise).
    """

    def sub(m: re.Match[str]) -> str:
        rel = m.group(2)
        for d in package_dirs:
            for candidate in (Path(d) / m.group(1) / rel, Path(d) / rel):
                if candidate.is_file():
                    return f'filename="file://{candidate.resolve()}"'
        return m.group(0)

    return re.sub(r'filename="package://([^/"]+)/([^"]+)"', sub, xml)


def _homogeneous(pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rot
    T[:3, 3] = pos
    return T


def _tf(t: float, frames: list[tuple[str, str, np.ndarray]]) -> Any:
    return _T["tf2_msgs/msg/TFMessage"](transforms=[transform(t, p, c, T) for p, c, T in frames])


def _path(t: float, stamps: np.ndarray, poses: list[np.ndarray]) -> Any:
    return _T["nav_msgs/msg/Path"](
        header=header(t, _ODOM),
        poses=[pose_stamped(float(s), _ODOM, T) for s, T in zip(stamps, poses, strict=True)],
    )


def _robot_for(log: RunLog, robot: MobileManipulator | None) -> MobileManipulator:
    if robot is not None:
        return robot
    name = log.meta.get("robot")
    if name not in robot_names():
        raise UnknownRobotError(
            f"the log's robot {name!r} is not an embedded robot; valid robots: "
            + ", ".join(repr(n) for n in robot_names())
        )
    return load_robot(str(name))


def wheel_angles(log: RunLog) -> np.ndarray:
    """(N, 2) left and right wheel angles [rad]: the wheel speeds of each step times its
    period, summed from 0 at the first row.
    """
    t = np.asarray(log["t"], dtype=float)
    dt = np.diff(t, prepend=t[:1])
    return np.cumsum(np.asarray(log["wheel_speed"], dtype=float) * dt[:, None], axis=0)


def export_log(
    log: RunLog,
    path: str | Path,
    *,
    robot: MobileManipulator | None = None,
    wheel_joints: Sequence[str] = WHEEL_JOINTS,
) -> Path:
    """Write a run log as a ROS 2 bag (one MCAP file), atomically.

    Args:
        log: The run log (:func:`wmra.run`, :func:`wmra.hw.run_hardware`, or
            :meth:`RunLog.load`).
        path: The ``.mcap`` file.
        robot: The robot; default the log's embedded robot (``meta["robot"]``).
        wheel_joints: The (left, right) wheel joints in the URDF.

    Raises:
        BagError: Not a bag name, or the log lacks a field.
        UnknownRobotError: The log's robot is not embedded and none is given.
    """
    robot = _robot_for(log, robot)
    tree = LinkTree(robot, wheel_joints)
    n = robot.n
    if log.rows == 0:
        raise BagError("the log has no rows to export")
    if log["arm"].shape[1:] != (n,):
        raise BagError(
            f"the log has {log['arm'].shape[1:]} arm joints, robot {robot.name!r} has {n}"
        )
    t = np.asarray(log["t"], dtype=float)
    arm, qdot, base = log["arm"], log["qdot"], log["platform"]
    wheels = wheel_angles(log)
    wheel_names = [j.name for j in tree.wheels] or list(wheel_joints)
    names = [*robot.arm_joints, *wheel_names]
    ee_des = [_homogeneous(p, R) for p, R in zip(log["ee_pos_des"], log["ee_rot_des"], strict=True)]
    ee = [_homogeneous(p, R) for p, R in zip(log["ee_pos"], log["ee_rot"], strict=True)]
    plat_des = [planar_transform(*p) for p in log["platform_des"]]
    levels = [str(v) for v in log.meta.get("levels", [])]
    L = log["level_met"].shape[1]
    if len(levels) != L:
        levels = [f"level_{i}" for i in range(L)]
    level_dims = [("level:" + ",".join(levels), L), (",".join(LEVEL_FIELDS), len(LEVEL_FIELDS))]
    step_dims = [(",".join(name for name, _, _ in STEP_FIELDS), len(STEP_FIELDS))]
    step_values = np.column_stack(
        [log[f] if i is None else log[f][:, i] for _, f, i in STEP_FIELDS]
    )
    level_values = np.stack([log["level_met"], log["level_residual"], log["level_damping"],
                             log["level_scale"], log["level_manip"]], -1)  # fmt: skip
    held = log["held"]
    held_dims = [level_dims[0], (",".join((*robot.arm_joints, *ROW_ORDER)), held.shape[2])]
    xml = resolve_meshes(tree.xml, robot.package_dirs)
    with BagWriter(path) as bag:
        for topic, msgtype in TOPICS.items():
            bag.topic(topic, msgtype, latched=topic in _LATCHED)
        t0 = float(t[0])
        bag.write("/robot_description", t0, string(xml))
        bag.write("/wmra/meta", t0, string(json.dumps(log.meta, sort_keys=True)))
        bag.write("/tf_static", t0, _tf(t0, tree.static))
        bag.write("/wmra/ee/desired_path", t0, _path(t0, t, ee_des))
        bag.write("/wmra/platform/desired_path", t0, _path(t0, t, plat_des))
        for k in range(log.rows):
            tk = float(t[k])
            T_base = planar_transform(*base[k])
            positions = dict(zip(names, [*arm[k], *wheels[k]], strict=True))
            frames = [(_ODOM, tree.root, T_base), *tree.moving(positions)]
            bag.write("/tf", tk, _tf(tk, frames))
            bag.write(
                "/joint_states",
                tk,
                joint_state(
                    tk, names, np.r_[arm[k], wheels[k]], np.r_[qdot[k, :n], log["wheel_speed"][k]]
                ),
            )
            twist = np.zeros(36)
            bag.write(
                "/odom",
                tk,
                _T["nav_msgs/msg/Odometry"](
                    header=header(tk, _ODOM),
                    child_frame_id=tree.root,
                    pose=_T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=pose(T_base), covariance=np.zeros(36)
                    ),
                    twist=_T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=_T["geometry_msgs/msg/Twist"](
                            linear=_T["geometry_msgs/msg/Vector3"](x=qdot[k, n], y=0.0, z=0.0),
                            angular=_T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=qdot[k, n + 1]),
                        ),
                        covariance=twist,
                    ),
                ),
            )
            bag.write("/wmra/ee/desired", tk, pose_stamped(tk, _ODOM, ee_des[k]))
            bag.write("/wmra/ee/actual", tk, pose_stamped(tk, _ODOM, ee[k]))
            bag.write("/wmra/platform/desired", tk, pose_stamped(tk, _ODOM, plat_des[k]))
            bag.write("/wmra/solver/levels", tk, float64_array(level_values[k], level_dims))
            bag.write("/wmra/solver/held", tk, float64_array(held[k], held_dims))
            bag.write("/wmra/solver/step", tk, float64_array(step_values[k], step_dims))
        t1 = float(t[-1])
        bag.write("/wmra/ee/actual_path", t1, _path(t1, t, ee))
    return bag.path
