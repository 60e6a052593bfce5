"""Frame-to-frame registration (Open3D ICP) seeded by the encoder motion, with gating.

Transform chain (SPEC section 9): the encoder's platform increment T_P,enc between two
frames is mapped into the camera frame, refined by ICP and mapped back:

    T_K,enc = T_PK⁻¹ T_P,enc T_PK        (Eq. 7.3)
    T_K,ICP = T_icp T_K,enc              (Eq. 7.4: ICP started at T_K,enc returns T_K,ICP)
    T_P,ICP = T_PK T_K,ICP T_PK⁻¹        (Eq. 7.5)

A registration is rejected, and the encoder increment used instead, when its fitness is
too low or when it differs from the encoder by more than ``gate_trans + gate_frac·|t_enc|``
[m] or ``gate_rot + gate_frac·|ψ_enc|`` [rad]. The scene may also leave a direction of
the platform's planar translation unconstrained (a single flat wall: motion along it
changes no depth). The constraint is C = Σ n_xy n_xyᵀ / N over the correspondences'
target normals expressed in the platform frame; along an eigenvector of C whose
eigenvalue is below ``min_constraint`` the translation is taken from the encoder
("partial"), and if no direction is constrained the registration is rejected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .sensor import Intrinsics
from .threads import check_threads, open3d, open3d_threads

__all__ = [
    "Frame",
    "FrameRegistration",
    "RegistrationResult",
    "camera_increment",
    "planar",
    "platform_increment",
    "platform_information",
    "se2",
]


def camera_increment(T_PK: np.ndarray, T_P: np.ndarray) -> np.ndarray:
    """Eq. 7.3: a platform-frame increment as a camera-frame increment."""
    return np.linalg.inv(T_PK) @ T_P @ T_PK


def platform_increment(T_PK: np.ndarray, T_K: np.ndarray) -> np.ndarray:
    """Eq. 7.5: a camera-frame increment as a platform-frame increment."""
    return T_PK @ T_K @ np.linalg.inv(T_PK)


def platform_information(T_PK: np.ndarray, info_K: np.ndarray) -> np.ndarray:
    """A camera-frame information matrix (ω, t ordering) in the platform frame.

    A left perturbation δ_K of the camera-frame motion is δ_P = Ad(T_PK) δ_K of the
    platform-frame one, Ad = [[R, 0], [p̂ R, R]] for T_PK = (R, p); so
    Λ_P = Ad⁻ᵀ Λ_K Ad⁻¹.
    """
    R, p = T_PK[:3, :3], T_PK[:3, 3]
    hat = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[3:, :3] = hat @ R
    Ad_inv = np.linalg.inv(Ad)
    return Ad_inv.T @ info_K @ Ad_inv


def se2(x: float, y: float, yaw: float) -> np.ndarray:
    """4 × 4 transform of a planar pose (x, y, yaw) [m, m, rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = [x, y]
    return T


def planar(T: np.ndarray) -> np.ndarray:
    """(x, y, yaw) [m, m, rad] of a 4 × 4 transform (its projection on the ground plane)."""
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


@dataclass
class Frame:
    """A prepared depth frame (camera frame): a sparse cloud to register as the source and
    a denser cloud with normals to register against as the target.
    """

    source: object
    target: object
    points: int


@dataclass(frozen=True)
class RegistrationResult:
    """One registration.

    Attributes:
        T_P: The platform increment used [4 × 4]: ICP's if accepted, else the encoder's.
        T_P_icp: ICP's platform increment (even if rejected).
        accepted: Whether ICP was used.
        reason: "ok" or why it was rejected.
        fitness: Fraction of source points with a correspondence.
        rmse: Inlier RMSE [m].
        constraint: Smallest eigenvalue of the planar translation constraint C.
        partial: The encoder supplied the translation along an unconstrained direction.
        information: Point-to-plane information matrix of T_P_icp, 6 × 6, in the older
            platform frame, ordered (ω_x, ω_y, ω_z, t_x, t_y, t_z) [1/rad², 1/m²] up to
            the noise variance: Σ JᵀJ over the correspondences (zero if rejected early).
    """

    T_P: np.ndarray
    T_P_icp: np.ndarray
    accepted: bool
    reason: str
    fitness: float
    rmse: float
    constraint: float
    partial: bool = False
    information: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))


