"""Mobile manipulator model: an n-joint arm on a differential-drive platform, on Pinocchio.

The platform is a Pinocchio ``JointModelPlanar`` root joint. Its velocity is expressed in
the joint's own frame as (v_x, v_y, ω); a differential drive cannot move sideways
(v_y = 0), so the velocity vector of the whole robot is (SPEC section 2, Eq. 3.2-3.3)

    q̇ = [θ̇_1 … θ̇_n, Ṡ, φ̇]    (n + 2 entries)

with Ṡ = v_x the forward speed [m/s] and φ̇ = ω the yaw rate [rad/s]. The world-aligned
end-effector Jacobian J_GE = [J_GE_A  J_GE_P] of Eq. 3.38 is therefore Pinocchio's
LOCAL_WORLD_ALIGNED frame Jacobian restricted to the arm columns and the planar joint's
v_x and ω columns.

Frames (SPEC section 2): G the world (ground, z = 0 on the floor), P the platform frame
(the middle of the driving axle), A the arm base, E the end-effector.
"""

from __future__ import annotations

import copy
import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf as _dpotrf

from .base import DiffDrive, arc_increment
from .errors import (
    DimensionError,
    FrameError,
    InvalidValueError,
    JointError,
    ModelError,
    StaleKinematicsError,
    choices,
)

__all__ = [
    "Kinematics",
    "MobileManipulator",
    "State",
    "load_description",
    "manipulability",
]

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


