"""Saturation in the null space: the prioritised solve under hard bounds lo ≤ A u ≤ hi.

The bounds policy named ``"sns"`` (after Flacco, De Luca and Khatib's saturation in the
null space, T-RO 2015), written here as an exact parametric linear programme per level.

Level k of the stack (Jacobian J_k, desired ṙ_k) starts from the solution u_{k−1} of the
levels above, which meets the bounds, and moves in the null space N_{k−1} of those levels
(so they keep what they achieved). Its unbounded step is the SR-damped
du_k = Ĵ_k* (ṙ_k − J_k u_{k−1}), Ĵ_k = J_k N_{k−1}. Under the bounds it takes the largest
task scale s_k ∈ [0, 1] for which some increment x in range(N_{k−1}) has

    Ĵ_k x = s_k Ĵ_k du_k   and   lo ≤ A (u_{k−1} + x) ≤ hi,

i.e. J_k u = J_k u_{k−1} + s_k (what the level asked for); s_k = 1 when it fits. s_k is
found by following x(s) from s = 0 (x = 0) upwards: along the least-norm direction of the
task with the saturated rows held at their bounds (those rows taken out of the level's
freedom); a row reaching its bound joins the saturated set; when it cannot (it depends on
the task and the saturated rows), a saturated row whose multiplier says it can move back
inside leaves the set instead (Bland's rule against cycling), and when none can, no
direction raises s any more and s is the programme's optimum (the multipliers are the
certificate). At the final set the least-norm increment is taken if it fits. Lower levels
then see the bounds met and the saturated rows at their bounds.

The gradient-projection term goes into the freedom the levels leave (range N of the last
level): it *sets* the velocity there to h = N k ∇w (Eq. 6.8) instead of adding h to
it, i.e. the step is h − N u. After saturation, and under acceleration bounds that hold
the velocity near the previous period's, u has a part N u in that freedom (last
period's gradient motion, kept by the bounds); adding h on top of it would integrate
the gradient over the periods (measured: a synthetic 7-DoF arm's joint drove to its
1.7 rad/s cap, the PMM's platform to 1.9 m/s and its tool 0.92 m off the path, where
the seed policy moves at 0.33 rad/s and tracks within 2 mm). Without saturation and
without acceleration bounds N u = 0 and the two agree. Rows at a bound the step would
push out are taken out of its directions, and what remains is shortened to fit
(:func:`wmra.solver.inside.gradient_term`).

If u = 0 itself breaks a bound (an acceleration bound around a moving joint), level 1
starts from the point of the bounds nearest 0 (Dykstra's alternating projections, then an
exact active-set pass), and its scale interpolates from what that point achieves toward
what the level asks for. (Starting from the previous velocity instead was tried: the
freedom the tasks leave then keeps its old motion and the joints drift into their
limits.) Bounds that cannot all be met (a yaw-acceleration bound against a track's
change of curvature) are widened, the soft (acceleration) rows first, by the least
factor that makes them meetable; the report says so (:mod:`wmra.solver.feasible`).

Plain loops and small SVDs, compiled by numba when it is installed, plain Python
otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import drop_stale_cache, njit
from . import core, feasible, inside
from .core import (
    aat,
    cholesky,
    fits,
    level_solve,
    level_terms,
    lower_times,
    max_step,
    mv,
    tri_inverse,
)
from .feasible import (
    CROSSED,
    MET,
    RELAXED,
    SV_TOL,
    clamp_box_rows,
    feasible_start,
    nearest_feasible,
)
from .inside import closest_inside, gradient_term, ratio_test

__all__ = [
    "CROSSED",
    "MET",
    "RELAXED",
    "clamp_box_rows",
    "closest_inside",
    "feasible_start",
    "gradient_term",
    "nearest_feasible",
    "scale_level",
    "sns_levels",
]

# these compile functions of the modules they import: a change there must recompile them
drop_stale_cache(__file__, [core.__file__, feasible.__file__, inside.__file__, __file__])

#: a blocking row is independent of the task and saturated rows above this relative residual
INDEPENDENT = 1e-9


@njit(cache=True)
def _row_basis(M):
    """(Y, C, rank) with Y (rank × p) an orthonormal basis of M's row space and C
    (q × rank) such that M⁺ b = Yᵀ Cᵀ b and G = Σ λ_k M_k has λ = C Y Gᵀ for G in that
    space: Y = L⁻¹ M, C = L⁻ᵀ from the Cholesky factor of M Mᵀ when it proves M well
    conditioned (as :func:`wmra.solver.core.level_solve`), else Y = Vᵀ[:rank],
    C = U[:, :rank] S⁻¹ of M's SVD.
    """
    q, p = M.shape
    if q == 0:
        return np.zeros((0, p)), np.zeros((0, 0)), 0
    A = aat(M)
    L = np.zeros((q, q))
    Li = np.empty((q, q))
    trace = 0.0
    for i in range(q):
        trace += A[i, i]
    if q <= p and cholesky(A, q, L):
        bound = tri_inverse(L, q, Li)  # λ_min ≥ 1/‖L⁻¹‖²_F
        if math.isfinite(bound) and bound * 1e-12 * max(trace, 1.0) <= 1.0:
            Y = np.empty((q, p))
            lower_times(Li, q, M, Y)
            return Y, np.ascontiguousarray(Li.T), q
    U, S, Vt = np.linalg.svd(M, full_matrices=False)
    smax = S[0] if S.size > 0 else 0.0
    rank = 0
    for i in range(S.size):
        if S[i] > SV_TOL * max(smax, 1.0):
            rank += 1
    C = np.empty((q, rank))
    for i in range(q):
        for r in range(rank):
            C[i, r] = U[i, r] / S[r]
    return np.ascontiguousarray(Vt[:rank]), C, rank


@njit(cache=True)
def _system(T, tau, G, rows, nW, s_target, bvals):
    """(M, b) of the working set's equations [T; G[rows[:nW]]] dy = [s_target τ; bvals]."""
    rho, p = T.shape
    q = rho + nW
    M = np.empty((q, p))
    b = np.empty(q)
    for i in range(rho):
        for j in range(p):
            M[i, j] = T[i, j]
        b[i] = s_target * tau[i]
    for k in range(nW):
        for j in range(p):
            M[rho + k, j] = G[rows[k], j]
        b[rho + k] = bvals[k]
    return M, b


