"""A floor on the arm's manipulability, as a bound on the velocity (issue 16)."""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence

import numpy as np

from ..errors import InvalidValueError
from ..objectives.manipulability import ManipulabilityObjective, arm_jacobian_derivative
from ..robot import Kinematics, MobileManipulator, State
from ..tasks.end_effector import ROWS, row_indices
from .limit import Limit, LimitRows

__all__ = ["ManipulabilityLimit"]


class ManipulabilityLimit(Limit):
    """Keep the arm's manipulability w above a floor, as a hard-priority bound.

    With w = √det(J_A J_Aᵀ) of the arm columns of the end-effector Jacobian (rows
    ``rows``; the log's ``manip_arm``), one row

        ∇w · q̇ ≥ −(w − w_min) / τ

    lets w fall toward w_min no faster than exponentially with time constant τ, so to
    first order it never crosses it, and pushes it back up at (w_min − w)/τ when it is
    below. Under saturation in the null space the row binds like a joint limit: the
    levels keep what they can with the rest of the robot (the platform takes the motion
    the stretched arm cannot), and a level is scaled only if nothing else can do it. The
    gradient objective (Eq. 6.8) only asks for manipulability in the freedom the tasks
    leave; this bound is what the stretched-elbow singularity needs when they leave none.

    It is a soft row (:attr:`Limit.soft`): where the floor cannot be met with the other
    bounds (a start below it, a period too short to turn back) it is widened with the
    acceleration rows, and the report says so. The general solve runs it; the fast path
    does not cover it yet and says so (a scenario with it runs on the general path).

    Args:
        minimum: w_min > 0 (the arm measure's units: m³ for three position rows, …).
        rows: End-effector rows of the measure (default all six).
        recovery: τ > 0 [s].
    """

    name = "arm manipulability"
    soft = True

    def __init__(
        self, minimum: float = 1e-3, *, rows: Sequence[str] = ROWS, recovery: float = 0.25
    ) -> None:
        minimum, recovery = float(minimum), float(recovery)
        if not (math.isfinite(minimum) and minimum > 0):
            raise InvalidValueError(f"manipulability minimum must be > 0, got {minimum}")
        if not (math.isfinite(recovery) and recovery > 0):
            raise InvalidValueError(f"manipulability recovery must be > 0 [s], got {recovery}")
        self.row_index = row_indices(tuple(rows), "manipulability")
        self.minimum = minimum
        self.recovery = recovery
        self.rows_used = tuple(rows)
        # a scratch copy per robot for rows() called with a state alone (its kinematics
        # would otherwise overwrite the caller's)
        self._scratch: weakref.WeakKeyDictionary[MobileManipulator, MobileManipulator] = (
            weakref.WeakKeyDictionary()
        )

    def value_and_gradient(self, kin: Kinematics) -> tuple[float, np.ndarray]:
        """(w, ∇w over ``[θ̇.., Ṡ, φ̇]``) at a state: ∂w/∂q_k = w tr(J⁺ ∂J/∂q_k)
        (``ManipulabilityObjective.analytic_gradient``).
        """
        J, dJ = arm_jacobian_derivative(kin, self.row_index)
        w = ManipulabilityObjective.value(J)
        return w, ManipulabilityObjective.analytic_gradient(J, dJ)

    def rows(
        self,
        robot: MobileManipulator,
        state: State,
        dt: float | None,
        previous: np.ndarray | None = None,
        *,
        kin: Kinematics | None = None,
    ) -> LimitRows:
        """The row at ``state`` (``kin``: its kinematics, if computed already)."""
        if kin is None:
            scratch = self._scratch.get(robot)
            if scratch is None:
                scratch = self._scratch[robot] = robot.clone()
            kin = scratch.forward(scratch.state(state.arm, state.base))
        w, g = self.value_and_gradient(kin)
        lo = np.array([-(w - self.minimum) / self.recovery])
        return LimitRows(g[None, :], lo, np.array([math.inf]), (self.name,))

    def __repr__(self) -> str:
        return (
            f"ManipulabilityLimit(minimum={self.minimum:g}, rows={list(self.rows_used)}, "
            f"recovery={self.recovery:g})"
        )
