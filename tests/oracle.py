"""A textbook re-derivation of the prioritised SR solve, to test both solver paths against.

Plain numpy (SVD / pinv only), written from the SPEC equations in wmra.solver.solve's
docstring. From the library it reads only the solve's inputs: the tasks' parameters
(targets, rows, gains, feed-forwards), the stack's levels, damping, basis, objective and
limits, the weighting's limits and cap, and the robot's kinematics (Pinocchio's frame
placements and world-aligned Jacobians). The task rows (end-effector error, D/α/β and
their chain-rule Jacobians, platform waypoint error, track progress) and the joint-limit
weights of Eq. 4.24 are computed here from the frames, so a slip in the library's row
functions or weights cannot cancel out of a comparison with the oracle.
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


def platform_error(state, xy, heading=None, lookahead=None, radius=0.0):
    """(signed distance, bearing − heading), backwards if behind; or pure pursuit; within
    ``radius`` of the waypoint (0, desired heading − heading)."""
    dx, dy = xy[0] - state.x, xy[1] - state.y
    if lookahead is None and math.hypot(dx, dy) <= radius:
        return np.array([0.0, 0.0 if heading is None else wrap(heading - state.phi)])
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


def spherical_rows(kin, comps, target, planar=False, eps=1e-9):
    """(e, J) of D/α/β: target − value (α wrapped) and the chain rule on
    Δ = p_E − p_P, J_Δ = J_E − J_P (position rows); zero rows where undefined (D or ρ < eps)."""
    d = kin.T_world_ee.translation - kin.T_world_platform.translation
    Jd = kin.J_world_ee[:3] - kin.J_world_platform_pos
    if planar:
        d[2], Jd = 0.0, Jd * [[1.0], [1.0], [0.0]]
    D, rho = math.sqrt(d @ d), math.hypot(d[0], d[1])
    e, J = np.zeros(len(comps)), np.zeros((len(comps), Jd.shape[1]))
    value = dict(zip(("D", "alpha", "beta"), spherical(kin, planar)))
    for i, c in enumerate(comps):
        if D < eps if c == "D" else rho < eps:
            continue
        e[i] = wrap(target[i] - value[c]) if c == "alpha" else target[i] - value[c]
        if c == "D":  # ∂|Δ| = Δᵀ ∂Δ / |Δ|
            J[i] = d @ Jd / D
        elif c == "alpha":  # ∂ atan2(Δy, Δx) − ∂φ
            J[i] = (d[0] * Jd[1] - d[1] * Jd[0]) / rho**2
            J[i, -1] -= 1.0
        else:  # ∂ atan2(Δz, ρ)
            J[i] = (rho * Jd[2] - d[2] * (d[0] * Jd[0] + d[1] * Jd[1]) / rho) / D**2
    return e, J


def rows(kin, task):
    """(e, J, ṙ = feed-forward + gain e) of a library task, from its parameters."""
    nv, kind = kin.robot.nv, type(task).__name__
    if kind == "EndEffectorTask" and task.orientation == "luh" and task.frame is None:
        e = ee_error(kin, task.target.homogeneous, task.rows)
        J = kin.J_world_ee[[ROWS.index(r) for r in task.rows]]
    elif kind == "SphericalTask":
        e, J = spherical_rows(kin, task.components, task.target, task.planar, task.eps)
    elif kind == "PlatformTask":  # the task variables are (Ṡ, φ̇) (Eq. 3.10)
        heading = task.compiled_target()[2]  # the waypoint's heading, nan if none
        heading = None if math.isnan(heading) else heading
        lookahead = task.lookahead if heading is not None else None
        e = platform_error(kin.state, task.target, heading, lookahead, task.heading_radius)
        J = np.eye(2, nv, nv - 2)
    elif kind == "TrackProgressTask":  # s_d − s, the row of Ṡ
        e = np.array([task.target - task.constraint.arclength(kin.state)])
        J = np.eye(1, nv, kin.robot.n)
    else:  # a user's task: its own rows
        e, J = task.compute_error(kin), task.compute_jacobian(kin)
    ff = task.feedforward
    return e, J, task.gain * e + (0.0 if ff is None else ff)


def jla_weights(weighting, robot, state, qdot):
    """Eq. 4.24: w_i = 1 + |∂H/∂q_i| while q̇_i moves |∂H/∂q_i| up, else 1; max_weight
    for a joint at or beyond a limit moving out; platform and unlimited joints 1."""
    lo, hi = weighting.limits(robot)
    q, v, cap = state.arm, qdot[: robot.n], weighting.max_weight
    with np.errstate(divide="ignore", invalid="ignore"):
        dH = (hi - lo) ** 2 * (2 * q - hi - lo) / (4 * (hi - q) ** 2 * (q - lo) ** 2)
    dH = np.where(np.isfinite(lo) & np.isfinite(hi), np.nan_to_num(dH, nan=0.0), 0.0)
    w = np.where(np.sign(dH) * v > 0, 1 + np.abs(dH), 1.0)
    w = np.where(((q >= hi) & (v > 0)) | ((q <= lo) & (v < 0)), cap, w)
    return np.r_[np.minimum(w, cap), np.ones(robot.nv - robot.n)]


# -- the solve --------------------------------------------------------------------------
def sr_factor(damping, w):
    """λ: 0 (no damping), a constant, or k_SR = k0 (1 − w/w0)² below w0 (Eq. 4.9)."""
    if damping is None or not hasattr(damping, "k0"):
        return float(damping or 0.0)
    return damping.k0 * (1 - w / damping.w0) ** 2 if w < damping.w0 else 0.0


def manipulability(J):
    """√det(J Jᵀ) = Π σ_i (0 for more rows than columns)."""
    return float(np.prod(np.linalg.svd(J, compute_uv=False))) if J.shape[0] <= J.shape[1] else 0.0


def rank(J):
    """Numerical rank: singular values above RCOND · σ_max (pinv's cut)."""
    s = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(s > RCOND * s[0])) if s.size and s[0] > 0 else 0


