"""Free translation along a track: the track-constrained base (ch. 6, SPEC section 7)."""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import InvalidValueError
from ..robot import Kinematics, MobileManipulator, State
from ..trajectories.track import Track

__all__ = ["TrackConstraint"]

logger = logging.getLogger(__name__)


class TrackConstraint:
    """Restrict the platform to a track, leaving its speed Ṡ along it free.

    The heading is tied to the travelled distance by the track's *signed* curvature,
    φ̇ = κ Ṡ (Eq. 6.1 with Errata 5), so the velocity space shrinks to
    q̇_AS = [θ̇_1 … θ̇_n, Ṡ] (n + 1) and q̇ = B q̇_AS with the basis

        B = [[I_n, 0], [0, 1], [0, κ(s)]]        ((n+2) × (n+1)).

    Every task Jacobian J becomes J B, whose last column is J_Ṡ = J_S + κ J_φ
    (Eq. 6.4, 6.14, 8.18). The platform is parametrised by its arc length s along the
    track, so integration puts it exactly on the track with no drift.

    Args:
        track: The platform's track.
    """

    def __init__(self, track: Track) -> None:
        if not isinstance(track, Track):
            raise InvalidValueError(
                f"TrackConstraint needs a wmra Track, got {type(track).__name__}"
            )
        self.track = track

    def arclength(self, state: State) -> float:
        """Arc length s [m] of the platform on the track."""
        return self.track.arclength_of(state.x, state.y)

    def state_at(self, robot: MobileManipulator, arm: np.ndarray, s: float) -> State:
        """The state with the given arm positions and the platform at arc length s [m]."""
        return robot.state(arm, self.track.pose(s))

    def reduced_dim(self, robot: MobileManipulator) -> int:
        """Dimension n + 1 of the reduced velocity space."""
        return robot.nv - 1

    def basis(self, kin: Kinematics) -> np.ndarray:
        """B(s), shape (n+2, n+1)."""
        n = kin.robot.n
        B = np.zeros((n + 2, n + 1))
        B[:n, :n] = np.eye(n)
        B[n, n] = 1.0
        B[n + 1, n] = self.track.curvature(self.arclength(kin.state))
        return B

    def basis_derivative(self, kin: Kinematics) -> np.ndarray:
        """∂B/∂q_AS_k, shape (n+2, n+1, n+1): only the Ṡ direction changes κ (dκ/ds)."""
        n = kin.robot.n
        dB = np.zeros((n + 2, n + 1, n + 1))
        dB[n + 1, n, n] = self.track.curvature_rate(self.arclength(kin.state))
        return dB

    def integrate(
        self, robot: MobileManipulator, state: State, qdot: np.ndarray, dt: float
    ) -> State:
        """Advance along the track: θ += θ̇ dt, s += Ṡ dt, pose = track(s).

        Args:
            robot: The robot.
            state: Current state (on the track).
            qdot: Full ``[θ̇.., Ṡ, φ̇]`` (φ̇ is implied by the track and ignored) or
                reduced ``[θ̇.., Ṡ]`` velocity.
            dt: Duration [s].
        """
        qdot = np.asarray(qdot, dtype=float).reshape(-1)
        if qdot.size not in (robot.nv, robot.nv - 1):
            raise InvalidValueError(
                f"track velocity needs {robot.nv - 1} (reduced) or {robot.nv} values, "
                f"got {qdot.size}"
            )
        if not (np.all(np.isfinite(qdot)) and math.isfinite(dt)):
            raise InvalidValueError("track integration needs a finite velocity and dt")
        s = self.arclength(state) + qdot[robot.n] * dt
        if not 0.0 <= s <= self.track.length:
            logger.warning(
                "platform reached the end of its track (s = %.4f m of %.4f m); held at the end",
                s,
                self.track.length,
            )
            s = min(max(s, 0.0), self.track.length)
        return self.state_at(robot, state.arm + qdot[: robot.n] * dt, s)

    def __repr__(self) -> str:
        return f"TrackConstraint(track={self.track!r})"
