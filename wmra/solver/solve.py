"""The stack-of-tasks solve: strict priority with SR damping, weights and gradient projection.

For levels k = 1 … K with Jacobians J_k and desired velocities ṙ_k (in the solver's
velocity space, after the optional basis B and joint weights W_q^(−½)):

    u_0 = 0,  N_0 = I
    Ĵ_k = J_k N_{k−1}
    u_k = u_{k−1} + Ĵ_k* (ṙ_k − J_k u_{k−1}),     Ĵ_k* = Ĵ_kᵀ(Ĵ_k Ĵ_kᵀ + λ_k I)⁻¹
    N_k = N_{k−1} − V_k V_kᵀ                       (V_k: Ĵ_k's row space)
    u   = u_K + N_K k ∇w                            (gradient projection)

which for two levels is Nakamura's Eq. 4.25 / 5.10 (Ĵ_2 = J_2 (I − J_1#J_1)); λ_k is the
SR factor of Eq. 4.9 from Ĵ_k's own manipulability. The weighted least norm of Eq. 4.19
is the same solve in u = W_q^½ q̇. Finally the speed caps scale the whole solution
uniformly, keeping its direction.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DimensionError, InvalidValueError
from ..robot import Kinematics, MobileManipulator
from .report import LevelReport, SolveReport
from .stack import Level, Stack

__all__ = ["solve", "stack_jacobian"]

_RANK_TOL = 1e-10


def _level_terms(level: Level, kin: Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    errors, jacobians, rdots = [], [], []
    nv = kin.robot.nv
    for task in level.tasks:
        e = np.asarray(task.compute_error(kin), dtype=float)
        J = np.asarray(task.compute_jacobian(kin), dtype=float)
        if e.shape != (task.dim,) or J.shape != (task.dim, nv):
            raise DimensionError(
                f"task {task.name!r} returned error {e.shape} and Jacobian {J.shape}; "
                f"expected ({task.dim},) and ({task.dim}, {nv})"
            )
        rdot = task.task_velocity(kin, e)
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(J)) and np.all(np.isfinite(rdot))):
            raise InvalidValueError(f"task {task.name!r} produced a non-finite error or Jacobian")
        errors.append(e)
        jacobians.append(J)
        rdots.append(rdot)
    return np.concatenate(errors), np.vstack(jacobians), np.concatenate(rdots)


def stack_jacobian(stack: Stack, kin: Kinematics, basis: np.ndarray | None = None) -> np.ndarray:
    """All active levels' Jacobians stacked, in the solver's space (× B on a track)."""
    J = np.vstack([t.compute_jacobian(kin) for lv in stack.active_levels for t in lv.tasks])
    return J if basis is None else J @ basis


def _measure_jacobian(
    stack: Stack, kin: Kinematics, basis: np.ndarray | None, J_stack: np.ndarray | None = None
) -> np.ndarray:
    obj = stack.objective
    if obj.measure == "stack":
        if J_stack is not None:
            return J_stack if basis is None else J_stack @ basis
        return stack_jacobian(stack, kin, basis)
    J = kin.J_world_ee[obj.row_index]
    if obj.measure == "arm":
        return J[:, : kin.robot.n]
    return J if basis is None else J @ basis


def _measure_derivative(
    stack: Stack, kin: Kinematics, basis: np.ndarray | None, J_stack: np.ndarray
) -> np.ndarray | None:
    """∂J_measure/∂q_k in the solver's space, or None if a task has no derivative."""
    obj = stack.objective
    n = kin.robot.n
    if obj.measure == "stack":
        parts = []
        for lv in stack.active_levels:
            for t in lv.tasks:
                d = t.compute_jacobian_derivative(kin)
                if d is None:
                    return None
                parts.append(d)
        dJ, J = np.concatenate(parts), J_stack
    else:
        dJ = kin.jacobian_derivative(kin.robot._ee_id)[obj.row_index]
        J = kin.J_world_ee[obj.row_index]
        if obj.measure == "arm":
            out = np.zeros((dJ.shape[0], n, dJ.shape[2] - (0 if basis is None else 1)))
            # the arm Jacobian changes with the arm joints only (world-aligned w is
            # invariant to the platform pose); on a track the last direction is Ṡ
            out[:, :, :n] = dJ[:, :n, :n]
            return out
    if basis is None:
        return dJ
    dB = stack.basis.basis_derivative(kin)
    # d(J B)/dq_AS_k = Σ_i (∂J/∂q_i) B_ik B + J ∂B/∂q_AS_k
    dJ_dir = np.einsum("mji,ik->mjk", dJ, basis)
    return np.einsum("mjk,jl->mlk", dJ_dir, basis) + np.einsum("mj,jlk->mlk", J, dB)


def _objective_gradient(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    basis: np.ndarray | None,
    J_stack: np.ndarray,
) -> tuple[float, np.ndarray]:
    """Objective value and gradient; J_stack: the levels' Jacobians, full space."""
    obj = stack.objective
    J = _measure_jacobian(stack, kin, basis, J_stack)
    w = obj.value(J)
    dim = robot.nv if basis is None else robot.nv - 1
    if obj.method == "analytic":
        dJ = _measure_derivative(stack, kin, basis, J_stack)
        if dJ is not None:
            g = obj.analytic_gradient(J, dJ)
            if g.size < dim:  # "arm" without a basis: no platform directions
                g = np.concatenate([g, np.zeros(dim - g.size)])
            return w, g
    scratch = robot.clone()

    def jacobian_at(k: int, h: float) -> np.ndarray:
        e = np.zeros(dim)
        e[k] = 1.0
        qdot = e if basis is None else basis @ e
        moved = stack.integrate(scratch, kin.state, qdot, h)
        kin_h = scratch.forward(moved)
        B_h = None if basis is None else stack.basis.basis(kin_h)
        return _measure_jacobian(stack, kin_h, B_h)

    return w, obj.fd_gradient(jacobian_at, dim, obj.step)