@njit(cache=True)
def _least_norm(Y, C, rank, b, dy):
    """dy = Yᵀ Cᵀ b, the least-norm solution of M dy = b from M's :func:`_row_basis`."""
    for j in range(dy.size):
        dy[j] = 0.0
    for r in range(rank):
        t = 0.0
        for i in range(b.size):
            t += C[i, r] * b[i]
        for j in range(dy.size):
            dy[j] += Y[r, j] * t


@njit(cache=True)
def _direction(T, tau, G, rows, nW, s_target, bvals, dy):
    """Least-norm dy of [T; G[rows[:nW]]] dy = [s_target τ; bvals], into ``dy``; returns
    that matrix's :func:`_row_basis` for the independence test and the multipliers.
    """
    M, b = _system(T, tau, G, rows, nW, s_target, bvals)
    Y, C, rank = _row_basis(M)
    _least_norm(Y, C, rank, b, dy)
    return Y, C, rank


@njit(cache=True)
def _release(G, j, Y, C, rank, rho, rows, nW, side, sj):
    """The saturated row to swap for the dependent blocking row j, or −1 (s is optimal).

    With G_j = λ_Tᵀ T + Σ λ_i G_i over the matrix's rows (λ = C Y G_jᵀ), row i may move
    back inside while j holds its bound iff sign(λ_i) = side_i · side_j (λ_i ≠ 0); the
    lowest row index wins (Bland's rule).
    """
    q, p = rho + nW, G.shape[1]
    c = np.zeros(rank)
    for r in range(rank):
        t = 0.0
        for k in range(p):
            t += Y[r, k] * G[j, k]
        c[r] = t
    best = -1
    scale = 0.0
    for k in range(q):
        lam = 0.0
        for r in range(rank):
            lam += C[k, r] * c[r]
        if k < rho:
            scale = max(scale, abs(lam))
    for k in range(nW):
        lam = 0.0
        for r in range(rank):
            lam += C[rho + k, r] * c[r]
        i = rows[k]
        if abs(lam) > 1e-9 * max(scale, 1.0) and lam * side[i] * sj > 0.0:
            if best < 0 or i < best:
                best = i
    return best


