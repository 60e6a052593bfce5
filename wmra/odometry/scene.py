"""A scene of axis-aligned boxes, ray cast in plain numpy: the same depth on any machine.

Open3D's ray casting (Embree) picks its SIMD code by the CPU, so its hit distances can
differ in the last bits between machines, and the Kinect's disparity quantisation turns
a last-bit difference at a rounding boundary into a whole quantisation step. The rooms
of the experiments are boxes, so they are cast here with the slab test in numpy's
elementwise arithmetic (IEEE, no fused multiply-adds, no BLAS), whose results do not
depend on the machine. A triangle mesh (:meth:`BoxScene.mesh`) is still available for
viewers and for :class:`~wmra.odometry.sensor.DepthCamera` given any Open3D mesh.

Slab test (Kay and Kajiya 1986): for the ray o + t d and the box [lo, hi],
t_near = maxᵢ min(tᵢ¹, tᵢ²) and t_far = minᵢ max(tᵢ¹, tᵢ²) with
tᵢ¹ = (loᵢ − oᵢ)/dᵢ, tᵢ² = (hiᵢ − oᵢ)/dᵢ; it hits at t_near if t_near ≤ t_far and
t_near > 0, where the face's normal is along the axis attaining t_near.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ..errors import InvalidValueError

__all__ = ["BoxScene"]

#: A box corner (x, y, z) [m]
Corner = Sequence[float] | np.ndarray


class BoxScene:
    """Axis-aligned boxes.

    Args:
        boxes: (lo, hi) corner pairs, each (x, y, z) [m], lo < hi on every axis.
    """

    def __init__(self, boxes: Iterable[tuple[Corner, Corner]] = ()) -> None:
        self._lo: list[np.ndarray] = []
        self._hi: list[np.ndarray] = []
        for lo, hi in boxes:
            self.add(lo, hi)

    def add(self, lo: Corner, hi: Corner) -> BoxScene:
        """Add the box [lo, hi] [m]; returns the scene."""
        lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if lo_a.shape != (3,) or hi_a.shape != (3,) or not np.all(lo_a < hi_a):
            raise InvalidValueError(f"a box needs lo < hi on x, y and z [m], got {lo}, {hi}")
        self._lo.append(lo_a)
        self._hi.append(hi_a)
        return self

    def add_box(self, size: Sequence[float], corner: Sequence[float]) -> BoxScene:
        """Add a box of (w, d, h) [m] at its (x, y, z) minimum corner [m]."""
        c = np.asarray(corner, dtype=float)
        return self.add(c, c + np.asarray(size, dtype=float))

    def __len__(self) -> int:
        return len(self._lo)

    @property
    def bounds(self) -> np.ndarray:
        """(n, 2, 3) the boxes' (lo, hi) corners [m]."""
        return np.array([[lo, hi] for lo, hi in zip(self._lo, self._hi, strict=True)])

    def cast(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest hits of rays from one origin.

        Args:
            origin: (3,) ray origin [m].
            dirs: (n, 3) ray directions (any length; t is in their units).

        Returns:
            t: (n,) hit parameter (inf: no hit); normals: (n, 3) the unit face normals
            (zero where nothing is hit), facing the ray.
        """
        dirs = np.asarray(dirs, dtype=float)
        o = np.asarray(origin, dtype=float).reshape(3)
        with np.errstate(divide="ignore"):
            inv = [1.0 / dirs[:, i] for i in range(3)]
        best = np.full(len(dirs), np.inf)
        which = np.full(len(dirs), -1)
        for b, (lo, hi) in enumerate(zip(self._lo, self._hi, strict=True)):
            near, far = self._slab(inv, lo - o, hi - o)
            hit = (near <= far) & (near > 0.0) & (near < best)
            best[hit] = near[hit]
            which[hit] = b
        normals = np.zeros_like(dirs)
        for b, (lo, hi) in enumerate(zip(self._lo, self._hi, strict=True)):
            rows = np.nonzero(which == b)[0]
            if rows.size:
                t_min = [self._lower(inv[i][rows], lo[i] - o[i], hi[i] - o[i]) for i in range(3)]
                axis = np.argmax(np.stack(t_min, axis=1), axis=1)
                normals[rows, axis] = -np.sign(dirs[rows, axis])
        return best, normals

    @staticmethod
    def _lower(inv: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """min(t¹, t²) of one axis (fmin: the NaN of 0 · inf loses)."""
        with np.errstate(invalid="ignore"):
            out: np.ndarray = np.fmin(lo * inv, hi * inv)
        return out

    @classmethod
    def _slab(
        cls, inv: list[np.ndarray], lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """t_near and t_far of every ray for one box, the origin moved to 0."""
        near = far = None
        for i in range(3):
            with np.errstate(invalid="ignore"):
                t1, t2 = lo[i] * inv[i], hi[i] * inv[i]
            lower, upper = np.fmin(t1, t2), np.fmax(t1, t2)
            near = lower if near is None else np.fmax(near, lower)
            far = upper if far is None else np.fmin(far, upper)
        assert near is not None and far is not None
        return near, far

    def mesh(self) -> Any:
        """The scene as one Open3D triangle mesh (needs open3d)."""
        from .threads import open3d

        o3d = open3d()
        mesh = o3d.geometry.TriangleMesh()
        for lo, hi in zip(self._lo, self._hi, strict=True):
            b = o3d.geometry.TriangleMesh.create_box(*(hi - lo))
            b.translate(lo)
            mesh += b
        mesh.compute_triangle_normals()
        return mesh
