"""The start of a bounded solve: the point of {lo ≤ A u ≤ hi} nearest 0, and what to do
when no point meets every bound.

:func:`nearest_feasible` runs Dykstra's alternating projections over the rows' slabs to
find which rows the nearest point touches, then an exact active-set pass (min ‖x‖ with
those rows at their bounds, KKT signs checked). :func:`feasible_start` is where
saturation in the null space (:mod:`wmra.solver.sns`) starts level 1: 0 when it meets
the bounds (no acceleration bound excludes it), else that nearest point; bounds that
cannot all be met are widened, the soft (acceleration) rows first, by the least factor
that makes them meetable (bisection), else every row just enough to hold the
projections' point. Plain loops (an SVD only for nearly dependent rows), compiled by
numba when it is installed.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import drop_stale_cache, njit
from . import core
from .core import ata, chol_solve, fits, mtv, mv, row_space, well_factored

__all__ = ["CROSSED", "MET", "NEAREST_SWEEPS", "RELAXED", "SV_TOL", "clamp_box_rows",
           "feasible_start", "nearest_feasible", "vector_norm"]  # fmt: skip

# these compile functions of the modules they import: a change there must recompile them
drop_stale_cache(__file__, [core.__file__, __file__])

#: Dykstra sweeps at most, then plain projections until the bounds hold
NEAREST_SWEEPS = 500
#: singular values below SV_TOL σ_max (σ_max at least 1) count as zero
SV_TOL = 1e-10
#: what :func:`feasible_start` could do with the bounds: met as given, met with the soft
#: rows widened, or crossed (every row widened just enough to hold the nearest point)
MET, RELAXED, CROSSED = 0, 1, 2


@njit(cache=True)
def nearest_feasible(A, lo, hi, x):
    """The point of {lo ≤ A x ≤ hi} nearest 0 into ``x``; returns False if the bounds
    cannot be met (crossed bounds, lo > hi, or rows that contradict each other).

    Dykstra's alternating projections over the rows' slabs find the rows the nearest
    point touches; an active-set pass then solves min ‖x‖ with those rows at their bounds
    exactly (x = A_Wᵀ λ, KKT: σ_i λ_i ≤ 0 for a row at its upper (σ = +1) or lower
    (σ = −1) bound), adding violated rows and dropping ones of the wrong sign.
    """
    R, d = A.shape
    for i in range(d):
        x[i] = 0.0
    if fits(mv(A, x), lo, hi):
        return True
    for i in range(R):
        if lo[i] > hi[i]:
            return False
    if _clamp_to_box(A, lo, hi, x):
        return True
    for i in range(d):  # Dykstra's projection is of its start: 0
        x[i] = 0.0
    _dykstra(A, lo, hi, x)
    if _polish(A, lo, hi, x):
        return True
    for _ in range(200):  # plain projections onto the slabs, until every row holds
        if fits(mv(A, x), lo, hi):
            return True
        _project_once(A, lo, hi, x)
    return fits(mv(A, x), lo, hi)


@njit(cache=True)
def _single_variable(A, i):
    """The one variable row i of A acts on, or −1 (none, or several)."""
    j = -1
    for c in range(A.shape[1]):
        if A[i, c] != 0.0:
            if j >= 0:
                return -1
            j = c
    return j


@njit(cache=True)
def _clamp_to_box(A, lo, hi, x):
    """The nearest point of the rows of one variable (a box), into ``x``; True when it meets
    the other rows too, and is then the nearest point of all of them (it minimises ‖x‖
    over a superset of the bounds: the box alone). A joint's speed, position and
    acceleration rows are such rows, so a step whose acceleration bounds exclude 0 mostly
    needs no iterations. False (``x`` undefined) when the box is empty or another row is
    broken.
    """
    R, d = A.shape
    for j in range(d):
        x[j] = 0.0
    for i in range(R):
        j = _single_variable(A, i)
        if j < 0:
            continue
        a = A[i, j]
        top, bottom = (hi[i] / a, lo[i] / a) if a > 0.0 else (lo[i] / a, hi[i] / a)
        if x[j] > top:  # clamping in turn gives the intersection's point nearest 0
            x[j] = top
        elif x[j] < bottom:
            x[j] = bottom
    return fits(mv(A, x), lo, hi)


@njit(cache=True)
def _project_once(A, lo, hi, x):
    """One sweep of projections onto each row's slab."""
    R, d = A.shape
    for i in range(R):
        v, n2 = 0.0, 0.0
        for j in range(d):
            v += A[i, j] * x[j]
            n2 += A[i, j] * A[i, j]
        if n2 == 0.0:
            continue
        c = (hi[i] - v) / n2 if v > hi[i] else ((lo[i] - v) / n2 if v < lo[i] else 0.0)
        for j in range(d):
            x[j] += c * A[i, j]


