"""A scenario as data: robot, initial state, trajectories, stack, gains and variant."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..bases.track import CURVATURES, GIVE_WAY_INERTIA
from ..errors import InvalidValueError, choices
from ..limits.joint_acceleration import DEFAULT_RAMP
from ..limits.platform_speed import DEFAULT_YAW_RATE
from ..solver.stack import BOUNDS
from ..trajectories.segments import Arc, Line

__all__ = [
    "CONTROLS",
    "PRIORITIES",
    "TRANSLATIONS",
    "Gains",
    "Scenario",
    "SegmentSpec",
    "SineSpec",
]

CONTROLS = ("spherical", "track")
PRIORITIES = ("ee-first", "platform-first")
TRANSLATIONS = ("predefined", "ln", "mm")


@dataclass(frozen=True)
class SineSpec:
    """A sinusoidal curve y = d + a sin(π x / f) (and z likewise) starting at x0.

    For the end-effector, d and x0 are its start position (forward kinematics of the
    initial configuration); for the platform track, d = 0 and x0 = 0 (its start).

    Args:
        length: Travel in x [m].
        y: (a, f) of y [m], or None for a constant y.
        z: (a, f) of z [m], or None for a constant z (end-effector only).
    """

    length: float
    y: tuple[float, float] | None = None
    z: tuple[float, float] | None = None


@dataclass(frozen=True)
class SegmentSpec:
    """Lines and arcs chained from the start point, initially heading along +x.

    Args:
        segments: :class:`~wmra.trajectories.Line` / :class:`~wmra.trajectories.Arc`.
    """

    segments: tuple[Line | Arc, ...]


@dataclass(frozen=True)
class Gains:
    """Gains and damping of a run (the dissertation omits most of them; ours are stated).

    Args:
        task: Feedback gain of every task [1/s]; None means 1/dt (the whole error to the
            next waypoint is corrected in one period, Eq. 9.4).
        k0: SR damping at the singularity (Eq. 4.9), every level.
        w0: Manipulability threshold of the SR damping, level 1.
        w0_lower: Threshold of the SR damping of the lower levels (from the manipulability
            of their *projected* Jacobians, SPEC section 5).
        gpm: Gradient-projection gain k of H = k ∇w (Eq. 6.8) [1/s per unit of ∇w].
        measure: Manipulability maximised by the gradient term: "arm", "ee" or "stack".
        lookahead: Platform-first: path-following lookahead of the platform task [m]
            (None: the bearing to the next waypoint).
        catch_up: The braking-aware cap on the tasks that drive the platform (the
            spherical and the platform task; :attr:`wmra.tasks.Task.catch_up`): the
            acceleration [m/s² on length rows, rad/s² on angle rows] a row that has
            fallen behind is brought back at, each row's speed at each step how fast that
            step moves its targets; None: no cap; ``"auto"``: 0.02 (a fiftieth of the
            platform's 1.0 m/s² bound) when accelerations are bounded, else None.
    """

    task: float | None = None
    k0: float = 0.1
    w0: float = 0.01
    w0_lower: float = 0.1
    gpm: float = 1.0
    measure: str = "ee"
    lookahead: float | None = 0.2
    catch_up: float | str | None = "auto"


#: the catch-up acceleration of ``Gains.catch_up="auto"`` under bounded accelerations: a
#: lagging platform task takes little of the platform's 1.0 m/s² from the end-effector
#: above it. Chosen on bench.robustness's spherical starts (seed 16: within 1 mm 471 →
#: 507 of 600 runs against 0.25) and confirmed on other starts (seed 17: 448 → 497)
AUTO_CATCH_UP = 0.02


@dataclass(frozen=True)
class Scenario:
    """One experiment of SPEC section 8, fed to :func:`wmra.scenarios.run`.

    Args:
        name: Scenario name.
        robot: Robot name (:func:`wmra.models.robot_names`).
        title: One-line description.
        chapter: Where the dissertation reports it.
        arm_deg: Initial arm joint positions [deg], or [mm] for a prismatic joint
            (converted at the edge, :meth:`MobileManipulator.arm_from_edge_units`).
        ee: End-effector path (starts at the initial end-effector position).
        track: Platform path / track (starts at the platform's initial position).
        platform_xy: Initial platform position [m]; its heading is the track tangent.
        step: Path step per control step [m] (the dissertation's 5 mm).
        dt: Control period [s].
        control: "spherical" (D, α, β) or "track" (free translation along a track).
        priority: Spherical control: "ee-first" or "platform-first".
        terms: Spherical control: keep the first 1, 2 or all (None) terms of Eq. 5.10.
        translation: Track control: "predefined", "ln" or "mm".
        ee_turn: ((ax, ay, az), angle [rad]): turn the end-effector orientation about a
            world axis by ``angle`` in proportion to the path progress; None holds the
            initial orientation (the dissertation's experiments).
        ee_rows: End-effector task rows ("x", "y", "z", "wx", "wy", "wz").
        spherical: Spherical components of the D/α/β task.
        planar: The D/α task measured in the horizontal plane (the PMM).
        d_max: Stretch limit on the desired D [m] (None: no cap).
        reach: (L_max, l_A) [m]: also cap D at the reach bound D_max(α) of Eq. 5.17
            (:func:`wmra.tasks.reach_limit`), so the desired D never needs a fully
            stretched (singular) arm; or (L_max, (a_x, a_y, a_z)) [m]: the sphere of
            radius L_max about the shoulder a in the platform frame
            (:func:`wmra.tasks.reach_sphere`); None: the constant cap only.
        joint_limits: "urdf", "pick-place" (§9.6.2's limits) and whether to avoid them.
        avoid_limits: Weighted-least-norm joint-limit avoidance on.
        bounds: How the joint and wheel limits are met (``Stack(bounds=...)``): "sns"
            (saturation in the null space) or "seed" (the dissertation's policy).
        accelerations: Under "sns", also bound the joint and platform accelerations
            (:class:`~wmra.limits.JointAccelerationLimit`,
            :class:`~wmra.limits.PlatformAccelerationLimit` with their defaults).
        platform_yaw_rate: Under "sns", the platform's yaw rate cap [rad/s]
            (:class:`~wmra.limits.PlatformSpeedLimit`, default 1.0: a seated person's
            comfort, whether or not ``accelerations`` are bounded); None: none.
        ramp: Speed ramp of the sampled trajectories [s]: the desired speed rises from
            rest over this time at the start and falls back to rest at the end
            (:func:`wmra.trajectories.ramp_parameters`, rounded to whole periods);
            0: equal steps throughout, the dissertation's sampling (a velocity step at
            both ends); ``"auto"``: :data:`wmra.limits.DEFAULT_RAMP` (0.5 s, the time the
            default joint acceleration bound takes to reach any joint's speed limit)
            when accelerations are bounded, else 0.
        manipulability_floor: Under "sns": keep the arm's manipulability (the log's
            ``manip_arm``, rows ``ee_rows``) above this floor as a bound
            (:class:`~wmra.limits.ManipulabilityLimit`); None: no floor. Both paths
            run it. On a track it binds every level (there is one).
        manipulability_floor_level: On a spherical stack, the level the floor binds from
            (``Level(limits=...)``): 1 (default), the second level and the gradient, so
            the first level may take the arm below the floor where its path needs it
            while the lower ones may not pin it there; 0, every level.
        track_curvature: How the track basis reads the curvature
            (:class:`~wmra.bases.TrackConstraint`): "point" (κ(s), Eq. 6.1, the
            dissertation's), "period" (the mean over the step's own travel) or
            "auto": "period" under "sns", "point" under "seed".
        second_order: Feed the tool's second-order error of the previous step forward
            (``Stack(second_order=True)``; both paths, not the hardware loop): True,
            False or "auto" (True under "sns", False under "seed").
        track_travel_solves: Under "period", the most solves of a step's travel search
            (``TrackConstraint(travel_solves=...)``; 1: the previous speed's travel
            only, no search).
        track_give_way_inertia: The weight of the platform's change of speed in level
            1's give-way on the track (``TrackConstraint(give_way_inertia=...)``, acting
            under "sns" with the acceleration bounds; 0: off).
        gains: :class:`Gains`.
        platform_timing: "x" (the platform advances by the end-effector's x step) or
            "uniform" (equal arc-length steps over the whole track).
        variants: Variant name → overrides of these fields.
        default_variant: The variant run when none is named.
        claims: What the dissertation reports, for the results table.
    """

    name: str
    robot: str
    title: str
    chapter: str
    arm_deg: tuple[float, ...]
    ee: SineSpec | SegmentSpec
    track: SineSpec | SegmentSpec
    platform_xy: tuple[float, float] = (0.0, 0.0)
    step: float = 0.005
    dt: float = 0.05
    control: str = "spherical"
    priority: str = "ee-first"
    terms: int | None = None
    translation: str = "mm"
    ee_turn: tuple[tuple[float, float, float], float] | None = None
    ee_rows: tuple[str, ...] = ("x", "y", "z", "wx", "wy", "wz")
    spherical: tuple[str, ...] = ("D", "alpha")
    planar: bool = False
    d_max: float | None = None
    reach: tuple[float, float] | tuple[float, tuple[float, float, float]] | None = None
    joint_limits: str = "urdf"
    avoid_limits: bool = True
    bounds: str = "sns"
    accelerations: bool = True
    platform_yaw_rate: float | None = DEFAULT_YAW_RATE
    ramp: float | str = "auto"
    manipulability_floor: float | None = None
    manipulability_floor_level: int = 1
    track_curvature: str = "auto"
    track_travel_solves: int = 8
    track_give_way_inertia: float = GIVE_WAY_INERTIA
    second_order: bool | str = "auto"
    gains: Gains = field(default_factory=Gains)
    platform_timing: str = "x"
    variants: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    default_variant: str | None = None
    claims: str = ""
    variant: str | None = None

    def __post_init__(self) -> None:
        for name, value, valid in (
            ("control", self.control, CONTROLS),
            ("priority", self.priority, PRIORITIES),
            ("translation", self.translation, TRANSLATIONS),
            ("joint_limits", self.joint_limits, ("urdf", "pick-place")),
            ("platform_timing", self.platform_timing, ("x", "uniform")),
            ("bounds", self.bounds, BOUNDS),
            ("track_curvature", self.track_curvature, ("auto", *CURVATURES)),
        ):
            if value not in valid:
                raise InvalidValueError(
                    f"scenario {self.name!r}: unknown {name} {value!r}; valid choices: "
                    f"{choices(valid)}"
                )
        if not (isinstance(self.second_order, bool) or self.second_order == "auto"):
            raise InvalidValueError(
                f"scenario {self.name!r}: second_order must be True, False or 'auto', got "
                f"{self.second_order!r}"
            )
        tts = self.track_travel_solves
        if isinstance(tts, bool) or not isinstance(tts, int) or tts < 1:
            raise InvalidValueError(
                f"scenario {self.name!r}: track_travel_solves must be an integer >= 1 "
                f"(1: no travel search), got {tts!r}"
            )
        mu = self.track_give_way_inertia
        if isinstance(mu, bool) or not isinstance(mu, int | float) or not (0 <= mu < math.inf):
            raise InvalidValueError(
                f"scenario {self.name!r}: track_give_way_inertia must be a finite number >= 0 "
                f"(0: off), got {mu!r}"
            )
        if self.ramp != "auto" and not (
            isinstance(self.ramp, (int, float))
            and not isinstance(self.ramp, bool)
            and math.isfinite(self.ramp)
            and self.ramp >= 0
        ):
            raise InvalidValueError(
                f"scenario {self.name!r}: ramp must be 'auto' or a time >= 0 [s], got {self.ramp!r}"
            )
        cu = self.gains.catch_up
        if cu not in ("auto", None) and not (
            isinstance(cu, (int, float)) and not isinstance(cu, bool) and math.isfinite(cu)
            and cu > 0
        ):  # fmt: skip
            raise InvalidValueError(
                f"scenario {self.name!r}: gains.catch_up must be 'auto', None or > 0, got {cu!r}"
            )
        yaw = self.platform_yaw_rate
        if yaw is not None and not (
            isinstance(yaw, (int, float)) and not isinstance(yaw, bool) and yaw > 0
        ):
            raise InvalidValueError(
                f"scenario {self.name!r}: platform_yaw_rate must be None or > 0 [rad/s], "
                f"got {yaw!r}"
            )
        floor = self.manipulability_floor
        if floor is not None and not (
            isinstance(floor, (int, float)) and math.isfinite(floor) and floor > 0
        ):
            raise InvalidValueError(
                f"scenario {self.name!r}: manipulability_floor must be None or > 0, got {floor!r}"
            )
        if self.manipulability_floor_level not in (0, 1):
            raise InvalidValueError(
                f"scenario {self.name!r}: manipulability_floor_level must be 0 (every level) "
                f"or 1 (from the second level on), got {self.manipulability_floor_level!r}"
            )
        if self.terms not in (1, 2, None):
            raise InvalidValueError(f"scenario {self.name!r}: terms must be 1, 2 or None")
        for name in ("step", "dt"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidValueError(f"scenario {self.name!r}: {name} must be > 0, got {v!r}")

    @property
    def accelerations_bounded(self) -> bool:
        """Whether the run's accelerations are bounded (``"sns"`` with ``accelerations``):
        what the ``"auto"`` ramp and catch-up follow.
        """
        return self.bounds == "sns" and self.accelerations

    @property
    def catch_up(self) -> float | None:
        """The catch-up acceleration the platform-driving tasks get (``Gains.catch_up``
        resolved), or None.
        """
        value = self.gains.catch_up
        if value == "auto":
            return AUTO_CATCH_UP if self.accelerations_bounded else None
        return None if value is None else float(value)

    @property
    def curvature(self) -> str:
        """The track basis's curvature (``track_curvature`` resolved): "point" or
        "period".
        """
        if self.track_curvature == "auto":
            return "period" if self.bounds == "sns" else "point"
        return self.track_curvature

    @property
    def feeds_second_order(self) -> bool:
        """Whether the stack feeds the tool's second-order error forward
        (``second_order`` resolved).
        """
        if self.second_order == "auto":
            return self.bounds == "sns"
        return bool(self.second_order)

    @property
    def ramp_steps(self) -> int:
        """Periods of the speed ramp at each end of the trajectories (see ``ramp``)."""
        if self.ramp == "auto":
            seconds = DEFAULT_RAMP if self.accelerations_bounded else 0.0
        else:
            seconds = float(self.ramp)
        return round(seconds / self.dt)

    @property
    def variant_names(self) -> tuple[str, ...]:
        """The scenario's variants."""
        return tuple(self.variants)

    def with_variant(self, variant: str | None = None, **overrides: Any) -> Scenario:
        """The configuration of one variant (default: ``default_variant``), plus overrides.

        On a configuration that already is a variant's, ``variant=None`` keeps it.

        Raises:
            InvalidValueError: Unknown variant or field.
        """
        if variant is None and self.variant is not None:
            variant = None  # already a variant's configuration: only the overrides apply
            keep = self.variant
        else:
            variant = variant or self.default_variant
            keep = variant
        changes: dict[str, Any] = {}
        if variant is not None:
            if variant not in self.variants:
                raise InvalidValueError(
                    f"scenario {self.name!r} has no variant {variant!r}; valid choices: "
                    f"{choices(self.variants)}"
                )
            changes.update(self.variants[variant])
        changes.update(overrides)
        fields = {f.name for f in dataclasses.fields(self)}
        bad = sorted(set(changes) - fields)
        if bad:
            raise InvalidValueError(
                f"scenario {self.name!r}: unknown fields {bad}; valid choices: "
                f"{choices(sorted(fields))}"
            )
        if isinstance(changes.get("gains"), Mapping):
            changes["gains"] = dataclasses.replace(self.gains, **changes["gains"])
        return dataclasses.replace(self, variant=keep, **changes)

    def describe(self) -> dict[str, Any]:
        """A JSON-friendly summary of the configuration (for logs and metrics)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name in ("variants", "claims"):
                continue
            out[f.name] = _plain(getattr(self, f.name))
        return out


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        d = {"type": type(value).__name__}
        d.update({f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)})
        return d
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    return value
