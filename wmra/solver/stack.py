"""A stack of tasks: priority levels, damping, weights, objective, caps, velocity basis."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from ..tasks.joint_limits import JointLimitAvoidance
from ..tasks.manipulability import ManipulabilityObjective
from ..tasks.task import Task
from ..tasks.track import TrackConstraint
from .inverses import sr_damping

__all__ = ["Level", "SRDamping", "Stack"]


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

    Args:
        tasks: The level's tasks (one or several).
        damping: :class:`SRDamping`, a constant factor k ≥ 0, or ``None`` (exact
            pseudo-inverse).
        name: Report label (default the task names).
    """

    def __init__(
        self,
        tasks: Task | Sequence[Task],
        damping: SRDamping | float | None = None,
        name: str | None = None,
    ) -> None:
        tasks = [tasks] if isinstance(tasks, Task) else list(tasks)
        if not tasks or not all(isinstance(t, Task) for t in tasks):
            raise InvalidValueError(f"a Level needs one or more Task objects, got {tasks!r}")
        if damping is not None and not isinstance(damping, SRDamping):
            damping = float(damping)
            if not math.isfinite(damping) or damping < 0:
                raise InvalidValueError(f"level damping must be finite and >= 0, got {damping}")
        self.tasks = tuple(tasks)
        self.damping = damping
        self.name = name or "+".join(t.name for t in tasks)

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
        return f"Level({self.name!r}, dim={self.dim}, damping={self.damping!r})"


class Stack:
    """Tasks in strict priority order plus what shapes the solution.

    The solution follows Eq. 4.25 generalised to any number of levels (recursive
    null-space projection); ``terms`` keeps only the first k terms — the levels in order,
    then the gradient-projection term — so ``terms=1`` is the dissertation's first
    instance, 2 the first two terms and ``None`` all.

    Args:
        levels: Levels in priority order (a Task or a list of Tasks is made a Level).
        objective: Gradient-projection objective (Eq. 6.6), applied in the remaining
            null space.
        joint_limits: Weighted-least-norm joint-limit avoidance (Eq. 4.21-4.24).
        basis: Velocity basis, e.g. a :class:`TrackConstraint` (the solver then works
            in [θ̇.., Ṡ]).
        terms: Keep only the first k terms (None: all).
        max_joint_speed: Arm speed caps [rad/s]: a number, n numbers, ``"urdf"`` (the
            robot's velocity limits) or ``None`` (no cap).
        max_wheel_speed: Wheel speed cap [rad/s]: a number, ``"urdf"`` or ``None``.
        tolerance: A level counts as met when its residual ‖ṙ − J q̇‖ ≤ tolerance ·
            (1 + ‖ṙ‖).
        position_limits: When the solve is given dt, bound each arm rate so the joint
            stays inside its position limits over the period (like the speed caps, the
            lowest-priority terms give way first).
    """

    def __init__(
        self,
        levels: Sequence[Level | Task | Sequence[Task]],
        *,
        objective: ManipulabilityObjective | None = None,
        joint_limits: JointLimitAvoidance | None = None,
        basis: TrackConstraint | None = None,
        terms: int | None = None,
        max_joint_speed: float | Sequence[float] | str | None = "urdf",
        max_wheel_speed: float | str | None = "urdf",
        tolerance: float = 1e-6,
        position_limits: bool = True,
    ) -> None:
        self.levels = tuple(lv if isinstance(lv, Level) else Level(lv) for lv in levels)
        if not self.levels:
            raise InvalidValueError("a Stack needs at least one level")
        n_terms = len(self.levels) + (objective is not None)
        if terms is not None and not (isinstance(terms, int) and 1 <= terms <= n_terms):
            raise InvalidValueError(
                f"terms must be an integer in 1..{n_terms} or None, got {terms!r}"
            )
        for name, value in (("objective", objective), ("joint_limits", joint_limits)):
            expected = ManipulabilityObjective if name == "objective" else JointLimitAvoidance
            if value is not None and not isinstance(value, expected):
                raise InvalidValueError(f"{name} must be a {expected.__name__}, got {value!r}")
        if basis is not None and not isinstance(basis, TrackConstraint):
            raise InvalidValueError(f"basis must be a TrackConstraint, got {basis!r}")
        self.objective = objective
        self.joint_limits = joint_limits
        self.basis = basis
        self.terms = terms
        self.max_joint_speed = max_joint_speed
        self.max_wheel_speed = max_wheel_speed
        self.tolerance = float(tolerance)
        self.position_limits = bool(position_limits)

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

    def joint_caps(self, robot: MobileManipulator) -> np.ndarray:
        """Arm speed caps [rad/s] (inf where none)."""
        cap = self.max_joint_speed
        if cap is None:
            return np.full(robot.n, np.inf)
        if isinstance(cap, str):
            if cap != "urdf":
                raise InvalidValueError(
                    f"max_joint_speed {cap!r}: a number, n numbers, 'urdf' or None"
                )
            return robot.velocity_limit
        arr = np.broadcast_to(np.asarray(cap, dtype=float), (robot.n,)).copy()
        if np.any(arr <= 0) or np.any(np.isnan(arr)):
            raise InvalidValueError(f"max_joint_speed must be > 0 [rad/s], got {arr.tolist()}")
        return arr

    def wheel_cap(self, robot: MobileManipulator) -> float:
        """Wheel speed cap [rad/s] (inf where none)."""
        cap = self.max_wheel_speed
        if cap is None:
            return math.inf
        if isinstance(cap, str):
            if cap != "urdf":
                raise InvalidValueError(f"max_wheel_speed {cap!r}: a number, 'urdf' or None")
            v = robot.drive.max_wheel_speed
            return math.inf if v is None else v
        cap = float(cap)
        if not cap > 0:
            raise InvalidValueError(f"max_wheel_speed must be > 0 [rad/s], got {cap}")
        return cap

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
            f"joint_limits={self.joint_limits!r}, basis={self.basis!r}, terms={self.terms})"
        )
