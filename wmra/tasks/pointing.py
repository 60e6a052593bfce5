"""Pointing task: an axis of a frame kept pointed at a point in the world (2 rows).

E.g. a wrist camera kept on the object to grasp while the arm and the base move. With p
the frame's origin and R its rotation in the world, a = R e_axis the pointing axis and
b, c the frame's two other axes, L = |p_t − p| and d = (p_t − p)/L the unit direction to
the target point p_t:

    value  v = (bᵀ d, cᵀ d)          (0 when d is along ±a)
    error  e = −v                    (target 0; e = target − value, so ė = −J q̇)
    J_b = (b × d)ᵀ J_ω − bᵀ (I − d dᵀ) J_v / L,   likewise J_c,

from ḃ = ω × b and ḋ = −(I − d dᵀ) ṗ / L (target point at rest), with J_v, J_ω the
position and rotation rows of the frame's world-aligned Jacobian over [θ̇.., Ṡ, φ̇].
Units: the rows are sines of the angle between a and d [rad for small angles].

The task is local: at d = −a (the axis pointing away from the point) the error is zero
too, an unstable equilibrium; start with the axis roughly toward the point. Within
``eps`` of the point the direction is undefined: both rows and their error are zero.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._jit import njit
from ..errors import InvalidValueError, UnsupportedStackError, choices
from ..robot import Kinematics, MobileManipulator
from .task import KernelRows, Task

__all__ = ["AXES", "PointingTask", "pointing_rows"]

#: the kernel's code for this task kind (its branch in the kernel's task loop)
KIND = 4
AXES = ("x", "y", "z")


@njit(cache=True, inline="always")
def pointing_rows(T, J_frame, target, cols, e, J):
    """The task's rows, compiled once for both paths (module docstring).

    Args:
        T: The frame's placement T_world_frame (4 × 4) [m].
        J_frame: Its world-aligned Jacobian (6 × nv) over [θ̇.., Ṡ, φ̇].
        target: (x, y, z) of the target point [m], then the guard distance eps [m].
        cols: The columns of R that span the plane normal to the pointing axis (2).
        e: Output error (2) [rad].
        J: Output Jacobian (2 × nv).
    """
    nv = J_frame.shape[1]
    rx, ry, rz = target[0] - T[0, 3], target[1] - T[1, 3], target[2] - T[2, 3]
    L = math.sqrt(rx * rx + ry * ry + rz * rz)
    for r in range(2):
        e[r] = 0.0
        for j in range(nv):
            J[r, j] = 0.0
    if L < target[3]:
        return
    d = (rx / L, ry / L, rz / L)
    for r in range(2):
        k = cols[r]
        b = (T[0, k], T[1, k], T[2, k])
        bd = b[0] * d[0] + b[1] * d[1] + b[2] * d[2]
        e[r] = -bd
        # (I − d dᵀ) b / L  and  b × d
        pb = ((b[0] - bd * d[0]) / L, (b[1] - bd * d[1]) / L, (b[2] - bd * d[2]) / L)
        bxd = (b[1] * d[2] - b[2] * d[1], b[2] * d[0] - b[0] * d[2], b[0] * d[1] - b[1] * d[0])
        for j in range(nv):
            J[r, j] = (
                bxd[0] * J_frame[3, j] + bxd[1] * J_frame[4, j] + bxd[2] * J_frame[5, j]
                - pb[0] * J_frame[0, j] - pb[1] * J_frame[1, j] - pb[2] * J_frame[2, j]
            )  # fmt: skip


class PointingTask(Task):
    """Point an axis of a frame (default the end-effector's z) at a world point.

    Args:
        target: The point (x, y, z) [m] in the world.
        axis: The frame's axis that points: ``"x"``, ``"y"`` or ``"z"``.
        frame: The frame; default the robot's end-effector.
        eps: Guard distance to the point [m].
        gain: Feedback gain [1/s].
        name: Report label.
    """

    units = ("rad", "rad")

    def __init__(
        self,
        target: Sequence[float] | np.ndarray | None = None,
        *,
        axis: str = "z",
        frame: str | None = None,
        eps: float = 1e-6,
        gain: float = 1.0,
        name: str | None = None,
    ) -> None:
        if axis not in AXES:
            raise InvalidValueError(f"PointingTask axis {axis!r}; valid choices: {choices(AXES)}")
        if not (math.isfinite(eps) and eps > 0):
            raise InvalidValueError(f"PointingTask eps must be > 0 [m], got {eps}")
        super().__init__(gain=gain, name=name or f"pointing_{axis}")
        self.axis, self.frame, self.eps = axis, frame, float(eps)
        self._cols = np.array([i for i in range(3) if i != AXES.index(axis)], dtype=np.int64)
        self._target = np.zeros(3)
        if target is not None:
            self.set_target(target)

    @property
    def dim(self) -> int:
        return 2

    @property
    def target(self) -> np.ndarray:
        """The target point [m] (a copy)."""
        return self._target.copy()

    def set_target(self, target: Sequence[float] | np.ndarray) -> None:
        """Set the target point (x, y, z) [m] (stored as a copy)."""
        self._target = self._finite("PointingTask target", target, (3,)).copy()

    def compiled_target(self) -> np.ndarray:
        """What :func:`pointing_rows` reads: the point [m], then eps [m]."""
        return np.append(self._target, self.eps)

    def target_key(self) -> object:
        return self._target

    def kernel_rows(self, robot: MobileManipulator, stack: object) -> KernelRows:
        if self.frame not in (None, robot.ee_frame):
            raise UnsupportedStackError(
                f"{self.name!r}: the fast path points the robot's end-effector only"
            )
        return KernelRows(KIND, tuple(int(c) for c in self._cols), (-2, -2), 4)

    def compute(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        frame = self.frame or kin.robot.ee_frame
        e, J = np.empty(2), np.empty((2, kin.robot.nv))
        pointing_rows(
            np.ascontiguousarray(kin.placement(frame).homogeneous),
            np.ascontiguousarray(kin.jacobian(frame)), self.compiled_target(), self._cols, e, J,
        )  # fmt: skip
        return e, J

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[0]

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[1]

    def __repr__(self) -> str:
        return f"PointingTask(axis={self.axis!r}, target={self._target.tolist()}, gain={self.gain})"
