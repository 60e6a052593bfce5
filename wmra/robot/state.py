"""The configuration of a mobile manipulator: arm joint positions and platform pose.

A :class:`State` holds θ_1 … θ_n [rad] (or [m] for a prismatic joint) and the platform
pose (x, y, φ) [m, m, rad] of frame P's ground projection in the world G.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import DimensionError

__all__ = ["State"]


class State:
    """Configuration of a mobile manipulator.

    Args:
        arm: Arm joint positions θ_1 … θ_n [rad] (or [m] for a prismatic joint).
        base: Platform pose ``(x, y, phi)`` [m, m, rad] of frame P's ground projection in
            the world; φ is not wrapped, so a heading history stays continuous.
    """

    __slots__ = ("arm", "base")

    def __init__(self, arm: Sequence[float] | np.ndarray, base: Sequence[float] | np.ndarray):
        self.arm = np.array(arm, dtype=float).reshape(-1)
        self.base = np.array(base, dtype=float).reshape(-1)
        if self.base.shape != (3,):
            raise DimensionError(
                f"State.base is (x, y, phi) [m, m, rad]: 3 values, got {self.base.size}"
            )

    @property
    def x(self) -> float:
        """Platform x [m]."""
        return float(self.base[0])

    @property
    def y(self) -> float:
        """Platform y [m]."""
        return float(self.base[1])

    @property
    def phi(self) -> float:
        """Platform heading φ [rad]."""
        return float(self.base[2])

    def copy(self) -> State:
        """Return an independent copy."""
        return State(self.arm, self.base)

    def as_vector(self) -> np.ndarray:
        """``[θ_1 … θ_n, x, y, φ]`` (n + 3 values)."""
        return np.concatenate([self.arm, self.base])

    @classmethod
    def from_vector(cls, vector: Sequence[float] | np.ndarray) -> State:
        """Inverse of :meth:`as_vector`."""
        v = np.asarray(vector, dtype=float).reshape(-1)
        if v.size < 3:
            raise DimensionError(f"a state vector has n + 3 values, got {v.size}")
        return cls(v[:-3], v[-3:])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, State):
            return NotImplemented
        return np.array_equal(self.arm, other.arm) and np.array_equal(self.base, other.base)

    def __repr__(self) -> str:
        arm = np.array2string(self.arm, precision=4, separator=", ")
        return f"State(arm={arm}, base=[{self.x:.4f}, {self.y:.4f}, {self.phi:.4f}])"
