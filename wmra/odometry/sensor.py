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

__all__ = ["DepthCamera", "Intrinsics", "build_room", "camera_mount"]

_BASELINE = 0.075  # Kinect v1 projector-camera baseline [m]


def _o3d():
    import open3d as o3d

    return o3d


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
    """An indoor room as one Open3D triangle mesh: floor, four walls and furniture.

    Args:
        size: Inner size (x, y) [m]. In a 7 m room the far walls are 4 m away, where the
            Kinect's noise (2.6 cm) and quantisation (5 cm) swamp ICP (measured: 8-13 mm
            per 2 cm step against 0.4-2.8 mm in the 5 m room).
        center: Room centre (x, y) [m] in the world frame.
        height: Wall height [m].
        furniture: Add tables, shelves, cabinets and columns along the walls.
    """
    o3d = _o3d()
    sx, sy = size
    cx, cy = center
    x0, y0 = cx - sx / 2, cy - sy / 2
    mesh = o3d.geometry.TriangleMesh()

    def box(w, d, h, x, y, z=0.0):
        b = o3d.geometry.TriangleMesh.create_box(w, d, h)
        b.translate([x, y, z])
        return b

    t = 0.1
    mesh += box(sx + 2 * t, sy + 2 * t, t, x0 - t, y0 - t, -t)  # floor
    mesh += box(sx + 2 * t, t, height, x0 - t, y0 - t)  # walls
    mesh += box(sx + 2 * t, t, height, x0 - t, y0 + sy)
    mesh += box(t, sy, height, x0 - t, y0)
    mesh += box(t, sy, height, x0 + sx, y0)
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
            mesh += box(w, d, h, x, y)
    mesh.compute_triangle_normals()
    return mesh


class DepthCamera:
    """A depth camera ray-casting a static scene.

    Args:
        mesh: The scene (Open3D legacy triangle mesh, e.g. :func:`build_room`).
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
        o3d = _o3d()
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
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        intr = self.intrinsics
        u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
        pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        self._dirs_cam = (np.linalg.inv(intr.K) @ pix).T  # z-component 1: t_hit = depth

    def render(self, T_world_P: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Depth image (height, width) [m] from the platform pose T_world_P; 0 = no return."""
        o3d = _o3d()
        T = np.asarray(T_world_P, dtype=float) @ self.T_PK
        dirs = self._dirs_cam @ T[:3, :3].T
        rays = np.hstack([np.broadcast_to(T[:3, 3], dirs.shape), dirs]).astype(np.float32)
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))
        z = ans["t_hit"].numpy().astype(float)
        normals = ans["primitive_normals"].numpy().astype(float)
        z[~np.isfinite(z)] = 0.0
        if self.noise:
            d = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
            grazing = np.abs(np.sum(d * normals, axis=1)) < self.cos_incidence
            z[grazing] = 0.0
            if rng is not None:
                hit = z > 0
                sigma = 0.0012 + 0.0019 * np.square(z[hit] - 0.4)
                z[hit] = z[hit] + rng.normal(0.0, 1.0, sigma.size) * sigma
                z[rng.random(z.size) < self.dropout] = 0.0
            fb = self.intrinsics.fx * _BASELINE
            hit = z > 0
            disparity = np.round(8.0 * fb / z[hit]) / 8.0
            z[hit] = fb / disparity
        z[(z < self.z_range[0]) | (z > self.z_range[1])] = 0.0
        return z.reshape(self.intrinsics.height, self.intrinsics.width).astype(np.float32)
