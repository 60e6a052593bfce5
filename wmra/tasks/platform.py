"""Platform waypoint task: the rows [0 … 0 | I₂] of Eq. 3.10 / 5.5."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._jit import njit
from ..errors import DimensionError, InvalidValueError
from ..robot import Kinematics, MobileManipulator
from .task import KernelRows, Task

__all__ = ["PlatformTask", "platform_rows", "wrap_angle"]

#: the kernel's code for this task kind (its branch in the kernel's task loop)
KIND = 2
#: values per platform target in :func:`platform_rows`: x, y [m], heading [rad] (nan:
#: none), heading radius [m], lookahead [m] (nan: none)
PLATFORM_TARGET = 5


@njit(cache=True, inline="always")
def wrap_angle(angle):
    """Angle wrapped to (−π, π] [rad] (compiled; both paths use it)."""
    two_pi = 2.0 * math.pi
    a = angle - two_pi * math.floor((angle + math.pi) / two_pi)  # in [−π, π)
    if a <= -math.pi:
        a = math.pi
    return a


@njit(cache=True, inline="always")
def platform_rows(g, base, e, J):
    """The task's rows, compiled once for both paths.

    e = (signed distance, bearing − φ) toward the waypoint (reversing when it is behind),
    or (along-track distance, φ_d + atan(lateral / L) − φ) with a lookahead L, or
    (0, φ_d − φ) within the heading radius; J = [0 … 0 | I₂].

    Args:
        g: (x_d, y_d [m], φ_d [rad] or nan, heading radius [m], lookahead [m] or nan).
        base: Platform pose (x, y [m], φ [rad]).
        e: Output error (2) [m, rad].
        J: Output Jacobian (2 × nv).
    """
    nv = J.shape[1]
    for r in range(2):
        for j in range(nv):
            J[r, j] = 0.0
    J[0, nv - 2] = 1.0
    J[1, nv - 1] = 1.0
    x, y, phi = base[0], base[1], base[2]
    dx, dy = g[0] - x, g[1] - y
    heading, lookahead = g[2], g[4]
    if math.isfinite(lookahead) and math.isfinite(heading):
        c, s_ = math.cos(heading), math.sin(heading)
        along, lateral = c * dx + s_ * dy, -s_ * dx + c * dy
        e[0], e[1] = along, wrap_angle(heading + math.atan2(lateral, lookahead) - phi)
        return
    dist = math.hypot(dx, dy)
    if dist <= g[3]:
        e[0], e[1] = 0.0, (0.0 if not math.isfinite(heading) else wrap_angle(heading - phi))
        return
    ang = wrap_angle(math.atan2(dy, dx) - phi)
    if abs(ang) > 0.5 * math.pi:  # behind: reverse
        e[0], e[1] = -dist, wrap_angle(ang + math.pi)
    else:
        e[0], e[1] = dist, ang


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

    def compiled_target(self) -> np.ndarray:
        """The target as :func:`platform_rows` reads it (``PLATFORM_TARGET`` values)."""
        nan = math.nan
        heading = nan if self._target_heading is None else self._target_heading
        lookahead = nan if self.lookahead is None else self.lookahead
        return np.array([*self._target, heading, self.heading_radius, lookahead])

    def kernel_rows(self, robot: MobileManipulator, stack: object) -> KernelRows:
        return KernelRows(KIND, (0, 0), (-1, -1), PLATFORM_TARGET)

    def compute(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        e, J = np.empty(2), np.empty((2, kin.robot.nv))
        platform_rows(self.compiled_target(), np.ascontiguousarray(kin.state.base), e, J)
        return e, J

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[0]

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[1]

    def compute_jacobian_derivative(self, kin: Kinematics) -> np.ndarray:
        nv = kin.robot.nv
        return np.zeros((2, nv, nv))
