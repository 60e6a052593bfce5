"""A textbook re-derivation of the prioritised SR solve, to test both solver paths against.

Plain numpy (SVD / pinv only), written from the SPEC equations in wmra.solver.solve's
docstring. From the library it reads only the solve's inputs: the tasks' errors, Jacobians
and task velocities, the stack's levels, damping, basis, weighting, objective and limits,
and the robot's kinematics. Closed-form task rows (end-effector error, D/α/β, platform
waypoint error) are computed from the frames with plain trigonometry.
"""

from __future__ import annotations

import math

import numpy as np

RCOND = 1e-10  # singular values below RCOND · σ_max count as zero
H = 1e-3  # step of the objective gradient's 5-point central difference
ROWS = ("x", "y", "z", "wx", "wy", "wz")


# -- task rows in closed form -----------------------------------------------------------
def wrap(a):
    """Angle in (−π, π]."""
    a = (a + math.pi) % (2 * math.pi) - math.pi
    return math.pi if a == -math.pi else a


def ee_error(kin, target, rows=ROWS):
    """[p_d − p ; ½(n×n_d + s×s_d + a×a_d)] (Luh et al.), the named rows; target 4 × 4."""
    T = kin.T_world_ee
    e_o = 0.5 * sum(np.cross(T.rotation[:, i], target[:3, i]) for i in range(3))
    e = np.concatenate([target[:3, 3] - T.translation, e_o])
    return e[[ROWS.index(r) for r in rows]]


def spherical(kin, planar=False):
    """(D, α, β) of the end effector from the platform frame: distance, bearing, elevation."""
    d = kin.T_world_ee.translation - kin.T_world_platform.translation
    d[2] = 0.0 if planar else d[2]
    alpha = wrap(math.atan2(d[1], d[0]) - kin.state.phi)
    return np.array([math.sqrt(d @ d), alpha, math.atan2(d[2], math.hypot(d[0], d[1]))])


def platform_error(state, xy, heading=None, lookahead=None):
    """(signed distance, bearing − heading), backwards if behind; or pure pursuit."""
    dx, dy = xy[0] - state.x, xy[1] - state.y
    if lookahead is not None:
        c, s = math.cos(heading), math.sin(heading)
        lateral = -s * dx + c * dy
        return np.array(
            [c * dx + s * dy, wrap(heading + math.atan(lateral / lookahead) - state.phi)]
        )
    ang = wrap(math.atan2(dy, dx) - state.phi)
    if abs(ang) > math.pi / 2:
        return np.array([-math.hypot(dx, dy), wrap(ang + math.pi)])
    return np.array([math.hypot(dx, dy), ang])


# -- the solve --------------------------------------------------------------------------
def sr_factor(damping, w):
    """λ: 0 (no damping), a constant, or k_SR = k0 (1 − w/w0)² below w0 (Eq. 4.9)."""
    if damping is None or not hasattr(damping, "k0"):
        return float(damping or 0.0)
    return damping.k0 * (1 - w / damping.w0) ** 2 if w < damping.w0 else 0.0


def manipulability(J):
    """√det(J Jᵀ) = Π σ_i (0 for more rows than columns)."""
    return float(np.prod(np.linalg.svd(J, compute_uv=False))) if J.shape[0] <= J.shape[1] else 0.0


def prioritised(Js, rdots, dampings, inv_sqrt_w):
    """u_k = u_{k−1} + Ĵ_k*(ṙ_k − J_k u_{k−1}), Ĵ_k = J_k N_{k−1}, in u = W^½ q̇."""
    u, N = np.zeros(inv_sqrt_w.size), np.eye(inv_sqrt_w.size)
    partial, lams, ws = [], [], []
    for J, rdot, damping in zip(Js, rdots, dampings):
        Jw = J * inv_sqrt_w  # J W^-½
        Jh = Jw @ N
        ws.append(manipulability(Jh))
        lams.append(sr_factor(damping, ws[-1]))
        if lams[-1] > 0:  # Ĵ* = Ĵᵀ(Ĵ Ĵᵀ + λ I)⁻¹
            Jstar = Jh.T @ np.linalg.pinv(Jh @ Jh.T + lams[-1] * np.eye(len(Jh)))
        else:
            Jstar = np.linalg.pinv(Jh, rcond=RCOND)
        u = u + Jstar @ (rdot - Jw @ u)
        N = N - np.linalg.pinv(Jh, rcond=RCOND) @ Jh  # minus Ĵ's row-space projector
        partial.append(u)
    return u, N, partial, lams, ws


def measure(stack, kin, B):
    """w of the objective's Jacobian: arm columns, end effector or the stacked levels."""
    obj = stack.objective
    if obj.measure == "stack":
        J = np.vstack([t.compute_jacobian(kin) for lv in stack.active_levels for t in lv.tasks])
    else:
        J = kin.J_world_ee[list(obj.row_index)]
    return manipulability(
        J[:, : kin.robot.n] if obj.measure == "arm" else J if B is None else J @ B
    )


