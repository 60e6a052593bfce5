"""A planar track of straight lines and circular arcs (e.g. to drive around an obstacle)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import InvalidValueError
from .segments import Arc, Line, SegmentPath
from .track import Track

__all__ = ["SegmentTrack"]


class SegmentTrack(Track):
    """Lines and arcs in the ground plane; curvature ±1/r on arcs, 0 on lines.

    Unlike a :class:`GraphTrack` it need not be a graph y = f(x). The heading is the
    start heading plus the angle turned so far (never wrapped).

    Args:
        start: First point (x, y) [m].
        heading: Initial heading [rad].
        segments: :class:`Line` and :class:`Arc` pieces; an arc's angle > 0 turns left.
            Arcs must turn about the vertical (their ``axis`` is ignored).
    """

    def __init__(
        self, start: Sequence[float], heading: float, segments: Sequence[Line | Arc]
    ) -> None:
        start = np.asarray(start, dtype=float).reshape(-1)
        if start.shape != (2,) or not math.isfinite(heading):
            raise InvalidValueError(
                "SegmentTrack needs a start (x, y) [m] and a finite heading [rad]"
            )
        flat = [Arc(s.radius, s.angle) if isinstance(s, Arc) else s for s in segments]
        self._path = SegmentPath(
            [start[0], start[1], 0.0], [math.cos(heading), math.sin(heading), 0.0], flat
        )
        self._heading0 = float(heading)
        turned = [0.0]
        for seg in flat:
            turned.append(turned[-1] + (seg.angle if isinstance(seg, Arc) else 0.0))
        self._turned = turned
        # planar data per piece: (s0, x0, y0, heading0, length, radius or 0, sign, cx, cy)
        self._planar = []
        for k, seg in enumerate(flat):
            s0, p0, _ = self._path.piece_start(k)
            h0 = self._heading0 + turned[k]
            if isinstance(seg, Arc):
                sign = 1.0 if seg.angle > 0 else -1.0
                cx = p0[0] - sign * seg.radius * math.sin(h0)
                cy = p0[1] + sign * seg.radius * math.cos(h0)
                self._planar.append((s0, p0[0], p0[1], h0, seg.length, seg.radius, sign, cx, cy))
            else:
                self._planar.append((s0, p0[0], p0[1], h0, seg.length, 0.0, 0.0, 0.0, 0.0))

    def _eval(self, k: int, sigma: float) -> tuple[float, float, float]:
        """(x, y, heading) at distance sigma into piece k."""
        _, x0, y0, h0, _, r, sign, cx, cy = self._planar[k]
        if r == 0.0:
            return x0 + sigma * math.cos(h0), y0 + sigma * math.sin(h0), h0
        h = h0 + sign * sigma / r
        return cx + sign * r * math.sin(h), cy - sign * r * math.cos(h), h

    def _locate(self, s: float) -> tuple[int, float]:
        s = min(max(float(s), 0.0), self.length)
        k = self._path.piece_at(s)
        return k, s - self._planar[k][0]

    @property
    def path(self) -> SegmentPath:
        """The track as a 3-D :class:`SegmentPath` at z = 0."""
        return self._path

    @property
    def length(self) -> float:
        return self._path.length

    def point(self, s: float) -> np.ndarray:
        x, y, _ = self._eval(*self._locate(s))
        return np.array([x, y])

    def heading(self, s: float) -> float:
        return self._eval(*self._locate(s))[2]

    def pose(self, s: float) -> np.ndarray:
        return np.array(self._eval(*self._locate(s)))

    def poses(self, s: np.ndarray) -> np.ndarray:
        """:meth:`pose` at each arc length of ``s`` (vectorised)."""
        s = np.clip(np.asarray(s, dtype=float).reshape(-1), 0.0, self.length)
        P = np.array(self._planar).reshape(-1, 9)
        k = np.maximum(0, np.searchsorted(P[:, 0], s, side="right") - 1)
        s0, x0, y0, h0, _, r, sign, cx, cy = P[k].T
        sigma = s - s0
        line = r == 0.0
        h = np.where(line, h0, h0 + sign * sigma / np.where(line, 1.0, r))
        x = np.where(line, x0 + sigma * np.cos(h0), cx + sign * r * np.sin(h))
        y = np.where(line, y0 + sigma * np.sin(h0), cy - sign * r * np.cos(h))
        return np.column_stack([x, y, h])

    def curvature(self, s: float) -> float:
        seg = self._path.segments[self._path.piece_at(s)]
        return math.copysign(1.0 / seg.radius, seg.angle) if isinstance(seg, Arc) else 0.0

    def curvature_rate(self, s: float) -> float:
        return 0.0

    def curvature_jumps(self) -> tuple[np.ndarray, np.ndarray]:
        """Each joint of two pieces whose curvatures differ: (its arc length [m], the
        change κ_after − κ_before [1/m]).
        """
        kappa = [p[6] / p[5] if p[5] > 0.0 else 0.0 for p in self._planar]
        at = [k for k in range(1, len(kappa)) if kappa[k] != kappa[k - 1]]
        return (np.array([self._planar[k][0] for k in at], dtype=float),
                np.array([kappa[k] - kappa[k - 1] for k in at], dtype=float))  # fmt: skip

    def max_curvature(self) -> float:
        """The tightest arc's 1/radius [1/m] (0 on lines alone)."""
        return max((1.0 / p[5] for p in self._planar if p[5] > 0.0), default=0.0)

    def arclength_of(self, x: float, y: float) -> float:
        """Arc length of the nearest point, projecting exactly onto every segment."""
        x, y = float(x), float(y)
        best, best_s = math.inf, 0.0
        for k, (s0, x0, y0, h0, length, r, sign, cx, cy) in enumerate(self._planar):
            if r == 0.0:
                along = (x - x0) * math.cos(h0) + (y - y0) * math.sin(h0)
                candidates = (min(max(along, 0.0), length),)
            else:
                a0 = math.atan2(y0 - cy, x0 - cx)
                turn = (sign * (math.atan2(y - cy, x - cx) - a0)) % (2 * math.pi)
                candidates = (0.0, length, turn * r) if turn * r <= length else (0.0, length)
            for sigma in candidates:
                px, py, _ = self._eval(k, sigma)
                dist = math.hypot(px - x, py - y)
                if dist < best - 1e-12:
                    best, best_s = dist, s0 + sigma
        return best_s

    def arclength_of_many(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`arclength_of` for arrays of points: the same candidates in the same order,
        each evaluated for all points at once.
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if x.size <= 4:  # a few points: the scalar search costs less than numpy's overhead
            return np.array([self.arclength_of(a, b) for a, b in zip(x, y, strict=True)])
        best = np.full(x.shape, math.inf)
        best_s = np.zeros(x.shape)
        for s0, x0, y0, h0, length, r, sign, cx, cy in self._planar:
            if r == 0.0:
                along = (x - x0) * math.cos(h0) + (y - y0) * math.sin(h0)
                candidates = [(np.clip(along, 0.0, length), None)]
            else:
                a0 = math.atan2(y0 - cy, x0 - cx)
                turn = np.mod(sign * (np.arctan2(y - cy, x - cx) - a0), 2 * math.pi)
                inside = turn * r <= length
                candidates = [(np.zeros(x.shape), None), (np.full(x.shape, length), None),
                              (turn * r, inside)]  # fmt: skip
            for sigma, valid in candidates:
                if r == 0.0:
                    px, py = x0 + sigma * math.cos(h0), y0 + sigma * math.sin(h0)
                else:
                    h = h0 + sign * sigma / r
                    px, py = cx + sign * r * np.sin(h), cy - sign * r * np.cos(h)
                dist = np.hypot(px - x, py - y)
                better = dist < best - 1e-12
                if valid is not None:
                    better &= valid
                best = np.where(better, dist, best)
                best_s = np.where(better, s0 + sigma, best_s)
        return best_s

    def __repr__(self) -> str:
        return f"SegmentTrack(length={self.length:.4f}, segments={len(self._path.segments)})"
