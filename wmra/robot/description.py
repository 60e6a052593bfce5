"""Robot descriptions: reading URDF / xacro files and the Pinocchio model helpers.

:func:`load_description` turns a ``.urdf`` or ``.xacro`` file into URDF text. The private
helpers classify Pinocchio joints (revolute, continuous, prismatic), write joint positions
into a configuration, read the wheel geometry of a differential drive from its wheel
joints, and build the reduced model in which every joint that is not an arm joint is
locked. Lengths are in [m], angles in [rad], speeds in [rad/s] or [m/s].
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..base import DiffDrive
from ..errors import InvalidValueError, JointError, ModelError, choices

__all__ = ["ROOT_JOINT_NAME", "edge_factors", "edge_unit", "load_description"]

logger = logging.getLogger(__name__)

ROOT_JOINT_NAME = "platform_planar"

# Pinocchio joint models an arm joint may be: one velocity DoF each.
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


def edge_unit(kind: str) -> str:
    """A joint's unit at the edges (files, command line, plots): ``"mm"`` for a
    prismatic joint, ``"deg"`` for a revolute or continuous one.
    """
    return "mm" if kind == "prismatic" else "deg"


def edge_factors(kinds: Sequence[str], to_si: bool) -> np.ndarray:
    """Per joint, the factor from its edge unit to SI ([deg] → [rad], [mm] → [m]) or
    back; the products are those of ``np.radians`` and ``np.degrees``, to the last bit.

    Args:
        kinds: The joints' types (``MobileManipulator.joint_kinds``).
        to_si: Edge units to SI, else SI to edge units.
    """
    rad, mm = (math.pi / 180, 1e-3) if to_si else (180 / math.pi, 1e3)
    return np.array([mm if edge_unit(k) == "mm" else rad for k in kinds])


def load_description(path: str | Path, xacro_args: Mapping[str, str] | None = None) -> str:
    """Read a URDF file, or expand a xacro file, and return the URDF XML text.

    Args:
        path: ``.urdf`` or ``.xacro`` file.
        xacro_args: ``name: value`` arguments passed to xacro (``name:=value``).

    Raises:
        ModelError: The file is missing, or xacro / XML parsing fails.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"robot description not found: {path}")
    if path.suffix == ".xacro":
        import xacro  # imported lazily: only xacro files need it

        try:
            doc = xacro.process_file(str(path), mappings=dict(xacro_args or {}))
        except Exception as exc:  # xacro raises many types; report them as one
            raise ModelError(f"cannot expand xacro file {path}: {exc}") from exc
        xml = doc.toprettyxml(indent="  ")
    else:
        if xacro_args:
            raise ModelError(f"xacro_args given but {path} is not a .xacro file")
        xml = path.read_text()
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ModelError(f"malformed XML in {path}: {exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{path} is not a URDF: root element is <{root.tag}>, not <robot>")
    return xml


def _joint_kind(joint: pin.JointModel) -> str:
    name = joint.shortname()
    if name in _REVOLUTE:
        return "revolute"
    if name in _CONTINUOUS:
        return "continuous"
    if name in _PRISMATIC:
        return "prismatic"
    return name


def _set_joint_value(model: pin.Model, q: np.ndarray, jid: int, value: float) -> None:
    """Write a 1-DoF joint position (angle [rad] or length [m]) into a configuration."""
    joint = model.joints[jid]
    if _joint_kind(joint) == "continuous":
        q[joint.idx_q] = math.cos(value)
        q[joint.idx_q + 1] = math.sin(value)
    else:
        q[joint.idx_q] = value


def _wheel_geometry_from_urdf(
    model: pin.Model, xml: str, wheel_joints: Sequence[str]
) -> tuple[float, float, float | None]:
    """Wheel radius, separation and speed limit read from the wheel joints of a URDF.

    The separation is the distance between the two wheel joint origins; the radius is the
    wheel link's collision (else visual) cylinder radius, else the axle height above the
    ground frame.
    """
    if len(wheel_joints) != 2:
        raise JointError(f"wheel_joints must name (left, right), got {list(wheel_joints)}")
    names = list(model.names)
    for name in wheel_joints:
        if name not in names:
            raise JointError(
                f"unknown wheel joint {name!r}; joints of the model: {choices(names[2:])}"
            )
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    ids = [model.getJointId(n) for n in wheel_joints]
    p_left, p_right = (data.oMi[i].translation for i in ids)
    if p_left[1] <= p_right[1]:
        logger.warning(
            "wheel joint %r is not to the left (+y) of %r; check the wheel_joints order",
            wheel_joints[0],
            wheel_joints[1],
        )
    separation = float(np.linalg.norm((p_left - p_right)[:2]))
    axle_height = float(0.5 * (p_left[2] + p_right[2]))

    root = ET.fromstring(xml)
    child_of = {
        j.get("name"): j.find("child").get("link")  # type: ignore[union-attr]
        for j in root.iter("joint")
        if j.find("child") is not None
    }
    radius = None
    link_name = child_of.get(wheel_joints[0])
    for link in root.iter("link"):
        if link.get("name") != link_name:
            continue
        for tag in ("collision", "visual"):
            cyl = link.find(f"{tag}/geometry/cylinder")
            if cyl is not None and cyl.get("radius"):
                radius = float(cyl.get("radius"))  # type: ignore[arg-type]
                break
        break
    if radius is None:
        radius = axle_height
    elif axle_height > 0 and abs(radius - axle_height) > 0.05 * radius:
        logger.warning(
            "wheel radius %.4f m differs from the axle height %.4f m above the ground frame",
            radius,
            axle_height,
        )
    vmax = float(model.velocityLimit[model.joints[ids[0]].idx_v])
    speed = vmax if math.isfinite(vmax) and 0 < vmax < 1e10 else None
    return radius, separation, speed