@njit(cache=True)
def _independent(G, j, Vt, rank):
    """Whether row j of G is outside the row space spanned by Vt[:rank]."""
    p = G.shape[1]
    proj = np.zeros(p)
    for r in range(rank):
        t = 0.0
        for k in range(p):
            t += Vt[r, k] * G[j, k]
        for k in range(p):
            proj[k] += Vt[r, k] * t
    res, nrm = 0.0, 0.0
    for k in range(p):
        res += (G[j, k] - proj[k]) ** 2
        nrm += G[j, k] ** 2
    return math.sqrt(res) > INDEPENDENT * max(math.sqrt(nrm), 1e-300)


@njit(cache=True)
def _solvable(T, tau, G, rows, nW, dy):
    """Whether the working set with its newest row still has a direction: the least-norm
    dy of [T; G[rows[:nW]]] dy = [τ; 0] (into ``dy``) meets those equations to 1e-8 of
    their scale. Returns (that, the set's :func:`_row_basis`): the next pivot's direction
    is this one. A blocking row at the edge of :data:`INDEPENDENT` can pass the
    independence test yet leave the set numerically singular (its rows' basis
    orthonormal only to round-off amplified by their conditioning); the least-norm
    solution of the then inconsistent system would break the task and the saturated
    rows (measured on a stretched PMM arm: a bound left by 8e-4 and a scale of 6.3e-4
    reported where the optimum is 0).
    """
    Y, C, rank = _direction(T, tau, G, rows, nW, 1.0, np.zeros(nW), dy)
    rho, p = T.shape
    ndy = 0.0
    for c in range(p):
        ndy += dy[c] * dy[c]
    ndy = math.sqrt(ndy)
    for r in range(rho):
        t, nt = 0.0, 0.0
        for c in range(p):
            t += T[r, c] * dy[c]
            nt += T[r, c] * T[r, c]
        if abs(t - tau[r]) > 1e-8 * (abs(tau[r]) + math.sqrt(nt) * ndy + 1e-300):
            return False, Y, C, rank
    for k in range(nW):
        t, nt = 0.0, 0.0
        for c in range(p):
            t += G[rows[k], c] * dy[c]
            nt += G[rows[k], c] * G[rows[k], c]
        if abs(t) > 1e-8 * (math.sqrt(nt) * ndy + 1e-300):
            return False, Y, C, rank
    return True, Y, C, rank


@njit(cache=True)
def _fits_loosely(a, lo, hi):
    """Whether lo ≤ a ≤ hi to 1e-10 (1 + |a|): the least-norm point of the final set is
    taken over the path's point unless it leaves the bounds by more than round-off.
    """
    for i in range(a.size):
        tol = 1e-10 * (1.0 + abs(a[i]))
        if a[i] < lo[i] - tol or a[i] > hi[i] + tol:
            return False
    return True


