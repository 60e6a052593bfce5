"""Compiled manipulability measures and their analytic gradients, for the fast path's
objective (:class:`wmra.objectives.ManipulabilityObjective` on the kernel) and its logged measures.

w = √det(G Gᵀ) of rows G of a Jacobian (Eq. 4.20) and its gradient ∂w/∂q_k =
w Σ X ∘ ∂G/∂q_k, X = (G Gᵀ)⁻¹ G, with ∂G/∂q_k from the chain's world-aligned columns
(each function's docstring gives its ∂G). Plain loops over small dense arrays, compiled
by numba when it is installed, plain Python otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import drop_stale_cache, njit
from . import core
from .core import aat as _aat
from .core import cholesky as _cholesky
from .core import lower_times as _lower_times
from .core import tri_inverse as _tri_inverse

__all__ = ["arm_gradient", "manipulability", "measure_gradient"]

# these compile core's functions in: a change there must recompile them
drop_stale_cache(__file__, [core.__file__, __file__])


@njit(cache=True)
def _manip_dual(G, X):
    """w = √det(G Gᵀ) and X = (G Gᵀ)⁻¹ G (into ``X``) by Cholesky, for the manipulability
    gradients ∂w/∂q_k = w Σ X ∘ ∂G/∂q_k; 0 (X untouched) when G has more rows than
    columns or G Gᵀ is not positive definite.
    """
    m, cols = G.shape
    if m > cols:
        return 0.0
    A = _aat(G)
    L = np.zeros((m, m))
    if not _cholesky(A, m, L):
        return 0.0
    w = 1.0
    for i in range(m):
        w *= L[i, i]
    Li = np.empty((m, m))
    _tri_inverse(L, m, Li)
    Y = np.empty((m, cols))
    _lower_times(Li, m, G, Y)  # L⁻¹ G
    for q in range(m):  # X = L⁻ᵀ Y
        for j in range(cols):
            X[q, j] = 0.0
        for i in range(q, m):
            a = Li[i, q]
            for j in range(cols):
                X[q, j] += a * Y[i, j]
    return w


@njit(cache=True)
def arm_gradient(J_ee, rows, n, anc, dim, use_basis, kappa):
    """w and ∇w (over the solver's dim directions) of the arm manipulability √det(J Jᵀ),
    J = J_ee[rows, :n].

    ∂J_i/∂q_k = [ω_k × v_i ; ω_k × ω_i] when joint k is joint i or one of its ancestors,
    else [ω_i × v_k ; 0] (v, ω the columns' linear and angular parts). A prismatic
    column has ω = 0 and v its axis, so the same two forms hold for it: it translates
    its descendants rigidly, which moves none of their columns, and its own column
    does not depend on the joints after it. The platform's
    translation leaves the world-aligned J unchanged; its heading turns it about z,
    ∂J/∂φ = diag(E_z, E_z) J with E_z = [e_z]×, which moves w unless the rows are closed
    under that turn (x with y, wx with wy); on a track the Ṡ direction turns it by κ.
    """
    m = rows.size
    J = np.empty((m, n))
    for r in range(m):
        for j in range(n):
            J[r, j] = J_ee[rows[r], j]
    g = np.zeros(dim)
    X = np.zeros((m, n))
    w = _manip_dual(J, X)
    if w == 0.0:
        return 0.0, g
    turns = 0  # +1 per x or wx row, −1 per y or wy row (each row at most once)
    for r in range(m):
        if rows[r] % 3 == 0:
            turns += 1 << rows[r]
        elif rows[r] % 3 == 1:
            turns -= 1 << (rows[r] - 1)
    if turns != 0:  # x without y (or wx without wy): w depends on the heading
        t = 0.0
        for r in range(m):
            row = rows[r]
            if row % 3 == 2:
                continue  # z rows do not turn
            other, sign = (row + 1, -1.0) if row % 3 == 0 else (row - 1, 1.0)
            for c in range(n):
                t += X[r, c] * sign * J_ee[other, c]
        g[n if use_basis else n + 1] = w * t * (kappa if use_basis else 1.0)
    dcol = np.empty(6)
    for k in range(n):
        wk = J_ee[3:6, k]
        total = 0.0
        for i in range(n):
            if anc[k, i]:
                a, v = wk, J_ee[0:3, i]
                b = J_ee[3:6, i]
                dcol[0] = a[1] * v[2] - a[2] * v[1]
                dcol[1] = a[2] * v[0] - a[0] * v[2]
                dcol[2] = a[0] * v[1] - a[1] * v[0]
                dcol[3] = a[1] * b[2] - a[2] * b[1]
                dcol[4] = a[2] * b[0] - a[0] * b[2]
                dcol[5] = a[0] * b[1] - a[1] * b[0]
            else:
                a, v = J_ee[3:6, i], J_ee[0:3, k]
                dcol[0] = a[1] * v[2] - a[2] * v[1]
                dcol[1] = a[2] * v[0] - a[0] * v[2]
                dcol[2] = a[0] * v[1] - a[1] * v[0]
                dcol[3] = 0.0
                dcol[4] = 0.0
                dcol[5] = 0.0
            for r in range(m):
                total += X[r, i] * dcol[rows[r]]
        g[k] = w * total
    return w, g


@njit(cache=True)
def measure_gradient(Jm, src, J_ee, rotcol, anc, use_basis, kappa, dkappa):
    """w and ∇w of the manipulability √det(G Gᵀ), G = Jm B (or Jm without a basis), over
    the solver's velocity space (``ManipulabilityObjective.analytic_gradient`` on the
    general path's ∂(J B)/∂q).

    Jm (m, nv) is the measure's full-space Jacobian; ``src[r]`` names the end-effector row
    (0..5) that row r is, or −1 for a constant row (a platform or progress task). The
    derivative of column c along velocity column k, world-aligned at E:
    [ω_k × v_c ; ω_k × ω_c] when k moves with c (``anc``) and is rotational, else
    [ω_c × v_k ; 0] when c is rotational, else 0 (v, ω: the columns' linear and angular
    parts; Ṡ and φ̇ both move with every column). On a track the Ṡ direction is
    Ṡ + κ φ̇ and B itself changes with s: ∂B/∂s has dκ/ds at (φ̇, Ṡ).
    """
    m, nv = Jm.shape
    dim = nv - 1 if use_basis else nv
    n = nv - 2
    g = np.zeros(dim)
    G = np.empty((m, dim))
    for r in range(m):
        for j in range(dim):
            G[r, j] = Jm[r, j]
        if use_basis:
            G[r, n] = Jm[r, n] + kappa * Jm[r, n + 1]
    X = np.zeros((m, dim))
    w = _manip_dual(G, X)
    if w == 0.0:
        return 0.0, g
    # Σ_c' X[:, c'] (D B)[:, c'] = Σ_c (X Bᵀ)[:, c] D[:, c]
    Xb = np.empty((m, nv))
    for r in range(m):
        for j in range(dim):
            Xb[r, j] = X[r, j]
        if use_basis:
            Xb[r, n + 1] = kappa * X[r, n]
    gfull = np.zeros(nv)
    dcol = np.empty(6)
    for k in range(nv):
        wk0, wk1, wk2 = J_ee[3, k], J_ee[4, k], J_ee[5, k]
        total = 0.0
        for c in range(nv):
            if anc[k, c]:
                if rotcol[k] == 0:
                    continue
                a0, a1, a2 = wk0, wk1, wk2
                v0, v1, v2 = J_ee[0, c], J_ee[1, c], J_ee[2, c]
                b0, b1, b2 = J_ee[3, c], J_ee[4, c], J_ee[5, c]
                dcol[3] = a1 * b2 - a2 * b1
                dcol[4] = a2 * b0 - a0 * b2
                dcol[5] = a0 * b1 - a1 * b0
            else:
                if rotcol[c] == 0:
                    continue
                a0, a1, a2 = J_ee[3, c], J_ee[4, c], J_ee[5, c]
                v0, v1, v2 = J_ee[0, k], J_ee[1, k], J_ee[2, k]
                dcol[3] = 0.0
                dcol[4] = 0.0
                dcol[5] = 0.0
            dcol[0] = a1 * v2 - a2 * v1
            dcol[1] = a2 * v0 - a0 * v2
            dcol[2] = a0 * v1 - a1 * v0
            for r in range(m):
                if src[r] >= 0:
                    total += Xb[r, c] * dcol[src[r]]
        gfull[k] = w * total
    if use_basis:
        for k in range(n):
            g[k] = gfull[k]
        t = 0.0
        for r in range(m):
            t += X[r, n] * Jm[r, n + 1]
        g[n] = gfull[n] + kappa * gfull[n + 1] + w * dkappa * t
    else:
        for k in range(nv):
            g[k] = gfull[k]
    return w, g


@njit(cache=True)
def manipulability(J, rows, cols, use_basis, kappa):
    """√det(G Gᵀ) of G = J[rows, :cols], or on a track (``use_basis``, cols = nv − 1) of
    J[rows] B; 0 with more rows than columns (as ``wmra.robot.manipulability``).
    """
    m = rows.size
    if m > cols:
        return 0.0
    n = J.shape[1] - 2
    G = np.empty((m, cols))
    for i in range(m):
        for c in range(cols):
            G[i, c] = J[rows[i], c]
        if use_basis:
            G[i, n] = J[rows[i], n] + kappa * J[rows[i], n + 1]
    A = _aat(G)
    L = np.zeros((m, m))
    if _cholesky(A, m, L):
        w = 1.0
        for i in range(m):
            w *= L[i, i]
        return w
    det = np.linalg.det(A)
    return math.sqrt(det) if det > 0.0 else 0.0
