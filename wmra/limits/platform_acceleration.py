"""Platform acceleration bounds for the person on board: |Ṡ − Ṡ⁻| ≤ a dt [m/s] and
|φ̇ − φ̇⁻| ≤ α dt [rad/s] over one period (Ṡ⁻, φ̇⁻ the previous command).

Defaults: a = 1.0 m/s² (about 0.1 g, a powered wheelchair's gentle start and stop) and
α = 1.5 rad/s²: a seated person's head, some 0.5 m from the turning axis, then feels at
most α · 0.5 m = 0.75 m/s² tangentially, inside the same comfort bound.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows

__all__ = ["DEFAULT_LINEAR", "DEFAULT_YAW", "PlatformAccelerationLimit"]

#: Default linear acceleration bound [m/s²]
DEFAULT_LINEAR = 1.0
#: Default yaw acceleration bound [rad/s²]
DEFAULT_YAW = 1.5


class PlatformAccelerationLimit(Limit):
    """Bound the platform's change of forward speed and yaw rate per period.

    Args:
        linear: Forward acceleration bound [m/s²] (inf: none).
        yaw: Yaw acceleration bound [rad/s²] (inf: none).
    """

    name = "platform acceleration"
    soft = True

    def __init__(self, linear: float = DEFAULT_LINEAR, yaw: float = DEFAULT_YAW) -> None:
        for what, v in (("linear", linear), ("yaw", yaw)):
            if not (isinstance(v, (int, float)) and v > 0 and not math.isnan(v)):
                raise InvalidValueError(f"platform {what} acceleration must be > 0, got {v!r}")
        self.linear, self.yaw = float(linear), float(yaw)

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
        n = robot.n
        A = np.zeros((2, robot.nv))
        A[0, n], A[1, n + 1] = 1.0, 1.0
        step = np.array([self.linear, self.yaw]) * dt
        keep = np.isfinite(step)
        labels = tuple(
            np.array(["platform acceleration", "platform yaw acceleration"], dtype=object)[keep]
        )
        return LimitRows(A[keep], (prev[n:] - step)[keep], (prev[n:] + step)[keep], labels)

    def __repr__(self) -> str:
        return f"PlatformAccelerationLimit(linear={self.linear}, yaw={self.yaw})"
