"""Arm joint acceleration bounds: |θ̇ − θ̇⁻| ≤ a dt [rad/s] over one period, θ̇⁻ the
previous command.

URDF has no acceleration limits; the default ramps each joint to its velocity limit in
:data:`DEFAULT_RAMP` seconds (a = v_max / 0.5 s), gentle enough for an arm that moves
next to a person, quick enough not to lag a 5 mm-per-period path. In a stack the
position limits then brake at the same a (:mod:`wmra.limits.rate_bounds`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows, per_joint, per_joint_spec

__all__ = ["DEFAULT_RAMP", "JointAccelerationLimit"]

#: Seconds to reach a joint's velocity limit from rest under the default bound [s]
DEFAULT_RAMP = 0.5


class JointAccelerationLimit(Limit):
    """Bound every arm joint's change of rate per period.

    Args:
        accel: ``"default"`` (each joint's velocity limit / :data:`DEFAULT_RAMP`), one
            number for every joint, or one per joint [rad/s²]; ``inf`` leaves a joint
            unbounded.
    """

    name = "joint acceleration"
    soft = True

    def __init__(self, accel: float | Sequence[float] | str = "default") -> None:
        self._accel = per_joint_spec(accel, "default", "joint accelerations", "rad/s²")
        self.spec = accel

    def accelerations(self, robot: MobileManipulator) -> np.ndarray:
        """The bounds of ``robot``'s arm joints [rad/s²] (inf where none)."""
        if self._accel is None:
            return robot.velocity_limit / DEFAULT_RAMP
        return per_joint(self._accel, robot, "joint accelerations")

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        if dt is None:
            return LimitRows.empty(robot.nv)
        prev = np.zeros(robot.nv) if previous is None else np.asarray(previous, dtype=float)
        a = self.accelerations(robot)
        return LimitRows.arm(robot, prev[: robot.n] - a * dt, prev[: robot.n] + a * dt)

    def __repr__(self) -> str:
        return f"JointAccelerationLimit({self.spec!r})"
