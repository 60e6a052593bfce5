"""Differential-drive platform: wheel rates, encoder counts and encoder odometry.

Conventions (SPEC section 4, REP-103): the platform frame P sits at the middle of the
driving axle with x forward and y to the left; the *left* wheel is at +y. ``L`` and ``R``
are the arc lengths rolled by the left and right wheel (Errata 4: the dissertation's
Eq. 3.17-3.18 swap the labels).

- Eq. 3.24: Ṡ = w_r (θ̇_r + θ̇_l) / 2,  φ̇ = w_r (θ̇_r − θ̇_l) / w_b.
- Eq. 3.19 / 7.1 (corrected labels): Δφ = (R − L)/w_b, turn radius r = S/Δφ with
  S = (L + R)/2, Δx = r (sin(φ+Δφ) − sin φ), Δy = r (cos φ − cos(φ+Δφ)).

The odometry is evaluated in the equivalent form Δx = S cos(φ + Δφ/2) sinc(Δφ/2),
Δy = S sin(φ + Δφ/2) sinc(Δφ/2), which is exact, has the straight-line limit
(Δx = S cos φ, Δy = S sin φ) built in and never divides by R − L.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import DimensionError, InvalidValueError

__all__ = [
    "DEFAULT_COUNTS_PER_REV",
    "DiffDrive",
    "EncoderOdometry",
    "arc_increment",
    "integrate_odometry",
    "odometry_increment",
]

logger = logging.getLogger(__name__)

#: Encoder counts per wheel revolution used when none is given: a 500-line optical shaft
#: encoder (the WMRA-II used US Digital H5 encoders) read in quadrature on the wheel shaft.
#: Set it from your hardware; the dissertation does not state the resolution.
DEFAULT_COUNTS_PER_REV = 2000


def _positive(name: str, value: float, unit: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise InvalidValueError(f"{name} must be a finite number > 0 {unit}, got {value!r}")
    return value


@dataclass(frozen=True)
class DiffDrive:
    """Geometry of a two-wheel differential drive and its wheel encoders.

    Args:
        wheel_radius: Driving-wheel radius w_r [m].
        wheel_separation: Distance between the two driving wheels' contact points, the
            wheel base w_b [m].
        counts_per_rev: Encoder counts per wheel revolution [counts/rev].
        max_wheel_speed: Largest wheel rate [rad/s], or ``None`` for no limit.
    """

    wheel_radius: float
    wheel_separation: float
    counts_per_rev: int = DEFAULT_COUNTS_PER_REV
    max_wheel_speed: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "wheel_radius", _positive("wheel_radius", self.wheel_radius, "[m]")
        )
        object.__setattr__(
            self, "wheel_separation", _positive("wheel_separation", self.wheel_separation, "[m]")
        )
        cpr = self.counts_per_rev
        if isinstance(cpr, bool) or not isinstance(cpr, (int, np.integer)) or cpr <= 0:
            raise InvalidValueError(
                f"counts_per_rev must be a positive integer [counts/rev], got {cpr!r}"
            )
        object.__setattr__(self, "counts_per_rev", int(cpr))
        if self.max_wheel_speed is not None:
            object.__setattr__(
                self,
                "max_wheel_speed",
                _positive("max_wheel_speed", self.max_wheel_speed, "[rad/s]"),
            )

    # -- rates ------------------------------------------------------------------------
    def wheel_rates(self, s_dot: float, phi_dot: float) -> tuple[float, float]:
        """Wheel rates for a platform motion (inverse of Eq. 3.24).

        Args:
            s_dot: Forward speed Ṡ [m/s].
            phi_dot: Yaw rate φ̇ [rad/s].

        Returns:
            ``(left, right)`` wheel rates [rad/s]:
            θ̇_l = (Ṡ − φ̇ w_b/2)/w_r, θ̇_r = (Ṡ + φ̇ w_b/2)/w_r.
        """
        half = 0.5 * self.wheel_separation * phi_dot
        return (s_dot - half) / self.wheel_radius, (s_dot + half) / self.wheel_radius

    def platform_rates(self, left: float, right: float) -> tuple[float, float]:
        """Platform motion from wheel rates (Eq. 3.24).

        Args:
            left: Left wheel rate θ̇_l [rad/s].
            right: Right wheel rate θ̇_r [rad/s].

        Returns:
            ``(s_dot, phi_dot)``: forward speed [m/s] and yaw rate [rad/s].
        """
        r = self.wheel_radius
        return 0.5 * r * (right + left), r * (right - left) / self.wheel_separation

    # -- encoders ---------------------------------------------------------------------
    def counts(self, wheel_angle: float | np.ndarray) -> int | np.ndarray:
        """Encoder counts for a wheel angle, rounded to the nearest count.

        Args:
            wheel_angle: Wheel rotation [rad] (scalar or array).

        Returns:
            Counts [counts] (int, or an int64 array).
        """
        value = np.rint(np.asarray(wheel_angle, dtype=float) * self.counts_per_rev / (2 * np.pi))
        return int(value) if value.ndim == 0 else value.astype(np.int64)

    def wheel_angle(self, counts: int | np.ndarray) -> float | np.ndarray:
        """Wheel angle for an encoder reading.

        Args:
            counts: Encoder counts [counts] (scalar or array).

        Returns:
            Wheel rotation [rad].
        """
        value = np.asarray(counts, dtype=float) * (2 * np.pi / self.counts_per_rev)
        return float(value) if value.ndim == 0 else value

    def arc_length(self, counts: int | np.ndarray) -> float | np.ndarray:
        """Distance rolled by a wheel for an encoder count difference [m]."""
        return self.wheel_angle(counts) * self.wheel_radius


def odometry_increment(
    left_arc: float, right_arc: float, wheel_separation: float, heading: float = 0.0
) -> tuple[float, float, float]:
    """Pose increment of a differential drive for given wheel arc lengths (Eq. 3.19).

    Args:
        left_arc: Arc length L rolled by the left wheel [m].
        right_arc: Arc length R rolled by the right wheel [m].
        wheel_separation: Wheel base w_b [m].
        heading: Heading φ at the start of the increment [rad]; 0 gives the increment in
            the platform's own frame at the start (the local transform of Eq. 7.3).

    Returns:
        ``(dx, dy, dphi)`` [m, m, rad] in the frame in which ``heading`` is measured.
    """
    s = 0.5 * (left_arc + right_arc)
    return arc_increment(s, (right_arc - left_arc) / wheel_separation, heading)


def arc_increment(distance: float, dphi: float, heading: float = 0.0) -> tuple[float, float, float]:
    """Pose increment of a motion along a circular arc (or a straight line).

    Args:
        distance: Arc length S travelled by the platform origin [m] (negative: backward).
        dphi: Heading change Δφ [rad].
        heading: Heading φ at the start [rad].

    Returns:
        ``(dx, dy, dphi)`` [m, m, rad]: Δx = S cos(φ + Δφ/2) sinc(Δφ/2),
        Δy = S sin(φ + Δφ/2) sinc(Δφ/2), identical to Eq. 3.19 and exact for R = L.
    """
    half = 0.5 * dphi
    # r (sin(φ+Δφ) − sin φ) = S cos(φ+Δφ/2) sin(Δφ/2)/(Δφ/2), likewise for y.
    chord = distance * (math.sin(half) / half if half != 0.0 else 1.0)
    mid = heading + half
    return chord * math.cos(mid), chord * math.sin(mid), dphi


def integrate_odometry(
    pose: Sequence[float] | np.ndarray, left_arc: float, right_arc: float, wheel_separation: float
) -> np.ndarray:
    """Advance a platform pose by one encoder reading (Eq. 3.19).

    Args:
        pose: Platform pose ``(x, y, phi)`` [m, m, rad] before the motion.
        left_arc: Arc length rolled by the left wheel [m].
        right_arc: Arc length rolled by the right wheel [m].
        wheel_separation: Wheel base w_b [m].

    Returns:
        The new pose ``[x, y, phi]`` [m, m, rad] (the heading is not wrapped).
    """
    x, y, phi = _pose(pose)
    dx, dy, dphi = odometry_increment(left_arc, right_arc, wheel_separation, phi)
    return np.array([x + dx, y + dy, phi + dphi])


def _pose(pose: Sequence[float] | np.ndarray) -> np.ndarray:
    arr = np.asarray(pose, dtype=float)
    if arr.shape != (3,):
        raise DimensionError(f"a platform pose is (x, y, phi) [m, m, rad], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidValueError(f"platform pose must be finite, got {arr.tolist()}")
    return arr


class EncoderOdometry:
    """Dead-reckoning pose from cumulative wheel encoder readings.

    Args:
        drive: Wheel geometry and encoder resolution.
        pose: Initial platform pose ``(x, y, phi)`` [m, m, rad].
        counts: Encoder readings ``(left, right)`` [counts] at the initial pose.
    """

    def __init__(
        self,
        drive: DiffDrive,
        pose: Sequence[float] = (0.0, 0.0, 0.0),
        counts: tuple[int, int] = (0, 0),
    ) -> None:
        self.drive = drive
        self._pose = _pose(pose).copy()
        self._counts = (int(counts[0]), int(counts[1]))

    @property
    def pose(self) -> np.ndarray:
        """Current pose estimate ``[x, y, phi]`` [m, m, rad] (a copy)."""
        return self._pose.copy()

    @property
    def counts(self) -> tuple[int, int]:
        """Last encoder readings ``(left, right)`` [counts]."""
        return self._counts

    def reset(self, pose: Sequence[float], counts: tuple[int, int] | None = None) -> None:
        """Set the pose estimate (e.g. a correction from another sensor).

        Args:
            pose: New pose ``(x, y, phi)`` [m, m, rad].
            counts: Encoder readings at that pose [counts]; unchanged if ``None``.
        """
        self._pose = _pose(pose).copy()
        if counts is not None:
            self._counts = (int(counts[0]), int(counts[1]))

    def update(self, left_counts: int, right_counts: int) -> np.ndarray:
        """Integrate a new pair of cumulative encoder readings.

        Args:
            left_counts: Cumulative left encoder reading [counts].
            right_counts: Cumulative right encoder reading [counts].

        Returns:
            The new pose estimate ``[x, y, phi]`` [m, m, rad].
        """
        left_counts, right_counts = int(left_counts), int(right_counts)
        d_left = left_counts - self._counts[0]
        d_right = right_counts - self._counts[1]
        self._counts = (left_counts, right_counts)
        self._pose = integrate_odometry(
            self._pose,
            self.drive.arc_length(d_left),
            self.drive.arc_length(d_right),
            self.drive.wheel_separation,
        )
        return self._pose.copy()
