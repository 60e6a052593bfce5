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
    fits,
    level_solve,
    level_terms,
    max_step,
    mv,
    orthogonalise,
    times,
)
from .feasible import (
    CROSSED,
    MET,
    RELAXED,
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
def _lq_append(Y, L, q, g):
    """Put row g after the q rows of the working set's factors M = L Y (L lower triangular,
    Y orthonormal rows): g = Σ L[q, i] Y[i] + L[q, q] Y[q] by modified Gram–Schmidt, run
    twice so that Y stays orthonormal to round-off whatever the conditioning (Giraud et
    al., "twice is enough"). Writes row q of Y and of L; returns L[q, q], g's distance
    from the span of Y[:q]. Only a caller that then counts q + 1 rows keeps it.
    """
    p = g.size
    for c in range(p):
        Y[q, c] = g[c]
    for i in range(L.shape[1]):
        L[q, i] = 0.0
    d = orthogonalise(Y, q, Y[q], L[q])
    L[q, q] = d
    if d > 0.0:
        for c in range(p):
            Y[q, c] /= d
    return d


@njit(cache=True)
def _lq_delete(Y, L, q, k):
    """Take row k out of the q-row factors M = L Y: L's rows below k move up one, and
    Givens rotations of column pairs (i, i + 1) of L (rows i, i + 1 of Y alike) make it
    lower triangular again; O(q (q + p)) instead of a new factorisation.
    """
    n = L.shape[1]
    p = Y.shape[1]
    for i in range(k, q - 1):
        for c in range(n):
            L[i, c] = L[i + 1, c]
    for i in range(k, q - 1):
        a, b = L[i, i], L[i, i + 1]
        r = math.hypot(a, b)
        if r == 0.0:
            continue
        cs, sn = a / r, b / r
        for m in range(i, q - 1):
            x, z = L[m, i], L[m, i + 1]
            L[m, i] = cs * x + sn * z
            L[m, i + 1] = -sn * x + cs * z
        for c in range(p):
            x, z = Y[i, c], Y[i + 1, c]
            Y[i, c] = cs * x + sn * z
            Y[i + 1, c] = -sn * x + cs * z
        L[i, i + 1] = 0.0


@njit(cache=True)
def _least_norm(Y, L, q, b, dy):
    """dy = Yᵀ L⁻¹ b, the least-norm solution of M dy = b for the working set's q rows
    M = L Y (forward substitution, then the combination of Y's rows).
    """
    c = np.empty(q)
    for i in range(q):
        t = b[i]
        for k in range(i):
            t -= L[i, k] * c[k]
        c[i] = t / L[i, i]
    for j in range(dy.size):
        dy[j] = 0.0
    for i in range(q):
        for j in range(dy.size):
            dy[j] += Y[i, j] * c[i]


@njit(cache=True)
def _rhs(tau, q, s_target, bvals):
    """The working set's right-hand side [s_target τ; bvals[:q − ρ]]."""
    rho = tau.size
    b = np.empty(q)
    for i in range(rho):
        b[i] = s_target * tau[i]
    for k in range(q - rho):
        b[rho + k] = bvals[k]
    return b


@njit(cache=True)
def _release(Y, L, q, g, rho, rows, side, sj):
    """The saturated row to swap for the dependent blocking row g (on side sj), or −1 (s
    is optimal).

    With g = λ_Tᵀ T + Σ λ_i G_i over the working set's rows (Lᵀ λ = Y g), row i may move
    back inside while g holds its bound iff sign(λ_i) = side_i · sj (λ_i ≠ 0); the lowest
    row index wins (Bland's rule).
    """
    p = g.size
    lam = np.empty(q)
    for i in range(q):
        t = 0.0
        for c in range(p):
            t += Y[i, c] * g[c]
        lam[i] = t
    for i in range(q - 1, -1, -1):  # back substitution with Lᵀ
        t = lam[i]
        for k in range(i + 1, q):
            t -= L[k, i] * lam[k]
        lam[i] = t / L[i, i]
    scale = 0.0
    for k in range(rho):
        scale = max(scale, abs(lam[k]))
    best = -1
    for k in range(q - rho):
        i = rows[k]
        v = lam[rho + k]
        if abs(v) > 1e-9 * max(scale, 1.0) and v * side[i] * sj > 0.0:
            if best < 0 or i < best:
                best = i
    return best


@njit(cache=True)
def _solvable(Y, L, q, T, tau, G, rows, dy):
    """Whether the working set of q rows (T's, then G[rows]) still has a direction: the
    least-norm dy of [T; G[rows]] dy = [τ; 0] (into ``dy``) meets those equations to
    1e-8 of their scale. A blocking row at the edge of :data:`INDEPENDENT` can pass the
    independence test yet leave the set numerically singular; the least-norm solution
    of the then inconsistent system would break the task and the saturated rows
    (measured on a stretched PMM arm: a bound left by 8e-4 and a scale of 6.3e-4
    reported where the optimum is 0).
    """
    rho, p = T.shape
    _least_norm(Y, L, q, _rhs(tau, q, 1.0, np.zeros(q)), dy)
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
            return False
    for k in range(q - rho):
        t, nt = 0.0, 0.0
        for c in range(p):
            t += G[rows[k], c] * dy[c]
            nt += G[rows[k], c] * G[rows[k], c]
        if abs(t) > 1e-8 * (math.sqrt(nt) * ndy + 1e-300):
            return False
    return True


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

    T (ρ × p) has independent (here orthonormal) rows. The working set [T; G_W] is kept
    factorised as L Y (L lower triangular, Y orthonormal rows): a row that joins is
    appended by Gram–Schmidt (which is also its independence test), a row released is
    taken out by Givens rotations, so a pivot costs O(q (q + p)) where refactorising
    cost O(q² p). Returns (s, pivots, optimal): ``optimal`` False only if the pivot
    budget ran out (then s is feasible, maybe not the largest).
    """
    rho, p = T.shape
    R = G.shape[0]
    for i in range(R):
        side[i] = 0
    for i in range(p):
        y[i] = 0.0
    rows = np.empty(max(R, 1), dtype=np.int64)
    bvals = np.zeros(max(R, 1))
    Y = np.empty((p + 1, p))  # the factors' rows: at most p, and one tentative
    L = np.zeros((p + 1, p + 1))
    for r in range(rho):
        _lq_append(Y, L, r, T[r])
    q = rho
    s = 0.0
    dy = np.empty(p)
    dy_next = np.empty(p)
    optimal = False
    budget = 4 * (R + p) + 10
    it = 0
    _least_norm(Y, L, q, _rhs(tau, q, 1.0, bvals), dy)
    while it < budget:
        it += 1
        step, j, sj = ratio_test(G, glo, ghi, side, y, dy, 1.0 - s)
        for c in range(p):
            y[c] += step * dy[c]
        s += step
        if j < 0:
            s = 1.0
            optimal = True
            break
        g = G[j]
        if q < p:
            gn = 0.0
            for c in range(p):
                gn += g[c] * g[c]
            d = _lq_append(Y, L, q, g)  # tentative: kept only if independent and solvable
            if d > INDEPENDENT * max(math.sqrt(gn), 1e-300):
                rows[q - rho] = j
                if _solvable(Y, L, q + 1, T, tau, G, rows, dy_next):
                    q += 1
                    side[j] = sj
                    for c in range(p):
                        dy[c] = dy_next[c]
                    continue
            # dependent on the set (or independent only to round-off)
        i = _release(Y, L, q, g, rho, rows, side, sj)
        if i < 0:
            optimal = True
            break
        k = 0
        while rows[k] != i:
            k += 1
        _lq_delete(Y, L, q, rho + k)
        for m in range(k, q - rho - 1):
            rows[m] = rows[m + 1]
        q -= 1
        _lq_append(Y, L, q, g)
        rows[q - rho] = j
        q += 1
        side[i] = 0
        side[j] = sj
        _least_norm(Y, L, q, _rhs(tau, q, 1.0, np.zeros(q)), dy)
    # the least-norm y at the final saturated set, if it fits
    for k in range(q - rho):
        bvals[k] = ghi[rows[k]] if side[rows[k]] > 0 else glo[rows[k]]
    y2 = np.empty(p)
    _least_norm(Y, L, q, _rhs(tau, q, s, bvals), y2)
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
               u, N, row_from, prev_u, inertia):  # fmt: skip
    """The prioritised solve of :func:`wmra.solver.core.prioritised` with every level
    saturated in the null space under lo ≤ A u ≤ hi (rows in the solver's variables u).

    Writes u, N (the levels' null-space projector, as the unbounded solve's), partial[k]
    (u after level k), info[k] = (damping, manipulability, rank), scales[k] (level k's
    task scale) and side[k, i] (+1 / −1: row i at hi / lo after level k). When the bounds
    cannot all be met, the ``soft`` rows are widened first, then all (:func:`feasible_start`;
    lo and hi are changed in place). Returns (status, λ) of :func:`feasible_start`.

    Row i binds from level ``row_from[i]`` on (0: every level; K: the gradient term only,
    which reads lo and hi afterwards; an empty ``row_from``: every row from level 0). The
    levels above do not see it, and where they left it outside its bounds they are eased
    to its value there (in lo and hi), so that the lower levels do not take it further
    out (a priority level's inequality, ``Level(limits=...)``).

    ``inertia[i]`` μ_i ≥ 0 weighs variable i's change from ``prev_u[i]`` (the previous
    period's velocity in the solver's variables) in level 1's give-way: the nearest task
    velocity inside the bounds then minimises ‖Ĵ x − r‖² + k ‖x‖² + Σ μ_i (u_i + x_i −
    prev_u_i)² (:func:`_give_way`; on a track the platform's Ṡ,
    ``TrackConstraint.give_way_inertia``). All zero: none.
    """
    dim = isw.size
    K = starts.size - 1
    R = A.shape[0]
    staged = row_from.size > 0  # else every row binds every level (no copies then)
    lo_k, hi_k = (lo.copy(), hi.copy()) if staged else (lo, hi)
    if staged:
        for i in range(R):
            if row_from[i] > 0:
                lo_k[i], hi_k[i] = -math.inf, math.inf
    status, lam = feasible_start(A, lo_k, hi_k, soft, u)
    if staged:
        for i in range(R):
            if row_from[i] == 0:
                lo[i], hi[i] = lo_k[i], hi_k[i]
    for i in range(dim):
        for j in range(dim):
            N[i, j] = 1.0 if i == j else 0.0
    P = np.empty((dim, dim))
    du = np.empty(dim)
    cand = np.empty(dim)
    for lv in range(K + 1):
        if lv > 0 and staged:  # rows from this level on: met where the levels above left them
            a = mv(A, u)
            for i in range(R):
                if row_from[i] == lv:
                    lo_k[i], hi_k[i] = min(lo[i], a[i]), max(hi[i], a[i])
                    lo[i], hi[i] = lo_k[i], hi_k[i]
        if lv == K:
            break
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
        if R == 0 or fits(mv(A, cand), lo_k, hi_k):
            for i in range(dim):
                u[i] = cand[i]
        else:
            scales[lv] = _saturate(A, lo_k, hi_k, N, V, rank, du, lv == 0, side[lv], u, Jh, r, k,
                                   prev_u, inertia)  # fmt: skip
        _mark_at_bound(A, lo_k, hi_k, u, side[lv])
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
def _saturate(A, lo, hi, N, V, rank, du, first, side, u, Jh, r, k, prev_u, inertia):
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
        prev_u: The previous period's velocity (solver variables).
        inertia: Each variable's weight μ_i of its change from ``prev_u`` in level 1's
            give-way (:func:`_give_way`).
    """
    dim = u.size
    if rank == 0:
        return 0.0
    T = np.ascontiguousarray(V[:rank])
    tau = mv(T, du)
    G = A if first else times(A, N)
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
        T_g, r_g = _give_way(Jh, r, u, prev_u, inertia) if first else (Jh, r)
        closest_inside(T_g, r_g, G, glo, ghi, x, N, first, k)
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


@njit(cache=True)
def _give_way(Jh, r, u, prev_u, inertia):
    """Level 1's give-way as a least-squares problem ‖T x − τ‖² for
    :func:`closest_inside`: the level's rows (Ĵ, r), and for each variable i with
    μ_i = ``inertia[i]`` > 0 a row √μ_i e_iᵀ with target √μ_i (prev_u_i − u_i), so that
    the distance includes μ_i (u_i + x_i − prev_u_i)², the variable's change from the
    previous period (x is the increment on u). (Ĵ, r) themselves when every μ_i is 0.
    """
    m, dim = Jh.shape
    extra = 0
    for i in range(dim):
        if inertia[i] > 0.0:
            extra += 1
    if extra == 0:
        return Jh, r
    T = np.zeros((m + extra, dim))
    tau = np.empty(m + extra)
    for a in range(m):
        tau[a] = r[a]
        for c in range(dim):
            T[a, c] = Jh[a, c]
    a = m
    for i in range(dim):
        if inertia[i] > 0.0:
            w = math.sqrt(inertia[i])
            T[a, i] = w
            tau[a] = w * (prev_u[i] - u[i])
            a += 1
    return T, tau