def prioritised(Js, rdots, dampings, inv_sqrt_w):
    """u_k = u_{k−1} + Ĵ_k*(ṙ_k − J_k u_{k−1}), Ĵ_k = J_k N_{k−1}, in u = W^½ q̇."""
    u, N = np.zeros(inv_sqrt_w.size), np.eye(inv_sqrt_w.size)
    partial, lams, ws, ranks = [], [], [], []
    for J, rdot, damping in zip(Js, rdots, dampings):
        Jw = J * inv_sqrt_w  # J W^-½
        Jh = Jw @ N
        ws.append(manipulability(Jh))
        ranks.append(rank(Jh))
        lams.append(sr_factor(damping, ws[-1]))
        if lams[-1] > 0:  # Ĵ* = Ĵᵀ(Ĵ Ĵᵀ + λ I)⁻¹
            Jstar = Jh.T @ np.linalg.pinv(Jh @ Jh.T + lams[-1] * np.eye(len(Jh)))
        else:
            Jstar = np.linalg.pinv(Jh, rcond=RCOND)
        u = u + Jstar @ (rdot - Jw @ u)
        N = N - np.linalg.pinv(Jh, rcond=RCOND) @ Jh  # minus Ĵ's row-space projector
        partial.append(u)
    return u, N, partial, lams, ws, ranks


