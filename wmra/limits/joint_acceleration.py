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

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows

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
        if isinstance(accel, str):
            if accel != "default":
                raise InvalidValueError(
                    f"joint acceleration {accel!r}: a number, n numbers or 'default'"
                )
            self._accel: np.ndarray | None = None
        else:
            arr = np.atleast_1d(np.asarray(accel, dtype=float))
            if arr.ndim != 1 or np.any(np.isnan(arr)) or np.any(arr <= 0):
                raise InvalidValueError(
                    f"joint accelerations must be > 0 [rad/s²], got {np.asarray(accel).tolist()}"
                )
            self._accel = arr
        self.spec = accel

    def accelerations(self, robot: MobileManipulator) -> np.ndarray:
        """The bounds of ``robot``'s arm joints [rad/s²] (inf where none)."""
        if self._accel is None:
            return robot.velocity_limit / DEFAULT_RAMP
        if self._accel.size not in (1, robot.n):
            raise InvalidValueError(
                f"joint accelerations: 1 or {robot.n} values for this robot, got {self._accel.size}"
            )
        return np.broadcast_to(self._accel, (robot.n,)).copy()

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
        keep = np.isfinite(a)
        names = tuple(np.asarray(robot.arm_joints, dtype=object)[keep])
        lo, hi = prev[: robot.n] - a * dt, prev[: robot.n] + a * dt
        return LimitRows(np.eye(robot.n, robot.nv)[keep], lo[keep], hi[keep], names)

    def __repr__(self) -> str:
        return f"JointAccelerationLimit({self.spec!r})"