class FrameRegistration:
    """Point-to-plane ICP between depth frames, initialised by the encoder.

    Args:
        intrinsics: The camera's intrinsics.
        T_PK: Camera frame in the platform frame.
        stride: Pixel stride of the source cloud subsampled from the organised depth image
            (not a voxel grid: voxel grids in each camera frame bias small motions toward
            zero, notes/odometry.md).
        target_stride: Pixel stride of the target cloud; denser than the source, or the
            nearest neighbours of a sparse grid bias the fit by centimetres (measured: a
            2 cm step registered noise-free with 8/8 is 7-15 mm off, with 8/2 0.1 mm).
        voxel: Instead of pixel strides, voxel-grid both clouds (from every second
            pixel) with this cell size [m] — the common choice, kept to measure its bias
            (``bench/odometry.py``).
        max_distance: Correspondence distance [m].
        iterations: ICP iterations.
        normal_radius: Normal estimation radius [m].
        min_fitness: Reject below this fitness.
        min_constraint: Reject below this planar translation constraint.
        gate_trans: Translation gate against the encoder [m].
        gate_rot: Rotation gate against the encoder [rad].
        gate_frac: Relative part of both gates.
        threads: Threads of the ICP itself (its sums): 1 gives the same result on any
            machine and core count; None leaves Open3D's default (every core: 12 against
            20 ms per full registration on 2 cores; the last bits vary and can flip a
            gate: :mod:`.threads`). Preparing
            the clouds (normals) always uses every core.
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        T_PK: np.ndarray,
        *,
        stride: int = 8,
        target_stride: int = 4,
        voxel: float | None = None,
        max_distance: float = 0.05,
        iterations: int = 30,
        normal_radius: float = 0.1,
        min_fitness: float = 0.3,
        min_constraint: float = 0.02,
        gate_trans: float = 0.05,
        gate_rot: float = math.radians(2.0),
        gate_frac: float = 0.25,
        threads: int | None = 1,
    ) -> None:
        self.intrinsics = intrinsics
        self.T_PK = np.asarray(T_PK, dtype=float).copy()
        self.stride = int(stride)
        self.target_stride = int(target_stride)
        self.voxel = None if voxel is None else float(voxel)
        self.max_distance = float(max_distance)
        self.iterations = int(iterations)
        self.normal_radius = float(normal_radius)
        self.min_fitness = float(min_fitness)
        self.min_constraint = float(min_constraint)
        self.gate_trans = float(gate_trans)
        self.gate_rot = float(gate_rot)
        self.gate_frac = float(gate_frac)
        self.threads = check_threads(threads)
        self._grids = {k: self._grid(intrinsics, k) for k in {self.stride, self.target_stride, 2}}

    @property
    def pixel_stride(self) -> int:
        """The stride of the pixel grid this registration reads (both clouds on it)."""
        return 2 if self.voxel else math.gcd(self.stride, self.target_stride)

    @staticmethod
    def _grid(intr: Intrinsics, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v, u = np.mgrid[0 : intr.height : stride, 0 : intr.width : stride]
        u, v = u.ravel(), v.ravel()
        rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.size)], axis=1)
        return u, v, rays

    def _cloud(self, depth: np.ndarray, stride: int, normals: bool):
        o3d = open3d()
        u, v, rays = self._grids[2 if self.voxel else stride]
        z = depth[v, u]
        ok = z > 0
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rays[ok] * z[ok, None]))
        if self.voxel:
            cloud = cloud.voxel_down_sample(self.voxel)
            ok = np.ones(len(cloud.points), dtype=bool)
        if normals and int(ok.sum()) >= 3:
            cloud.estimate_normals(
                o3d.geometry.KDTreeSearchParamHybrid(radius=self.normal_radius, max_nn=30)
            )
            cloud.orient_normals_towards_camera_location(np.zeros(3))
        return cloud, int(ok.sum())

    def prepare(self, depth: np.ndarray) -> Frame:
        """Subsample a depth image [m] into the source and target clouds (camera frame)."""
        depth = np.asarray(depth, dtype=float)
        source, n = self._cloud(depth, self.stride, normals=False)
        target, _ = self._cloud(depth, self.target_stride, normals=True)
        return Frame(source=source, target=target, points=n)

    def register(self, source: Frame, target: Frame, T_P_enc: np.ndarray) -> RegistrationResult:
        """Platform increment from the target frame's pose to the source frame's.

        Args:
            source: The newer frame.
            target: The older frame (or keyframe).
            T_P_enc: The encoder's platform increment between them [4 × 4].
        """
        o3d = open3d()
        reg = o3d.pipelines.registration
        T_P_enc = np.asarray(T_P_enc, dtype=float)
        if source.points < 50 or target.points < 50:
            return RegistrationResult(T_P_enc, T_P_enc, False, "too few points", 0.0, 0.0, 0.0)
        init = camera_increment(self.T_PK, T_P_enc)
        with open3d_threads(self.threads):
            result = reg.registration_icp(
                source.source,
                target.target,
                self.max_distance,
                init,
                reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(max_iteration=self.iterations),
            )
        T_P_icp = platform_increment(self.T_PK, np.asarray(result.transformation))
        evals, evecs = self._constraint(target, np.asarray(result.correspondence_set))
        constraint = float(evals[0])
        reason = "ok"
        enc, icp = planar(T_P_enc), planar(T_P_icp)
        d_trans = float(np.linalg.norm(icp[:2] - enc[:2]))
        d_rot = abs(math.remainder(icp[2] - enc[2], 2 * math.pi))
        if result.fitness < self.min_fitness:
            reason = f"fitness {result.fitness:.2f} < {self.min_fitness}"
        elif evals[1] < self.min_constraint:
            reason = f"degenerate scene (constraint {evals[1]:.3g} < {self.min_constraint})"
        elif d_trans > self.gate_trans + self.gate_frac * float(np.linalg.norm(enc[:2])):
            reason = f"jump {d_trans:.3f} m from the encoder"
        elif d_rot > self.gate_rot + self.gate_frac * abs(enc[2]):
            reason = f"jump {math.degrees(d_rot):.2f} deg from the encoder"
        accepted = reason == "ok"
        partial = accepted and evals[0] < self.min_constraint
        T_P = T_P_icp if accepted else T_P_enc
        if partial:
            # keep ICP only along the constrained direction of the planar translation
            v = evecs[:, 1]
            t = enc[:2] + v * float(v @ (icp[:2] - enc[:2]))
            T_P = T_P_icp.copy()
            T_P[:2, 3] = t
            reason = "partial: encoder along the unconstrained direction"
        info_K = self._information(source, target, result)
        return RegistrationResult(
            T_P,
            T_P_icp,
            accepted,
            reason,
            float(result.fitness),
            float(result.inlier_rmse),
            constraint,
            partial,
            platform_information(self.T_PK, np.asarray(info_K)),
        )

    @staticmethod
    def _information(source: Frame, target: Frame, result) -> np.ndarray:
        """Σ JᵀJ of the point-to-plane residuals nᵀ(T s − q) at the solution, J = [p × n, n]
        (p = T s in the target camera frame; ω, t ordering).
        """
        corr = np.asarray(result.correspondence_set)
        if corr.size == 0:
            return np.zeros((6, 6))
        T = np.asarray(result.transformation)
        s_pts = np.asarray(source.source.points)[corr[:, 0]]
        p = s_pts @ T[:3, :3].T + T[:3, 3]
        n = np.asarray(target.target.normals)[corr[:, 1]]
        J = np.hstack([np.cross(p, n), n])
        return J.T @ J

    def _constraint(self, target: Frame, corr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eigenvalues (ascending) and eigenvectors of C (platform x, y)."""
        if corr.size == 0:
            return np.zeros(2), np.eye(2)
        normals = np.asarray(target.target.normals)[corr[:, 1]]
        n_xy = (normals @ self.T_PK[:3, :3].T)[:, :2]
        return np.linalg.eigh(n_xy.T @ n_xy / len(n_xy))
