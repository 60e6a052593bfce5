"""Joint-limit avoidance by weighted least norm (Eq. 4.21-4.24, Chan & Dubey)."""

from __future__ import annotations

import numpy as np

from ..robot import MobileManipulator, State

__all__ = ["JointLimitAvoidance"]


class JointLimitAvoidance:
    """Weights W_q = diag(w_i) for the weighted least-norm solution (Eq. 4.19-4.20).

    Performance criterion (Eq. 4.21)

        H(q) = Σ_i ¼ (q_i,max − q_i,min)² / ((q_i,max − q_i)(q_i − q_i,min)),

    ∂H/∂q_i = (q_max − q_min)² (2q_i − q_max − q_min) / (4 (q_max − q_i)² (q_i − q_min)²),
    and w_i = 1 + |∂H/∂q_i| while |∂H/∂q_i| grows, 1 otherwise (Eq. 4.23-4.24). Since H
    is convex in each q_i, |∂H/∂q_i| grows exactly when joint i moves away from the middle
    of its range, i.e. when q̇_i ∂H/∂q_i > 0 for the candidate velocity; so no memory of
    the previous step is needed. Platform DoFs and joints without finite limits keep
    weight 1; a joint at or beyond a limit moving further out gets weight ``max_weight``.

    Args:
        lower: Lower limits [rad or m]; default the robot's.
        upper: Upper limits [rad or m]; default the robot's.
        max_weight: Weight cap (keeps W well-conditioned).
    """

    def __init__(
        self,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        *,
        max_weight: float = 1e8,
    ) -> None:
        self.lower = None if lower is None else np.asarray(lower, dtype=float).copy()
        self.upper = None if upper is None else np.asarray(upper, dtype=float).copy()
        self.max_weight = float(max_weight)

    def limits(self, robot: MobileManipulator) -> tuple[np.ndarray, np.ndarray]:
        """The (lower, upper) limits [rad or m] the weights use: its own or the robot's."""
        lo = robot.lower if self.lower is None else self.lower
        hi = robot.upper if self.upper is None else self.upper
        return lo, hi

    def criterion(self, robot: MobileManipulator, state: State) -> float:
        """H(q) of Eq. 4.21 over the joints with finite limits."""
        lo, hi = self.limits(robot)
        q = state.arm
        ok = np.isfinite(lo) & np.isfinite(hi)
        r = hi[ok] - lo[ok]
        return float(np.sum(0.25 * r * r / ((hi[ok] - q[ok]) * (q[ok] - lo[ok]))))

    def gradient(self, robot: MobileManipulator, state: State) -> np.ndarray:
        """∂H/∂q_i (Eq. 4.23), 0 for joints without finite limits, shape (n,)."""
        lo, hi = self.limits(robot)
        q = state.arm
        g = np.zeros(robot.n)
        ok = np.isfinite(lo) & np.isfinite(hi)
        r = hi[ok] - lo[ok]
        a, b = hi[ok] - q[ok], q[ok] - lo[ok]
        with np.errstate(divide="ignore", invalid="ignore"):
            g[ok] = r * r * (2.0 * q[ok] - hi[ok] - lo[ok]) / (4.0 * a * a * b * b)
        g[~np.isfinite(g)] = np.sign(2.0 * q - hi - lo)[~np.isfinite(g)] * np.inf
        return g

    def weights(self, robot: MobileManipulator, state: State, qdot: np.ndarray) -> np.ndarray:
        """Diagonal of W_q over ``[θ̇.., Ṡ, φ̇]`` for a candidate velocity (Eq. 4.24),
        by :func:`wmra.solver.core.joint_limit_weights` (the fast path's too).
        """
        from ..solver import core

        lo, hi = self.limits(robot)
        w = np.ones(robot.nv)
        core.joint_limit_weights(
            np.ascontiguousarray(state.arm, dtype=float),
            np.ascontiguousarray(qdot, dtype=float),
            np.ascontiguousarray(lo, dtype=float),
            np.ascontiguousarray(hi, dtype=float),
            self.max_weight,
            w,
        )
        return w

    def __repr__(self) -> str:
        return f"JointLimitAvoidance(max_weight={self.max_weight:g})"
