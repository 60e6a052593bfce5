"""Manipulability objective for gradient projection (Eq. 4.7, 6.6-6.8)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import InvalidValueError, choices
from ..robot import Kinematics, manipulability
from ..tasks.end_effector import ROWS, row_indices

__all__ = ["MEASURES", "METHODS", "ManipulabilityObjective", "arm_jacobian_derivative"]

MEASURES = ("arm", "ee", "stack")
METHODS = ("analytic", "fd")


def arm_jacobian_derivative(
    kin: Kinematics, row_index: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The arm measure's Jacobian and its derivative along every velocity direction.

    J_A = the arm columns of the world-aligned end-effector Jacobian, rows ``row_index``
    (m × n); dJ[:, :, k] = ∂J_A/∂q_k over ``[θ̇.., Ṡ, φ̇]`` (m × n × (n + 2)). The arm
    joints change J_A through Pinocchio's kinematic Hessian; the platform's translation
    leaves it alone, and its heading turns the world-aligned rows about z
    (∂J/∂φ = diag(E_z, E_z) J), which changes w only for rows not closed under that turn
    (x without y, wx without wy).

    Args:
        kin: Kinematics of the current state.
        row_index: End-effector rows (0..5: x, y, z, wx, wy, wz).
    """
    n = kin.robot.n
    J6 = kin.J_world_ee[:, :n]
    dJ = kin.jacobian_derivative(kin.robot.ee_frame_id)[row_index]
    out = np.zeros((row_index.size, n, n + 2))
    out[:, :, :n] = dJ[:, :n, :n]
    rows = set(row_index.tolist())
    if (0 in rows) != (1 in rows) or (3 in rows) != (4 in rows):
        turned = np.zeros_like(J6)
        for a in (0, 3):
            turned[a], turned[a + 1] = -J6[a + 1], J6[a]
        out[:, :, n + 1] = turned[row_index]
    return J6[row_index], out


class ManipulabilityObjective:
    """Maximise w = √det(J Jᵀ) in the null space of the task levels: H = k ∇w.

    The Jacobian J is chosen by ``measure``:

    - ``"arm"``: the arm columns of the end-effector Jacobian (J_GE_A), rows ``rows``;
    - ``"ee"``: the end-effector Jacobian over all DoFs (J_GE), rows ``rows``;
    - ``"stack"``: all active task levels stacked (e.g. J_AS of Eq. 6.20 on a track).

    The gradient over the solver's velocity directions k is

        ∂w/∂q_k = w · Σ_ij (J⁺ᵀ)_ij (∂J/∂q_k)_ij        (d det A = det A tr(A⁻¹ dA)),

    analytic with ∂J/∂q_k from Pinocchio's kinematic Hessians, or by central finite
    differences of w along each velocity direction (the reference).

    Args:
        measure: ``"arm"``, ``"ee"`` or ``"stack"``.
        gain: k ≥ 0 (Eq. 6.8) [units of q̇ per unit of w-gradient].
        method: ``"analytic"`` or ``"fd"``.
        rows: End-effector rows for ``"arm"`` / ``"ee"`` (default all six).
        step: Finite-difference step [rad or m].
    """

    def __init__(
        self,
        measure: str = "stack",
        *,
        gain: float = 1.0,
        method: str = "analytic",
        rows: Sequence[str] = ROWS,
        step: float = 1e-6,
    ) -> None:
        if measure not in MEASURES:
            raise InvalidValueError(
                f"unknown manipulability measure {measure!r}; valid choices: {choices(MEASURES)}"
            )
        if method not in METHODS:
            raise InvalidValueError(
                f"unknown gradient method {method!r}; valid choices: {choices(METHODS)}"
            )
        gain = float(gain)
        if not math.isfinite(gain) or gain < 0:
            raise InvalidValueError(f"manipulability gain must be finite and >= 0, got {gain}")
        row_index = row_indices(tuple(rows), "manipulability")
        self.measure = measure
        self.gain = gain
        self.method = method
        self.rows = tuple(rows)
        self.row_index = row_index
        self.step = float(step)

    @staticmethod
    def value(J: np.ndarray) -> float:
        """w = √det(J Jᵀ) (:func:`wmra.manipulability`)."""
        return manipulability(J)

    @staticmethod
    def analytic_gradient(J: np.ndarray, dJ: np.ndarray) -> np.ndarray:
        """∇w from J (m × k) and dJ (m × k × k, dJ[:, :, i] = ∂J/∂q_i)."""
        w = ManipulabilityObjective.value(J)
        if w == 0.0:
            return np.zeros(J.shape[1])
        A_inv_J = np.linalg.solve(J @ J.T, J)  # (J Jᵀ)⁻¹ J = J⁺ᵀ
        return w * np.einsum("ij,ijk->k", A_inv_J, dJ)

    @staticmethod
    def fd_gradient(
        jacobian_at: Callable[[int, float], np.ndarray], dim: int, step: float
    ) -> np.ndarray:
        """∇w by central differences; ``jacobian_at(k, h)`` is J after a step h along k."""
        value = ManipulabilityObjective.value
        g = np.empty(dim)
        for k in range(dim):
            g[k] = (value(jacobian_at(k, step)) - value(jacobian_at(k, -step))) / (2.0 * step)
        return g

    def __repr__(self) -> str:
        return (
            f"ManipulabilityObjective(measure={self.measure!r}, gain={self.gain:g}, "
            f"method={self.method!r}, rows={self.rows})"
        )
