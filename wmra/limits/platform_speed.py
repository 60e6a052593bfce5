"""Platform speed caps for the person on board: |Ṡ| ≤ v [m/s] and |φ̇| ≤ ω [rad/s].

Default: no forward cap beyond the wheels' (:class:`~wmra.limits.WheelSpeedLimit`) and
ω = 1.0 rad/s. A platform turning at ω carries a seated person's head, some r = 0.5 m
from the turning axis, round a circle: it feels ω² r = 0.5 m/s² toward the axis, and
under the default yaw acceleration bound (1.5 rad/s², :mod:`platform_acceleration`)
at most 1.5 · 0.5 = 0.75 m/s² along its path; together √(0.5² + 0.75²) = 0.9 m/s²,
inside the 1 m/s² comfort bound of the forward acceleration. (At 1.41 rad/s the
centripetal part alone would reach it.)

Under ``bounds="sns"`` a stack combines these caps with the platform's acceleration
bounds into one interval per platform rate, the acceleration bound taking precedence
where they do not overlap (a platform turning faster than ω slows down as fast as it
may), as each arm joint's rate interval does (:mod:`wmra.limits.rate_bounds`).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows

__all__ = ["DEFAULT_YAW_RATE", "PlatformSpeedLimit"]

#: Default yaw rate cap [rad/s]
DEFAULT_YAW_RATE = 1.0


class PlatformSpeedLimit(Limit):
    """Cap the platform's forward speed and yaw rate.

    Args:
        linear: Forward speed cap [m/s] (inf: none beyond the wheels').
        yaw: Yaw rate cap [rad/s] (inf: none).
    """

    name = "platform speed"
    #: a comfort bound like the acceleration bounds: widened with them when the bounds
    #: cannot all be met (the report says so)
    soft = True

    def __init__(self, linear: float = math.inf, yaw: float = DEFAULT_YAW_RATE) -> None:
        for what, v in (("linear", linear), ("yaw", yaw)):
            if not (isinstance(v, (int, float)) and v > 0 and not math.isnan(v)):
                raise InvalidValueError(
                    f"platform {what} speed cap must be > 0 (inf: none), got {v!r}"
                )
        self.linear, self.yaw = float(linear), float(yaw)

    @property
    def caps(self) -> tuple[float, float]:
        """(forward [m/s], yaw [rad/s]) caps."""
        return self.linear, self.yaw

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        n = robot.n
        A = np.zeros((2, robot.nv))
        A[0, n], A[1, n + 1] = 1.0, 1.0
        cap = np.array(self.caps)
        keep = np.isfinite(cap)
        labels = tuple(np.array(["platform speed", "platform yaw speed"], dtype=object)[keep])
        return LimitRows(A[keep], -cap[keep], cap[keep], labels)

    def __repr__(self) -> str:
        return f"PlatformSpeedLimit(linear={self.linear}, yaw={self.yaw})"
