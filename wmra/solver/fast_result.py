"""What one compiled step computed besides the velocity: :class:`FastResult`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FastResult"]


@dataclass
class FastResult:
    """What one :meth:`FastSolver.step` computed besides the velocity.

    Attributes:
        qdot: ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` [rad/s, m/s, rad/s].
        errors: Task errors, all levels' rows in order [row units].
        desired: Desired task velocities ṙ [row units / s].
        achieved: J q̇ of the returned velocity [row units / s].
        damping: SR factor per level.
        manipulability: Manipulability of each level's projected Jacobian.
        rank: Rank of each level's projected Jacobian.
        level_rows: Row slice bounds per level (K + 1 values).
        term_scale: Fraction kept per term under the caps (level 1 entry unused).
        scale: Uniform factor of the whole solution (level 1 alone over a cap).
        objective: Arm manipulability (nan without the objective).
        weights: Joint weights W_q.
    """

    qdot: np.ndarray
    errors: np.ndarray
    desired: np.ndarray
    achieved: np.ndarray
    damping: np.ndarray
    manipulability: np.ndarray
    rank: np.ndarray
    level_rows: np.ndarray
    term_scale: np.ndarray
    scale: float
    objective: float
    weights: np.ndarray

    def residuals(self) -> np.ndarray:
        """‖ṙ − J q̇‖ per level."""
        r = self.level_rows
        d = self.desired - self.achieved
        return np.array([float(np.linalg.norm(d[r[i] : r[i + 1]])) for i in range(r.size - 1)])
