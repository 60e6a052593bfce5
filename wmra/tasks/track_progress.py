"""Predefined translation along a track: the row [0 … 0 1] of Eq. 6.16 / 8.21."""

from __future__ import annotations

import numpy as np

from ..bases.track import TrackConstraint
from ..robot import Kinematics
from .task import Task

__all__ = ["TrackProgressTask"]


class TrackProgressTask(Task):
    """Make the platform reach a given arc length along its track.

    e = s_d − s (arc length along the track); J selects Ṡ, so with the track basis the
    row is [0 … 0 1] of the predefined-translation case (Eq. 6.16, 8.21) — the reference
    case that fails where the end-effector cannot keep up.

    Args:
        constraint: The track constraint the platform moves on.
        target: Desired arc length s_d [m].
        gain: Feedback gain [1/s].
        name: Report label.
    """

    units = ("m",)

    def __init__(
        self,
        constraint: TrackConstraint,
        target: float = 0.0,
        *,
        gain: float = 1.0,
        name: str | None = None,
    ) -> None:
        super().__init__(gain=gain, name=name or "track_progress")
        self.constraint = constraint
        self._target = 0.0
        self.set_target(target)

    @property
    def dim(self) -> int:
        return 1

    @property
    def target(self) -> float:
        """Desired arc length [m]."""
        return self._target

    def set_target(self, target: float) -> None:
        """Set the desired arc length s_d [m]."""
        self._target = float(self._finite("TrackProgressTask target", target, ()))

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        return np.array([self._target - self.constraint.arclength(kin.state)])

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        J = np.zeros((1, kin.robot.nv))
        J[0, kin.robot.n] = 1.0
        return J

    def compute_jacobian_derivative(self, kin: Kinematics) -> np.ndarray:
        nv = kin.robot.nv
        return np.zeros((1, nv, nv))
