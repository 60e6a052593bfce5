"""End-effector position paths: 3-D curves over a progress parameter u."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from ..errors import InvalidValueError

__all__ = ["Path", "SinePath"]


class Path(ABC):
    """A 3-D curve p(u) for u ∈ [start, end]; u is the path's own progress parameter.

    Sampling at equal steps of u gives the waypoints of a resolved-rate run.
    """

    @property
    @abstractmethod
    def start(self) -> float:
        """First value of the parameter u."""

    @property
    @abstractmethod
    def end(self) -> float:
        """Last value of the parameter u."""

    @abstractmethod
    def point(self, u: float) -> np.ndarray:
        """Position (x, y, z) [m] at parameter u."""

    @abstractmethod
    def derivative(self, u: float) -> np.ndarray:
        """dp/du at parameter u."""

    def sample(self, u: Sequence[float] | np.ndarray) -> np.ndarray:
        """Positions (N, 3) [m] at the parameters u."""
        u = np.asarray(u, dtype=float)
        if u.ndim != 1 or not np.all(np.isfinite(u)):
            raise InvalidValueError("path parameters must be a finite 1-D sequence")
        return np.array([self.point(v) for v in u]).reshape(len(u), 3)

    def parameters(self, step: float) -> np.ndarray:
        """Parameters from start to end at spacing ``step`` (the last one is ``end``)."""
        step = float(step)
        span = self.end - self.start
        if not math.isfinite(step) or step <= 0:
            raise InvalidValueError(f"path step must be finite and > 0, got {step}")
        n = max(1, math.ceil(span / step - 1e-9))
        u = self.start + step * np.arange(n + 1)
        u[-1] = self.end
        return u


def _sine(spec: Sequence[float] | None, name: str) -> tuple[float, float, float] | None:
    if spec is None:
        return None
    vals = tuple(float(v) for v in spec)
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals) or vals[2] == 0:
        raise InvalidValueError(
            f"SinePath {name} must be (d, a, f) [m] finite with f != 0, got {spec!r}"
        )
    return vals  # type: ignore[return-value]


class SinePath(Path):
    """The dissertation's sinusoidal path (Errata 6), parametrised by x [m].

        y(x) = d_y + a_y sin(π (x − x0) / f_y),   z(x) = d_z + a_z sin(π (x − x0) / f_z).

    x0 is the start of the path, so (x0, d_y, d_z) is its first point (the dissertation's
    "d is the initial position").

    Args:
        x0: First x [m].
        length: Travel in x [m] (> 0 toward +x, < 0 toward −x).
        y: (d, a, f) of y [m], or None for y = ``y0``.
        z: (d, a, f) of z [m], or None for z = ``z0``.
        y0: Constant y [m] when ``y`` is None.
        z0: Constant z [m] when ``z`` is None.
    """

    def __init__(
        self,
        x0: float,
        length: float,
        *,
        y: Sequence[float] | None = None,
        z: Sequence[float] | None = None,
        y0: float = 0.0,
        z0: float = 0.0,
    ) -> None:
        x0, length = float(x0), float(length)
        if not (math.isfinite(x0) and math.isfinite(length) and length != 0):
            raise InvalidValueError(
                f"SinePath needs finite x0 and length != 0 [m], got {x0}, {length}"
            )
        self.x0, self.length = x0, length
        self.y, self.z = _sine(y, "y"), _sine(z, "z")
        self.y0, self.z0 = float(y0), float(z0)

    @property
    def start(self) -> float:
        return min(self.x0, self.x0 + self.length)

    @property
    def end(self) -> float:
        return max(self.x0, self.x0 + self.length)

    def _value(self, spec: tuple[float, float, float] | None, const: float, x: float) -> float:
        if spec is None:
            return const
        d, a, f = spec
        return d + a * math.sin(math.pi * (x - self.x0) / f)

    def _slope(self, spec: tuple[float, float, float] | None, x: float) -> float:
        if spec is None:
            return 0.0
        _, a, f = spec
        return a * math.pi / f * math.cos(math.pi * (x - self.x0) / f)

    def point(self, u: float) -> np.ndarray:
        return np.array([u, self._value(self.y, self.y0, u), self._value(self.z, self.z0, u)])

    def derivative(self, u: float) -> np.ndarray:
        return np.array([1.0, self._slope(self.y, u), self._slope(self.z, u)])

    def sample(self, u: Sequence[float] | np.ndarray) -> np.ndarray:
        """Positions (N, 3) [m] at the parameters u (vectorised :meth:`point`)."""
        u = np.asarray(u, dtype=float)
        if u.ndim != 1 or not np.all(np.isfinite(u)):
            raise InvalidValueError("path parameters must be a finite 1-D sequence")
        out = np.empty((len(u), 3))
        out[:, 0] = u
        for col, spec, const in ((1, self.y, self.y0), (2, self.z, self.z0)):
            if spec is None:
                out[:, col] = const
            else:
                d, a, f = spec
                out[:, col] = d + a * np.sin(math.pi * (u - self.x0) / f)
        return out

    def __repr__(self) -> str:
        return f"SinePath(x0={self.x0}, length={self.length}, y={self.y}, z={self.z})"
