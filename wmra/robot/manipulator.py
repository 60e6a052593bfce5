"""The mobile manipulator: an n-joint arm on a differential-drive platform, on Pinocchio.

:class:`MobileManipulator` holds the reduced Pinocchio model (the planar root joint and
the n arm joints), the drive geometry, the arm's position [rad or m] and speed
[rad/s or m/s] limits, and the map between the velocity vector
q̇ = [θ̇_1 … θ̇_n, Ṡ, φ̇] and Pinocchio's configuration and velocity. ``forward`` returns
the :class:`~wmra.robot.Kinematics` of one state.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..base import DiffDrive, arc_increment
from ..errors import (
    DimensionError,
    FrameError,
    InvalidValueError,
    JointError,
    ModelError,
    choices,
)
from .description import (
    ROOT_JOINT_NAME,
    _checked_joints,
    _drive_from_urdf,
    _joint_kind,
    _lock_joints,
    edge_factors,
    edge_unit,
    load_description,
)
from .kinematics import Kinematics
from .state import State

__all__ = ["MobileManipulator"]

logger = logging.getLogger(__name__)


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
        locked = _checked_joints(full, arm_joints, locked_joints, path.name)
        drive = _drive_from_urdf(
            full,
            xml,
            wheel_radius=wheel_radius,
            wheel_separation=wheel_separation,
            wheel_joints=wheel_joints,
            counts_per_rev=counts_per_rev,
        )
        model = _lock_joints(full, arm_joints, locked)
        robot = cls(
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
        pairs = zip(robot.arm_joints, robot.velocity_limit, strict=True)
        uncapped = [j for j, v in pairs if not math.isfinite(v)]
        if uncapped:  # "urdf" caps and the default acceleration bounds (v / ramp) follow
            logger.warning(
                "%s: no velocity limit in the URDF for %s (0 or none): their speed and "
                "acceleration are unbounded unless the stack's limits give numbers "
                "(JointSpeedLimit, JointAccelerationLimit)",
                path.name,
                ", ".join(uncapped),
            )
        return robot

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

    @property
    def edge_units(self) -> tuple[str, ...]:
        """Each arm joint's unit at the edges (scenario files, the command line, plots):
        ``"deg"`` for a revolute or continuous joint, ``"mm"`` for a prismatic one.
        """
        return tuple(edge_unit(k) for k in self._kinds)

    def arm_from_edge_units(self, values: Sequence[float] | np.ndarray) -> np.ndarray:
        """Arm positions given at the edges, [deg] (or [mm] for a prismatic joint, see
        :attr:`edge_units`), in SI: [rad] (or [m]).

        Raises:
            DimensionError: Not one finite value per arm joint.
        """
        v = np.asarray(values, dtype=float)
        if v.shape != (self.n,) or not np.all(np.isfinite(v)):
            raise DimensionError(
                f"arm positions need {self.n} finite values, one per joint "
                f"({self._edge_names()}), got {np.asarray(values).tolist()!r}"
            )
        return v * edge_factors(self._kinds, to_si=True)

    def arm_to_edge_units(self, arm: Sequence[float] | np.ndarray) -> np.ndarray:
        """Arm positions [rad] (or [m]) in the edges' units, [deg] (or [mm]); the inverse
        of :meth:`arm_from_edge_units` (also for an array of rows, one joint per column).
        """
        return np.asarray(arm, dtype=float) * edge_factors(self._kinds, to_si=False)

    def _edge_names(self) -> str:
        pairs = zip(self.arm_joints, self.edge_units, strict=True)
        return ", ".join(f"{j} [{u}]" for j, u in pairs)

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