@njit(cache=True)
def scale_level(T, tau, G, glo, ghi, side, y):
    """The largest s ∈ [0, 1] with T y = s τ and glo ≤ G y ≤ ghi (glo ≤ 0 ≤ ghi), and a y
    reaching it, into ``y``; ``side[i]`` ends +1 / −1 for a row saturated at ghi / glo.

    T (ρ × p) has orthonormal rows. Returns (s, pivots, optimal): ``optimal`` False only
    if the pivot budget ran out (then s is feasible, maybe not the largest).
    """
    rho, p = T.shape
    R = G.shape[0]
    for i in range(R):
        side[i] = 0
    for i in range(p):
        y[i] = 0.0
    rows = np.empty(max(R, 1), dtype=np.int64)
    bvals = np.zeros(max(R, 1))
    nW = 0
    s = 0.0
    dy = np.empty(p)
    optimal = False
    budget = 4 * (R + p) + 10
    it = 0
    # (Y, C, rank) is the basis of the current working set and dy its direction: a row
    # that joins is factorised once (its solvability test's basis is the next pivot's),
    # a row that cannot join leaves the set's basis as it was
    dy_next = np.empty(p)
    Y, C, rank = _direction(T, tau, G, rows, nW, 1.0, np.zeros(nW), dy)
    current = True
    while it < budget:
        it += 1
        if not current:
            Y, C, rank = _direction(T, tau, G, rows, nW, 1.0, np.zeros(nW), dy)
            current = True
        step, j, sj = ratio_test(G, glo, ghi, side, y, dy, 1.0 - s)
        for c in range(p):
            y[c] += step * dy[c]
        s += step
        if j < 0:
            s = 1.0
            optimal = True
            break
        if nW + rho < p and _independent(G, j, Y, rank):
            rows[nW] = j
            nW += 1
            ok, Y2, C2, rank2 = _solvable(T, tau, G, rows, nW, dy_next)
            if ok:
                side[j] = sj
                Y, C, rank = Y2, C2, rank2
                for c in range(p):
                    dy[c] = dy_next[c]
                continue
            nW -= 1  # independent only to round-off: the set cannot hold it, so j is
            # dependent, on the set's own basis
        i = _release(G, j, Y, C, rank, rho, rows, nW, side, sj)
        if i < 0:
            optimal = True
            break
        for k in range(nW):
            if rows[k] == i:
                rows[k] = j
        side[i] = 0
        side[j] = sj
        current = False
    # the least-norm y at the final saturated set, if it fits
    for k in range(nW):
        bvals[k] = ghi[rows[k]] if side[rows[k]] > 0 else glo[rows[k]]
    y2 = np.empty(p)
    if current:
        _least_norm(Y, C, rank, _system(T, tau, G, rows, nW, s, bvals[:nW])[1], y2)
    else:
        _direction(T, tau, G, rows, nW, s, bvals[:nW], y2)
    if _fits_loosely(mv(G, y2), glo, ghi):
        ok = True
        for r in range(rho):
            t = 0.0
            for c in range(p):
                t += T[r, c] * y2[c]
            if abs(t - s * tau[r]) > 1e-9 * (1.0 + abs(tau[r])):
                ok = False
        if ok:
            for c in range(p):
                y[c] = y2[c]
    return s, it, optimal


@njit(cache=True)
def sns_levels(J, rdot, starts, dkind, da, db, isw, A, lo, hi, soft, partial, info, scales, side,
               u, N):  # fmt: skip
    """The prioritised solve of :func:`wmra.solver.core.prioritised` with every level
    saturated in the null space under lo ≤ A u ≤ hi (rows in the solver's variables u).

    Writes u, N (the levels' null-space projector, as the unbounded solve's), partial[k]
    (u after level k), info[k] = (damping, manipulability, rank), scales[k] (level k's
    task scale) and side[k, i] (+1 / −1: row i at hi / lo after level k). When the bounds
    cannot all be met, the ``soft`` rows are widened first, then all (:func:`feasible_start`;
    lo and hi are changed in place). Returns (status, λ) of :func:`feasible_start`.
    """
    dim = isw.size
    K = starts.size - 1
    R = A.shape[0]
    status, lam = feasible_start(A, lo, hi, soft, u)
    for i in range(dim):
        for j in range(dim):
            N[i, j] = 1.0 if i == j else 0.0
    P = np.empty((dim, dim))
    du = np.empty(dim)
    cand = np.empty(dim)
    for lv in range(K):
        r0, r1 = starts[lv], starts[lv + 1]
        m = r1 - r0
        Jh, r = level_terms(J, rdot, r0, r1, isw, u, N, lv == 0)
        V = np.empty((m, dim))
        k, w, rank = level_solve(Jh, m, dim, dkind[lv], da[lv], db[lv], r, du, P, V)
        info[lv, 0], info[lv, 1], info[lv, 2] = k, w, rank
        scales[lv] = 1.0
        for i in range(R):
            side[lv, i] = 0
        for i in range(dim):
            cand[i] = u[i] + du[i]
        if R == 0 or fits(mv(A, cand), lo, hi):
            for i in range(dim):
                u[i] = cand[i]
        else:
            scales[lv] = _saturate(A, lo, hi, N, V, rank, du, lv == 0, side[lv], u, Jh, r, k)
        _mark_at_bound(A, lo, hi, u, side[lv])
        for i in range(dim):
            for j in range(dim):
                N[i, j] -= P[i, j]
            partial[lv, i] = u[i]
    return status, lam