def measure(stack, kin, B):
    """w of the objective's Jacobian: arm columns, end effector or the stacked levels."""
    obj = stack.objective
    if obj.measure == "stack":
        J = np.vstack([rows(kin, t)[1] for lv in stack.active_levels for t in lv.tasks])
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
    if level 1 alone does not, scale it uniformly. Returns (q̇, uniform scale, the fraction
    kept of each term)."""
    kept = [1.0] * len(terms)
    if fits(A @ terms[-1], lo, hi):
        return terms[-1], 1.0, kept
    for j in range(len(terms) - 1, 0, -1):
        if fits(A @ terms[j - 1], lo, hi):
            step = terms[j] - terms[j - 1]
            kept[j] = largest_c(A @ terms[j - 1], A @ step, lo, hi)
            return terms[j - 1] + kept[j] * step, 1.0, kept
        kept[j] = 0.0
    scale = largest_c(np.zeros(len(lo)), A @ terms[0], lo, hi)
    return scale * terms[0], scale, kept


def solve(robot, kin, stack, dt=None):
    """q̇ and {damping λ_k, manipulability w_k, rank_k, weights, scale, kept (per term),
    objective w, q̇ in the basis' space, and per level its error e, ṙ and (full-space) J}
    for a stack at kin."""
    levels = stack.active_levels
    B = None if stack.basis is None else stack.basis.basis(kin)
    per_level = [list(zip(*(rows(kin, t) for t in lv.tasks))) for lv in levels]
    es = [np.concatenate(e) for e, _, _ in per_level]
    Js_full = [np.vstack(J) for _, J, _ in per_level]
    rdots = [np.concatenate(rdot) for _, _, rdot in per_level]
    Js = Js_full if B is None else [J @ B for J in Js_full]
    full = (lambda v: v) if B is None else (lambda v: B @ v)
    dampings = [lv.damping for lv in levels]
    weights = np.ones(Js[0].shape[1])
    u, N, partial, lams, ws, ranks = prioritised(Js, rdots, dampings, weights)
    weighting = getattr(stack, "weighting", None) or getattr(stack, "joint_limits", None)
    if weighting is not None:  # Eq. 4.24's weights for the unweighted candidate
        weights = jla_weights(weighting, robot, kin.state, full(u))[: weights.size]
        u, N, partial, lams, ws, ranks = prioritised(Js, rdots, dampings, 1 / np.sqrt(weights))
    objective = None
    if stack.uses_objective:  # u += N_K k W^-½ ∇w
        objective = measure(stack, kin, B)
        g = gradient(robot, kin.state, stack)
        partial.append(u + N @ (stack.objective.gain * g / np.sqrt(weights)))
    terms = [full(p / np.sqrt(weights)) for p in partial]  # q̇ after each term
    qdot, scale, kept = give_way(terms, *bounds(robot, stack, kin.state, dt))
    reduced = qdot if B is None else np.linalg.lstsq(B, qdot, rcond=None)[0]
    return qdot, {
        "damping": lams, "manipulability": ws, "rank": ranks, "weights": weights,
        "scale": scale, "kept": kept, "objective": objective, "reduced": reduced,
        "error": es, "rdot": rdots, "J": Js_full,
    }  # fmt: skip


def level_values(info, qdot, dt=None, tolerance=1e-6):
    """Per level: residual ‖ṙ − J q̇‖, met (residual ≤ tolerance (1 + ‖ṙ‖)) and the
    predicted error after the step e − J q̇ dt (None without dt)."""
    out = []
    for e, rdot, J in zip(info["error"], info["rdot"], info["J"]):
        res = float(np.linalg.norm(rdot - J @ qdot))
        after = None if dt is None else e - J @ qdot * dt
        out.append((res, res <= tolerance * (1 + np.linalg.norm(rdot)), after))
    return out


def step(robot, stack, state, qdot, dt):
    """The state after dt at constant q̇: the arm by θ̇ dt; the platform along the chord of
    its arc (Δx, Δy) = v dt sinc(ω dt/2) (cos, sin)(φ + ω dt/2), or on a track at
    s + Ṡ dt (clipped to the track)."""
    n, arm = robot.n, state.arm + qdot[: robot.n] * dt
    if stack.basis is not None:
        track = stack.basis.track
        s = min(max(stack.basis.arclength(state) + qdot[n] * dt, 0.0), track.length)
        return robot.state(arm, track.pose(s))
    v, w = qdot[n], qdot[n + 1]
    chord, mid = v * dt * np.sinc(w * dt / (2 * math.pi)), state.phi + w * dt / 2
    x, y, phi = state.base
    return robot.state(arm, [x + chord * math.cos(mid), y + chord * math.sin(mid), phi + w * dt])
