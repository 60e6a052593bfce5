"""End-effector pose task."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .._jit import njit
from ..errors import InvalidValueError, UnsupportedStackError, choices
from ..robot import Kinematics, MobileManipulator
from .task import KernelRows, Task

__all__ = [
    "SECOND_ORDER_MAX",
    "EndEffectorTask",
    "end_effector_rows",
    "orientation_error",
    "predict_position",
    "row_indices",
    "second_order_rows",
    "tool_gap",
]

#: the kernel's code for this task kind (its branch in the kernel's task loop)
KIND = 0
ROWS = ("x", "y", "z", "wx", "wy", "wz")
_EYE3 = np.eye(3)
_UNITS = ("m", "m", "m", "rad", "rad", "rad")
ORIENTATION_ERRORS = ("luh", "log3")


def row_indices(rows: Sequence[str], what: str) -> np.ndarray:
    """The indices in :data:`ROWS` of end-effector ``rows`` (at least one), for ``what``.

    Raises:
        InvalidValueError: No rows, or one not in ``ROWS`` (the message lists them).
    """
    bad = [r for r in rows if r not in ROWS]
    if bad or not rows:
        raise InvalidValueError(f"{what} rows {list(rows)}: from {choices(ROWS)}")
    return np.array([ROWS.index(r) for r in rows])


def orientation_error(R_world_ee: np.ndarray, R_world_target: np.ndarray, kind: str) -> np.ndarray:
    """Orientation error in world coordinates [rad].

    Args:
        R_world_ee: Current end-effector rotation.
        R_world_target: Desired rotation.
        kind: ``"luh"``: e_o = ½(n×n_d + s×s_d + a×a_d), the dissertation's choice (after
            Luh et al.; n, s, a the columns); ``"log3"``: log₃(R_d Rᵀ). Both equal the
            rotation vector to first order.
    """
    if kind == "luh":
        # Σ_i c_i × d_i = vee(R_d Rᵀ − R R_dᵀ) for the columns c_i of R, d_i of R_d
        M = R_world_target @ R_world_ee.T
        return 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    if kind == "log3":
        return pin.log3(R_world_target @ R_world_ee.T)
    raise InvalidValueError(
        f"unknown orientation error {kind!r}; valid choices: {choices(ORIENTATION_ERRORS)}"
    )


@njit(cache=True, inline="always")
def _rrt(A, B, a, b):
    """(R_A R_Bᵀ)[a, b] of two placements' rotations."""
    return A[a, 0] * B[b, 0] + A[a, 1] * B[b, 1] + A[a, 2] * B[b, 2]


@njit(cache=True, inline="always")
def end_effector_rows(T, J_frame, T_target, rows, e, J):
    """The task's rows, compiled once for both paths (Luh orientation error).

    e = [p_d − p ; ½ vee(R_d Rᵀ − R R_dᵀ)] and J = the frame's world-aligned Jacobian, each
    restricted to ``rows`` (indices into x, y, z, wx, wy, wz).

    Args:
        T: The frame's placement T_world_frame (4 × 4) [m].
        J_frame: Its world-aligned Jacobian (6 × nv) over [θ̇.., Ṡ, φ̇].
        T_target: T_world_target (4 × 4) [m].
        rows: Row indices (m).
        e: Output error (m) [m, rad].
        J: Output Jacobian (m × nv).
    """
    # the antisymmetric part of M = R_d Rᵀ, M[a, b] = Σ_c R_d[a, c] R[b, c]
    eo = (
        0.5 * (_rrt(T_target, T, 2, 1) - _rrt(T_target, T, 1, 2)),
        0.5 * (_rrt(T_target, T, 0, 2) - _rrt(T_target, T, 2, 0)),
        0.5 * (_rrt(T_target, T, 1, 0) - _rrt(T_target, T, 0, 1)),
    )
    nv = J_frame.shape[1]
    for r in range(rows.size):
        row = rows[r]
        e[r] = T_target[row, 3] - T[row, 3] if row < 3 else eo[row - 3]
        for j in range(nv):
            J[r, j] = J_frame[row, j]


#: The largest gap [m] between the tool and the previous step's prediction of it that
#: :func:`tool_gap` feeds forward; a larger one (a reset, a clipped step, a drive that
#: did not follow) is not a second-order error and is left to the feedback.
SECOND_ORDER_MAX = 0.01


@njit(cache=True)
def tool_gap(T_world_ee, predicted, delta):
    """δ = x − x̂ [m] into ``delta``: where the tool is (``T_world_ee``, 4 × 4) against
    where the previous step's first-order model put it, x̂ = x⁻ + J⁻ q̇⁻ dt
    (``predicted``, (3,) [m]; NaN: none). Returns whether δ is fed forward: both finite
    and ‖δ‖ ≤ :data:`SECOND_ORDER_MAX` (else ``delta`` is 0).
    """
    n2 = 0.0
    for a in range(3):
        delta[a] = T_world_ee[a, 3] - predicted[a]
        n2 += delta[a] * delta[a]
    if not n2 <= SECOND_ORDER_MAX * SECOND_ORDER_MAX:  # NaN fails too
        for a in range(3):
            delta[a] = 0.0
        return False
    return True


@njit(cache=True)
def second_order_rows(rows, delta, dt, rdot):
    """ṙ −= δ/dt on the position rows of an end-effector task (``rows``: indices into
    x … wz; ``rdot`` its desired velocity, changed in place; dt [s]): the step then
    asks for the motion its second-order error will not add (``Stack(second_order=...)``).
    """
    for r in range(rows.size):
        if rows[r] < 3:
            rdot[r] -= delta[rows[r]] / dt


