"""A sampled dual trajectory: end-effector waypoints and platform waypoints, step by step."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import DimensionError, InvalidValueError, choices
from .orientation import OrientationProfile
from .path import Path
from .timing import ramp_parameters
from .track import GraphTrack, Track

__all__ = ["PLATFORM_TIMING", "DualTrajectory", "sample_dual", "spherical_targets", "wrap_angles"]

PLATFORM_TIMING = ("x", "uniform")


def wrap_angles(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [−π, π) [rad], elementwise."""
    return np.remainder(a + np.pi, 2 * np.pi) - np.pi


def _takes_beta(f: Callable[..., float]) -> bool:
    """Whether a D cap takes (α, β) rather than α alone."""
    try:
        params = list(inspect.signature(f).parameters.values())
    except (TypeError, ValueError):  # a builtin without a signature: α alone
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 or any(p.kind is p.VAR_POSITIONAL for p in params)


def spherical_targets(
    ee_position: np.ndarray,
    platform_pose: np.ndarray,
    platform_height: float | np.ndarray,
    d_max: float | Callable[[float, float], float] | None = None,
    planar: bool = False,
) -> np.ndarray:
    """Desired D, α, β from the two desired trajectories (Eq. 5.6-5.8), D capped.

    Δ = E_i − P_i with P_i = (x_i, y_i, platform_height):
    D = |Δ| (|Δ_xy| if planar), α = atan2(Δy, Δx) − φ_i wrapped to (−π, π],
    β = atan2(Δz, √(Δx² + Δy²)); D is capped at ``d_max`` (a number, or a function of
    the desired α, or of α and β, such as :func:`wmra.tasks.reach_limit` or
    :func:`wmra.tasks.reach_sphere`) — the arm-stretch limit.

    Args:
        ee_position: (N, 3) end-effector waypoints [m].
        platform_pose: (N, 3) platform waypoints (x, y, φ) [m, m, rad].
        platform_height: Height of the platform frame P [m] (or one per waypoint).
        d_max: Cap on D [m] or None.
        planar: Measure D in the horizontal plane.

    Returns:
        (N, 3) array of D [m], α [rad], β [rad] (β = 0 if planar).
    """
    E = np.asarray(ee_position, dtype=float)
    P = np.asarray(platform_pose, dtype=float)
    if E.ndim != 2 or E.shape[1] != 3 or P.shape != (len(E), 3):
        raise DimensionError(
            f"spherical_targets needs (N, 3) and (N, 3) arrays, got {E.shape} and {P.shape}"
        )
    height = np.broadcast_to(np.asarray(platform_height, dtype=float), (len(P),))
    delta = E - np.column_stack([P[:, 0], P[:, 1], height])
    rho = np.hypot(delta[:, 0], delta[:, 1])
    D = rho.copy() if planar else np.linalg.norm(delta, axis=1)
    alpha = wrap_angles(np.arctan2(delta[:, 1], delta[:, 0]) - P[:, 2])
    beta = np.zeros(len(E)) if planar else np.arctan2(delta[:, 2], rho)
    if d_max is not None:
        if callable(d_max) and _takes_beta(d_max):
            caps = np.array([d_max(a, b) for a, b in zip(alpha, beta, strict=True)])
        elif callable(d_max):  # a cap of α alone, e.g. a user's lambda alpha: ...
            caps = np.array([d_max(a) for a in alpha])
        else:
            caps = float(d_max)
        D = np.minimum(D, caps)
    return np.column_stack([D, alpha, beta])


@dataclass(frozen=True)
class DualTrajectory:
    """N waypoints of both trajectories; waypoint 0 is the start.

    Attributes:
        progress: (N,) the end-effector path parameter [m] (x for a :class:`SinePath`,
            arc length for a :class:`SegmentPath`).
        ee_position: (N, 3) desired end-effector positions [m].
        ee_rotation: (N, 3, 3) desired end-effector orientations.
        platform_pose: (N, 3) desired platform poses (x, y, φ) [m, m, rad], φ the track
            tangent.
        track_s: (N,) arc length of each platform waypoint along its track [m].
    """

    progress: np.ndarray
    ee_position: np.ndarray
    ee_rotation: np.ndarray
    platform_pose: np.ndarray
    track_s: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.progress)
        shapes = {
            "ee_position": (n, 3),
            "ee_rotation": (n, 3, 3),
            "platform_pose": (n, 3),
            "track_s": (n,),
        }
        for name, shape in shapes.items():
            value = getattr(self, name)
            if value.shape != shape:
                raise DimensionError(
                    f"DualTrajectory.{name} has shape {value.shape}, expected {shape}"
                )
        if n < 2:
            raise InvalidValueError("a DualTrajectory needs at least two waypoints")

    def __len__(self) -> int:
        return len(self.progress)

    @property
    def steps(self) -> int:
        """Control steps (one per waypoint after the first)."""
        return len(self) - 1

    def ee_placement(self, i: int) -> pin.SE3:
        """Desired end-effector placement T_world_ee at waypoint i."""
        return pin.SE3(self.ee_rotation[i], self.ee_position[i])

    def spherical(
        self,
        platform_height: float,
        d_max: float | Callable[[float, float], float] | None = None,
        planar: bool = False,
    ) -> np.ndarray:
        """Desired (D, α, β) per waypoint: :func:`spherical_targets`."""
        return spherical_targets(
            self.ee_position, self.platform_pose, platform_height, d_max, planar
        )


def sample_dual(
    ee_path: Path,
    track: Track,
    step: float,
    orientation: OrientationProfile | np.ndarray,
    platform_timing: str = "x",
    ramp_steps: int = 0,
) -> DualTrajectory:
    """Sample both trajectories at equal steps of the end-effector path parameter.

    Args:
        ee_path: End-effector path.
        track: Platform path (its tangent gives the desired heading).
        step: Path-parameter step per control step [m] (the dissertation's 5 mm).
        orientation: An :class:`OrientationProfile` or a fixed rotation matrix.
        platform_timing: ``"x"``: the platform advances by the same x step as the
            end-effector (needs a :class:`GraphTrack`; SPEC section 8); ``"uniform"``:
            equal arc-length steps spanning the whole track in the same number of steps.
        ramp_steps: Periods of a speed ramp from rest at the start and back to rest at
            the end (:func:`wmra.trajectories.timing.ramp_parameters`); 0: equal steps
            throughout (the dissertation's sampling).
    """
    if platform_timing not in PLATFORM_TIMING:
        raise InvalidValueError(
            f"unknown platform timing {platform_timing!r}; valid choices: "
            f"{choices(PLATFORM_TIMING)}"
        )
    if not isinstance(orientation, OrientationProfile):
        orientation = OrientationProfile(orientation)
    u = ramp_parameters(ee_path.parameters(step), ramp_steps)
    span = ee_path.end - ee_path.start
    fraction = (u - ee_path.start) / span
    if platform_timing == "x":
        if not isinstance(track, GraphTrack):
            raise InvalidValueError(
                "platform_timing 'x' needs a GraphTrack (y = f(x)); use 'uniform' for "
                f"{type(track).__name__}"
            )
        s = track.s_of_x_many(track.x_start + (u - u[0]))
    else:
        s = fraction * track.length
    return DualTrajectory(
        progress=u,
        ee_position=ee_path.sample(u),
        ee_rotation=orientation.many(fraction),
        platform_pose=track.poses(s),
        track_s=s,
    )
