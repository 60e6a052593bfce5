"""Platform waypoint task: the rows [0 … 0 | I₂] of Eq. 3.10 / 5.5."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import DimensionError, InvalidValueError
from ..robot import Kinematics
from .task import Task

__all__ = ["PlatformTask", "wrap_angle"]


def wrap_angle(angle: float) -> float:
    """Angle wrapped to (−π, π] [rad]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


class PlatformTask(Task):
    """Drive the platform toward its next waypoint.

    The task variables are the platform's own velocities (Ṡ, φ̇): J = [0 … 0 | I₂]. The
    error toward the waypoint (x_d, y_d) is (SPEC section 6, Eq. 8.14, 9.2)

        e = (signed distance, bearing − heading),

    with the bearing atan2(y_d − y, x_d − x) and the angle wrapped to (−π, π]. A waypoint
    behind the platform (|bearing − heading| > π/2) gives a negative distance and the
    bearing of the reversed heading, so the platform backs up instead of turning around.
    Within ``heading_radius`` of the waypoint the angle error is the desired heading
    minus the heading, if a desired heading is given (else 0).

    Args:
        target: Waypoint (x, y) [m] or (x, y, phi) [m, m, rad].
        heading_radius: Distance [m] below which the bearing is not used.
        lookahead: Path following instead: with a waypoint heading φ_d (the path
            tangent), e = (along-track distance, φ_d + atan(lateral / L) − φ), L this
            lookahead [m]. A waypoint one control step ahead makes the plain bearing
            ill-conditioned (millimetres of lateral noise become tenths of a radian);
            this does not.
        gain: Feedback gain [1/s].
        name: Report label.
    """

    units = ("m", "rad")

    def __init__(
        self,
        target: Sequence[float] | np.ndarray | None = None,
        *,
        heading_radius: float = 1e-6,
        lookahead: float | None = None,
        gain: float = 1.0,
        name: str | None = None,
    ) -> None:
        super().__init__(gain=gain, name=name or "platform")
        self.heading_radius = float(heading_radius)
        if lookahead is not None and not (math.isfinite(lookahead) and lookahead > 0):
            raise InvalidValueError(f"PlatformTask lookahead must be > 0 [m], got {lookahead}")
        self.lookahead = None if lookahead is None else float(lookahead)
        self._target = np.zeros(2)
        self._target_heading: float | None = None
        if target is not None:
            self.set_target(target)

    @property
    def dim(self) -> int:
        return 2

    @property
    def target(self) -> np.ndarray:
        """Waypoint ``[x, y]`` [m] (a copy)."""
        return self._target.copy()

    def set_target(self, target: Sequence[float] | np.ndarray) -> None:
        """Set the waypoint (x, y) or (x, y, phi) [m, m, rad] (stored as a copy)."""
        arr = self._finite("PlatformTask target", target).reshape(-1)
        if arr.size not in (2, 3):
            raise DimensionError(
                f"PlatformTask target is (x, y) or (x, y, phi), got {arr.size} values"
            )
        self._target = arr[:2].copy()
        self._target_heading = float(arr[2]) if arr.size == 3 else None

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        x, y, phi = kin.state.base
        dx, dy = self._target[0] - x, self._target[1] - y
        if self.lookahead is not None and self._target_heading is not None:
            # path following: along-track distance, and the heading toward the path point
            # `lookahead` ahead of the waypoint's projection (pure pursuit)
            c, s_ = math.cos(self._target_heading), math.sin(self._target_heading)
            along, lateral = c * dx + s_ * dy, -s_ * dx + c * dy
            ang = wrap_angle(self._target_heading + math.atan2(lateral, self.lookahead) - phi)
            return np.array([along, ang])
        dist = math.hypot(dx, dy)
        if dist <= self.heading_radius:
            ang = 0.0 if self._target_heading is None else wrap_angle(self._target_heading - phi)
            return np.array([0.0, ang])
        ang = wrap_angle(math.atan2(dy, dx) - phi)
        if abs(ang) > 0.5 * math.pi:  # behind: reverse
            return np.array([-dist, wrap_angle(ang + math.pi)])
        return np.array([dist, ang])

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        nv = kin.robot.nv
        J = np.zeros((2, nv))
        J[0, nv - 2] = 1.0
        J[1, nv - 1] = 1.0
        return J

    def compute_jacobian_derivative(self, kin: Kinematics) -> np.ndarray:
        nv = kin.robot.nv
        return np.zeros((2, nv, nv))
