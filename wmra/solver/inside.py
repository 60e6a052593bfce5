"""What a bounded level does with the freedom the bounds leave (saturation in the null
space, :mod:`wmra.solver.sns`).

:func:`closest_inside`: when a level's task had to be scaled, the task velocity nearest
the asked one that the bounds allow (a primal active-set least squares), so the
direction gives way before the robot stops. :func:`gradient_term`: the
gradient-projection term with the rows it would push past a bound taken out, then
shortened to fit. :func:`ratio_test`: the longest step along a direction that keeps the
free rows inside (shared with the scale's parametric programme). Plain loops and small
SVDs, compiled by numba when it is installed.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import drop_stale_cache, njit
from . import core, feasible
from .core import mv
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
        for _ in range(R):
            nh = 0
            for i in range(R):
                nh += held[i]
            Ah = np.empty((nh, dim))
            r = 0
            for i in range(R):
                if held[i]:
                    Ah[r] = A[i]
                    r += 1
            G = Ah @ N  # the held rows inside range N, where h lives
            hp = h.copy()
            _, S, Vt = np.linalg.svd(G, full_matrices=False)
            smax = S[0] if S.size > 0 else 0.0
            for k in range(S.size):  # h minus its part in the held rows' row space
                if S[k] > SV_TOL * max(smax, 1.0):
                    t = 0.0
                    for c in range(dim):
                        t += Vt[k, c] * hp[c]
                    for c in range(dim):
                        hp[c] -= Vt[k, c] * t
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
def closest_inside(T, tau, G, glo, ghi, y, N, free, eps):
    """min ½‖T y − τ‖² + ½ ε‖y‖² subject to glo ≤ G y ≤ ghi, from a feasible y (updated
    in place), ε = max(``eps``, 1e-6): the level's SR damping (so that without bounds the
    minimiser is the level's own damped step), and at least 1e-6, which makes the
    minimiser unique and its reduced Hessian well conditioned (1e-9 left directions the
    task does not see decided by round-off). A primal active-set method. Unless
    ``free``, the steps are kept in range N (the null space of the levels above; T's and
    G's rows lie in it). Per iteration the step is the
    equality-constrained minimiser on the null space of the active rows; at a zero step
    the multipliers λ of G_Wᵀ λ = −∇ (sign σ_i λ_i ≥ 0 for a row at its upper (σ = +1) or
    lower (σ = −1) bound) either prove optimality or name the row to release; otherwise
    a ratio test adds the row that blocks. Returns the iterations used.
    """
    p = y.size
    R = G.shape[0]
    H = T.T @ T + max(eps, 1e-6) * np.eye(p)
    g = T.T @ tau
    side = np.zeros(R, dtype=np.int64)
    a = mv(G, y)
    for i in range(R):
        tol = 1e-9 * (1.0 + abs(a[i]))
        if a[i] >= ghi[i] - tol:
            side[i] = 1
        elif a[i] <= glo[i] + tol:
            side[i] = -1
    budget = 4 * (R + p) + 10
    stationary = False  # y minimises on the current active set (after a full step)
    for it in range(budget):
        nW = 0
        for i in range(R):
            nW += side[i] != 0
        rows = np.empty(nW, dtype=np.int64)
        M = np.empty((nW, p))
        k = 0
        for i in range(R):
            if side[i] != 0:
                rows[k] = i
                M[k] = G[i]
                k += 1
        q = H @ y - g
        step = np.zeros(p)
        if not stationary:
            Zw = _null_basis(M, p)
            if Zw.shape[1] > 0:
                Hr = Zw.T @ H @ Zw
                step = -(Zw @ np.linalg.solve(Hr, Zw.T @ q))
                if not free:
                    step = mv(N, step)
        if stationary or vector_norm(step) <= 1e-9 * (1.0 + vector_norm(y)):
            stationary = False
            if nW == 0:
                return it
            lam = np.linalg.lstsq(M.T, -q)[0]
            worst, drop = -1e-9 * (1.0 + vector_norm(q)), -1
            for kk in range(nW):
                v = side[rows[kk]] * lam[kk]
                if v < worst:
                    worst, drop = v, rows[kk]
            if drop < 0:
                return it
            side[drop] = 0
            continue
        alpha, j, sj = ratio_test(G, glo, ghi, side, y, step, 1.0)
        for c in range(p):
            y[c] += alpha * step[c]
        if j >= 0:
            side[j] = sj
        else:
            stationary = True
    return budget
