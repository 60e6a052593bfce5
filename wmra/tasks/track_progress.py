"""Predefined translation along a track: the row [0 … 0 1] of Eq. 6.16 / 8.21."""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..bases.track import TrackConstraint
from ..errors import UnsupportedStackError
from ..robot import Kinematics, MobileManipulator
from .task import KernelRows, Task

__all__ = ["TrackProgressTask", "progress_rows"]

#: the kernel's code for this task kind (its branch in the kernel's task loop)
KIND = 3


@njit(cache=True, inline="always")
def progress_rows(s_target, s, n, e, J):
    """The task's row, compiled once for both paths: e = s_d − s [m], J = e_Ṡ.

    Args:
        s_target: Desired arc length s_d [m].
        s: Current arc length along the track [m].
        n: Number of arm joints (Ṡ is column n).
        e: Output error (1) [m].
        J: Output Jacobian (1 × nv).
    """
    e[0] = s_target - s
    for j in range(J.shape[1]):
        J[0, j] = 0.0
    J[0, n] = 1.0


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

    def compiled_target(self) -> np.ndarray:
        """The target as :func:`progress_rows` reads it: (s_d,) [m]."""
        return np.array([self._target])

    def target_key(self) -> object:
        return self._target

    def kernel_rows(self, robot: MobileManipulator, stack: object) -> KernelRows:
        if self.constraint is not getattr(stack, "basis", None):
            raise UnsupportedStackError(
                f"{self.name!r}: a TrackProgressTask is covered on its own constraint as the "
                "stack's basis"
            )
        return KernelRows(KIND, (0,), (-1,), 1)

    def compute(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        e, J = np.empty(1), np.empty((1, kin.robot.nv))
        progress_rows(self._target, self.constraint.arclength(kin.state), kin.robot.n, e, J)
        return e, J

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[0]

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[1]

    def compute_jacobian_derivative(self, kin: Kinematics) -> np.ndarray:
        nv = kin.robot.nv
        return np.zeros((1, nv, nv))
