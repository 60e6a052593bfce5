"""A 2-D occupancy grid from depth points, A* on it, and a line-of-sight path smoother."""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

from ..errors import InvalidValueError

__all__ = ["OccupancyGrid"]


class OccupancyGrid:
    """Square cells over a rectangle of the ground plane; a cell is occupied or free.

    Args:
        origin: World (x, y) of the lower-left corner [m].
        size: Extent (x, y) [m].
        resolution: Cell side [m].
    """

    def __init__(
        self, origin: Sequence[float], size: Sequence[float], resolution: float = 0.05
    ) -> None:
        if not (math.isfinite(resolution) and resolution > 0):
            raise InvalidValueError(f"grid resolution must be > 0 [m], got {resolution}")
        self.origin = np.asarray(origin, dtype=float).reshape(2)
        self.resolution = float(resolution)
        self.shape = (math.ceil(size[1] / resolution), math.ceil(size[0] / resolution))  # rows = y
        self.occupied = np.zeros(self.shape, dtype=bool)

    def cell(self, xy: Sequence[float]) -> tuple[int, int]:
        """(row, col) of a world point."""
        c = (np.asarray(xy, dtype=float) - self.origin) / self.resolution
        return math.floor(c[1]), math.floor(c[0])

    def center(self, rc: tuple[int, int]) -> np.ndarray:
        """World (x, y) of a cell's centre."""
        return self.origin + (np.array([rc[1], rc[0]]) + 0.5) * self.resolution

    def inside(self, rc: tuple[int, int]) -> bool:
        """Whether a cell is on the grid."""
        return 0 <= rc[0] < self.shape[0] and 0 <= rc[1] < self.shape[1]

    def add_points(self, xy: np.ndarray) -> int:
        """Mark the cells of world points (N, 2) occupied; returns how many fell on the grid."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        c = np.floor((xy - self.origin) / self.resolution).astype(int)
        ok = (c[:, 0] >= 0) & (c[:, 0] < self.shape[1]) & (c[:, 1] >= 0) & (c[:, 1] < self.shape[0])
        self.occupied[c[ok, 1], c[ok, 0]] = True
        return int(ok.sum())

    def inflated(self, radius: float) -> np.ndarray:
        """Occupancy grown by ``radius`` [m] (the robot's footprint)."""
        r = math.ceil(radius / self.resolution)
        out = self.occupied.copy()
        rows, cols = np.nonzero(self.occupied)
        for dr in range(-r, r + 1):
            for dc in range(-r, r + 1):
                if dr * dr + dc * dc <= r * r:
                    rr, cc = rows + dr, cols + dc
                    ok = (rr >= 0) & (rr < self.shape[0]) & (cc >= 0) & (cc < self.shape[1])
                    out[rr[ok], cc[ok]] = True
        return out

    def astar(
        self, start: Sequence[float], goal: Sequence[float], blocked: np.ndarray
    ) -> list[tuple[int, int]]:
        """8-connected A* from start to goal (world points) over free cells.

        Raises:
            InvalidValueError: Start or goal off the grid or blocked, or no path.
        """
        s, g = self.cell(start), self.cell(goal)
        for name, rc in (("start", s), ("goal", g)):
            if not self.inside(rc):
                raise InvalidValueError(f"{name} {rc} is off the grid {self.shape}")
            if blocked[rc]:
                raise InvalidValueError(f"{name} cell {rc} is occupied")
        moves = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
        h = lambda rc: math.hypot(rc[0] - g[0], rc[1] - g[1])  # noqa: E731
        open_heap = [(h(s), 0.0, s)]
        came: dict[tuple[int, int], tuple[int, int]] = {}
        cost = {s: 0.0}
        while open_heap:
            _, c, rc = heapq.heappop(open_heap)
            if rc == g:
                path = [rc]
                while rc in came:
                    rc = came[rc]
                    path.append(rc)
                return path[::-1]
            if c > cost[rc]:
                continue
            for dr, dc, step in moves:
                nb = (rc[0] + dr, rc[1] + dc)
                if not self.inside(nb) or blocked[nb]:
                    continue
                nc = c + step
                if nc < cost.get(nb, math.inf):
                    cost[nb] = nc
                    came[nb] = rc
                    heapq.heappush(open_heap, (nc + h(nb), nc, nb))
        raise InvalidValueError("no path from start to goal on the grid")

    def line_free(self, a: tuple[int, int], b: tuple[int, int], blocked: np.ndarray) -> bool:
        """Whether the straight segment between two cells crosses only free cells."""
        n = max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2 + 1
        for t in np.linspace(0.0, 1.0, n):
            rc = (round(a[0] + t * (b[0] - a[0])), round(a[1] + t * (b[1] - a[1])))
            if blocked[rc]:
                return False
        return True

    def smooth(self, path: list[tuple[int, int]], blocked: np.ndarray) -> list[np.ndarray]:
        """Waypoints (world) of the path with every line-of-sight shortcut taken."""
        if not path:
            return []
        out = [path[0]]
        i = 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and not self.line_free(path[i], path[j], blocked):
                j -= 1
            out.append(path[j])
            i = j
        return [self.center(rc) for rc in out]
