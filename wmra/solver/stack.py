"""A stack of tasks: priority levels, damping, weighting, objective, limits, velocity basis."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from ..bases.track import TrackConstraint
from ..errors import InvalidValueError, choices
from ..limits import (
    JOINT_KINDS,
    JointAccelerationLimit,
    JointPositionLimit,
    JointSpeedLimit,
    Limit,
    ManipulabilityLimit,
    PlatformAccelerationLimit,
    PlatformSpeedLimit,
    TrackExtentLimit,
    WheelSpeedLimit,
    joint_caps,
    platform_accelerations,
    wheel_cap,
)
from ..limits.platform_acceleration import DEFAULT_LINEAR, DEFAULT_YAW
from ..limits.platform_speed import DEFAULT_YAW_RATE
from ..objectives.manipulability import ManipulabilityObjective
from ..robot import MobileManipulator, State
from ..tasks.task import Task
from ..weightings.joint_limits import JointLimitAvoidance
from .inverses import sr_damping

__all__ = ["BOUNDS", "KEYWORD_DEFAULTS", "Level", "SRDamping", "Stack", "default_limits"]

#: Values of ``Stack(bounds=...)``: saturation in the null space, or the dissertation's policy.
BOUNDS = ("sns", "seed")


@dataclass(frozen=True)
class SRDamping:
    """Adaptive singularity-robust damping of one level (Eq. 4.9), from the manipulability
    of that level's *projected* Jacobian Ĵ_k (SPEC section 5, stability note).

    Args:
        k0: Damping factor at the singularity.
        w0: Manipulability below which damping starts.
    """

    k0: float = 0.1
    w0: float = 0.01

    def __post_init__(self) -> None:
        for name in ("k0", "w0"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise InvalidValueError(f"SRDamping.{name} must be finite and >= 0, got {v}")

    def factor(self, w: float) -> float:
        """k_SR for manipulability w (:func:`wmra.solver.sr_damping`)."""
        return sr_damping(w, self.k0, self.w0)


class Level:
    """One priority level: tasks stacked row-wise, solved together.

    A level may also carry limits (inequalities at that priority): under
    ``bounds="sns"`` they bind this level, the levels below it and the gradient term, but
    not the levels above, and where those left a row outside its bounds the row's bound
    is eased to where they left it (lower levels never take it further out). The stack's
    own ``limits`` bind every level. E.g. an arm-manipulability floor on the second level
    keeps that level from pinning the arm stretched while the first (the end-effector)
    may still use the arm's whole range when its path needs it.

    Args:
        tasks: The level's tasks (one or several).
        damping: :class:`SRDamping`, a constant factor k ≥ 0, or ``None`` (exact
            pseudo-inverse).
        name: Report label (default the task names).
        limits: Limits from this level on (:mod:`wmra.limits`; not the joint kinds, which
            bind every level).
    """

    def __init__(
        self,
        tasks: Task | Sequence[Task],
        damping: SRDamping | float | None = None,
        name: str | None = None,
        limits: Sequence[Limit] = (),
    ) -> None:
        tasks = [tasks] if isinstance(tasks, Task) else list(tasks)
        if not tasks or not all(isinstance(t, Task) for t in tasks):
            raise InvalidValueError(f"a Level needs one or more Task objects, got {tasks!r}")
        if damping is not None and not isinstance(damping, SRDamping):
            damping = float(damping)
            if not math.isfinite(damping) or damping < 0:
                raise InvalidValueError(f"level damping must be finite and >= 0, got {damping}")
        limits = tuple(limits)
        bad = [lim for lim in limits if not isinstance(lim, Limit) or isinstance(lim, JOINT_KINDS)]
        if bad:
            raise InvalidValueError(
                f"a level's limits must be wmra.limits.Limit objects other than the joint "
                f"kinds (joint speed, position, acceleration: they bind every level), got {bad!r}"
            )
        self.tasks = tuple(tasks)
        self.damping = damping
        self.name = name or "+".join(t.name for t in tasks)
        self.limits: tuple[Limit, ...] = limits

    @property
    def dim(self) -> int:
        """Number of rows."""
        return sum(t.dim for t in self.tasks)

    def damping_factor(self, w: float) -> float:
        """Damping k for a projected Jacobian of manipulability w."""
        if self.damping is None:
            return 0.0
        if isinstance(self.damping, SRDamping):
            return self.damping.factor(w)
        return self.damping

    def __repr__(self) -> str:
        extra = f", limits={list(self.limits)!r}" if self.limits else ""
        return f"Level({self.name!r}, dim={self.dim}, damping={self.damping!r}{extra})"


#: The limit keywords of :class:`Stack` and their defaults (under ``bounds="sns"``; the
#: seed policy leaves the acceleration bounds out): ``default_limits(**KEYWORD_DEFAULTS)``
#: is the limits a ``Stack(bounds="sns")`` gets (with ``basis=`` its track's extent too).
KEYWORD_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {
        "max_joint_speed": "urdf",
        "max_wheel_speed": "urdf",
        "position_limits": True,
        "max_joint_acceleration": "default",
        "max_platform_acceleration": (DEFAULT_LINEAR, DEFAULT_YAW),
        "max_platform_speed": (math.inf, DEFAULT_YAW_RATE),
    }
)


def default_limits(
    max_joint_speed: float | Sequence[float] | str | None = "urdf",
    max_wheel_speed: float | str | None = "urdf",
    position_limits: bool = True,
    max_joint_acceleration: float | Sequence[float] | str | None = None,
    max_platform_acceleration: tuple[float, float] | None = None,
    basis: TrackConstraint | None = None,
    max_platform_speed: tuple[float, float] | None = None,
) -> tuple[Limit, ...]:
    """The limits a :class:`Stack` gets from its keywords (None: that limit left out).

    With a track ``basis`` and ``position_limits`` also the track's extent
    (:class:`~wmra.limits.TrackExtentLimit`, braking at the platform's linear
    acceleration bound; within one period without one).
    """
    out: list[Limit] = []
    if max_joint_speed is not None:
        out.append(JointSpeedLimit(max_joint_speed))
    if position_limits:
        out.append(JointPositionLimit())
    if max_joint_acceleration is not None:
        out.append(JointAccelerationLimit(max_joint_acceleration))
    if max_wheel_speed is not None:
        out.append(WheelSpeedLimit(max_wheel_speed))
    if max_platform_acceleration is not None:
        out.append(PlatformAccelerationLimit(*max_platform_acceleration))
    if max_platform_speed is not None:
        out.append(PlatformSpeedLimit(*max_platform_speed))
    if basis is not None and position_limits:
        linear = math.inf if max_platform_acceleration is None else max_platform_acceleration[0]
        out.append(TrackExtentLimit(basis, linear))
    return tuple(out)


class Stack:
    """Tasks in strict priority order plus what shapes the solution.

    The solution follows Eq. 4.25 generalised to any number of levels (recursive
    null-space projection); ``terms`` keeps only the first k terms — the levels in order,
    then the gradient-projection term — so ``terms=1`` is the dissertation's first
    instance, 2 the first two terms and ``None`` all.

    Args:
        levels: Levels in priority order (a Task or a list of Tasks is made a Level).
        objective: Gradient-projection objective (Eq. 6.6), applied in the remaining
            null space (:mod:`wmra.objectives`).
        weighting: Weighted-least-norm joint weights, e.g. the joint-limit avoidance of
            Eq. 4.21-4.24 (:mod:`wmra.weightings`).
        basis: Velocity basis, e.g. a :class:`~wmra.bases.TrackConstraint` (the solver
            then works in [θ̇.., Ṡ]).
        terms: Keep only the first k terms (None: all).
        limits: Bounds lo ≤ A q̇ ≤ hi (:mod:`wmra.limits`) on every level (a level's own
            ``limits`` join them from that level on: :attr:`limits` holds both), met by
            the lowest-priority terms giving way first. Default: built from the three
            keywords below.
        max_joint_speed: Without ``limits``: arm speed caps [rad/s], a number, n numbers,
            ``"urdf"`` (the robot's velocity limits) or ``None`` (no cap).
        max_wheel_speed: Without ``limits``: wheel speed cap [rad/s], a number,
            ``"urdf"`` or ``None``.
        position_limits: Without ``limits``: when the solve is given dt, bound each arm
            rate so the joint stays inside its position limits over the period (braking
            at the acceleration bound when there is one); under ``bounds="sns"`` with a
            track ``basis``, the platform's rate along the track likewise, so that it
            stays between the track's ends (:class:`~wmra.limits.TrackExtentLimit`).
        max_joint_acceleration: Without ``limits`` and under ``bounds="sns"``: arm
            acceleration bounds [rad/s²], ``"default"``
            (:class:`~wmra.limits.JointAccelerationLimit`), a number, n numbers or None.
        max_platform_acceleration: Without ``limits`` and under ``bounds="sns"``:
            (linear [m/s²], yaw [rad/s²]) bounds of the platform, or None.
        max_platform_speed: Without ``limits`` and under ``bounds="sns"``: (forward
            [m/s], yaw [rad/s]) caps of the platform
            (:class:`~wmra.limits.PlatformSpeedLimit`; inf: none), or None. The default
            caps the yaw rate at 1 rad/s, a seated person's comfort; the wheels' cap
            bounds the forward speed.
        bounds: How the limits are met: ``"sns"`` (saturation in the null space,
            :mod:`wmra.solver.sns`: per level the bounded joints are saturated and the
            rest re-solved; the level's task is scaled only when no joint set can do it)
            or ``"seed"`` (the dissertation's: the lowest-priority terms give way first,
            and level 1 alone over a bound is scaled uniformly).
        tolerance: A level counts as met when its residual ‖ṙ − J q̇‖ ≤ tolerance ·
            (1 + ‖ṙ‖).
        joint_limits: Deprecated name of ``weighting``.
        second_order: Feed the previous step's second-order error of the tool's position
            forward: the position rows of each end-effector task on the robot's
            end-effector ask for δ/dt less, δ = x − x̂ the gap between where the tool is
            and where the previous step's first-order model put it (the solve's
            ``predicted``, the previous report's ``predicted_ee``;
            :func:`wmra.tasks.end_effector.tool_gap`). Under acceleration bounds q̇
            changes little between periods, so this step's second-order error is close
            to the last one's.
    """

    def __init__(
        self,
        levels: Sequence[Level | Task | Sequence[Task]],
        *,
        objective: ManipulabilityObjective | None = None,
        weighting: JointLimitAvoidance | None = None,
        basis: TrackConstraint | None = None,
        terms: int | None = None,
        limits: Sequence[Limit] | None = None,
        max_joint_speed: float | Sequence[float] | str | None = "urdf",
        max_wheel_speed: float | str | None = "urdf",
        tolerance: float = 1e-6,
        position_limits: bool = True,
        joint_limits: JointLimitAvoidance | None = None,
        bounds: str = "seed",
        max_joint_acceleration: float | Sequence[float] | str | None = "default",
        max_platform_acceleration: tuple[float, float] | None = (DEFAULT_LINEAR, DEFAULT_YAW),
        max_platform_speed: tuple[float, float] | None = (math.inf, DEFAULT_YAW_RATE),
        second_order: bool = False,
    ) -> None:
        if not isinstance(second_order, bool | np.bool_):
            raise InvalidValueError(f"second_order must be True or False, got {second_order!r}")
        self.second_order = bool(second_order)
        if bounds not in BOUNDS:
            raise InvalidValueError(f"unknown bounds {bounds!r}; valid choices: {choices(BOUNDS)}")
        self.bounds = bounds
        self.levels = tuple(lv if isinstance(lv, Level) else Level(lv) for lv in levels)
        if not self.levels:
            raise InvalidValueError("a Stack needs at least one level")
        n_terms = len(self.levels) + (objective is not None)
        if terms is not None and not (isinstance(terms, int) and 1 <= terms <= n_terms):
            raise InvalidValueError(
                f"terms must be an integer in 1..{n_terms} or None, got {terms!r}"
            )
        if joint_limits is not None:
            if weighting is not None:
                raise InvalidValueError("give weighting= (joint_limits= is its old name), not both")
            warnings.warn(
                "Stack(joint_limits=...) is now Stack(weighting=...)", DeprecationWarning, 2
            )
            weighting = joint_limits
        for name, value in (("objective", objective), ("weighting", weighting)):
            expected = ManipulabilityObjective if name == "objective" else JointLimitAvoidance
            if value is not None and not isinstance(value, expected):
                raise InvalidValueError(f"{name} must be a {expected.__name__}, got {value!r}")
        if basis is not None and not isinstance(basis, TrackConstraint):
            raise InvalidValueError(f"basis must be a TrackConstraint, got {basis!r}")
        keywords = {
            "max_joint_speed": max_joint_speed,
            "max_wheel_speed": max_wheel_speed,
            "position_limits": position_limits,
            "max_joint_acceleration": max_joint_acceleration,
            "max_platform_acceleration": max_platform_acceleration,
            "max_platform_speed": max_platform_speed,
        }
        if limits is None:
            sns = bounds == "sns"  # the seed policy has no acceleration bounds
            limits = default_limits(
                max_joint_speed,
                max_wheel_speed,
                bool(position_limits),
                max_joint_acceleration if sns else None,
                max_platform_acceleration if sns else None,
                basis if sns else None,  # the seed policy as the dissertation has it
                max_platform_speed if sns else None,
            )
        else:
            changed = [k for k, v in keywords.items() if v != KEYWORD_DEFAULTS[k]]
            if changed:
                raise InvalidValueError(
                    f"give limits= or {', '.join(changed)}=, not both (limits replaces them)"
                )
            limits = tuple(limits)
            bad = [lim for lim in limits if not isinstance(lim, Limit)]
            if bad:
                raise InvalidValueError(f"limits must be wmra.limits.Limit objects, got {bad!r}")
            accel = (JointAccelerationLimit, PlatformAccelerationLimit, ManipulabilityLimit)
            if bounds == "seed" and any(isinstance(lim, accel) for lim in limits):
                raise InvalidValueError(
                    "acceleration and manipulability limits need bounds='sns' (the seed "
                    "policy assumes that q̇ = 0 meets every bound); valid choices: "
                    "bounds='sns', or none of those limits"
                )
        self.objective = objective
        self.weighting = weighting
        self.basis = basis
        self.terms = terms
        level_limits = [(lim, k) for k, lv in enumerate(self.levels) for lim in lv.limits]
        ids = {id(lim) for lim, _ in level_limits}
        if len(ids) != len(level_limits) or any(id(lim) in ids for lim in limits):
            raise InvalidValueError(
                "a limit object may be given once: to the stack or to one level"
            )
        if bounds == "seed" and level_limits:
            raise InvalidValueError(
                "a level's limits need bounds='sns' (the seed policy scales every level "
                "alike); valid choices: bounds='sns', or the limits on the stack"
            )
        self.limits: tuple[Limit, ...] = tuple(limits) + tuple(lim for lim, _ in level_limits)
        self.tolerance = float(tolerance)

    def first_level(self, limit: Limit) -> int:
        """The index of the first active level ``limit`` binds: 0 for the stack's own
        limits, its level's index for a level's (the number of active levels when ``terms``
        cuts that level off: then it binds the gradient term only).
        """
        # by identity, searched each time (a table keyed by id would not carry over to a
        # copy of the stack)
        k = next((k for k, lv in enumerate(self.levels) if any(x is limit for x in lv.limits)), 0)
        return min(k, len(self.active_levels))

    @property
    def joint_limits(self) -> JointLimitAvoidance | None:
        """Deprecated name of :attr:`weighting`."""
        return self.weighting

    @property
    def active_levels(self) -> tuple[Level, ...]:
        """The levels kept by ``terms``."""
        return self.levels if self.terms is None else self.levels[: self.terms]

    @property
    def uses_objective(self) -> bool:
        """Whether the gradient-projection term is kept."""
        return self.objective is not None and (self.terms is None or self.terms > len(self.levels))

    @property
    def tasks(self) -> tuple[Task, ...]:
        """All tasks of all levels, in priority order."""
        return tuple(t for lv in self.levels for t in lv.tasks)

    @property
    def give_way_inertia(self) -> float:
        """The weight μ of the platform's change of speed in level 1's give-way
        (:class:`TrackConstraint`'s ``give_way_inertia``) where it acts: under
        ``bounds="sns"`` on a track, with the platform's forward acceleration bounded;
        else 0. One home for both paths (the general solve and the kernel's plan).
        """
        if self.bounds != "sns" or not isinstance(self.basis, TrackConstraint):
            return 0.0
        if not math.isfinite(platform_accelerations(self.limits)[0]):
            return 0.0
        return self.basis.give_way_inertia

    def joint_caps(self, robot: MobileManipulator) -> np.ndarray:
        """Arm speed caps [rad/s] of all :class:`JointSpeedLimit` limits (inf where none)."""
        return joint_caps(self.limits, robot)

    def wheel_cap(self, robot: MobileManipulator) -> float:
        """Wheel speed cap [rad/s] of all :class:`WheelSpeedLimit` limits (inf if none)."""
        return wheel_cap(self.limits, robot)

    def integrate(
        self, robot: MobileManipulator, state: State, qdot: np.ndarray, dt: float
    ) -> State:
        """Advance the state by a solved velocity (on the track when there is one)."""
        if self.basis is not None:
            return self.basis.integrate(robot, state, qdot, dt)
        return robot.integrate(state, qdot, dt)

    def __repr__(self) -> str:
        return (
            f"Stack(levels={[lv.name for lv in self.levels]}, objective={self.objective!r}, "
            f"weighting={self.weighting!r}, basis={self.basis!r}, terms={self.terms}, "
            f"limits={list(self.limits)!r}, bounds={self.bounds!r})"
        )
