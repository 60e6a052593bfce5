"""Platform tracks: planar curves parametrised by arc length (SPEC section 7).

A track fixes the platform's path but not where on it the platform is at each instant.
The platform pose on a track at arc length s is the track point and its tangent heading;
the signed curvature κ(s) ties the heading rate to the speed, φ̇ = κ Ṡ (Eq. 6.1 with the
signed curvature of Errata 5).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from ..errors import InvalidValueError

__all__ = ["GraphTrack", "SineTrack", "Track"]

# 8-point Gauss-Legendre rule on [-1, 1]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


class Track(ABC):
    """A planar curve parametrised by arc length s ∈ [0, length] [m]."""

    @property
    @abstractmethod
    def length(self) -> float:
        """Total arc length [m]."""

    @abstractmethod
    def point(self, s: float) -> np.ndarray:
        """Track point (x, y) [m] at arc length s [m]."""

    @abstractmethod
    def heading(self, s: float) -> float:
        """Tangent heading [rad] at arc length s [m]."""

    @abstractmethod
    def curvature(self, s: float) -> float:
        """Signed curvature κ [1/m] at arc length s (positive: turning left)."""

    @abstractmethod
    def curvature_rate(self, s: float) -> float:
        """dκ/ds [1/m²] at arc length s [m]."""

    def max_curvature(self) -> float:
        """An upper bound of |κ| over the track [1/m] (inf: none known; a track may give
        one, which lets the solver skip braking for turns it cannot reach).
        """
        return math.inf

    def curvature_jumps(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the curvature jumps: (arc lengths [m], κ after − κ before [1/m]), in
        order of s; none by default (a curvature continuous along the track). A track
        whose curvature jumps (a line meeting an arc) lists them, so that the solver
        slows the platform before it, where its yaw rate must change at once
        (:func:`wmra.limits.rate_bounds.junction_speed_cap`).
        """
        return np.zeros(0), np.zeros(0)

    @abstractmethod
    def arclength_of(self, x: float, y: float) -> float:
        """Arc length [m] of the track point nearest to (x, y) [m]."""

    def arclength_of_many(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`arclength_of` for arrays of points [m] (a track may vectorise it)."""
        return np.array([self.arclength_of(a, b) for a, b in zip(x, y, strict=True)])

    def poses(self, s: np.ndarray) -> np.ndarray:
        """:meth:`pose` at each arc length of ``s`` [m]: (len(s), 3) (a track may
        vectorise it).
        """
        return np.array([self.pose(v) for v in np.asarray(s, dtype=float)]).reshape(-1, 3)

    def pose(self, s: float) -> np.ndarray:
        """Platform pose ``[x, y, phi]`` [m, m, rad] on the track at arc length s [m]."""
        p = self.point(s)
        return np.array([p[0], p[1], self.heading(s)])


class GraphTrack(Track):
    """A track that is the graph y = f(x) over x ∈ [x_start, x_end], travelled toward +x.

    Subclasses give f and its first three derivatives. Arc lengths are integrated with
    Gauss-Legendre quadrature (exact to round-off for smooth f), and x(s) is inverted by
    Newton's method, so points, headings and curvatures are consistent to ~1e-12.

    Args:
        x_start: First x of the track [m].
        x_end: Last x of the track [m].
        segments: Quadrature segments of the arc-length table.
    """

    def __init__(self, x_start: float, x_end: float, segments: int = 2000) -> None:
        if not (math.isfinite(x_start) and math.isfinite(x_end) and x_end > x_start):
            raise InvalidValueError(
                f"a track needs finite x_start < x_end [m], got {x_start}, {x_end}"
            )
        self.x_start = float(x_start)
        self.x_end = float(x_end)
        self._knots = np.linspace(self.x_start, self.x_end, segments + 1)
        pieces = self._integrals(self._knots[:-1], self._knots[1:])
        self._s_knots = np.concatenate([[0.0], np.cumsum(pieces)])
        self._x_cache: dict[float, float] = {}

    # f and its derivatives, to be provided
    @abstractmethod
    def f(self, x: float) -> float:
        """y = f(x) [m]."""

    @abstractmethod
    def df(self, x: float) -> float:
        """f'(x)."""

    @abstractmethod
    def ddf(self, x: float) -> float:
        """f''(x) [1/m]."""

    @abstractmethod
    def dddf(self, x: float) -> float:
        """f'''(x) [1/m²]."""

    def _speed(self, x: float | np.ndarray) -> float | np.ndarray:
        return np.sqrt(1.0 + np.square(self.df(x)))

    def _integral(self, a: float, b: float) -> float:
        half, mid = 0.5 * (b - a), 0.5 * (b + a)
        return float(half * np.dot(_GL_W, self._speed(mid + half * _GL_X)))

    def _integrals(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """:meth:`_integral` over arrays of intervals."""
        half, mid = 0.5 * (b - a), 0.5 * (b + a)
        return half * (self._speed(mid[:, None] + half[:, None] * _GL_X[None, :]) @ _GL_W)

    @property
    def length(self) -> float:
        return float(self._s_knots[-1])

    def s_of_x(self, x: float) -> float:
        """Arc length [m] from the start to abscissa x [m]."""
        x = min(max(float(x), self.x_start), self.x_end)
        i = min(int(np.searchsorted(self._knots, x, side="right")) - 1, len(self._knots) - 2)
        return float(self._s_knots[i] + self._integral(self._knots[i], x))

    def x_of_s(self, s: float) -> float:
        """Abscissa x [m] at arc length s [m] (s clipped to [0, length])."""
        s = min(max(float(s), 0.0), self.length)
        # point, heading and curvature at one s each invert it: remember the last few
        cached = self._x_cache.get(s)
        if cached is not None:
            return cached
        x = self._invert(s)
        if len(self._x_cache) >= 8:
            self._x_cache.pop(next(iter(self._x_cache)))
        self._x_cache[s] = x
        return x

    def _invert(self, s: float) -> float:
        x = float(np.interp(s, self._s_knots, self._knots))
        for _ in range(8):
            step = (self.s_of_x(x) - s) / float(self._speed(x))
            x = min(max(x - step, self.x_start), self.x_end)
            if abs(step) < 1e-14:
                break
        return x

    def point(self, s: float) -> np.ndarray:
        x = self.x_of_s(s)
        return np.array([x, self.f(x)])

    def heading(self, s: float) -> float:
        return math.atan(self.df(self.x_of_s(s)))

    def curvature(self, s: float) -> float:
        x = self.x_of_s(s)
        return float(self.ddf(x) / (1.0 + self.df(x) ** 2) ** 1.5)

    def curvature_rate(self, s: float) -> float:
        x = self.x_of_s(s)
        d1, d2, d3 = self.df(x), self.ddf(x), self.dddf(x)
        g = 1.0 + d1 * d1
        dkappa_dx = d3 / g**1.5 - 3.0 * d1 * d2 * d2 / g**2.5
        return float(dkappa_dx / math.sqrt(g))

    def arclength_of(self, x: float, y: float) -> float:
        """Arc length of the nearest track point, searched near the abscissa x."""
        # Newton on the squared distance in x, started at x itself (exact on the track).
        u = min(max(float(x), self.x_start), self.x_end)
        for _ in range(20):
            fx, d1, d2 = self.f(u), self.df(u), self.ddf(u)
            grad = (u - x) + (fx - y) * d1
            hess = 1.0 + d1 * d1 + (fx - y) * d2
            if hess <= 0:
                break
            step = grad / hess
            u = min(max(u - step, self.x_start), self.x_end)
            if abs(step) < 1e-14:
                break
        return self.s_of_x(u)

    def s_of_x_many(self, x: np.ndarray) -> np.ndarray:
        """:meth:`s_of_x` for an array of abscissae [m]."""
        x = np.clip(np.asarray(x, dtype=float), self.x_start, self.x_end)
        i = np.minimum(np.searchsorted(self._knots, x, side="right") - 1, len(self._knots) - 2)
        return self._s_knots[i] + self._integrals(self._knots[i], x)

    def x_of_s_many(self, s: np.ndarray) -> np.ndarray:
        """:meth:`x_of_s` for an array of arc lengths [m]: the same Newton iteration,
        vectorised (a value stops once its step is below 1e-14).
        """
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        x = np.interp(s, self._s_knots, self._knots)
        active = np.ones(s.shape, dtype=bool)
        for _ in range(8):
            step = np.where(active, (self.s_of_x_many(x) - s) / self._speed(x), 0.0)
            x = np.where(active, np.clip(x - step, self.x_start, self.x_end), x)
            active &= np.abs(step) >= 1e-14
            if not active.any():
                break
        return x

    def poses(self, s: np.ndarray) -> np.ndarray:
        x = self.x_of_s_many(s)
        return np.column_stack([x, self.f(x), np.arctan(self.df(x))])

    def arclength_of_many(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`arclength_of` for arrays of points: the same Newton iteration, vectorised
        (a point stops when its step is below 1e-14 or the distance is not convex there).
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if x.size <= 4:  # a few points: the scalar search costs less than numpy's overhead
            return np.array([self.arclength_of(a, b) for a, b in zip(x, y, strict=True)])
        u = np.clip(x, self.x_start, self.x_end)
        active = np.ones(u.shape, dtype=bool)
        for _ in range(20):
            fx, d1, d2 = self.f(u), self.df(u), self.ddf(u)
            grad = (u - x) + (fx - y) * d1
            hess = 1.0 + d1 * d1 + (fx - y) * d2
            active &= hess > 0
            step = np.where(active, grad / np.where(hess > 0, hess, 1.0), 0.0)
            u = np.where(active, np.clip(u - step, self.x_start, self.x_end), u)
            active &= np.abs(step) >= 1e-14
            if not active.any():
                break
        return self.s_of_x_many(u)


class SineTrack(GraphTrack):
    """The dissertation's track y = d + a sin(πx/f) (Errata 6), x ∈ [x_start, x_end].

    Args:
        d: Offset [m].
        a: Amplitude [m].
        f: Half-period [m].
        x_start: First x [m].
        x_end: Last x [m].
    """

    def __init__(self, d: float, a: float, f: float, x_start: float, x_end: float) -> None:
        if not (math.isfinite(f) and f != 0.0 and math.isfinite(a) and math.isfinite(d)):
            raise InvalidValueError(
                f"SineTrack needs finite d, a and f != 0 [m], got {d}, {a}, {f}"
            )
        self.d, self.a, self.w = float(d), float(a), math.pi / float(f)
        self.half_period = float(f)
        super().__init__(x_start, x_end)

    def max_curvature(self) -> float:
        """|κ| = |f''| / (1 + f'²)^(3/2) ≤ |a| ω² [1/m] (at f' = 0)."""
        return abs(self.a) * self.w * self.w

    def f(self, x):
        return self.d + self.a * np.sin(self.w * x)

    def df(self, x):
        return self.a * self.w * np.cos(self.w * x)

    def ddf(self, x):
        return -self.a * self.w**2 * np.sin(self.w * x)

    def dddf(self, x):
        return -self.a * self.w**3 * np.cos(self.w * x)

    def __repr__(self) -> str:
        return (
            f"SineTrack(d={self.d}, a={self.a}, f={self.half_period}, "
            f"x_start={self.x_start}, x_end={self.x_end})"
        )
