"""Arm joint speed caps: −c_i ≤ θ̇_i ≤ c_i [rad/s] (or [m/s] for a prismatic joint)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows

__all__ = ["JointSpeedLimit"]


class JointSpeedLimit(Limit):
    """Cap every arm joint rate.

    Args:
        caps: ``"urdf"`` (the robot's velocity limits), one number for every joint, or
            one per joint [rad/s]; ``inf`` leaves a joint uncapped.
    """

    name = "joint speed"

    def __init__(self, caps: float | Sequence[float] | str = "urdf") -> None:
        if isinstance(caps, str):
            if caps != "urdf":
                raise InvalidValueError(f"joint speed caps {caps!r}: a number, n numbers or 'urdf'")
            self._caps: np.ndarray | None = None
        else:
            arr = np.atleast_1d(np.asarray(caps, dtype=float))
            if arr.ndim != 1 or np.any(np.isnan(arr)) or np.any(arr <= 0):
                raise InvalidValueError(
                    f"joint speed caps must be > 0 [rad/s], got {np.asarray(caps).tolist()}"
                )
            self._caps = arr
        self.spec = caps

    def caps(self, robot: MobileManipulator) -> np.ndarray:
        """The caps of ``robot``'s arm joints [rad/s] (inf where none)."""
        if self._caps is None:
            return robot.velocity_limit
        if self._caps.size not in (1, robot.n):
            raise InvalidValueError(
                f"joint speed caps: 1 or {robot.n} values for this robot, got {self._caps.size}"
            )
        return np.broadcast_to(self._caps, (robot.n,)).copy()

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        caps = self.caps(robot)
        keep = np.isfinite(caps)
        A = np.eye(robot.n, robot.nv)[keep]
        names = tuple(np.asarray(robot.arm_joints, dtype=object)[keep])
        return LimitRows(A, -caps[keep], caps[keep], names)

    def __repr__(self) -> str:
        return f"JointSpeedLimit({self.spec!r})"
