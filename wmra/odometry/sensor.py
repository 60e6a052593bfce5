"""A simulated Kinect v1 on the platform: ray casting (Open3D) in an indoor room.

The depth image is cast from the *true* camera pose T_world_K = T_world_P · T_PK
(ground truth is the simulator's pose), then degraded like a Kinect v1:

- axial noise σ(z) = 1.2 mm + 1.9 mm · (z − 0.4 m)² / m² (Nguyen et al. 2012);
- disparity quantisation to 1/8 px: z = f b / (round(8 f b / z) / 8), b = 7.5 cm;
- range limits [0.5, 4.5] m, dropouts at grazing incidence (> 75°) and at random.

Rays R K⁻¹ [u, v, 1]ᵀ are not normalised, so the hit distance is the z-depth directly.
Camera axes are optical (x right, y down, z forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidValueError
from .scene import BoxScene
from .threads import open3d

__all__ = ["BoxScene", "DepthCamera", "Intrinsics", "build_room", "camera_mount"]

_BASELINE = 0.075  # Kinect v1 projector-camera baseline [m]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics [px].

    Args:
        width: Image width [px].
        height: Image height [px].
        fx: Focal length along x [px].
        fy: Focal length along y [px].
        cx: Principal point x [px].
        cy: Principal point y [px].
    """

    width: int = 640
    height: int = 480
    fx: float = 525.0
    fy: float = 525.0
    cx: float = 319.5
    cy: float = 239.5

    @property
    def K(self) -> np.ndarray:
        """3 × 3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, factor: float) -> Intrinsics:
        """The same camera at another resolution (0.5: QVGA)."""
        return Intrinsics(
            round(self.width * factor),
            round(self.height * factor),
            self.fx * factor,
            self.fy * factor,
            (self.cx + 0.5) * factor - 0.5,
            (self.cy + 0.5) * factor - 0.5,
        )


def camera_mount(
    forward: float = 0.25, height: float = 0.9, pitch_down: float = math.radians(15.0)
) -> np.ndarray:
    """T_PK: the camera frame in the platform frame (4 × 4).

    Args:
        forward: Camera ahead of the axle [m].
        height: Camera above the platform frame P [m] (P is at axle height).
        pitch_down: Downward pitch [rad].
    """
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    t = -pitch_down
    rx = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    T = np.eye(4)
    T[:3, :3] = base @ rx
    T[:3, 3] = [forward, 0.0, height]
    return T


def build_room(
    size: tuple[float, float] = (5.0, 5.0),
    center: tuple[float, float] = (1.0, 1.0),
    height: float = 2.6,
    furniture: bool = True,
):
    """An indoor room of boxes (:class:`BoxScene`): floor, four walls and furniture.

    Args:
        size: Inner size (x, y) [m]. In a 7 m room the far walls are 4 m away, where the
            Kinect's noise (2.6 cm) and quantisation (5 cm) swamp ICP (measured: 8-13 mm
            per 2 cm step against 0.4-2.8 mm in the 5 m room).
        center: Room centre (x, y) [m] in the world frame.
        height: Wall height [m].
        furniture: Add tables, shelves, cabinets and columns along the walls.
    """
    sx, sy = size
    cx, cy = center
    x0, y0 = cx - sx / 2, cy - sy / 2
    scene = BoxScene()

    def box(w, d, h, x, y, z=0.0):
        scene.add_box((w, d, h), (x, y, z))

    t = 0.1
    box(sx + 2 * t, sy + 2 * t, t, x0 - t, y0 - t, -t)  # floor
    box(sx + 2 * t, t, height, x0 - t, y0 - t)  # walls
    box(sx + 2 * t, t, height, x0 - t, y0 + sy)
    box(t, sy, height, x0 - t, y0)
    box(t, sy, height, x0 + sx, y0)
    if furniture:
        # (w, d, h, x, y) in a 5 m room from its south-west corner, along the walls and
        # clear of the square path's strip; positions scale with the room's size
        fx, fy = sx / 5.0, sy / 5.0
        items = [
            (w, d, h, x0 + x * fx, y0 + y * fy)
            for w, d, h, x, y in (
                (1.2, 0.6, 0.75, 1.5, 0.0),  # table, south wall
                (0.4, 1.8, 1.9, 0.0, 1.7),  # shelf, west wall
                (0.8, 0.5, 1.0, 3.3, 4.5),  # cabinet, north wall
                (0.4, 0.4, 2.6, 4.5, 2.0),  # column, east wall
                (0.6, 0.6, 0.45, 4.4, 3.7),  # box, east wall
                (1.6, 0.4, 1.2, 0.7, 4.6),  # sideboard, north wall
                (0.5, 1.0, 0.9, 4.5, 0.3),  # desk, east wall
                (0.7, 0.7, 0.5, 3.5, 0.0),  # crate, south wall
                (0.6, 0.6, 0.8, 0.0, 0.0),  # chair, south-west corner
            )
        ]
        for w, d, h, x, y in items:
            box(w, d, h, x, y)
    return scene


def _compose(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B of two 4 × 4 transforms in Python floats (the same bits on every machine)."""
    a, b = A.tolist(), B.tolist()
    rows = [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]
    return np.array(rows)


