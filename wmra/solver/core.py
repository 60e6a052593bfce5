"""The prioritised solve, compiled once for both paths: :func:`wmra.solver.solve` (any
tasks, stacked into J and ṙ) and :class:`wmra.solver.fast.FastSolver` (its kernel).

For levels k = 1 … K of the stacked Jacobian J (rows ``starts[k]:starts[k+1]``) and
desired velocities ṙ, in the solver's variables u = W^½ q̇_s (q̇_s: the velocity in the
basis' space, W the joint weights, so J is used as J W^(−½) through ``isw``):

    u_0 = 0,  N_0 = I
    Ĵ_k = J_k W^(−½) N_{k−1}
    u_k = u_{k−1} + Ĵ_k* (ṙ_k − J_k W^(−½) u_{k−1}),   Ĵ_k* = Ĵ_kᵀ(Ĵ_k Ĵ_kᵀ + λ_k I)⁻¹
    N_k = N_{k−1} − Ĵ_k⁺ Ĵ_k

(SPEC section 5, Eq. 4.25 generalised; λ_k the SR factor of Eq. 4.9 from Ĵ_k's own
manipulability, or a constant, or 0). Each level is solved by Cholesky of Ĵ Ĵᵀ when its
factor proves it well-conditioned (λ_min ≥ 1/‖L⁻¹‖²_F ≥ 1e-12 max(tr A, 1)), else by the
SVD — one rule for both paths. :func:`joint_limit_weights` gives W (Eq. 4.21-4.24) and
:func:`give_way` the bounds policy: lo ≤ A u ≤ hi met by shortening the lowest-priority
term first.

Plain loops over small dense arrays, compiled by numba when it is installed (the ``fast``
extra), plain Python otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = [
    "CONDITION",
    "CONST",
    "NONE",
    "RANK_TOL",
    "SR",
    "aat",
    "ata",
    "backward_solve",
    "chol_solve",
    "cholesky",
    "damping",
    "fits",
    "forward_solve",
    "give_way",
    "joint_limit_weights",
    "level_solve",
    "level_terms",
    "lower_times",
    "max_step",
    "mtv",
    "mv",
    "orthogonalise",
    "prioritised",
    "row_space",
    "times",
    "tri_inverse",
    "well_factored",
]

#: singular values below RANK_TOL σ_max (σ_max at least 1) count as zero
RANK_TOL = 1e-10
#: damping kinds of a level: none (exact pseudo-inverse), a constant factor, SR (Eq. 4.9)
NONE, CONST, SR = 0, 1, 2


@njit(cache=True)
def cholesky(A, m, L):
    """Lower Cholesky factor of A[:m, :m] into L; False if A is not positive definite."""
    for j in range(m):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, m):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def damping(kind, a, b, w):
    """A level's damping factor λ for manipulability w: ``a`` (CONST), the SR factor
    a (1 − w/b)² for w < b and 0 above (SR, Eq. 4.9: a = k0, b = w0), or 0 (NONE).
    """
    if kind == CONST:
        return a
    if kind == SR:
        if b <= 0.0 or w >= b:
            return 0.0
        return a * (1.0 - w / b) ** 2
    return 0.0


@njit(cache=True)
def mv(A, x):
    """A @ x by loops."""
    m, k = A.shape
    out = np.zeros(m)
    for i in range(m):
        t = 0.0
        for p in range(k):
            t += A[i, p] * x[p]
        out[i] = t
    return out


@njit(cache=True)
def aat(A):
    """A Aᵀ by loops."""
    m, k = A.shape
    out = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            t = 0.0
            for p in range(k):
                t += A[i, p] * A[j, p]
            out[i, j] = t
            out[j, i] = t
    return out


@njit(cache=True)
def ata(A):
    """Aᵀ A by loops (symmetric)."""
    m, k = A.shape
    out = np.empty((k, k))
    for i in range(k):
        for j in range(i + 1):
            t = 0.0
            for r in range(m):
                t += A[r, i] * A[r, j]
            out[i, j] = t
            out[j, i] = t
    return out


@njit(cache=True)
def mtv(A, x):
    """Aᵀ x by loops."""
    m, k = A.shape
    out = np.zeros(k)
    for r in range(m):
        for j in range(k):
            out[j] += A[r, j] * x[r]
    return out


@njit(cache=True)
def times(A, B):
    """A B by loops."""
    m, k = A.shape
    n = B.shape[1]
    out = np.zeros((m, n))
    for i in range(m):
        for r in range(k):
            a = A[i, r]
            for j in range(n):
                out[i, j] += a * B[r, j]
    return out


@njit(cache=True)
def tri_inverse(L, m, Li):
    """Li = L⁻¹ for lower-triangular L (m × m), row by row; returns ‖L⁻¹‖²_F."""
    frob = 0.0
    for i in range(m):
        d = 1.0 / L[i, i]
        for j in range(i):
            t = 0.0
            for k in range(j, i):
                t += L[i, k] * Li[k, j]
            Li[i, j] = -t * d
            frob += Li[i, j] * Li[i, j]
        Li[i, i] = d
        frob += d * d
        for j in range(i + 1, m):
            Li[i, j] = 0.0
    return frob


@njit(cache=True)
def lower_times(Li, m, B, Y):
    """Y = Li B for lower-triangular Li (m × m) and B (m, c), rows contiguous."""
    c = B.shape[1]
    for i in range(m):
        for j in range(c):
            Y[i, j] = 0.0
        for k in range(i + 1):
            a = Li[i, k]
            for j in range(c):
                Y[i, j] += a * B[k, j]


#: a Cholesky factor is used when it proves its matrix's condition number below this
CONDITION = 1e12


@njit(cache=True)
def forward_solve(L, b, out):
    """out = L⁻¹ b for lower-triangular L (forward substitution; out may be b)."""
    n = b.size
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= L[i, k] * out[k]
        out[i] = t / L[i, i]


@njit(cache=True)
def backward_solve(L, b, out):
    """out = L⁻ᵀ b for lower-triangular L (backward substitution; out may be b)."""
    n = b.size
    for i in range(n - 1, -1, -1):
        t = b[i]
        for k in range(i + 1, n):
            t -= L[k, i] * out[k]
        out[i] = t / L[i, i]


@njit(cache=True)
def chol_solve(L, b, out):
    """out = (L Lᵀ)⁻¹ b for lower-triangular L (forward, then backward substitution)."""
    forward_solve(L, b, out)
    backward_solve(L, out, out)


@njit(cache=True)
def well_factored(A, L):
    """Cholesky of the SPD matrix A into L, True only when it proves cond(A) ≤ CONDITION
    (λ_max ≤ trace, λ_min ≥ 1/‖L⁻¹‖²_F, the test :func:`level_solve` makes).
    """
    m = A.shape[0]
    if not cholesky(A, m, L):
        return False
    trace = 0.0
    for i in range(m):
        trace += A[i, i]
    Li = np.empty((m, m))
    bound = tri_inverse(L, m, Li)
    return math.isfinite(bound) and bound * trace <= CONDITION


@njit(cache=True)
def orthogonalise(Q, r, g, coef):
    """g minus its part in the span of the orthonormal rows Q[:r], in place, by modified
    Gram–Schmidt run twice ("twice is enough": orthogonal to round-off whatever the
    conditioning); the components are added to coef[:r]. Returns the norm of what is
    left of g.
    """
    p = g.size
    for _ in range(2):
        for i in range(r):
            t = 0.0
            for c in range(p):
                t += Q[i, c] * g[c]
            coef[i] += t
            for c in range(p):
                g[c] -= t * Q[i, c]
    d = 0.0
    for c in range(p):
        d += g[c] * g[c]
    return math.sqrt(d)


@njit(cache=True)
def row_space(M):
    """(Q, C, r): an orthonormal basis Q (r × p) of the span of M's rows and the
    coefficients C (rows × r) with M = C Q, by modified Gram–Schmidt run twice. A row
    whose part outside the earlier rows' span is at most RANK_TOL · max(largest row, 1)
    adds no direction: a joint's position, speed and acceleration rows are parallel
    (one constraint), and rows the projection onto range N emptied constrain nothing.
    """
    nW, p = M.shape
    top = 1.0
    for k in range(nW):
        t = 0.0
        for c in range(p):
            t += M[k, c] * M[k, c]
        top = max(top, math.sqrt(t))
    Q = np.empty((min(nW, p), p))
    C = np.zeros((nW, min(nW, p)))
    g = np.empty(p)
    r = 0
    for k in range(nW):
        for c in range(p):
            g[c] = M[k, c]
        d = orthogonalise(Q, r, g, C[k])
        if d <= RANK_TOL * top or r == Q.shape[0]:
            continue
        for c in range(p):
            Q[r, c] = g[c] / d
        C[k, r] = d
        r += 1
    return Q[:r], np.ascontiguousarray(C[:, :r]), r


@njit(cache=True)
def level_solve(Jh, m, dim, kind, a, b, r, du, P, V):
    """One level: du = Ĵ* r into ``du`` (dim), the row-space projector Ĵ⁺Ĵ into ``P``
    (dim, dim) and an orthonormal basis of that row space into the first ``rank`` rows of
    ``V`` (m, dim); returns (k, w, rank).

    Cholesky when A = Ĵ Ĵᵀ is proven well-conditioned: with
    A = L Lᵀ and Y = L⁻¹ Ĵ, P = Yᵀ Y and, undamped, Ĵ* r = Yᵀ (L⁻¹ r); damped by k,
    the same with the factor of A + k I. Else the SVD (any rank; rank threshold 1e-10 σ_max).
    """
    A = aat(Jh)
    L = np.zeros((m, m))
    Li = np.empty((m, m))
    trace = 0.0
    for i in range(m):
        trace += A[i, i]
    use_chol = m <= dim and cholesky(A, m, L)
    if use_chol:
        # λ_min ≥ 1/‖L⁻¹‖²_F
        bound = tri_inverse(L, m, Li)
        use_chol = math.isfinite(bound) and bound * 1e-12 * max(trace, 1.0) <= 1.0
    if use_chol:
        w = 1.0
        for i in range(m):
            w *= L[i, i]
        k = damping(kind, a, b, w)
        Y = np.empty((m, dim))
        lower_times(Li, m, Jh, Y)  # Y Yᵀ = L⁻¹ Ĵ Ĵᵀ L⁻ᵀ = I: orthonormal rows
        for i in range(m):
            for j in range(dim):
                V[i, j] = Y[i, j]
        for i in range(dim):  # P = Yᵀ Y, symmetric
            for j in range(i + 1):
                t = 0.0
                for q in range(m):
                    t += Y[q, i] * Y[q, j]
                P[i, j] = t
                P[j, i] = t
        if k > 0.0:
            for i in range(m):
                A[i, i] += k
            cholesky(A, m, L)
            tri_inverse(L, m, Li)
            lower_times(Li, m, Jh, Y)
        z = np.empty(m)  # L⁻¹ r
        for i in range(m):
            t = 0.0
            for q in range(i + 1):
                t += Li[i, q] * r[q]
            z[i] = t
        for j in range(dim):
            du[j] = 0.0
        for q in range(m):
            zq = z[q]
            for j in range(dim):
                du[j] += Y[q, j] * zq
        return k, w, m
    U, s, Vt = np.linalg.svd(Jh, full_matrices=False)
    w = 1.0
    if m <= dim and s.size == m:
        for i in range(m):
            w *= s[i]
    else:
        w = 0.0
    k = damping(kind, a, b, w)
    smax = s[0] if s.size > 0 else 0.0
    rank = 0
    for i in range(s.size):
        if s[i] > RANK_TOL * max(smax, 1.0):
            rank += 1
    inv = np.zeros(s.size)
    for i in range(s.size):
        if k > 0.0:
            inv[i] = s[i] / (s[i] * s[i] + k)
        elif i < rank:
            inv[i] = 1.0 / s[i]
    # du = V diag(inv) Uᵀ r
    c = np.zeros(s.size)
    for q in range(s.size):
        t = 0.0
        for j in range(m):
            t += U[j, q] * r[j]
        c[q] = inv[q] * t
    for i in range(dim):
        t = 0.0
        for q in range(s.size):
            t += Vt[q, i] * c[q]
        du[i] = t
    for i in range(dim):
        for j in range(dim):
            t = 0.0
            for q in range(rank):
                t += Vt[q, i] * Vt[q, j]
            P[i, j] = t
    for q in range(rank):
        for j in range(dim):
            V[q, j] = Vt[q, j]
    return k, w, rank


@njit(cache=True)
def level_terms(J, rdot, r0, r1, isw, u, N, first):
    """Level rows r0:r1 in the solver's variables: (Ĵ, r) with J_w = J W^(−½) (``isw``),
    Ĵ = J_w N (J_w itself for the first level, N = I) and the residual r = ṙ − J_w u.
    """
    m, dim = r1 - r0, isw.size
    Jw = np.empty((m, dim))
    r = np.empty(m)
    for i in range(m):
        t = 0.0
        for j in range(dim):
            Jw[i, j] = J[r0 + i, j] * isw[j]
            t += Jw[i, j] * u[j]
        r[i] = rdot[r0 + i] - t
    if first:
        return Jw, r
    Jh = np.zeros((m, dim))
    for i in range(m):
        for q in range(dim):
            a = Jw[i, q]
            for j in range(dim):
                Jh[i, j] += a * N[q, j]
    return Jh, r


@njit(cache=True)
def prioritised(J, rdot, starts, dkind, da, db, isw, partial, info, u, N):
    """Recursive null-space solution (``solve.prioritised``) into u (dim) and N
    (dim, dim): u_i = u_{i−1} + Ĵ_i* (ṙ_i − J_i u_{i−1}), Ĵ_i = J_i N_{i−1},
    N_i = N_{i−1} − Ĵ_i⁺ Ĵ_i.
    """
    dim = isw.size
    K = starts.size - 1
    for i in range(dim):
        u[i] = 0.0
        for j in range(dim):
            N[i, j] = 1.0 if i == j else 0.0
    P = np.empty((dim, dim))
    du = np.empty(dim)
    for lv in range(K):
        r0, r1 = starts[lv], starts[lv + 1]
        m = r1 - r0
        Jh, r = level_terms(J, rdot, r0, r1, isw, u, N, lv == 0)
        V = np.empty((m, dim))
        k, w, rank = level_solve(Jh, m, dim, dkind[lv], da[lv], db[lv], r, du, P, V)
        for i in range(dim):
            u[i] += du[i]
            for j in range(dim):
                N[i, j] -= P[i, j]
        info[lv, 0], info[lv, 1], info[lv, 2] = k, w, rank
        for j in range(dim):
            partial[lv, j] = u[j]


@njit(cache=True)
def fits(a, lo, hi):
    """Whether lo ≤ a ≤ hi, to 1e-12 (1 + |a|)."""
    for i in range(a.size):
        tol = 1e-12 * (1.0 + abs(a[i]))
        if a[i] < lo[i] - tol or a[i] > hi[i] + tol:
            return False
    return True


@njit(cache=True)
def max_step(a0, a1, lo, hi):
    """Largest c in [0, 1] with lo ≤ a0 + c a1 ≤ hi, given lo ≤ a0 ≤ hi."""
    c = 1.0
    for i in range(a0.size):
        if a1[i] > 0.0:
            c = min(c, (hi[i] - a0[i]) / a1[i])
        elif a1[i] < 0.0:
            c = min(c, (lo[i] - a0[i]) / a1[i])
    return max(0.0, c)


@njit(cache=True)
def give_way(A, lo, hi, u, partial, n_terms, term_scale):
    """Meet lo ≤ A u ≤ hi by giving up the lowest-priority terms first.

    ``partial[j]`` is the solution after term j (the levels, then the gradient term);
    each increment partial[j] − partial[j−1] lies in the null space of the terms above
    it, so it can be shortened by the largest c ∈ [0, 1] that fits, or dropped, without
    disturbing them. If level 1 alone does not fit, it is scaled uniformly (its
    direction kept; u = 0 always fits when lo ≤ 0 ≤ hi). ``term_scale[j]`` receives each
    term's factor.

    Returns:
        (u, scale): the bounded solution and level 1's uniform factor.
    """
    R = lo.size
    if R == 0 or fits(mv(A, u), lo, hi):
        return u, 1.0
    u = partial[0].copy()
    for j in range(n_terms - 1, 0, -1):
        base = partial[j - 1]
        a0 = mv(A, base)
        if fits(a0, lo, hi):
            c = max_step(a0, mv(A, partial[j] - base), lo, hi)
            term_scale[j] = c
            return base + c * (partial[j] - base), 1.0
        term_scale[j] = 0.0
    scale = max_step(np.zeros(R), mv(A, u), lo, hi)
    return u * scale, scale


@njit(cache=True)
def joint_limit_weights(q, qdot, lo, hi, max_weight, weights):
    """Weighted-least-norm weights of the arm joints (Eq. 4.21-4.24) into ``weights``.

    H(q) = Σ ¼ (q_max − q_min)² / ((q_max − q)(q − q_min)), so ∂H/∂q_i =
    (q_max − q_min)² (2q_i − q_max − q_min) / (4 (q_max − q_i)² (q_i − q_min)²); w_i =
    1 + |∂H/∂q_i| while the candidate rate ``qdot`` makes |∂H/∂q_i| grow (q̇_i ∂H/∂q_i > 0),
    else 1; a joint at or beyond a limit moving further out gets ``max_weight``; joints
    without finite limits keep 1; every weight is at most ``max_weight``.

    Args:
        q: Arm joint positions [rad or m] (n).
        qdot: Candidate arm rates [rad/s] (n or more; the first n are read).
        lo: Lower limits [rad or m] (n).
        hi: Upper limits [rad or m] (n).
        max_weight: Weight cap.
        weights: Output (n or more; the first n are written).
    """
    for i in range(q.size):
        qi, ql, qh = q[i], lo[i], hi[i]
        grad = 0.0
        if math.isfinite(ql) and math.isfinite(qh):
            r = qh - ql
            a, b = qh - qi, qi - ql
            den = 4.0 * a * a * b * b
            if den != 0.0:
                grad = r * r * (2.0 * qi - qh - ql) / den
                if not math.isfinite(grad):
                    grad = math.copysign(math.inf, 2.0 * qi - qh - ql)
            else:
                grad = math.copysign(math.inf, 2.0 * qi - qh - ql)
        wi = 1.0 + abs(grad) if grad * qdot[i] > 0.0 else 1.0
        if (qi >= qh and qdot[i] > 0) or (qi <= ql and qdot[i] < 0):
            wi = max_weight
        weights[i] = min(wi, max_weight)
