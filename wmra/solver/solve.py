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
is the same solve in u = W_q^½ q̇.

Speed caps (joint and wheel rates) are met by giving up the lowest-priority terms
first: each increment u_k − u_{k−1} (and the gradient term) lies in the null space of
the levels above it, so it is shortened by the largest factor c ∈ [0, 1] that fits the
caps, or dropped, without disturbing the levels above. Only when level 1 alone exceeds
a cap is the whole solution scaled uniformly, keeping its direction.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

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


def _bound_rows(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    B: np.ndarray | None,
    inv_sqrt_w: np.ndarray,
    dt: float | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stack's limits as lo <= A u <= hi on u (q̇ = B W^-1/2 u).

    Each limit gives lo ≤ A_q q̇ ≤ hi for the state and period (:mod:`wmra.limits`: joint
    speed caps, joint positions over the period, wheel speed caps); on u the rows are
    A_q B W^(−½).
    """
    M = (np.eye(robot.nv) if B is None else B) * inv_sqrt_w[None, :]
    rows = [lim.rows(robot, kin.state, dt) for lim in stack.limits]
    rows = [r for r in rows if r.A.shape[0]]
    if not rows:
        return np.zeros((0, M.shape[1])), np.zeros(0), np.zeros(0)
    A = np.vstack([r.A for r in rows])
    return A @ M, np.concatenate([r.lo for r in rows]), np.concatenate([r.hi for r in rows])


def _fits(a: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    tol = 1e-12 * (1.0 + np.abs(a))
    return bool(np.all(a >= lo - tol) and np.all(a <= hi + tol))


def _max_step(a0: np.ndarray, a1: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Largest c in [0, 1] with lo <= a0 + c a1 <= hi, given lo <= a0 <= hi."""
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(a1 > 0, (hi - a0) / a1, np.inf)
        down = np.where(a1 < 0, (lo - a0) / a1, np.inf)
    return max(
        0.0, min(1.0, float(np.min(up, initial=np.inf)), float(np.min(down, initial=np.inf)))
    )


def _level_svd(
    Jh: np.ndarray, level: Level, dim: int
) -> tuple[np.ndarray, np.ndarray, float, float, int]:
    """Ĵ* and Ĵ's row-space projector by SVD (any rank); also (k, w, rank)."""
    U, s, Vt = np.linalg.svd(Jh, full_matrices=False)
    m = Jh.shape[0]
    w = float(np.prod(s)) if m <= dim and s.size == m else 0.0
    k = level.damping_factor(w)
    smax = s[0] if s.size else 0.0
    rank = int(np.sum(s > _RANK_TOL * max(smax, 1.0)))
    if k > 0.0:
        inv = s / (s * s + k)
    else:
        inv = np.zeros_like(s)
        inv[:rank] = 1.0 / s[:rank]
    V = Vt[:rank]
    return (Vt.T * inv) @ U.T, V.T @ V, k, w, rank


def _level_cholesky(
    Jh: np.ndarray, level: Level
) -> tuple[np.ndarray, np.ndarray, float, float, int] | None:
    """The same by Cholesky of A = Ĵ Ĵᵀ, or None when A is not safely full rank.

    For full row rank Ĵ* = Ĵᵀ(A + kI)⁻¹ and the row-space projector is Ĵᵀ A⁻¹ Ĵ, with
    w = √det A = Π diag(L). It is used only when the Cholesky pivots prove σ_min ≥ 1e-6
    σ_max (λ_min ≥ d_min^(2m) / tr(A)^(m−1) for pivots d_i = L_ii), far from the SVD's
    rank threshold (1e-10), so both paths decide the rank alike.
    """
    m = Jh.shape[0]
    A = Jh @ Jh.T
    L, info = _dpotrf(A, lower=1, clean=0)
    if info != 0:
        return None
    d = L.diagonal()
    trace = float(A.trace())
    d_min = float(d.min())
    if d_min <= 0.0 or trace <= 0.0:
        return None
    # log of the lower bound on λ_min, against (1e-6 σ_max)² with σ_max² ≤ tr(A)
    log_lam_min = 2 * m * math.log(d_min) - (m - 1) * math.log(trace)
    if log_lam_min < 2 * math.log(1e-6) + math.log(max(trace, 1.0)):
        return None
    w = float(np.prod(d))
    k = level.damping_factor(w)
    X, _ = _dpotrs(L, Jh, lower=1)  # A⁻¹ Ĵ
    if k > 0.0:
        Lk, info = _dpotrf(A + k * np.eye(m), lower=1, clean=0)
        if info != 0:
            return None
        Xk, _ = _dpotrs(Lk, Jh, lower=1)
        inv = Xk.T
    else:
        inv = X.T
    return inv, Jh.T @ X, k, w, m


def _prioritised(
    levels_J: list[np.ndarray],
    rdots: list[np.ndarray],
    levels: tuple[Level, ...],
    inv_sqrt_w: np.ndarray,
    method: str = "auto",
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float, int]], list[np.ndarray]]:
    """Recursive null-space solution; also the cumulative solution after each level.

    ``method``: "auto" (Cholesky where well-conditioned, else SVD) or "svd" (always).
    """
    dim = inv_sqrt_w.size
    u = np.zeros(dim)
    N = np.eye(dim)
    info = []
    partial = []
    for level, J, rdot in zip(levels, levels_J, rdots, strict=True):
        Jw = J * inv_sqrt_w[None, :]
        Jh = Jw @ N
        out = _level_cholesky(Jh, level) if method == "auto" and J.shape[0] <= dim else None
        if out is None:
            out = _level_svd(Jh, level, dim)
        Jh_star, P, k, w, rank = out
        u = u + Jh_star @ (rdot - Jw @ u)
        N = N - P
        info.append((k, w, rank))
        partial.append(u.copy())
    return u, N, info, partial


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
    u, N, info, partial = _prioritised(Js, rdots, levels, weights)
    if stack.weighting is not None:
        # Eq. 4.24 decided on the unweighted candidate: weight joints moving outward
        candidate = u if B is None else B @ u
        w_full = stack.weighting.weights(robot, kin.state, candidate)
        weights = w_full if B is None else np.concatenate([w_full[: robot.n], [1.0]])
        u, N, info, partial = _prioritised(Js, rdots, levels, 1.0 / np.sqrt(weights))
    inv_sqrt_w = 1.0 / np.sqrt(weights)

    objective_value = gradient = None
    if stack.uses_objective:
        objective_value, gradient = _objective_gradient(robot, kin, stack, B, np.vstack(Js_full))
        u = u + N @ (stack.objective.gain * inv_sqrt_w * gradient)
        partial.append(u)

    # speed caps and position limits, lo <= A u <= hi: give up the lowest-priority
    # terms first (each term's increment lies in the null space of the terms above it,
    # so shortening it leaves them intact); if level 1 alone does not fit, scale it
    # uniformly (direction kept; u = 0 always fits)
    A, lo, hi = _bound_rows(robot, kin, stack, B, 1.0 / np.sqrt(weights), dt)
    term_scale = [1.0] * len(partial)
    scale = 1.0
    if A.shape[0] and not _fits(A @ u, lo, hi):
        u = partial[0]
        for j in range(len(partial) - 1, 0, -1):
            base = partial[j - 1]
            if _fits(A @ base, lo, hi):
                c = _max_step(A @ base, A @ (partial[j] - base), lo, hi)
                u = base + c * (partial[j] - base)
                term_scale[j] = c
                break
            term_scale[j] = 0.0
        else:
            scale = _max_step(np.zeros(len(lo)), A @ u, lo, hi)
            u = u * scale
    qdot_s = inv_sqrt_w * u
    qdot = qdot_s if B is None else B @ qdot_s
    if not np.all(np.isfinite(qdot)):
        raise InvalidValueError("the solve produced a non-finite velocity")

    reports = []
    tol = stack.tolerance
    for i, (level, e, J, rdot, (k, w, rank)) in enumerate(
        zip(levels, errors, Js, rdots, info, strict=True)
    ):
        reports.append(
            LevelReport.of(
                level,
                e,
                rdot,
                J @ qdot_s,
                dt=dt,
                tolerance=tol,
                damping=k,
                manipulability=w,
                rank=rank,
                scale=scale if i == 0 else term_scale[i],
            )
        )
    report = SolveReport(
        levels=reports,
        scale=scale,
        weights=weights,
        objective=objective_value,
        gradient=gradient,
        qdot_reduced=qdot_s,
        objective_scale=term_scale[-1] if stack.uses_objective else 1.0,
    )
    return qdot, report