def _prioritised(
    levels_J: list[np.ndarray],
    rdots: list[np.ndarray],
    levels: tuple[Level, ...],
    inv_sqrt_w: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float, int]]]:
    dim = inv_sqrt_w.size
    u = np.zeros(dim)
    N = np.eye(dim)
    info = []
    for level, J, rdot in zip(levels, levels_J, rdots, strict=True):
        Jw = J * inv_sqrt_w[None, :]
        Jh = Jw @ N
        U, s, Vt = np.linalg.svd(Jh, full_matrices=False)
        m = J.shape[0]
        w = float(np.prod(s)) if m <= dim and s.size == m else 0.0
        k = level.damping_factor(w)
        smax = s[0] if s.size else 0.0
        rank = int(np.sum(s > _RANK_TOL * max(smax, 1.0)))
        if k > 0.0:
            inv = s / (s * s + k)
        else:
            inv = np.zeros_like(s)
            inv[:rank] = 1.0 / s[:rank]
        Jh_star = (Vt.T * inv) @ U.T
        u = u + Jh_star @ (rdot - Jw @ u)
        V = Vt[:rank]
        N = N - V.T @ V
        info.append((k, w, rank))
    return u, N, info


def solve(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    *,
    dt: float | None = None,
) -> tuple[np.ndarray, SolveReport]:
    """Velocity that executes a stack of tasks at one state.

    Args:
        robot: The robot.
        kin: ``robot.forward(state)`` of the current state (forward kinematics once).
        stack: Tasks in priority order and solver options.
        dt: Control period [s]; if given, reports predict each level's error after the
            step.

    Returns:
        ``(qdot, report)``: ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` [rad/s, m/s, rad/s] and a
        :class:`SolveReport`.
    """
    if kin.robot is not robot:
        raise InvalidValueError("kin was computed for another robot")
    kin._fresh()
    levels = stack.active_levels
    B = None if stack.basis is None else stack.basis.basis(kin)
    dim = robot.nv if B is None else B.shape[1]

    errors, Js_full, Js, rdots = [], [], [], []
    for level in levels:
        e, J, rdot = _level_terms(level, kin)
        errors.append(e)
        Js_full.append(J)
        Js.append(J if B is None else J @ B)
        rdots.append(rdot)

    weights = np.ones(dim)
    u, N, info = _prioritised(Js, rdots, levels, weights)
    if stack.joint_limits is not None:
        # Eq. 4.24 decided on the unweighted candidate: weight joints moving outward
        candidate = u if B is None else B @ u
        w_full = stack.joint_limits.weights(robot, kin.state, candidate)
        weights = w_full if B is None else np.concatenate([w_full[: robot.n], [1.0]])
        u, N, info = _prioritised(Js, rdots, levels, 1.0 / np.sqrt(weights))
    inv_sqrt_w = 1.0 / np.sqrt(weights)

    objective_value = gradient = None
    if stack.uses_objective:
        objective_value, gradient = _objective_gradient(robot, kin, stack, B, np.vstack(Js_full))
        u = u + N @ (stack.objective.gain * inv_sqrt_w * gradient)

    qdot_s = inv_sqrt_w * u
    qdot = qdot_s if B is None else B @ qdot_s

    # speed caps: one uniform factor keeps the direction
    scale = 1.0
    caps = stack.joint_caps(robot)
    arm = np.abs(qdot[: robot.n])
    with np.errstate(divide="ignore"):
        ratios = np.where(arm > 0, caps / arm, np.inf)
    scale = min(scale, float(np.min(ratios)) if ratios.size else 1.0)
    wheel_cap = stack.wheel_cap(robot)
    if math.isfinite(wheel_cap):
        left, right = robot.drive.wheel_rates(qdot[-2], qdot[-1])
        fastest = max(abs(left), abs(right))
        if fastest > wheel_cap:
            scale = min(scale, wheel_cap / fastest)
    scale = min(scale, 1.0)
    if scale < 1.0:
        qdot = qdot * scale
        qdot_s = qdot_s * scale
    if not np.all(np.isfinite(qdot)):
        raise InvalidValueError("the solve produced a non-finite velocity")

    reports = []
    tol = stack.tolerance
    for level, e, J, rdot, (k, w, rank) in zip(levels, errors, Js, rdots, info, strict=True):
        achieved = J @ qdot_s
        residual = float(np.linalg.norm(rdot - achieved))
        reports.append(
            LevelReport(
                name=level.name,
                units=tuple(u_ for t in level.tasks for u_ in t.units),
                error=e,
                desired=rdot,
                achieved=achieved,
                error_after=None if dt is None else e - achieved * dt,
                damping=k,
                manipulability=w,
                rank=rank,
                met=residual <= tol * (1.0 + float(np.linalg.norm(rdot))),
            )
        )
    report = SolveReport(
        levels=reports,
        scale=scale,
        weights=weights,
        objective=objective_value,
        gradient=gradient,
        qdot_reduced=qdot_s,
    )
    return qdot, report