def _checked_joints(
    full: pin.Model,
    arm_joints: Sequence[str],
    locked_joints: Mapping[str, float] | None,
    source: str,
) -> dict[str, float]:
    """Check the arm and locked joint names against the full URDF model.

    Args:
        full: Model of the whole URDF (planar root joint, then every movable joint).
        arm_joints: Controlled arm joints.
        locked_joints: Locked joint positions [rad or m] by joint name, or None.
        source: File name for the messages.

    Returns:
        The locked joint positions as a new dict (empty if none).

    Raises:
        JointError: An unknown joint, or a joint both arm joint and locked.
    """
    movable = list(full.names)[2:]
    for jname in arm_joints:
        if jname not in movable:
            raise JointError(
                f"unknown arm joint {jname!r}; movable joints of {source}: {choices(movable)}"
            )
    locked = dict(locked_joints or {})
    for jname in locked:
        if jname not in movable:
            raise JointError(
                f"unknown locked joint {jname!r}; movable joints of {source}: {choices(movable)}"
            )
        if jname in arm_joints:
            raise JointError(f"joint {jname!r} is listed both as arm joint and locked")
    return locked


def _drive_from_urdf(
    full: pin.Model,
    xml: str,
    *,
    wheel_radius: float | None,
    wheel_separation: float | None,
    wheel_joints: Sequence[str] | None,
    counts_per_rev: int | None,
) -> DiffDrive:
    """The platform's drive: given wheel radius and separation [m], else the URDF's.

    With ``wheel_joints`` the radius, separation and wheel speed limit are read from the
    URDF (:func:`_wheel_geometry_from_urdf`); an explicitly given radius or separation
    takes precedence.

    Raises:
        ModelError: Neither the geometry nor ``wheel_joints`` is given.
    """
    radius, separation, wheel_speed = wheel_radius, wheel_separation, None
    if wheel_joints is not None:
        r_urdf, s_urdf, wheel_speed = _wheel_geometry_from_urdf(full, xml, wheel_joints)
        radius = r_urdf if radius is None else radius
        separation = s_urdf if separation is None else separation
    if radius is None or separation is None:
        raise ModelError(
            "the wheel geometry is unknown: give wheel_radius and wheel_separation [m], "
            "or wheel_joints=(left, right) to read them from the URDF"
        )
    return DiffDrive(
        wheel_radius=radius,
        wheel_separation=separation,
        max_wheel_speed=wheel_speed,
        **({"counts_per_rev": counts_per_rev} if counts_per_rev is not None else {}),
    )


def _lock_joints(
    full: pin.Model, arm_joints: Sequence[str], locked: Mapping[str, float]
) -> pin.Model:
    """The model with every movable joint that is not an arm joint locked.

    Locked joints are held at their ``locked`` position [rad or m], the others at 0
    (their neutral position); the reduced model keeps the full model's name.

    Raises:
        JointError: A locked joint with more than one DoF.
        InvalidValueError: A locked position outside its joint's limits.
    """
    q_ref = pin.neutral(full)
    for jname, value in locked.items():
        jid = full.getJointId(jname)
        joint = full.joints[jid]
        if joint.nv != 1:
            raise JointError(f"locked joint {jname!r} has {joint.nv} DoF; only 1-DoF joints")
        value = float(value)
        if _joint_kind(joint) != "continuous":
            lo = full.lowerPositionLimit[joint.idx_q]
            hi = full.upperPositionLimit[joint.idx_q]
            if not lo <= value <= hi:
                raise InvalidValueError(
                    f"locked joint {jname!r} at {value} is outside its limits [{lo}, {hi}]"
                )
        _set_joint_value(full, q_ref, jid, value)
    movable = list(full.names)[2:]
    lock_ids = [full.getJointId(n) for n in movable if n not in arm_joints]
    model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    model.name = full.name
    return model