@njit(cache=True)
def _dykstra(A, lo, hi, x):
    """Dykstra's algorithm from 0 over the rows' slabs (at most NEAREST_SWEEPS sweeps)."""
    R, d = A.shape
    norm2 = np.empty(R)
    for i in range(R):
        t = 0.0
        for j in range(d):
            t += A[i, j] * A[i, j]
        norm2[i] = t
    P = np.zeros((R, d))  # the increments
    z = np.empty(d)
    for _ in range(NEAREST_SWEEPS):
        moved = 0.0
        for i in range(R):
            if norm2[i] == 0.0:
                continue
            v = 0.0
            for j in range(d):
                z[j] = x[j] + P[i, j]
                v += A[i, j] * z[j]
            c = (hi[i] - v) / norm2[i] if v > hi[i] else (
                (lo[i] - v) / norm2[i] if v < lo[i] else 0.0)  # fmt: skip
            for j in range(d):
                new = z[j] + c * A[i, j]
                P[i, j] = z[j] - new
                moved = max(moved, abs(new - x[j]))
                x[j] = new
        if moved <= 1e-13 * (1.0 + vector_norm(x)):
            break


@njit(cache=True)
def _least_norm_on(M, b, y, lam):
    """y = M⁺ b, the least-norm least-squares solution of M y = b, and λ = (M Mᵀ)⁺ b (so
    y = Mᵀ λ), into ``y`` and ``lam``. With M = C Q (:func:`wmra.solver.core.row_space`,
    C of full column rank): z = (CᵀC)⁻¹ Cᵀ b, y = Qᵀ z, λ = C (CᵀC)⁻¹ z. The SVD when
    CᵀC is not provably well conditioned.
    """
    nW, d = M.shape
    Q, C, r = row_space(M)
    L = np.empty((r, r))
    if well_factored(ata(C), L):
        z = np.empty(r)
        chol_solve(L, mtv(C, b), z)
        w = np.empty(r)
        chol_solve(L, z, w)
        y[:] = mtv(Q, z)
        lam[:] = mv(C, w)
        return
    U, S, Vt = np.linalg.svd(M, full_matrices=False)
    smax = S[0]
    for j in range(d):
        y[j] = 0.0
    for q in range(nW):
        lam[q] = 0.0
    for k in range(S.size):
        if S[k] <= SV_TOL * max(smax, 1.0):
            continue
        t = 0.0
        for q in range(nW):
            t += U[q, k] * b[q]
        for j in range(d):
            y[j] += Vt[k, j] * t / S[k]
        for q in range(nW):
            lam[q] += U[q, k] * t / (S[k] * S[k])


@njit(cache=True)
def _polish(A, lo, hi, x):
    """The exact nearest point from Dykstra's estimate ``x`` (active set on the touched
    rows); True, with x replaced, when it met the bounds and the KKT signs.
    """
    R, d = A.shape
    a = mv(A, x)
    side = np.zeros(R, dtype=np.int64)
    for i in range(R):
        tol = 1e-7 * (1.0 + abs(a[i]))
        if a[i] >= hi[i] - tol:
            side[i] = 1
        elif a[i] <= lo[i] + tol:
            side[i] = -1
    y = np.empty(d)
    for _ in range(3 * R + 3):
        nW = 0
        for i in range(R):
            nW += side[i] != 0
        rows = np.empty(nW, dtype=np.int64)
        b = np.empty(nW)
        M = np.empty((nW, d))
        k = 0
        for i in range(R):
            if side[i] != 0:
                rows[k] = i
                b[k] = hi[i] if side[i] > 0 else lo[i]
                M[k] = A[i]
                k += 1
        if nW == 0:
            return False
        lam = np.empty(nW)  # y = Mᵀ λ, the least-norm point on the active rows
        _least_norm_on(M, b, y, lam)
        worst, drop = 0.0, -1
        for q in range(nW):
            v = side[rows[q]] * lam[q]
            if v > worst + 1e-12:
                worst, drop = v, rows[q]
        if drop >= 0:
            side[drop] = 0
            continue
        ay = mv(A, y)
        viol, add, sa = 0.0, -1, 0
        for i in range(R):
            if side[i] != 0:
                continue
            over, under = ay[i] - hi[i], lo[i] - ay[i]
            if over > viol:
                viol, add, sa = over, i, 1
            if under > viol:
                viol, add, sa = under, i, -1
        if add < 0 or fits(ay, lo, hi):
            if fits(ay, lo, hi):
                for j in range(d):
                    x[j] = y[j]
                return True
            return False
        side[add] = sa
    return False