@njit(cache=True)
def _mark_at_bound(A, lo, hi, u, side):
    """side[i] = +1 / −1 for a row at its finite upper / lower bound (to 1e-9), else 0."""
    a = mv(A, u)
    for i in range(a.size):
        tol = 1e-9 * (1.0 + abs(a[i]))
        side[i] = 0
        if math.isfinite(hi[i]) and a[i] >= hi[i] - tol:
            side[i] = 1
        elif math.isfinite(lo[i]) and a[i] <= lo[i] + tol:
            side[i] = -1


@njit(cache=True)
def _saturate(A, lo, hi, N, V, rank, du, first, side, u, Jh, r, k):
    """One level under the bounds: u += x, x from :func:`scale_level` with the task rows
    T = V[:rank] (an orthonormal basis of the level's row space, inside range N),
    τ = T du and the bound rows projected onto range N (G = A N): every direction the
    least-norm solves take is a combination of those rows, so it stays in range N and
    the levels above keep what they achieved. Returns the level's scale. When the task
    had to be scaled, x then moves on to the task velocity nearest the asked one that the
    bounds allow (:func:`closest_inside`): the direction gives way rather than the robot
    freezing where another direction still closes part of the error.

    "Nearest" is measured in the task's own space and damped as the level is:
    min ‖Ĵ x − r‖² + k ‖x‖² within the bounds (Ĵ = ``Jh``, r the level's residual, k its SR
    damping), the bounded form of the level's damped step, which is that problem's
    minimiser without bounds. (It was ‖T x − τ‖², the distance to the damped step in
    the joint space of the row space: near a singularity the damped step is long along
    the direction the task barely sees, and chasing it from a box of acceleration
    bounds drove the arm back and forth at its bounds, the tool metres off its path.
    Measured on 324 starts of the robustness set, 12 per set and case: runs worse than
    the seed policy by more than 1 mm went from 66 to 38, better from 27 to 55; the
    wmra-track worst from 5.8 m to 0.25 m, 9 worse to none.)

    Args:
        A: The bound rows' matrix (lo ≤ A u ≤ hi, in the solver's variables).
        lo: Their lower bounds.
        hi: Their upper bounds.
        N: The null-space projector of the levels above.
        V: The level's row-space basis from its solve (first ``rank`` rows).
        rank: Its rank.
        du: The level's unbounded (damped) step.
        first: Level 1 (N = I).
        side: Out: +1 / −1 for a row saturated at hi / lo.
        u: The velocity so far (solver variables), updated.
        Jh: The level's projected Jacobian Ĵ.
        r: Its residual ṙ − J u.
        k: Its SR damping (added to Ĵ Ĵᵀ's diagonal).
    """
    dim = u.size
    if rank == 0:
        return 0.0
    T = np.ascontiguousarray(V[:rank])
    tau = mv(T, du)
    G = A if first else np.ascontiguousarray(A @ N)
    Au = mv(A, u)
    R = A.shape[0]
    glo = np.empty(R)
    ghi = np.empty(R)
    for i in range(R):  # u meets the bounds: 0 is inside (round-off aside)
        glo[i] = min(lo[i] - Au[i], 0.0)
        ghi[i] = max(hi[i] - Au[i], 0.0)
    x = np.empty(dim)
    s, _, _ = scale_level(T, tau, G, glo, ghi, side, x)
    if s < 1.0 - 1e-9:  # what the scaled task leaves: the nearest task velocity inside
        closest_inside(Jh, r, G, glo, ghi, x, N, first, k)
    if not first:
        # x is in range N but for round-off, which an ill-conditioned set of rows can
        # amplify: project it, and check it against the bounds' own rows (A, not A N)
        x = mv(N, x)
        Ax = mv(A, x)
        if not _fits_loosely(Au + Ax, lo, hi):
            c = max_step(Au, Ax, lo, hi)
            for i in range(dim):
                x[i] *= c
    for i in range(dim):
        u[i] += x[i]
    return s
