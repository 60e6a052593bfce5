"""Wheel speed cap: −c ≤ ω_L, ω_R ≤ c [rad/s], with (ω_L, ω_R) = W [Ṡ, φ̇] (Eq. 3.16)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows

__all__ = ["WheelSpeedLimit"]


class WheelSpeedLimit(Limit):
    """Cap both wheel rates of the differential drive.

    Args:
        cap: ``"urdf"`` (the drive's ``max_wheel_speed``) or a number [rad/s].
    """

    name = "wheel speed"

    def __init__(self, cap: float | str = "urdf") -> None:
        if isinstance(cap, str):
            if cap != "urdf":
                raise InvalidValueError(f"wheel speed cap {cap!r}: a number or 'urdf'")
        else:
            cap = float(cap)
            if not cap > 0:
                raise InvalidValueError(f"wheel speed cap must be > 0 [rad/s], got {cap}")
        self.spec = cap

    def cap(self, robot: MobileManipulator) -> float:
        """The cap for ``robot`` [rad/s] (inf where none)."""
        if isinstance(self.spec, str):
            v = robot.drive.max_wheel_speed
            return math.inf if v is None else float(v)
        return self.spec

    @staticmethod
    def wheel_matrix(robot: MobileManipulator) -> np.ndarray:
        """W (2 × 2): wheel rates (left, right) [rad/s] from (Ṡ, φ̇) [m/s, rad/s]."""
        return np.array([robot.drive.wheel_rates(1.0, 0.0), robot.drive.wheel_rates(0.0, 1.0)]).T

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        cap = self.cap(robot)
        if not math.isfinite(cap):
            return LimitRows.empty(robot.nv)
        A = np.zeros((2, robot.nv))
        A[:, robot.n :] = self.wheel_matrix(robot)
        return LimitRows(
            A, np.full(2, -cap), np.full(2, cap), ("left wheel speed", "right wheel speed")
        )

    def __repr__(self) -> str:
        return f"WheelSpeedLimit({self.spec!r})"
