"""Kinematics of one state: frame placements, Jacobians and manipulability.

:class:`Kinematics` is what :meth:`MobileManipulator.forward` returns: world placements
T_world_frame and world-aligned (LOCAL_WORLD_ALIGNED) Jacobians over the velocity vector
q̇ = [θ̇_1 … θ̇_n, Ṡ, φ̇] [rad/s or m/s, m/s, rad/s], with rows
``[v_x, v_y, v_z, ω_x, ω_y, ω_z]`` [m/s, rad/s]. :func:`manipulability` is the measure
w = √det(J Jᵀ) of a Jacobian (Eq. 4.7, 4.30).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf as _dpotrf

from ..errors import DimensionError, StaleKinematicsError

if TYPE_CHECKING:
    from .manipulator import MobileManipulator
    from .state import State

__all__ = ["Kinematics", "manipulability"]


def manipulability(J: np.ndarray) -> float:
    """Manipulability measure w = √det(J Jᵀ) (Eq. 4.7, 4.30).

    Args:
        J: Jacobian, m × k with m ≤ k.

    Returns:
        w ≥ 0; 0 when J has more rows than columns (J Jᵀ is singular) or a round-off
        negative determinant.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        raise DimensionError(f"manipulability needs a 2-D Jacobian, got shape {J.shape}")
    if J.shape[0] > J.shape[1]:
        return 0.0
    A = J @ J.T
    L, info = _dpotrf(A, lower=1, clean=0)
    if info == 0:  # positive definite: √det A = Π diag(L)
        return float(np.prod(L.diagonal()))
    det = float(np.linalg.det(A))
    return math.sqrt(det) if det > 0.0 else 0.0


class Kinematics:
    """Frame placements and Jacobians of one state, computed once by
    :meth:`MobileManipulator.forward`.

    Jacobians are over the velocity vector ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` and world-aligned
    (Pinocchio LOCAL_WORLD_ALIGNED): rows ``[v_x, v_y, v_z, ω_x, ω_y, ω_z]`` of the
    frame's origin in world coordinates.
    """

    def __init__(self, robot: MobileManipulator, state: State, q: np.ndarray, stamp: int):
        self.robot = robot
        self.state = state
        self.q = q
        self._stamp = stamp
        self._jacobians: dict[int, np.ndarray] = {}
        self._hessians: dict[int, np.ndarray] = {}
        self._hessians_ready = False

    def _fresh(self) -> None:
        if self._stamp != self.robot._stamp:
            raise StaleKinematicsError(
                "these kinematics belong to an earlier state: the robot's forward() ran "
                "since; call forward(state) again"
            )

    def placement(self, frame: str | int) -> pin.SE3:
        """World placement T_world_frame of a frame (a copy)."""
        self._fresh()
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        return pin.SE3(self.robot.data.oMf[fid])

    def jacobian(self, frame: str | int) -> np.ndarray:
        """World-aligned 6 × (n+2) Jacobian of a frame (cached, read-only)."""
        self._fresh()
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        J = self._jacobians.get(fid)
        if J is None:
            J_pin = pin.getFrameJacobian(
                self.robot.model, self.robot.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            J = self.robot.select_columns(J_pin)
            J.flags.writeable = False
            self._jacobians[fid] = J
        return J

    def jacobian_derivative(self, frame: str | int) -> np.ndarray:
        """Derivative of a frame's world-aligned Jacobian along each velocity direction.

        Returns:
            H, shape (6, n+2, n+2), with ``H[:, j, k]`` = ∂J[:, j]/∂q_k, the change of
            column j when the robot moves along velocity direction k (Pinocchio's frame
            kinematic Hessian, LOCAL_WORLD_ALIGNED; cached, read-only).
        """
        self._fresh()
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        H = self._hessians.get(fid)
        if H is None:
            model, data = self.robot.model, self.robot.data
            if not self._hessians_ready:
                pin.computeJointKinematicHessians(model, data, self.q)
                self._hessians_ready = True
            raw = pin.getFrameKinematicHessian(
                model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            # pin 4.1 hands the (6, nv, nv) tensor over with a column-major buffer
            full = raw.ravel().reshape((6, model.nv, model.nv), order="F")
            cols = self.robot._v_cols
            H = full[:, cols][:, :, cols]
            H.flags.writeable = False
            self._hessians[fid] = H
        return H

    @property
    def T_world_ee(self) -> pin.SE3:
        """End-effector placement in the world."""
        return self.placement(self.robot._ee_id)

    @property
    def T_world_platform(self) -> pin.SE3:
        """Platform frame P placement in the world."""
        return self.placement(self.robot._platform_id)

    @property
    def T_world_arm_base(self) -> pin.SE3:
        """Arm base frame A placement in the world."""
        return self.placement(self.robot._arm_base_id)

    @property
    def J_world_ee(self) -> np.ndarray:
        """J_GE (Eq. 3.38): 6 × (n+2) world-aligned end-effector Jacobian."""
        return self.jacobian(self.robot._ee_id)

    @property
    def J_world_platform_pos(self) -> np.ndarray:
        """3 × (n+2) Jacobian of the platform frame origin's world position."""
        return self.jacobian(self.robot._platform_id)[:3]

    def manipulability(self) -> float:
        """w = √det(J_GE J_GEᵀ) of the full end-effector Jacobian (Eq. 4.7)."""
        return manipulability(self.J_world_ee)