class DepthCamera:
    """A depth camera ray-casting a static scene.

    Args:
        mesh: The scene: a :class:`BoxScene` (e.g. :func:`build_room`; cast in numpy, the
            same on every machine) or any Open3D legacy triangle mesh (cast by Embree,
            whose last bits may depend on the CPU).
        intrinsics: Pinhole intrinsics.
        T_PK: Camera frame in the platform frame (:func:`camera_mount`).
        z_range: Valid depths [m].
        noise: Apply the Kinect noise, quantisation and dropouts.
        dropout: Random dropout probability per pixel.
        max_incidence_deg: Rays hitting at a larger incidence angle return nothing [deg].
    """

    def __init__(
        self,
        mesh,
        intrinsics: Intrinsics | None = None,
        T_PK: np.ndarray | None = None,
        *,
        z_range: tuple[float, float] = (0.5, 4.5),
        noise: bool = True,
        dropout: float = 0.01,
        max_incidence_deg: float = 75.0,
    ) -> None:
        self.intrinsics = intrinsics or Intrinsics()
        self.T_PK = camera_mount() if T_PK is None else np.asarray(T_PK, dtype=float).copy()
        if self.T_PK.shape != (4, 4):
            raise InvalidValueError(f"T_PK must be 4 x 4, got {self.T_PK.shape}")
        if not (0 < z_range[0] < z_range[1]):
            raise InvalidValueError(f"z_range must be 0 < near < far [m], got {z_range}")
        self.z_range = (float(z_range[0]), float(z_range[1]))
        self.noise = bool(noise)
        self.dropout = float(dropout)
        self.cos_incidence = math.cos(math.radians(max_incidence_deg))
        self._boxes = mesh if isinstance(mesh, BoxScene) else None
        if self._boxes is None:
            o3d = open3d()
            self._scene = o3d.t.geometry.RaycastingScene()
            self._scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        intr = self.intrinsics
        u, v = np.meshgrid(np.arange(intr.width, dtype=float), np.arange(intr.height, dtype=float))
        # K⁻¹ [u, v, 1] elementwise (z-component 1: the hit parameter is the depth)
        self._dirs_cam = np.stack(
            [(u.ravel() - intr.cx) / intr.fx, (v.ravel() - intr.cy) / intr.fy, np.ones(u.size)],
            axis=1,
        )
        self._dir_norms = np.linalg.norm(self._dirs_cam, axis=1)  # rotations keep them
        self._grids: dict[int, np.ndarray] = {}

    def render(
        self,
        T_world_P: np.ndarray,
        rng: np.random.Generator | None = None,
        stride: int = 1,
    ) -> np.ndarray:
        """Depth image (height, width) [m] from the platform pose; 0 = no return.

        Args:
            T_world_P: The platform frame in the world [4 × 4].
            rng: The frame's noise stream (:func:`~wmra.odometry.streams.frame_rng`);
                None: no random noise (the quantisation still applies). It draws one
                normal and one uniform number per pixel of the whole image whatever the
                stride, so a pixel's noise does not depend on which others are rendered.
            stride: Ray-cast only the pixels (v, u) with v and u multiples of it, the
                others 0: what a registration subsampling at multiples of this stride
                reads. Those pixels equal the full image's.
        """
        stride = int(stride)
        if stride < 1:
            raise InvalidValueError(f"render stride must be an integer >= 1, got {stride}")
        pix = self._pixels(stride)
        T = _compose(np.asarray(T_world_P, dtype=float), self.T_PK)
        d = self._dirs_cam[pix]
        # R d elementwise: no BLAS, whose kernels (and fused multiply-adds) vary by CPU
        dirs = np.stack([T[i, 0] * d[:, 0] + T[i, 1] * d[:, 1] + T[i, 2] * d[:, 2]
                         for i in range(3)], axis=1)  # fmt: skip
        z, normals = self._cast(T[:3, 3], dirs)
        z[~np.isfinite(z)] = 0.0
        if self.noise:
            dot = dirs[:, 0] * normals[:, 0] + dirs[:, 1] * normals[:, 1]
            cos = np.abs(dot + dirs[:, 2] * normals[:, 2]) / self._dir_norms[pix]
            z[cos < self.cos_incidence] = 0.0
            if rng is not None:
                n_all = self.intrinsics.width * self.intrinsics.height
                gauss = rng.standard_normal(n_all)[pix]
                drop = rng.random(n_all)[pix] < self.dropout
                hit = z > 0
                z[hit] += gauss[hit] * (0.0012 + 0.0019 * np.square(z[hit] - 0.4))
                z[drop] = 0.0
            fb = self.intrinsics.fx * _BASELINE
            hit = z > 0
            disparity = np.round(8.0 * fb / z[hit]) / 8.0
            z[hit] = fb / disparity
        z[(z < self.z_range[0]) | (z > self.z_range[1])] = 0.0
        out = np.zeros(self.intrinsics.height * self.intrinsics.width, dtype=np.float32)
        out[pix] = z
        return out.reshape(self.intrinsics.height, self.intrinsics.width)

    def _cast(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hit depths [m] (inf: none) and face normals of rays from the camera."""
        if self._boxes is not None:
            return self._boxes.cast(origin, dirs)
        o3d = open3d()
        rays = np.empty((len(dirs), 6), dtype=np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dirs
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))
        return ans["t_hit"].numpy().astype(float), ans["primitive_normals"].numpy().astype(float)

    def _pixels(self, stride: int) -> np.ndarray:
        """Flat indices of the pixels on the grid of a stride (cached)."""
        if stride not in self._grids:
            intr = self.intrinsics
            v, u = np.mgrid[0 : intr.height : stride, 0 : intr.width : stride]
            self._grids[stride] = (v * intr.width + u).ravel()
        return self._grids[stride]
