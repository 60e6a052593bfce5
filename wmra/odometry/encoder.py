"""Wheel-encoder odometry and the wheel errors that make it drift (UMBmark model).

The robot's encoders count true wheel rotation; the odometry turns counts into motion with
the *nominal* geometry. The true motion uses the real geometry, which differs
systematically (Borenstein & Feng's UMBmark parameters) and randomly (slip):

- E_d = D_R / D_L, the ratio of the real wheel diameters;
- E_s, the real mean diameter over the nominal one;
- E_b = b_real / b_nominal, the effective wheelbase error;
- slip: each wheel's rolled arc is scaled by (1 + ε), ε ~ N(0, σ²) per step.

With the nominal radius r: r_R = r E_s 2E_d/(E_d + 1), r_L = r E_s 2/(E_d + 1).
A 360° turn commanded through the odometry turns the robot by 360°/E_b in truth, so the
heading error per turn is |1 − 1/E_b| (7.2 % needs E_b ≈ 0.933).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..base import DiffDrive, EncoderOdometry, arc_increment
from ..errors import InvalidValueError

__all__ = ["EncoderOdometry", "SimulatedDrive", "WheelErrorModel"]


@dataclass(frozen=True)
class WheelErrorModel:
    """Systematic and random wheel errors (defaults: about the dissertation's drift).

    The defaults give, on one counter-clockwise loop of a 2 m square driven by encoder
    odometry, 7.5 % of the distance in position and 7.2 % per 360° in heading (the
    dissertation: ≈10 % and ≈7.2 %; 10 % is out of reach of E_d, E_s and E_b alone,
    notes/odometry.md). Clockwise the E_d part flips sign: 2.7 % and 2.5 %.

    Args:
        ed: Right/left wheel diameter ratio E_d.
        es: Mean diameter scale E_s.
        eb: Effective wheelbase scale E_b.
        slip: Standard deviation of the per-step relative slip of each wheel.
    """

    ed: float = 1.01
    es: float = 0.97
    eb: float = 0.925
    slip: float = 0.002

    def __post_init__(self) -> None:
        for name in ("ed", "es", "eb"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.5 < v < 2.0):
                raise InvalidValueError(f"WheelErrorModel.{name} must be in (0.5, 2), got {v}")
        if not (math.isfinite(self.slip) and 0.0 <= self.slip < 0.5):
            raise InvalidValueError(f"WheelErrorModel.slip must be in [0, 0.5), got {self.slip}")

    @classmethod
    def ideal(cls) -> WheelErrorModel:
        """No error at all: the true motion is the odometry's."""
        return cls(ed=1.0, es=1.0, eb=1.0, slip=0.0)

    def true_motion(
        self,
        drive: DiffDrive,
        d_left: float,
        d_right: float,
        rng: np.random.Generator | None = None,
    ) -> tuple[float, float]:
        """True (ΔS, Δφ) [m, rad] for wheel rotations (Δθ_L, Δθ_R) [rad]."""
        r = drive.wheel_radius
        r_left = r * self.es * 2.0 / (self.ed + 1.0)
        r_right = r * self.es * 2.0 * self.ed / (self.ed + 1.0)
        left, right = r_left * d_left, r_right * d_right
        if self.slip > 0.0 and rng is not None:
            eps = rng.normal(0.0, self.slip, 2)
            left *= 1.0 + eps[0]
            right *= 1.0 + eps[1]
        return 0.5 * (left + right), (right - left) / (drive.wheel_separation * self.eb)


class SimulatedDrive:
    """A differential drive commanded in (v, ω): true motion, encoder counts, odometry.

    The commanded wheel rates turn the wheels; the encoders count that rotation and the
    odometry integrates the counts with the nominal geometry, while the true pose moves
    by the real geometry of ``wheels`` (and its slip).

    Args:
        drive: Nominal geometry and encoder resolution.
        wheels: The real wheels' errors.
        rng: Random generator of the slip.
    """

    def __init__(self, drive: DiffDrive, wheels: WheelErrorModel, rng: np.random.Generator) -> None:
        self.drive, self.wheels, self.rng = drive, wheels, rng
        self.odometry = EncoderOdometry(drive)
        self.true_pose = np.zeros(3)
        self._wheel = np.zeros(2)

    @property
    def pose(self) -> np.ndarray:
        """The encoder odometry's pose (x, y, φ) [m, m, rad]."""
        return self.odometry.pose

    @property
    def wheel_angles(self) -> np.ndarray:
        """The true (left, right) wheel rotations since the start [rad] (a copy)."""
        return self._wheel.copy()

    def step(self, v: float, w: float, dt: float) -> None:
        """Drive at speed v [m/s] and turn rate ω [rad/s] for dt [s]."""
        left, right = self.drive.wheel_rates(v, w)
        d = np.array([left, right]) * dt
        self._wheel += d
        self.odometry.update(*self.drive.counts(self._wheel))
        dS, dphi = self.wheels.true_motion(self.drive, d[0], d[1], self.rng)
        dx, dy, _ = arc_increment(dS, dphi, self.true_pose[2])
        self.true_pose = self.true_pose + np.array([dx, dy, dphi])
