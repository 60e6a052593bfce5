"""Arm joint position limits as a rate bound over one period.

With the period dt, a joint stays inside [q_min, q_max] over the step when

    min(0, (q_min − q)/dt) ≤ θ̇ ≤ max(0, (q_max − q)/dt),

which never excludes θ̇ = 0 (a joint already outside may stop, or move back in).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows

__all__ = ["JointPositionLimit"]


class JointPositionLimit(Limit):
    """Keep the arm joints inside their position limits over each period.

    Without a period (``dt`` None) it bounds nothing.

    Args:
        lower: Lower limits [rad or m] (default the robot's).
        upper: Upper limits [rad or m] (default the robot's).
    """

    name = "joint position"

    def __init__(
        self, lower: Sequence[float] | None = None, upper: Sequence[float] | None = None
    ) -> None:
        self.lower = None if lower is None else np.asarray(lower, dtype=float)
        self.upper = None if upper is None else np.asarray(upper, dtype=float)
        if self.lower is not None and self.upper is not None and np.any(self.lower > self.upper):
            raise InvalidValueError("joint position limits: lower > upper")

    def range(self, robot: MobileManipulator) -> tuple[np.ndarray, np.ndarray]:
        """The (lower, upper) position limits [rad or m]: its own, or the robot's."""
        lower = robot.lower if self.lower is None else self.lower
        upper = robot.upper if self.upper is None else self.upper
        if lower.shape != (robot.n,) or upper.shape != (robot.n,):
            raise InvalidValueError(f"joint position limits need {robot.n} values per side")
        return lower, upper

    def bounds(
        self, robot: MobileManipulator, q: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint rate bounds (lo, hi) [rad/s] for the arm at ``q`` over ``dt`` [s]."""
        lower, upper = self.range(robot)
        return np.minimum(0.0, (lower - q) / dt), np.maximum(0.0, (upper - q) / dt)

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        if dt is None:
            return LimitRows.empty(robot.nv)
        return LimitRows.arm(robot, *self.bounds(robot, state.arm, dt))

    def __repr__(self) -> str:
        own = self.lower is not None or self.upper is not None
        return "JointPositionLimit(own limits)" if own else "JointPositionLimit()"
