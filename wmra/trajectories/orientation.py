"""End-effector orientation along a path: held, or turned about one fixed axis."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..errors import InvalidValueError

__all__ = ["OrientationProfile"]


class OrientationProfile:
    """R(λ) = exp(λ θ [a]×) R_start for the progress fraction λ ∈ [0, 1].

    With ``angle = 0`` (the default) the orientation is held at ``R_start`` (the
    dissertation's "same initial orientation all over its trajectory").

    Args:
        R_start: Orientation at λ = 0 (world frame).
        axis: Rotation axis in the world frame (normalised here); needed if angle ≠ 0.
        angle: Total rotation θ at λ = 1 [rad].
    """

    def __init__(
        self,
        R_start: np.ndarray,
        axis: Sequence[float] | None = None,
        angle: float = 0.0,
    ) -> None:
        R = np.asarray(R_start, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise InvalidValueError("OrientationProfile R_start must be a finite 3x3 matrix")
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise InvalidValueError("OrientationProfile R_start is not a rotation matrix")
        angle = float(angle)
        if not math.isfinite(angle):
            raise InvalidValueError(f"OrientationProfile angle must be finite [rad], got {angle}")
        if angle != 0.0:
            a = np.asarray(axis if axis is not None else (), dtype=float)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
                raise InvalidValueError(
                    "OrientationProfile: a non-zero angle needs a finite non-zero 3-vector axis"
                )
            self.axis = a / np.linalg.norm(a)
        else:
            self.axis = np.zeros(3)
        self.R_start = R.copy()
        self.angle = angle

    def at(self, fraction: float) -> np.ndarray:
        """Orientation at progress fraction λ (clipped to [0, 1])."""
        lam = min(max(float(fraction), 0.0), 1.0)
        if self.angle == 0.0:
            return self.R_start.copy()
        return pin.exp3(self.axis * (self.angle * lam)) @ self.R_start

    def many(self, fractions: np.ndarray) -> np.ndarray:
        """:meth:`at` for an array of fractions: (len, 3, 3), by Rodrigues' formula."""
        lam = np.clip(np.asarray(fractions, dtype=float).reshape(-1), 0.0, 1.0)
        if self.angle == 0.0:
            return np.broadcast_to(self.R_start, (lam.size, 3, 3)).copy()
        a = self.axis
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        th = self.angle * lam
        R = (
            np.eye(3)[None] + np.sin(th)[:, None, None] * K[None]
            + (1.0 - np.cos(th))[:, None, None] * (K @ K)[None]
        )  # fmt: skip
        return R @ self.R_start

    def __repr__(self) -> str:
        return f"OrientationProfile(axis={self.axis.tolist()}, angle={self.angle})"
