"""The platform stays on its track: 0 ≤ s ≤ L for the arc length s of a
:class:`~wmra.bases.TrackConstraint`'s track of length L, braking at a deceleration a.

Like a joint's position limit (:mod:`wmra.limits.rate_bounds`), the rate along the
track after one period dt must still let the platform stop inside the track:

    −√(2 a s) ≲ Ṡ ≲ √(2 a (L − s))    (exactly: ``position_rate_bounds`` on [0, L]),

so Ṡ ≥ 0 at the track's start and Ṡ ≤ 0 at its end. Without this row the solver may ask
for motion past an end, which ``TrackConstraint.integrate`` then holds at the end: the
tool leaves its path by what the platform did not do (measured on the pick-and-place's
perturbed starts under sns: Ṡ < 0 at s = 0 for 7–20 periods, the tool 2–5 mm off).
"""

from __future__ import annotations

import math

import numpy as np

from ..bases import TrackConstraint
from ..errors import InvalidValueError
from ..robot import MobileManipulator, State
from .limit import Limit, LimitRows
from .platform_acceleration import DEFAULT_LINEAR
from .rate_bounds import position_rate_bounds

__all__ = ["TrackExtentLimit"]


class TrackExtentLimit(Limit):
    """Keep the platform between the two ends of its track.

    Args:
        basis: The stack's :class:`~wmra.bases.TrackConstraint` (its track's length and
            the state's arc length on it).
        deceleration: The braking deceleration [m/s²] (inf: stop within one period;
            default: the platform's default acceleration bound).
    """

    name = "track extent"

    def __init__(self, basis: TrackConstraint, deceleration: float = DEFAULT_LINEAR) -> None:
        if not isinstance(basis, TrackConstraint):
            raise InvalidValueError(f"a track extent needs a TrackConstraint, got {basis!r}")
        ok = isinstance(deceleration, (int, float)) and not math.isnan(deceleration)
        if not ok or deceleration <= 0:
            raise InvalidValueError(f"track deceleration must be > 0 [m/s²], got {deceleration!r}")
        self.basis = basis
        self.deceleration = float(deceleration)

    @property
    def length(self) -> float:
        """The track's length L [m]."""
        return float(self.basis.track.length)

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        """One row on Ṡ; none without a period (dt None)."""
        if dt is None:
            return LimitRows.empty(robot.nv)
        s = self.basis.arclength(state)
        A = np.zeros((1, robot.nv))
        A[0, robot.n] = 1.0
        lo, hi = position_rate_bounds(s, 0.0, self.length, self.deceleration, dt)
        return LimitRows(A, np.array([lo]), np.array([hi]), (self.name,))

    def __repr__(self) -> str:
        return f"TrackExtentLimit({self.basis!r}, deceleration={self.deceleration})"