def gradient(robot, state, stack):
    """∇w along each of the solver's velocity directions (moving along the track if any)."""
    scratch, basis, n = robot.clone(), stack.basis, robot.n
    dim = robot.nv if basis is None else robot.nv - 1

    def w_at(k, h):
        if basis is None:
            moved = robot.integrate(state, np.eye(robot.nv)[k], h)
        else:
            s = basis.arclength(state) + (h if k == n else 0.0)
            moved = basis.state_at(robot, state.arm + h * np.eye(dim)[k, :n], s)
        kin = scratch.forward(moved)
        return measure(stack, kin, None if basis is None else basis.basis(kin))

    d = [8 * (w_at(k, H) - w_at(k, -H)) - (w_at(k, 2 * H) - w_at(k, -2 * H)) for k in range(dim)]
    return np.array(d) / (12 * H)


def textbook_bounds(robot, state, dt, caps, wheel_cap):
    """|θ̇| ≤ caps, min(0, (q_min − q)/dt) ≤ θ̇ ≤ max(0, (q_max − q)/dt), |wheel rates| ≤ cap."""
    lo, hi = -caps, caps
    if dt is not None:
        lo = np.maximum(lo, np.minimum(0.0, (robot.lower - state.arm) / dt))
        hi = np.minimum(hi, np.maximum(0.0, (robot.upper - state.arm) / dt))
    W = np.zeros((2, robot.nv))
    W[:, robot.n :] = np.array([robot.drive.wheel_rates(1, 0), robot.drive.wheel_rates(0, 1)]).T
    A = np.vstack([np.eye(robot.n, robot.nv), W])
    return A, np.r_[lo, -wheel_cap, -wheel_cap], np.r_[hi, wheel_cap, wheel_cap]


def bounds(robot, stack, state, dt):
    """lo ≤ A q̇ ≤ hi: the rows of the stack's limits (or an older Stack's keyword caps)."""
    if not hasattr(stack, "limits"):
        dt = dt if stack.position_limits else None
        return textbook_bounds(robot, state, dt, stack.joint_caps(robot), stack.wheel_cap(robot))
    rows = [lim.rows(robot, state, dt) for lim in stack.limits]
    A = np.vstack([np.zeros((0, robot.nv)), *[r.A for r in rows]])
    return (
        A,
        np.concatenate([[], *[r.lo for r in rows]]),
        np.concatenate([[], *[r.hi for r in rows]]),
    )


def fits(a, lo, hi):
    tol = 1e-12 * (1 + np.abs(a))
    return bool(np.all(a >= lo - tol) and np.all(a <= hi + tol))


def largest_c(a0, a1, lo, hi):
    """Largest c ∈ [0, 1] with lo ≤ a0 + c a1 ≤ hi."""
    c = 1.0
    for x0, x1, low, high in zip(a0, a1, lo, hi):
        c = min(c, (high - x0) / x1 if x1 > 0 else (low - x0) / x1 if x1 < 0 else 1.0)
    return max(c, 0.0)


def give_way(terms, A, lo, hi):
    """From the cumulative q̇ after each term: shorten or drop the lowest terms until it fits;
    if level 1 alone does not, scale it uniformly. Returns (q̇, uniform scale)."""
    if fits(A @ terms[-1], lo, hi):
        return terms[-1], 1.0
    for j in range(len(terms) - 1, 0, -1):
        if fits(A @ terms[j - 1], lo, hi):
            step = terms[j] - terms[j - 1]
            return terms[j - 1] + largest_c(A @ terms[j - 1], A @ step, lo, hi) * step, 1.0
    scale = largest_c(np.zeros(len(lo)), A @ terms[0], lo, hi)
    return scale * terms[0], scale


def solve(robot, kin, stack, dt=None):
    """q̇ and {damping λ_k, manipulability w_k, weights, scale} for a stack at kin."""
    levels = stack.active_levels
    B = None if stack.basis is None else stack.basis.basis(kin)
    Js, rdots = [], []
    for lv in levels:
        Js.append(np.vstack([t.compute_jacobian(kin) for t in lv.tasks]))
        rdots.append(np.concatenate([t.task_velocity(kin, t.compute_error(kin)) for t in lv.tasks]))
    Js = Js if B is None else [J @ B for J in Js]
    full = (lambda v: v) if B is None else (lambda v: B @ v)
    dampings = [lv.damping for lv in levels]
    weights = np.ones(Js[0].shape[1])
    u, N, partial, lams, ws = prioritised(Js, rdots, dampings, weights)
    weighting = getattr(stack, "weighting", None) or getattr(stack, "joint_limits", None)
    if weighting is not None:  # Eq. 4.24's weights for the unweighted candidate
        weights = weighting.weights(robot, kin.state, full(u))[: weights.size]
        u, N, partial, lams, ws = prioritised(Js, rdots, dampings, 1 / np.sqrt(weights))
    if stack.uses_objective:  # u += N_K k W^-½ ∇w
        g = gradient(robot, kin.state, stack)
        partial.append(u + N @ (stack.objective.gain * g / np.sqrt(weights)))
    terms = [full(p / np.sqrt(weights)) for p in partial]  # q̇ after each term
    qdot, scale = give_way(terms, *bounds(robot, stack, kin.state, dt))
    return qdot, {"damping": lams, "manipulability": ws, "weights": weights, "scale": scale}
