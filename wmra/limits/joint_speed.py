"""Arm joint speed caps: −c_i ≤ θ̇_i ≤ c_i [rad/s] (or [m/s] for a prismatic joint)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows, per_joint, per_joint_spec

__all__ = ["JointSpeedLimit"]


class JointSpeedLimit(Limit):
    """Cap every arm joint rate.

    Args:
        caps: ``"urdf"`` (the robot's velocity limits), one number for every joint, or
            one per joint [rad/s]; ``inf`` leaves a joint uncapped.
    """

    name = "joint speed"

    def __init__(self, caps: float | Sequence[float] | str = "urdf") -> None:
        self._caps = per_joint_spec(caps, "urdf", "joint speed caps", "rad/s")
        self.spec = caps

    def caps(self, robot: MobileManipulator) -> np.ndarray:
        """The caps of ``robot``'s arm joints [rad/s] (inf where none)."""
        if self._caps is None:
            return robot.velocity_limit
        return per_joint(self._caps, robot, "joint speed caps")

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        caps = self.caps(robot)
        return LimitRows.arm(robot, -caps, caps)

    def __repr__(self) -> str:
        return f"JointSpeedLimit({self.spec!r})"
