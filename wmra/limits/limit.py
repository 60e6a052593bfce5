"""The limit interface: a bound lo ≤ A q̇ ≤ hi on the robot's velocity at one state.

q̇ = [θ̇_1 … θ̇_n, Ṡ, φ̇] [rad/s, m/s, rad/s] is the full velocity; A has one row per bounded
quantity, lo and hi may be ±inf. The stack's solver maps the rows into its own variables
(A B W^(−½) on a track and with joint weights) and meets them by its bounds policy
(``Stack(bounds=...)``: saturation in the null space, or the lowest-priority terms
giving way first).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from ..robot import MobileManipulator, State

__all__ = ["Limit", "LimitRows"]


class LimitRows(NamedTuple):
    """lo ≤ A q̇ ≤ hi: A (m × nv), lo and hi (m) in the rows' units; ``labels`` names what
    each row bounds (a joint's name, "left wheel"), for the report's saturated rows.
    """

    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    labels: tuple[str, ...] = ()

    @classmethod
    def empty(cls, nv: int) -> LimitRows:
        """No rows."""
        return cls(np.zeros((0, nv)), np.zeros(0), np.zeros(0))

    def label(self, i: int, default: str) -> str:
        """Row i's label, or ``default`` when the limit gave none."""
        return self.labels[i] if i < len(self.labels) else default


class Limit(ABC):
    """A bound on the velocity, for the current state and control period."""

    #: report label
    name: str = "limit"
    #: a bound the solver may widen when the bounds cannot all be met (acceleration
    #: bounds: a period's change, not a speed or a position the hardware must keep)
    soft: bool = False

    @abstractmethod
    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
    ) -> LimitRows:
        """The limit's rows at ``state`` for a period ``dt`` [s] (None: no period known).

        ``previous`` is the velocity commanded in the period before
        ``[θ̇.., Ṡ, φ̇]`` [rad/s, m/s, rad/s], for bounds on its change (None: at rest).
        Rows whose bounds are both infinite are left out.
        """

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
