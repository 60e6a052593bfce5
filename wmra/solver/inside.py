"""What a bounded level does with the freedom the bounds leave (saturation in the null
space, :mod:`wmra.solver.sns`).

:func:`closest_inside`: when a level's task had to be scaled, the task velocity nearest
the asked one that the bounds allow (a primal active-set least squares), so the
direction gives way before the robot stops. :func:`gradient_term`: the
gradient-projection term with the rows it would push past a bound taken out, then
shortened to fit. :func:`ratio_test`: the longest step along a direction that keeps the
free rows inside (shared with the scale's parametric programme). Plain loops (an SVD
only as a fallback for nearly dependent rows), compiled by numba when it is installed.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import drop_stale_cache, njit
from . import core, feasible
from .core import (
    RANK_TOL,
    ata,
    backward_solve,
    chol_solve,
    forward_solve,
    mtv,
    mv,
    orthogonalise,
    row_space,
    well_factored,
)
from .feasible import SV_TOL, vector_norm

__all__ = ["closest_inside", "gradient_term", "ratio_test"]

# these compile functions of the modules they import: a change there must recompile them
drop_stale_cache(__file__, [core.__file__, feasible.__file__, __file__])


@njit(cache=True)
def ratio_test(G, glo, ghi, side, y, dy, step):
    """The largest step ≤ ``step`` along dy keeping the free rows inside; (step, row, side)
    of the row that blocks (row −1: none).
    """
    R, p = G.shape
    nd = vector_norm(dy)
    j, sj = -1, 0
    for i in range(R):
        if side[i] != 0:
            continue
        rate, v, gn = 0.0, 0.0, 0.0
        for c in range(p):
            rate += G[i, c] * dy[c]
            v += G[i, c] * y[c]
            gn += G[i, c] * G[i, c]
        if abs(rate) <= 1e-13 * math.sqrt(gn) * nd:
            continue
        if rate > 0.0:
            t, si = (ghi[i] - v) / rate, 1
        else:
            t, si = (glo[i] - v) / rate, -1
        t = max(t, 0.0)
        if t < step:
            step, j, sj = t, i, si
    return step, j, sj


@njit(cache=True)
def _at_bound_pushed(A, lo, hi, a0, h, held):
    """Mark (in ``held``) rows at a bound that h pushes out; returns how many were new."""
    a1 = mv(A, h)
    top = 0.0
    for i in range(a1.size):
        top = max(top, abs(a1[i]))
    new = 0
    for i in range(a1.size):
        if held[i] or abs(a1[i]) <= 1e-10 * top:
            continue
        tol = 1e-9 * (1.0 + abs(a0[i]))
        if (a1[i] > 0.0 and a0[i] >= hi[i] - tol) or (a1[i] < 0.0 and a0[i] <= lo[i] + tol):
            held[i] = True
            new += 1
    return new


@njit(cache=True)
def gradient_term(A, lo, hi, u, N, h):
    """The gradient-projection term under the bounds: h (in range N) with the rows it
    would push past a bound they sit at taken out (h projected onto their null space
    inside range N, repeated while another is pushed), then shortened by the largest
    c ∈ [0, 1] that fits (rates below 1e-10 of the largest ignored as round-off).

    The held rows' projections A_i N are orthonormalised as they come (modified
    Gram–Schmidt, twice), and h loses its part along each new direction; a row whose
    projection lies in the span of the earlier ones (within SV_TOL of the largest
    projection, or 1) adds none.

    Returns:
        (h', c): the term to add is c h'.
    """
    R = A.shape[0]
    if R == 0:
        return h.copy(), 1.0
    a0 = mv(A, u)
    held = np.zeros(R, dtype=np.bool_)
    hp = h.copy()
    if _at_bound_pushed(A, lo, hi, a0, hp, held) > 0:
        dim = h.size
        Q = np.empty((dim, dim))  # orthonormal rows: the held rows' directions in range N
        nq = 0
        done = np.zeros(R, dtype=np.bool_)
        top = 1.0
        g = np.empty(dim)
        coef = np.zeros(dim)  # (the components are not needed)
        for _ in range(R):
            for i in range(R):
                if not held[i] or done[i]:
                    continue
                done[i] = True
                for c in range(dim):  # g = (A_i N)ᵀ
                    t = 0.0
                    for k in range(dim):
                        t += A[i, k] * N[k, c]
                    g[c] = t
                gn = vector_norm(g)
                top = max(top, gn)
                if nq >= dim:
                    continue
                d = orthogonalise(Q, nq, g, coef)
                if d <= SV_TOL * top:
                    continue
                t = 0.0
                for c in range(dim):
                    Q[nq, c] = g[c] / d
                    t += Q[nq, c] * hp[c]
                for c in range(dim):
                    hp[c] -= t * Q[nq, c]
                nq += 1
            if _at_bound_pushed(A, lo, hi, a0, hp, held) == 0:
                break
    a1 = mv(A, hp)
    top = 0.0
    for i in range(R):
        top = max(top, abs(a1[i]))
    c = 1.0
    for i in range(R):
        if abs(a1[i]) <= 1e-10 * top:
            continue
        if a1[i] > 0.0:
            c = min(c, (hi[i] - a0[i]) / a1[i])
        else:
            c = min(c, (lo[i] - a0[i]) / a1[i])
    return hp, max(0.0, c)


@njit(cache=True)
def _null_basis(M, p):
    """An orthonormal basis of the null space of M (rows × p), (p, p − rank)."""
    if M.shape[0] == 0:
        return np.eye(p)
    _, S, Vt = np.linalg.svd(M, full_matrices=True)
    smax = S[0] if S.size > 0 else 0.0
    rank = 0
    for i in range(S.size):
        if S[i] > SV_TOL * max(smax, 1.0):
            rank += 1
    return np.ascontiguousarray(Vt[rank:].T)


@njit(cache=True)
def _constrained_step(Lh, Q, r, q, dim, step):
    """The equality-constrained step of :func:`closest_inside` by the range-space method:
    min ½ sᵀHs + qᵀs subject to M s = 0, H = Lh Lhᵀ. In w = Lhᵀ s the rows are
    B = M Lh⁻ᵀ, and with Q[:r] an orthonormal basis of B's row space the minimiser is
    w = −(I − QᵀQ) Lh⁻¹ q, so s = Lh⁻ᵀ w; s = 0 when the rows span the ``dim``
    dimensions they lie in (the variables', or range N's below level 1). Into ``step``.
    """
    p = q.size
    if r >= dim:
        for c in range(p):
            step[c] = 0.0
        return
    v = np.empty(p)
    forward_solve(Lh, q, v)
    for k in range(r):
        t = 0.0
        for c in range(p):
            t += Q[k, c] * v[c]
        for c in range(p):
            v[c] -= t * Q[k, c]
    for c in range(p):
        v[c] = -v[c]
    backward_solve(Lh, v, step)


@njit(cache=True)
def _multipliers_on(C, b, lam):
    """The least-norm λ with Cᵀλ = b for C of full column rank (the coefficients of
    :func:`wmra.solver.core.row_space`): λ = C (CᵀC)⁻¹ b, into ``lam`` (a constraint's
    parallel rows share its multiplier in proportion to their scale). False (nothing
    written) when CᵀC is not provably well conditioned.
    """
    nW, r = C.shape
    if r == 0:
        for k in range(nW):
            lam[k] = 0.0
        return True
    L = np.empty((r, r))
    if not well_factored(ata(C), L):
        return False
    z = np.empty(r)
    chol_solve(L, b, z)
    lam[:] = mv(C, z)
    return True


@njit(cache=True)
def _multipliers(M, q):
    """λ with Mᵀλ = −q in the least-squares sense, the least-norm one. With M = C Q
    (:func:`wmra.solver.core.row_space`) that is Cᵀλ = −Q q (:func:`_multipliers_on`);
    numpy's least squares when CᵀC is not provably well conditioned.
    """
    Qm, C, _ = row_space(M)
    lam = np.zeros(M.shape[0])
    if not _multipliers_on(C, -mv(Qm, q), lam):
        return np.linalg.lstsq(M.T, -q)[0]
    return lam


@njit(cache=True)
def _add_active(B, j, top, act, Q, C, nW, r):
    """Row j joins the active set (position nW): its transformed row B[j] orthogonalised
    against Q[:r] (the components into C[nW]); a new direction of Q unless what is left
    is at most RANK_TOL · top (parallel and emptied rows). Returns the new r.
    """
    p = B.shape[1]
    act[nW] = j
    g = B[j].copy()
    for i in range(C.shape[1]):
        C[nW, i] = 0.0
    d = orthogonalise(Q, r, g, C[nW])
    if d <= RANK_TOL * top or r == Q.shape[0]:
        return r
    for c in range(p):
        Q[r, c] = g[c] / d
    C[nW, r] = d
    return r + 1


@njit(cache=True)
def _rebuild_active(B, side, top, act, Q, C):
    """The active set of ``side`` (rows at a bound, in index order) built anew with
    :func:`_add_active`; returns (its size, its basis' rank).
    """
    nW, r = 0, 0
    for i in range(side.size):
        if side[i] != 0:
            r = _add_active(B, i, top, act, Q, C, nW, r)
            nW += 1
    return nW, r


@njit(cache=True)
def _active_rows(G, act, nW):
    """The active rows G[act[:nW]] as a matrix (the fallbacks' M)."""
    M = np.empty((nW, G.shape[1]))
    for k in range(nW):
        M[k] = G[act[k]]
    return M


@njit(cache=True)
def closest_inside(T, tau, G, glo, ghi, y, N, free, eps):
    """min ½‖T y − τ‖² + ½ ε‖y‖² subject to glo ≤ G y ≤ ghi, from a feasible y (updated
    in place), ε = max(``eps``, 1e-6): the level's SR damping (so that without bounds the
    minimiser is the level's own damped step), and at least 1e-6, which makes the
    minimiser unique and its reduced Hessian well conditioned (1e-9 left directions the
    task does not see decided by round-off). A primal active-set method. Unless
    ``free``, the steps are kept in range N (the null space of the levels above; T's and
    G's rows lie in it).

    Per iteration the step is the equality-constrained minimiser on the null space of the
    active rows, by the range-space method (:func:`_constrained_step`): H = Lh Lhᵀ is
    factorised once, the rows are taken to w = Lhᵀ y (B = G Lh⁻ᵀ), and an orthonormal
    basis of the active rows' span there is kept as rows join (Gram–Schmidt, O(q p)) and
    rebuilt when one leaves; parallel and dependent rows count once. (An SVD's basis of
    that null space when H is not provably well conditioned.) At a zero step the
    multipliers λ of G_Wᵀ λ = −∇ (sign σ_i λ_i ≥ 0 for a row at its upper (σ = +1) or
    lower (σ = −1) bound) either prove optimality or name the row to release; otherwise
    a ratio test adds the row that blocks. Returns the iterations used.
    """
    p = y.size
    R = G.shape[0]
    H = ata(T)
    for i in range(p):
        H[i, i] += max(eps, 1e-6)
    g = mtv(T, tau)
    Lh = np.empty((p, p))
    range_space = well_factored(H, Lh)  # the steps by the range-space method
    dim = p  # the rows lie in range N: more than its dimension are dependent
    if not free:
        trace = 0.0
        for i in range(p):
            trace += N[i, i]
        dim = round(trace)
    side = np.zeros(R, dtype=np.int64)
    a = mv(G, y)
    for i in range(R):
        tol = 1e-9 * (1.0 + abs(a[i]))
        if a[i] >= ghi[i] - tol:
            side[i] = 1
        elif a[i] <= glo[i] + tol:
            side[i] = -1
    B = np.empty((R, p))  # the rows in w = Lhᵀ y
    top = 1.0
    if range_space:
        for i in range(R):
            forward_solve(Lh, np.ascontiguousarray(G[i]), B[i])
            top = max(top, vector_norm(B[i]))
    act = np.empty(max(R, 1), dtype=np.int64)
    Q = np.empty((p, p))
    C = np.zeros((max(R, 1), p))
    nW, r = _rebuild_active(B, side, top, act, Q, C)
    budget = 4 * (R + p) + 10
    stationary = False  # y minimises on the current active set (after a full step)
    step = np.empty(p)
    for it in range(budget):
        q = mv(H, y) - g
        for c in range(p):
            step[c] = 0.0
        if not stationary:
            if range_space:
                _constrained_step(Lh, Q, r, q, dim, step)
            else:  # the null-space method on an SVD's basis
                Zw = _null_basis(_active_rows(G, act, nW), p)
                if Zw.shape[1] > 0:
                    Hr = Zw.T @ H @ Zw
                    step = -(Zw @ np.linalg.solve(Hr, Zw.T @ q))
            if not free:
                step = mv(N, step)
        if stationary or vector_norm(step) <= 1e-9 * (1.0 + vector_norm(y)):
            stationary = False
            if nW == 0:
                return it
            lam = np.empty(nW)
            done = False
            if range_space:  # Bᵀλ = −Lh⁻¹ q: Cᵀλ = −Q Lh⁻¹ q
                v = np.empty(p)
                forward_solve(Lh, q, v)
                qv = -mv(Q[:r], v)
                done = _multipliers_on(np.ascontiguousarray(C[:nW, :r]), qv, lam)
            if not done:
                lam = _multipliers(_active_rows(G, act, nW), q)
            worst, drop = -1e-9 * (1.0 + vector_norm(q)), -1
            for kk in range(nW):
                val = side[act[kk]] * lam[kk]
                if val < worst:
                    worst, drop = val, act[kk]
            if drop < 0:
                return it
            side[drop] = 0
            nW, r = _rebuild_active(B, side, top, act, Q, C)  # the basis without it
            continue
        alpha, j, sj = ratio_test(G, glo, ghi, side, y, step, 1.0)
        for c in range(p):
            y[c] += alpha * step[c]
        if j >= 0:
            side[j] = sj
            r = _add_active(B, j, top, act, Q, C, nW, r)
            nW += 1
        else:
            stationary = True
    return budget