@njit(cache=True)
def vector_norm(x):
    """‖x‖ by a loop."""
    t = 0.0
    for i in range(x.size):
        t += x[i] * x[i]
    return math.sqrt(t)


@njit(cache=True)
def _relax_soft(A, lo, hi, soft, u):
    """Widen the soft rows about their centres by the least factor λ ≥ 1 (to 1e-12) that
    lets the bounds be met (bisection; u receives the nearest point); lo and hi are
    changed in place. Returns λ, or inf if even without the soft rows they cannot be met.
    """
    R = lo.size
    c = (lo + hi) * 0.5
    h = (hi - lo) * 0.5
    lo2, hi2 = lo.copy(), hi.copy()
    for i in range(R):
        if soft[i]:
            lo2[i], hi2[i] = -math.inf, math.inf
    if not nearest_feasible(A, lo2, hi2, u):
        return math.inf
    a, b = 1.0, 2.0
    for _ in range(60):  # grow until feasible
        for i in range(R):
            if soft[i]:
                lo2[i], hi2[i] = c[i] - b * h[i], c[i] + b * h[i]
        if nearest_feasible(A, lo2, hi2, u):
            break
        a, b = b, 2.0 * b
    for _ in range(60):
        if b - a <= 1e-12 * a:
            break
        m = 0.5 * (a + b)
        for i in range(R):
            if soft[i]:
                lo2[i], hi2[i] = c[i] - m * h[i], c[i] + m * h[i]
        if nearest_feasible(A, lo2, hi2, u):
            b = m
        else:
            a = m
    for i in range(R):
        if soft[i]:
            lo[i], hi[i] = c[i] - b * h[i], c[i] + b * h[i]
    nearest_feasible(A, lo, hi, u)
    return b


@njit(cache=True)
def feasible_start(A, lo, hi, soft, u):
    """The start of level 1: the point of the bounds nearest 0 into ``u``; lo and hi may
    be widened in place so that the bounds can be met. Returns (status, λ): MET;
    RELAXED, the soft rows (acceleration bounds) widened about their centres by λ; or
    CROSSED, every row widened to hold the nearest point of the projections (λ: inf).
    """
    R = lo.size
    if R == 0:
        for i in range(u.size):
            u[i] = 0.0
        return MET, 1.0
    if nearest_feasible(A, lo, hi, u):
        return MET, 1.0
    any_soft = False
    for i in range(R):
        any_soft = any_soft or soft[i]
    if any_soft:
        lam = _relax_soft(A, lo, hi, soft, u)
        if math.isfinite(lam):
            return RELAXED, lam
    a = mv(A, u)  # hard rows crossed: hold the projections' point
    for i in range(R):
        lo[i] = min(lo[i], a[i])
        hi[i] = max(hi[i], a[i])
    return CROSSED, math.inf


@njit(cache=True)
def clamp_box_rows(A, lo, hi, u):
    """Clamp u into every row of one variable (lo ≤ a u_j ≤ hi), in place.

    The solves meet the bounds to round-off (1e-9 relative at most); a joint held at its
    position limit for many periods would add those crumbs up past the limit. A row of
    one variable (a joint's) is met exactly by moving that variable alone, which changes
    what the tasks achieve by no more than the crumb.
    """
    R = A.shape[0]
    for i in range(R):
        j = _single_variable(A, i)
        if j < 0:
            continue
        a = A[i, j]
        v = a * u[j]
        if v > hi[i]:
            u[j] = hi[i] / a
        elif v < lo[i]:
            u[j] = lo[i] / a
