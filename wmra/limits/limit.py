"""The limit interface: a bound lo ≤ A q̇ ≤ hi on the robot's velocity at one state.

q̇ = [θ̇_1 … θ̇_n, Ṡ, φ̇] [rad/s, m/s, rad/s] is the full velocity; A has one row per bounded
quantity, lo and hi may be ±inf. The stack's solver maps the rows into its own variables
(A B W^(−½) on a track and with joint weights) and meets them by its bounds policy
(``Stack(bounds=...)``: saturation in the null space, or the lowest-priority terms
giving way first).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..errors import InvalidValueError
from ..robot import MobileManipulator, State

__all__ = ["Limit", "LimitRows", "per_joint", "per_joint_spec"]


def per_joint_spec(
    values: float | Sequence[float] | str, keyword: str, what: str, unit: str
) -> np.ndarray | None:
    """A per-joint bound as given: None for the ``keyword`` (the robot's own), else the
    numbers (one, or one per joint; each > 0, inf for none).

    Raises:
        InvalidValueError: Another word, a NaN or a bound ≤ 0.
    """
    if isinstance(values, str):
        if values != keyword:
            raise InvalidValueError(f"{what} {values!r}: a number, n numbers or {keyword!r}")
        return None
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise InvalidValueError(f"{what} must be > 0 [{unit}], got {np.asarray(values).tolist()}")
    return arr


def per_joint(values: np.ndarray, robot: MobileManipulator, what: str) -> np.ndarray:
    """One value per arm joint of ``robot`` from one or n values (a copy)."""
    if values.size not in (1, robot.n):
        raise InvalidValueError(f"{what}: 1 or {robot.n} values for this robot, got {values.size}")
    return np.broadcast_to(values, (robot.n,)).copy()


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

    @classmethod
    def arm(cls, robot: MobileManipulator, lo: np.ndarray, hi: np.ndarray) -> LimitRows:
        """lo_i ≤ θ̇_i ≤ hi_i per arm joint, the joints bounded on neither side left out,
        each row labelled with its joint's name.
        """
        keep = np.isfinite(lo) | np.isfinite(hi)
        names = tuple(j for j, k in zip(robot.arm_joints, keep.tolist(), strict=True) if k)
        return cls(np.eye(robot.n, robot.nv)[keep], lo[keep], hi[keep], names)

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