@njit(cache=True)
def predict_position(T_world_ee, J_world_ee, qdot, dt, out):
    """x̂ = x + J_pos q̇ dt [m] into ``out`` (3,): where the first-order model puts the
    tool after the step (J world-aligned over ``[θ̇.., Ṡ, φ̇]``, q̇ [rad/s, m/s, rad/s]).
    """
    for a in range(3):
        v = 0.0
        for j in range(qdot.size):
            v += J_world_ee[a, j] * qdot[j]
        out[a] = T_world_ee[a, 3] + v * dt


class EndEffectorTask(Task):
    """Pose of a frame (default the robot's end-effector) in the world.

    e = [p_d − p ; e_o(R, R_d)] restricted to ``rows``; J = the matching rows of the
    world-aligned frame Jacobian J_GE (Eq. 3.38).

    Args:
        target: Desired placement T_world_target (``pin.SE3`` or a 4×4 matrix).
        rows: Which of ``"x", "y", "z", "wx", "wy", "wz"`` to control (e.g. ``("x", "y")``
            for the planar PMM).
        frame: Controlled frame; default the robot's end-effector.
        orientation: ``"luh"`` or ``"log3"`` (see :func:`orientation_error`).
        gain: Feedback gain [1/s].
        name: Report label.
    """

    def __init__(
        self,
        target: pin.SE3 | np.ndarray | None = None,
        *,
        rows: Sequence[str] = ROWS,
        frame: str | None = None,
        orientation: str = "luh",
        gain: float = 1.0,
        name: str | None = None,
    ) -> None:
        rows = tuple(rows)
        bad = [r for r in rows if r not in ROWS]
        if bad or not rows or len(set(rows)) != len(rows):
            raise InvalidValueError(
                f"EndEffectorTask rows {list(rows)}: each once, from {choices(ROWS)}"
            )
        if orientation not in ORIENTATION_ERRORS:
            raise InvalidValueError(
                f"unknown orientation error {orientation!r}; valid choices: "
                f"{choices(ORIENTATION_ERRORS)}"
            )
        self.rows = rows
        self._index = np.array([ROWS.index(r) for r in rows], dtype=np.int64)
        self.units = tuple(_UNITS[i] for i in self._index)
        self.frame = frame
        self.orientation = orientation
        super().__init__(gain=gain, name=name or "end_effector")
        self._target = pin.SE3.Identity()
        self._target_flat = np.eye(4).reshape(-1)
        if target is not None:
            self.set_target(target)

    @property
    def dim(self) -> int:
        return len(self.rows)

    @property
    def row_index(self) -> np.ndarray:
        """Indices of the task's rows in (x, y, z, wx, wy, wz) (a copy)."""
        return self._index.copy()

    @property
    def target(self) -> pin.SE3:
        """Desired placement T_world_target (a copy)."""
        return pin.SE3(self._target)

    def set_target(self, target: pin.SE3 | np.ndarray) -> None:
        """Set the desired placement (stored as a copy)."""
        M = target.homogeneous if isinstance(target, pin.SE3) else target
        M = self._finite("EndEffectorTask target", M, (4, 4))
        R = M[:3, :3]
        # det R = r0 · (r1 × r2) for the rows, by hand (np.linalg.det costs 7 µs)
        det = (
            R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
            - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
            + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0])
        )
        if np.abs(R.T @ R - _EYE3).max() > 1e-6 or det < 0:
            raise InvalidValueError("EndEffectorTask target rotation is not a rotation matrix")
        self._target = pin.SE3(R.copy(), M[:3, 3].copy())
        self._target_flat = self._target.homogeneous.reshape(-1)  # for the fast path

    def set_target_from(self, kin: Kinematics) -> None:
        """Take the frame's current placement as target."""
        self.set_target(kin.placement(self._frame(kin)))

    def _frame(self, kin: Kinematics) -> str:
        return self.frame or kin.robot.ee_frame

    def compiled_target(self) -> np.ndarray:
        """The target as :func:`end_effector_rows` reads it: T_world_target (4 × 4) [m]."""
        return self._target_flat.reshape(4, 4)

    def target_key(self) -> object:
        return self._target_flat

    def kernel_rows(self, robot: MobileManipulator, stack: object) -> KernelRows:
        if self.frame not in (None, robot.ee_frame) or self.orientation != "luh":
            raise UnsupportedStackError(
                f"{self.name!r}: only the robot's end-effector with the 'luh' orientation "
                "error is covered"
            )
        rows = tuple(int(i) for i in self._index)
        return KernelRows(KIND, rows, rows, 16)

    def compute(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        if self.orientation != "luh":
            return self.compute_error(kin), self.compute_jacobian(kin)
        frame = self._frame(kin)
        e, J = np.empty(self.dim), np.empty((self.dim, kin.robot.nv))
        end_effector_rows(
            np.ascontiguousarray(kin.placement(frame).homogeneous),
            np.ascontiguousarray(kin.jacobian(frame)), self._target_flat.reshape(4, 4),
            self._index, e, J,
        )  # fmt: skip
        return e, J

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        if self.orientation == "luh":
            return self.compute(kin)[0]
        T = kin.placement(self._frame(kin))
        e = np.empty(6)
        e[:3] = self._target.translation - T.translation
        e[3:] = orientation_error(T.rotation, self._target.rotation, self.orientation)
        return e[self._index]

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return kin.jacobian(self._frame(kin))[self._index]

    def compute_jacobian_derivative(self, kin: Kinematics) -> np.ndarray:
        return kin.jacobian_derivative(self._frame(kin))[self._index]
