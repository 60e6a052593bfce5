"""Paths made of straight lines and circular arcs, joined with a continuous tangent."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidValueError
from .path import Path

__all__ = ["Arc", "Line", "SegmentPath"]


@dataclass(frozen=True)
class Line:
    """A straight segment along the current tangent.

    Args:
        length: Length [m] (> 0).
    """

    length: float


@dataclass(frozen=True)
class Arc:
    """A circular arc turning the tangent about ``axis`` by ``angle`` (right-hand rule).

    The axis must be perpendicular to the tangent where the arc starts; in the plane,
    axis (0, 0, 1) with angle > 0 turns left, angle < 0 right.

    Args:
        radius: Radius [m] (> 0).
        angle: Turned angle [rad] (≠ 0).
        axis: Turning axis (normalised here).
    """

    radius: float
    angle: float
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)

    @property
    def length(self) -> float:
        """Arc length [m]."""
        return self.radius * abs(self.angle)


class SegmentPath(Path):
    """Lines and arcs chained from a start point and direction, parametrised by arc length.

    Like a turtle: each segment starts where the previous one ends, with its tangent, so
    the path is C¹ (its curvature jumps at the joints).

    Args:
        start: First point (x, y, z) [m].
        direction: Initial tangent (normalised here).
        segments: :class:`Line` and :class:`Arc` pieces in order.
    """

    def __init__(
        self,
        start: Sequence[float],
        direction: Sequence[float],
        segments: Sequence[Line | Arc],
    ) -> None:
        p = np.asarray(start, dtype=float).reshape(-1)
        t = np.asarray(direction, dtype=float).reshape(-1)
        if (
            p.shape != (3,)
            or t.shape != (3,)
            or not np.all(np.isfinite(p))
            or not np.all(np.isfinite(t))
        ):
            raise InvalidValueError("SegmentPath start and direction must be finite 3-vectors")
        if np.linalg.norm(t) < 1e-12:
            raise InvalidValueError("SegmentPath direction must be non-zero")
        if not segments:
            raise InvalidValueError("SegmentPath needs at least one Line or Arc")
        t = t / np.linalg.norm(t)
        self._pieces: list[tuple[float, np.ndarray, np.ndarray, Line | Arc, np.ndarray | None]] = []
        self._centers: list[np.ndarray | None] = []
        s = 0.0
        for k, seg in enumerate(segments):
            if isinstance(seg, Line):
                if not (math.isfinite(seg.length) and seg.length > 0):
                    raise InvalidValueError(
                        f"segment {k}: Line length must be > 0 [m], got {seg.length}"
                    )
                self._pieces.append((s, p.copy(), t.copy(), seg, None))
                self._centers.append(None)
                p = p + seg.length * t
            elif isinstance(seg, Arc):
                axis = np.asarray(seg.axis, dtype=float)
                if not (
                    math.isfinite(seg.radius)
                    and seg.radius > 0
                    and math.isfinite(seg.angle)
                    and seg.angle != 0
                ):
                    raise InvalidValueError(
                        f"segment {k}: Arc needs radius > 0 [m] and angle != 0 [rad], got {seg}"
                    )
                if axis.shape != (3,) or np.linalg.norm(axis) < 1e-12:
                    raise InvalidValueError(f"segment {k}: Arc axis must be a non-zero 3-vector")
                axis = axis / np.linalg.norm(axis)
                if abs(axis @ t) > 1e-9:
                    raise InvalidValueError(
                        f"segment {k}: Arc axis {axis.tolist()} is not perpendicular to the "
                        f"tangent {t.tolist()}"
                    )
                center = p + math.copysign(seg.radius, seg.angle) * np.cross(axis, t)
                self._pieces.append((s, p.copy(), t.copy(), seg, axis))
                self._centers.append(center)
                R = pin.exp3(axis * seg.angle)
                p = center + R @ (p - center)
                t = R @ t
            else:
                raise InvalidValueError(
                    f"segment {k}: expected a Line or an Arc, got {type(seg).__name__}"
                )
            s += seg.length
        self._length = s
        self._starts = np.array([piece[0] for piece in self._pieces])

    @property
    def start(self) -> float:
        return 0.0

    @property
    def end(self) -> float:
        return self._length

    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return self._length

    @property
    def segments(self) -> tuple[Line | Arc, ...]:
        """The pieces, in order."""
        return tuple(piece[3] for piece in self._pieces)

    def piece_at(self, u: float) -> int:
        """Index of the segment that contains arc length u [m] (clipped to the path)."""
        u = min(max(float(u), 0.0), self._length)
        return max(0, int(np.searchsorted(self._starts, u, side="right")) - 1)

    def piece_start(self, k: int) -> tuple[float, np.ndarray, np.ndarray]:
        """(arc length [m], point [m], unit tangent) where segment k starts."""
        s0, p0, t0, _, _ = self._pieces[k]
        return s0, p0.copy(), t0.copy()

    def piece_axis(self, k: int) -> np.ndarray | None:
        """Unit turning axis of segment k (None for a line)."""
        axis = self._pieces[k][4]
        return None if axis is None else axis.copy()

    def _local(self, u: float) -> tuple[int, float]:
        k = self.piece_at(u)
        return k, min(max(float(u), 0.0), self._length) - self._pieces[k][0]

    def point(self, u: float) -> np.ndarray:
        k, sigma = self._local(u)
        _, p0, t0, seg, axis = self._pieces[k]
        if axis is None:
            return p0 + sigma * t0
        assert isinstance(seg, Arc)
        center = self._centers[k]
        turn = math.copysign(sigma / seg.radius, seg.angle)
        return center + pin.exp3(axis * turn) @ (p0 - center)

    def sample(self, u: Sequence[float] | np.ndarray) -> np.ndarray:
        """Positions (N, 3) [m] at the arc lengths u: :meth:`point` vectorised, the arcs
        turned by Rodrigues' formula.
        """
        u = np.asarray(u, dtype=float)
        if u.ndim != 1 or not np.all(np.isfinite(u)):
            raise InvalidValueError("path parameters must be a finite 1-D sequence")
        u = np.clip(u, 0.0, self._length)
        k = np.maximum(0, np.searchsorted(self._starts, u, side="right") - 1)
        out = np.empty((u.size, 3))
        for j, (s0, p0, t0, seg, axis) in enumerate(self._pieces):
            sel = k == j
            sigma = u[sel] - s0
            if axis is None:
                out[sel] = p0 + sigma[:, None] * t0
                continue
            center = self._centers[j]
            turn = np.copysign(sigma / seg.radius, seg.angle)[:, None]
            v = p0 - center
            # R(a, θ) v = v cos θ + (a × v) sin θ + a (a·v)(1 − cos θ)
            out[sel] = (center + v * np.cos(turn) + np.cross(axis, v) * np.sin(turn)
                        + axis * (axis @ v) * (1.0 - np.cos(turn)))  # fmt: skip
        return out

    def derivative(self, u: float) -> np.ndarray:
        """Unit tangent at arc length u."""
        k, sigma = self._local(u)
        _, _, t0, seg, axis = self._pieces[k]
        if axis is None:
            return t0.copy()
        assert isinstance(seg, Arc)
        turn = math.copysign(sigma / seg.radius, seg.angle)
        return pin.exp3(axis * turn) @ t0

    def __repr__(self) -> str:
        return f"SegmentPath(length={self._length:.4f}, segments={len(self._pieces)})"