def manipulability(J: np.ndarray) -> float:
    """Manipulability measure w = √det(J Jᵀ) (Eq. 4.7, 4.30).

    Args:
        J: Jacobian, m × k with m ≤ k.

    Returns:
        w ≥ 0; 0 when J has more rows than columns (J Jᵀ is singular) or a round-off
        negative determinant.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        raise DimensionError(f"manipulability needs a 2-D Jacobian, got shape {J.shape}")
    if J.shape[0] > J.shape[1]:
        return 0.0
    A = J @ J.T
    L, info = _dpotrf(A, lower=1, clean=0)
    if info == 0:  # positive definite: √det A = Π diag(L)
        return float(np.prod(L.diagonal()))
    det = float(np.linalg.det(A))
    return math.sqrt(det) if det > 0.0 else 0.0


class State:
    """Configuration of a mobile manipulator.

    Args:
        arm: Arm joint positions θ_1 … θ_n [rad] (or [m] for a prismatic joint).
        base: Platform pose ``(x, y, phi)`` [m, m, rad] of frame P's ground projection in
            the world; φ is not wrapped, so a heading history stays continuous.
    """

    __slots__ = ("arm", "base")

    def __init__(self, arm: Sequence[float] | np.ndarray, base: Sequence[float] | np.ndarray):
        self.arm = np.array(arm, dtype=float).reshape(-1)
        self.base = np.array(base, dtype=float).reshape(-1)
        if self.base.shape != (3,):
            raise DimensionError(
                f"State.base is (x, y, phi) [m, m, rad]: 3 values, got {self.base.size}"
            )

    @property
    def x(self) -> float:
        """Platform x [m]."""
        return float(self.base[0])

    @property
    def y(self) -> float:
        """Platform y [m]."""
        return float(self.base[1])

    @property
    def phi(self) -> float:
        """Platform heading φ [rad]."""
        return float(self.base[2])

    def copy(self) -> State:
        """Return an independent copy."""
        return State(self.arm, self.base)

    def as_vector(self) -> np.ndarray:
        """``[θ_1 … θ_n, x, y, φ]`` (n + 3 values)."""
        return np.concatenate([self.arm, self.base])

    @classmethod
    def from_vector(cls, vector: Sequence[float] | np.ndarray) -> State:
        """Inverse of :meth:`as_vector`."""
        v = np.asarray(vector, dtype=float).reshape(-1)
        if v.size < 3:
            raise DimensionError(f"a state vector has n + 3 values, got {v.size}")
        return cls(v[:-3], v[-3:])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, State):
            return NotImplemented
        return np.array_equal(self.arm, other.arm) and np.array_equal(self.base, other.base)

    def __repr__(self) -> str:
        arm = np.array2string(self.arm, precision=4, separator=", ")
        return f"State(arm={arm}, base=[{self.x:.4f}, {self.y:.4f}, {self.phi:.4f}])"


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


class MobileManipulator:
    """An n-joint arm on a differential-drive platform, with Pinocchio kinematics.

    Build one with :meth:`from_urdf` or :func:`wmra.load_robot`. Every joint that is not
    an arm joint is locked (removed from the model at a fixed position), so the model has
    exactly the planar root joint and the n arm joints.

    Args:
        model: Pinocchio model whose first joint is a ``JointModelPlanar`` and whose other
            joints are exactly ``arm_joints``.
        ee_frame: End-effector frame E.
        arm_joints: Arm joint names, in the order of the velocity vector.
        drive: Wheel geometry of the platform.
        platform_frame: Platform frame P (middle of the driving axle). Default: the frame
            of the planar root joint's child link.
        arm_base_frame: Arm base frame A. Default: the parent frame of the first arm joint.
        name: Robot name.
        urdf_xml: The URDF text the model was built from (kept for viewers).
        package_dirs: Directories that resolve ``package://`` mesh paths.
        home: Default arm positions [rad]; zeros (clipped into the limits) if omitted.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        ee_frame: str,
        arm_joints: Sequence[str],
        drive: DiffDrive,
        platform_frame: str | None = None,
        arm_base_frame: str | None = None,
        name: str | None = None,
        urdf_xml: str | None = None,
        package_dirs: Sequence[str | Path] = (),
        home: Sequence[float] | None = None,
    ) -> None:
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelPlanar":
            raise ModelError("the model's first joint must be a JointModelPlanar root joint")
        names = list(model.names)
        arm_joints = list(arm_joints)
        if not arm_joints:
            raise JointError(f"arm_joints is empty; joints of the model: {choices(names[2:])}")
        if len(set(arm_joints)) != len(arm_joints):
            raise JointError(f"arm_joints lists a joint twice: {arm_joints}")
        for jname in arm_joints:
            if jname not in names[2:]:
                raise JointError(
                    f"unknown arm joint {jname!r}; joints of the model: {choices(names[2:])}"
                )
        extra = [n for n in names[2:] if n not in arm_joints]
        if extra:
            raise JointError(
                f"joints {extra} are neither arm joints nor locked; lock them "
                "(MobileManipulator.from_urdf locks every joint that is not an arm joint)"
            )
        self.model = model
        self.data = model.createData()
        self.name = name or model.name or "robot"
        self.drive = drive
        self.urdf_xml = urdf_xml
        self.package_dirs = [str(p) for p in package_dirs]
        self.arm_joints = tuple(arm_joints)
        self.n = len(arm_joints)
        self.nv = self.n + 2

        self._joint_ids = [model.getJointId(j) for j in arm_joints]
        self._kinds = []
        for jname, jid in zip(arm_joints, self._joint_ids, strict=True):
            kind = _joint_kind(model.joints[jid])
            if kind not in ("revolute", "continuous", "prismatic"):
                raise JointError(
                    f"arm joint {jname!r} is a {kind}; valid arm joint types: "
                    "'revolute', 'continuous', 'prismatic'"
                )
            self._kinds.append(kind)
        # velocity vector [θ̇_1..θ̇_n, Ṡ, φ̇] -> Pinocchio velocity indices (v_x = 0, ω = 2)
        self._v_cols = np.array([model.joints[j].idx_v for j in self._joint_ids] + [0, 2])
        self._arm_q_idx = np.array([model.joints[j].idx_q for j in self._joint_ids])
        self._revolute_mask = np.array([k != "continuous" for k in self._kinds])
        self._continuous = [i for i, k in enumerate(self._kinds) if k == "continuous"]

        lower, upper = [], []
        for jid, kind in zip(self._joint_ids, self._kinds, strict=True):
            iq = model.joints[jid].idx_q
            if kind == "continuous":
                lower.append(-math.inf)
                upper.append(math.inf)
            else:
                lo, hi = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
                lower.append(lo if lo > -1e10 else -math.inf)
                upper.append(hi if hi < 1e10 else math.inf)
        self._lower = np.array(lower)
        self._upper = np.array(upper)
        vel = np.array([float(model.velocityLimit[model.joints[j].idx_v]) for j in self._joint_ids])
        vel[(vel <= 0) | (vel > 1e10)] = math.inf
        self._velocity_limit = vel

        self.ee_frame = ee_frame
        self.platform_frame = platform_frame or model.frames[self._root_child_frame()].name
        self.arm_base_frame = arm_base_frame or model.frames[self._arm_parent_frame()].name
        self._ee_id = self.frame_id(self.ee_frame)
        self._platform_id = self.frame_id(self.platform_frame)
        self._arm_base_id = self.frame_id(self.arm_base_frame)

        self._stamp = 0
        self.home = self.clip_to_limits(np.zeros(self.n) if home is None else home)

    # -- construction -----------------------------------------------------------------
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        ee_frame: str,
        arm_joints: Sequence[str],
        wheel_radius: float | None = None,
        wheel_separation: float | None = None,
        wheel_joints: Sequence[str] | None = None,
        locked_joints: Mapping[str, float] | None = None,
        platform_frame: str | None = None,
        arm_base_frame: str | None = None,
        counts_per_rev: int | None = None,
        xacro_args: Mapping[str, str] | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        name: str | None = None,
        home: Sequence[float] | None = None,
    ) -> MobileManipulator:
        """Build a mobile manipulator from a URDF or xacro file.

        The URDF's root link becomes the child of a planar root joint: it must lie on the
        ground under the middle of the driving axle, x forward (REP-103), as ROS's
        ``base_footprint`` does.

        Args:
            path: ``.urdf`` or ``.xacro`` file.
            ee_frame: End-effector frame (a link or frame name).
            arm_joints: Controlled arm joints, in velocity-vector order.
            wheel_radius: Driving-wheel radius [m]; read from ``wheel_joints`` if omitted.
            wheel_separation: Wheel base [m]; read from ``wheel_joints`` if omitted.
            wheel_joints: ``(left, right)`` wheel joint names, to read the wheel geometry
                (and the wheel speed limit) from the URDF.
            locked_joints: Positions [rad or m] at which joints that are not arm joints
                are held; joints not listed are held at 0 (their neutral position).
            platform_frame: Platform frame P; default the URDF's root link's child frame.
            arm_base_frame: Arm base frame A; default the first arm joint's parent.
            counts_per_rev: Wheel encoder counts per revolution [counts/rev].
            xacro_args: Arguments for a xacro file.
            package_dirs: Directories resolving ``package://`` meshes (viewer only);
                default the file's directory.
            name: Robot name; default the URDF's.
            home: Default arm positions [rad].

        Raises:
            ModelError: Missing file, malformed URDF/xacro.
            JointError: Unknown or unsupported arm, wheel or locked joint.
            FrameError: Unknown frame.
            InvalidValueError: Bad wheel geometry or locked position outside its limits.
        """
        path = Path(path)
        xml = load_description(path, xacro_args)
        try:
            full = pin.buildModelFromXML(xml, pin.JointModelPlanar(), ROOT_JOINT_NAME)
        except Exception as exc:  # Pinocchio raises RuntimeError / ValueError
            raise ModelError(f"Pinocchio cannot build a model from {path}: {exc}") from exc
        names = list(full.names)
        movable = names[2:]
        for jname in arm_joints:
            if jname not in movable:
                raise JointError(
                    f"unknown arm joint {jname!r}; movable joints of {path.name}: "
                    f"{choices(movable)}"
                )
        locked = dict(locked_joints or {})
        for jname in locked:
            if jname not in movable:
                raise JointError(
                    f"unknown locked joint {jname!r}; movable joints of {path.name}: "
                    f"{choices(movable)}"
                )
            if jname in arm_joints:
                raise JointError(f"joint {jname!r} is listed both as arm joint and locked")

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
        drive = DiffDrive(
            wheel_radius=radius,
            wheel_separation=separation,
            max_wheel_speed=wheel_speed,
            **({"counts_per_rev": counts_per_rev} if counts_per_rev is not None else {}),
        )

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
        lock_ids = [full.getJointId(n) for n in movable if n not in arm_joints]
        model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
        model.name = full.name
        return cls(
            model,
            ee_frame=ee_frame,
            arm_joints=arm_joints,
            drive=drive,
            platform_frame=platform_frame,
            arm_base_frame=arm_base_frame,
            name=name or full.name,
            urdf_xml=xml,
            package_dirs=package_dirs if package_dirs is not None else [path.parent],
            home=home,
        )

    def with_joint_limits(
        self, lower: Sequence[float] | np.ndarray, upper: Sequence[float] | np.ndarray
    ) -> MobileManipulator:
        """A copy of this robot with other arm position limits.

        Args:
            lower: Lower limits of the arm joints [rad or m].
            upper: Upper limits of the arm joints [rad or m].
        """
        lower = self._arm_vector(lower, "lower", finite=False)
        upper = self._arm_vector(upper, "upper", finite=False)
        if np.any(lower >= upper):
            bad = [self.arm_joints[i] for i in np.flatnonzero(lower >= upper)]
            raise InvalidValueError(f"lower limit >= upper limit for joints {bad}")
        other = copy.copy(self)
        other.model = self.model.copy()
        other.data = other.model.createData()
        other._lower, other._upper = lower.copy(), upper.copy()
        for i, jid in enumerate(self._joint_ids):
            if self._kinds[i] != "continuous":
                iq = self.model.joints[jid].idx_q
                other.model.lowerPositionLimit[iq] = lower[i]
                other.model.upperPositionLimit[iq] = upper[i]
        other.home = other.clip_to_limits(self.home)
        other._stamp = 0
        return other

    # -- names and frames -------------------------------------------------------------
    def _root_child_frame(self) -> int:
        for fid, frame in enumerate(self.model.frames):
            if frame.parentJoint == 1 and frame.type == pin.FrameType.BODY:
                return fid
        raise ModelError("no body is attached to the planar root joint")

    def _arm_parent_frame(self) -> int:
        jname = self.arm_joints[0]
        for _fid, frame in enumerate(self.model.frames):
            if frame.name == jname and frame.type == pin.FrameType.JOINT:
                return frame.parentFrame
        raise ModelError(f"no joint frame for arm joint {jname!r}")

    @property
    def joint_kinds(self) -> tuple[str, ...]:
        """Each arm joint's type: ``"revolute"``, ``"continuous"`` or ``"prismatic"``."""
        return tuple(self._kinds)

    @property
    def joint_ids(self) -> tuple[int, ...]:
        """Each arm joint's Pinocchio joint index."""
        return tuple(self._joint_ids)

    @property
    def velocity_columns(self) -> np.ndarray:
        """Pinocchio's velocity index of each entry of [θ̇_1..θ̇_n, Ṡ, φ̇] (a copy)."""
        return self._v_cols.copy()

    @property
    def ee_frame_id(self) -> int:
        """Pinocchio frame index of the end-effector frame E."""
        return self._ee_id

    @property
    def platform_frame_id(self) -> int:
        """Pinocchio frame index of the platform frame P."""
        return self._platform_id

    @property
    def frame_names(self) -> list[str]:
        """Names of all frames of the model."""
        return [f.name for f in self.model.frames]

    def frame_id(self, frame: str) -> int:
        """Pinocchio frame index of a frame name.

        Raises:
            FrameError: The model has no such frame (the message lists the frames).
        """
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            body = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
            raise FrameError(
                f"unknown frame {frame!r} in robot {self.name!r}; link frames: {choices(body)}"
            )
        return self.model.getFrameId(frame)

    # -- limits -------------------------------------------------------------------------
    @property
    def lower(self) -> np.ndarray:
        """Arm joint lower position limits [rad or m] (−inf for continuous joints)."""
        return self._lower.copy()

    @property
    def upper(self) -> np.ndarray:
        """Arm joint upper position limits [rad or m] (+inf for continuous joints)."""
        return self._upper.copy()

    @property
    def velocity_limit(self) -> np.ndarray:
        """Arm joint speed limits from the URDF [rad/s or m/s] (inf where none)."""
        return self._velocity_limit.copy()

    def clip_to_limits(self, arm: Sequence[float] | np.ndarray) -> np.ndarray:
        """Arm positions clipped into the position limits [rad or m]."""
        return np.clip(self._arm_vector(arm, "arm"), self._lower, self._upper)

    def limit_margin(self, state: State) -> np.ndarray:
        """Distance of each arm joint to its nearer position limit [rad or m].

        Negative where a joint is beyond a limit; inf for continuous joints.
        """
        self._check_state(state)
        return np.minimum(state.arm - self._lower, self._upper - state.arm)

    def within_limits(self, state: State) -> bool:
        """True when every arm joint is within its position limits."""
        return bool(np.all(self.limit_margin(state) >= 0.0))

    # -- states -------------------------------------------------------------------------
    def state(
        self,
        arm: Sequence[float] | np.ndarray | None = None,
        base: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    ) -> State:
        """Make a checked :class:`State`.

        Args:
            arm: Arm positions [rad or m]; :attr:`home` if omitted.
            base: Platform pose ``(x, y, phi)`` [m, m, rad].
        """
        state = State(self.home if arm is None else arm, base)
        self._check_state(state)
        return state

    def random_state(self, rng: np.random.Generator, base_range: float = 2.0) -> State:
        """A uniformly random state within the joint limits (for tests and sampling).

        Args:
            rng: Random generator.
            base_range: Platform x, y are drawn in [−base_range, base_range] [m].
        """
        lo = np.where(np.isfinite(self._lower), self._lower, -math.pi)
        hi = np.where(np.isfinite(self._upper), self._upper, math.pi)
        arm = rng.uniform(lo, hi)
        base = np.array(
            [
                rng.uniform(-base_range, base_range),
                rng.uniform(-base_range, base_range),
                rng.uniform(-math.pi, math.pi),
            ]
        )
        return State(arm, base)

    def _arm_vector(self, values: object, what: str, finite: bool = True) -> np.ndarray:
        try:
            arr = np.array(values, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InvalidValueError(f"{what} must be numbers, got {values!r}") from exc
        if arr.size != self.n:
            raise DimensionError(
                f"{what} needs {self.n} values for the arm joints {list(self.arm_joints)}, "
                f"got {arr.size}"
            )
        if np.any(np.isnan(arr)) or (finite and not np.all(np.isfinite(arr))):
            raise InvalidValueError(f"{what} must be finite numbers, got {arr.tolist()}")
        return arr

    def _check_state(self, state: State) -> None:
        if not isinstance(state, State):
            raise InvalidValueError(f"expected a wmra.State, got {type(state).__name__}")
        if state.arm.size != self.n:
            raise DimensionError(
                f"state has {state.arm.size} arm values, robot {self.name!r} has {self.n} "
                f"arm joints {list(self.arm_joints)}"
            )
        # one reduction instead of two isfinite/all passes (a NaN or ±inf makes the sum
        # non-finite; finite values large enough to overflow it are not joint values)
        if not math.isfinite(state.arm.sum() + state.base.sum()):
            raise InvalidValueError(f"state must be finite, got {state!r}")

    def _check_velocity(self, qdot: object) -> np.ndarray:
        v = np.asarray(qdot, dtype=float).reshape(-1)
        if v.size != self.nv:
            raise DimensionError(
                f"a velocity vector is [θ̇_1..θ̇_{self.n}, Ṡ, φ̇]: {self.nv} values, got {v.size}"
            )
        if not np.all(np.isfinite(v)):
            raise InvalidValueError(f"velocity must be finite, got {v.tolist()}")
        return v

    def to_configuration(self, state: State) -> np.ndarray:
        """Pinocchio configuration vector q (nq values) of a state."""
        self._check_state(state)
        q = np.empty(self.model.nq)
        q[0], q[1] = state.base[0], state.base[1]
        q[2], q[3] = math.cos(state.base[2]), math.sin(state.base[2])
        if self._continuous:
            q[self._arm_q_idx[self._revolute_mask]] = state.arm[self._revolute_mask]
            for i in self._continuous:
                iq = self._arm_q_idx[i]
                q[iq], q[iq + 1] = math.cos(state.arm[i]), math.sin(state.arm[i])
        else:
            q[self._arm_q_idx] = state.arm
        return q

    def state_from_configuration(self, q: Sequence[float] | np.ndarray) -> State:
        """State of a Pinocchio configuration vector (headings and continuous joints in
        (−π, π]).
        """
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.size != self.model.nq:
            raise DimensionError(f"configuration needs {self.model.nq} values, got {q.size}")
        arm = np.empty(self.n)
        for i, iq in enumerate(self._arm_q_idx):
            arm[i] = q[iq] if self._revolute_mask[i] else math.atan2(q[iq + 1], q[iq])
        return State(arm, [q[0], q[1], math.atan2(q[3], q[2])])

    def integrate(self, state: State, qdot: Sequence[float] | np.ndarray, dt: float) -> State:
        """Exact motion under a constant velocity vector for a duration.

        The arm joints move linearly; the platform follows the arc of a differential
        drive with constant (Ṡ, φ̇), through ``pinocchio.integrate`` of the planar joint
        with v = (Ṡ dt, 0, φ̇ dt) (SPEC section 2). The heading is not wrapped.

        Args:
            state: Start state.
            qdot: Velocity ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` [rad/s, m/s, rad/s].
            dt: Duration [s].
        """
        v = self._check_velocity(qdot)
        self._check_state(state)
        dt = float(dt)
        if not math.isfinite(dt):
            raise InvalidValueError(f"dt must be finite [s], got {dt}")
        x, y, phi = state.base
        dx, dy, dphi = arc_increment(v[-2] * dt, v[-1] * dt, phi)
        base = np.array([x + dx, y + dy, phi + dphi])
        return State(state.arm + v[: self.n] * dt, base)

    # -- kinematics ---------------------------------------------------------------------
    def forward(self, state: State) -> Kinematics:
        """Run forward kinematics and joint Jacobians once for a state.

        All frame placements and Jacobians of this state are read from the returned
        :class:`Kinematics`; it becomes stale (and raises) once ``forward`` runs again.
        """
        q = self.to_configuration(state)
        pin.computeJointJacobians(self.model, self.data, q)  # includes forward kinematics
        pin.updateFramePlacements(self.model, self.data)
        self._stamp += 1
        return Kinematics(self, state.copy(), q, self._stamp)

    def clone(self) -> MobileManipulator:
        """A copy sharing the model but with its own Pinocchio data.

        Use it to evaluate other states (e.g. finite differences) without making the
        :class:`Kinematics` of this robot stale.
        """
        other = copy.copy(self)
        other.data = self.model.createData()
        other._stamp = 0
        return other

    def velocity_to_pinocchio(self, qdot: Sequence[float] | np.ndarray) -> np.ndarray:
        """Pinocchio velocity (model.nv values) of ``[θ̇.., Ṡ, φ̇]`` with v_y = 0."""
        v = self._check_velocity(qdot)
        out = np.zeros(self.model.nv)
        out[self._v_cols] = v
        return out

    def select_columns(self, J_pin: np.ndarray) -> np.ndarray:
        """Columns ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` of a Jacobian over Pinocchio's velocity."""
        return J_pin[:, self._v_cols]

    def __repr__(self) -> str:
        return (
            f"MobileManipulator(name={self.name!r}, n={self.n}, ee_frame={self.ee_frame!r}, "
            f"platform_frame={self.platform_frame!r}, wheel_radius={self.drive.wheel_radius}, "
            f"wheel_separation={self.drive.wheel_separation})"
        )


class Kinematics:
    """Frame placements and Jacobians of one state, computed once by
    :meth:`MobileManipulator.forward`.

    Jacobians are over the velocity vector ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` and world-aligned
    (Pinocchio LOCAL_WORLD_ALIGNED): rows ``[v_x, v_y, v_z, ω_x, ω_y, ω_z]`` of the
    frame's origin in world coordinates.
    """

    def __init__(self, robot: MobileManipulator, state: State, q: np.ndarray, stamp: int):
        self.robot = robot
        self.state = state
        self.q = q
        self._stamp = stamp
        self._jacobians: dict[int, np.ndarray] = {}
        self._hessians: dict[int, np.ndarray] = {}
        self._hessians_ready = False

    def _fresh(self) -> None:
        if self._stamp != self.robot._stamp:
            raise StaleKinematicsError(
                "these kinematics belong to an earlier state: the robot's forward() ran "
                "since; call forward(state) again"
            )

    def placement(self, frame: str | int) -> pin.SE3:
        """World placement T_world_frame of a frame (a copy)."""
        self._fresh()
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        return pin.SE3(self.robot.data.oMf[fid])

    def jacobian(self, frame: str | int) -> np.ndarray:
        """World-aligned 6 × (n+2) Jacobian of a frame (cached, read-only)."""
        self._fresh()
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        J = self._jacobians.get(fid)
        if J is None:
            J_pin = pin.getFrameJacobian(
                self.robot.model, self.robot.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            J = self.robot.select_columns(J_pin)
            J.flags.writeable = False
            self._jacobians[fid] = J
        return J

    def jacobian_derivative(self, frame: str | int) -> np.ndarray:
        """Derivative of a frame's world-aligned Jacobian along each velocity direction.

        Returns:
            H, shape (6, n+2, n+2), with ``H[:, j, k]`` = ∂J[:, j]/∂q_k, the change of
            column j when the robot moves along velocity direction k (Pinocchio's frame
            kinematic Hessian, LOCAL_WORLD_ALIGNED; cached, read-only).
        """
        self._fresh()
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        H = self._hessians.get(fid)
        if H is None:
            model, data = self.robot.model, self.robot.data
            if not self._hessians_ready:
                pin.computeJointKinematicHessians(model, data, self.q)
                self._hessians_ready = True
            raw = pin.getFrameKinematicHessian(
                model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            # pin 4.1 hands the (6, nv, nv) tensor over with a column-major buffer
            full = raw.ravel().reshape((6, model.nv, model.nv), order="F")
            cols = self.robot._v_cols
            H = full[:, cols][:, :, cols]
            H.flags.writeable = False
            self._hessians[fid] = H
        return H

    @property
    def T_world_ee(self) -> pin.SE3:
        """End-effector placement in the world."""
        return self.placement(self.robot._ee_id)

    @property
    def T_world_platform(self) -> pin.SE3:
        """Platform frame P placement in the world."""
        return self.placement(self.robot._platform_id)

    @property
    def T_world_arm_base(self) -> pin.SE3:
        """Arm base frame A placement in the world."""
        return self.placement(self.robot._arm_base_id)

    @property
    def J_world_ee(self) -> np.ndarray:
        """J_GE (Eq. 3.38): 6 × (n+2) world-aligned end-effector Jacobian."""
        return self.jacobian(self.robot._ee_id)

    @property
    def J_world_platform_pos(self) -> np.ndarray:
        """3 × (n+2) Jacobian of the platform frame origin's world position."""
        return self.jacobian(self.robot._platform_id)[:3]

    def manipulability(self) -> float:
        """w = √det(J_GE J_GEᵀ) of the full end-effector Jacobian (Eq. 4.7)."""
        return manipulability(self.J_world_ee)
