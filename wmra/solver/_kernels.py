"""Compiled kernels of the fast path (:class:`wmra.solver.fast.FastSolver`).

Plain loops over small dense arrays, compiled by numba when it is installed (the ``fast``
extra) and run as ordinary Python otherwise (same results, only slow). Each function
mirrors a piece of :func:`wmra.solver.solve` and its tasks; ``tests/test_fast.py``
checks that they agree with it to round-off.

Conventions: a Jacobian is (rows, nv) over ``[θ̇_1..θ̇_n, Ṡ, φ̇]``, world-aligned;
``ROWS`` order x, y, z, wx, wy, wz.
"""

from __future__ import annotations

import math

import numpy as np

try:  # the `fast` extra
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without the extra
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        """Without numba: leave the function as it is."""
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f


__all__ = ["FP_HEADER", "HAVE_NUMBA", "IP_HEADER", "out_size", "step_kernel"]

_RANK_TOL = 1e-10
# task kinds
EE, SPHERICAL = 0, 1
# damping kinds
NONE, CONST, SR = 0, 1, 2


@njit(cache=True)
def _wrap(a):
    """Wrap to (−π, π] like wmra.tasks.wrap_angle."""
    two_pi = 2.0 * math.pi
    a = a - two_pi * math.floor((a + math.pi) / two_pi)  # in [−π, π)
    if a <= -math.pi:
        a = math.pi
    return a


@njit(cache=True)
def _cholesky(A, m, L):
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
def _chol_solve(L, m, B, X):
    """X = A⁻¹ B for A = L Lᵀ (m × m), B and X (m, c)."""
    c = B.shape[1]
    for col in range(c):
        for i in range(m):  # forward
            t = B[i, col]
            for k in range(i):
                t -= L[i, k] * X[k, col]
            X[i, col] = t / L[i, i]
        for i in range(m - 1, -1, -1):  # backward
            t = X[i, col]
            for k in range(i + 1, m):
                t -= L[k, i] * X[k, col]
            X[i, col] = t / L[i, i]


@njit(cache=True)
def _damping(kind, a, b, w):
    if kind == CONST:
        return a
    if kind == SR:
        if b <= 0.0 or w >= b:
            return 0.0
        return a * (1.0 - w / b) ** 2
    return 0.0


@njit(cache=True)
def _mm(A, B):
    """A @ B by loops (small matrices: cheaper than a BLAS call)."""
    m, k = A.shape
    c = B.shape[1]
    out = np.zeros((m, c))
    for i in range(m):
        for p in range(k):
            a = A[i, p]
            if a != 0.0:
                for j in range(c):
                    out[i, j] += a * B[p, j]
    return out


@njit(cache=True)
def _mv(A, x):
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
def _aat(A):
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
def _atb(A, B):
    """Aᵀ B by loops."""
    k, m = A.shape
    c = B.shape[1]
    out = np.zeros((m, c))
    for p in range(k):
        for i in range(m):
            a = A[p, i]
            if a != 0.0:
                for j in range(c):
                    out[i, j] += a * B[p, j]
    return out


@njit(cache=True)
def _level(Jh, m, dim, kind, a, b, Jstar, P):
    """Ĵ* into Jstar (dim, m) and the row-space projector into P (dim, dim); (k, w, rank).

    Cholesky when A = Ĵ Ĵᵀ is proven well-conditioned (as ``solve._level_cholesky``),
    else the SVD (as ``solve._level_svd``).
    """
    A = _aat(Jh)
    L = np.zeros((m, m))
    trace = 0.0
    for i in range(m):
        trace += A[i, i]
    use_chol = m <= dim and _cholesky(A, m, L)
    if use_chol:
        # λ_min ≥ 1/‖L⁻¹‖²_F: L⁻¹ by forward substitution, column by column
        bound = 0.0
        col = np.empty(m)
        for jc in range(m):
            for i in range(m):
                t = 1.0 if i == jc else 0.0
                for kk in range(i):
                    t -= L[i, kk] * col[kk]
                col[i] = t / L[i, i]
                bound += col[i] * col[i]
        use_chol = math.isfinite(bound) and bound * 1e-12 * max(trace, 1.0) <= 1.0
    if use_chol:
        w = 1.0
        for i in range(m):
            w *= L[i, i]
        k = _damping(kind, a, b, w)
        X = np.empty((m, dim))
        _chol_solve(L, m, Jh, X)  # A⁻¹ Ĵ
        P[:, :] = _atb(Jh, X)
        if k > 0.0:
            for i in range(m):
                A[i, i] += k
            _cholesky(A, m, L)
            _chol_solve(L, m, Jh, X)
        Jstar[:, :] = X.T
        return k, w, m
    U, s, Vt = np.linalg.svd(Jh, full_matrices=False)
    w = 1.0
    if m <= dim and s.size == m:
        for i in range(m):
            w *= s[i]
    else:
        w = 0.0
    k = _damping(kind, a, b, w)
    smax = s[0] if s.size > 0 else 0.0
    rank = 0
    for i in range(s.size):
        if s[i] > _RANK_TOL * max(smax, 1.0):
            rank += 1
    inv = np.zeros(s.size)
    for i in range(s.size):
        if k > 0.0:
            inv[i] = s[i] / (s[i] * s[i] + k)
        elif i < rank:
            inv[i] = 1.0 / s[i]
    for i in range(dim):
        for j in range(m):
            t = 0.0
            for r in range(s.size):
                t += Vt[r, i] * inv[r] * U[j, r]
            Jstar[i, j] = t
    for i in range(dim):
        for j in range(dim):
            t = 0.0
            for r in range(rank):
                t += Vt[r, i] * Vt[r, j]
            P[i, j] = t
    return k, w, rank


@njit(cache=True)
def _prioritised(J, rdot, starts, dkind, da, db, isw, partial, info):
    """Recursive null-space solution (``solve._prioritised``); returns (u, N)."""
    dim = isw.size
    K = starts.size - 1
    u = np.zeros(dim)
    N = np.eye(dim)
    for lv in range(K):
        r0, r1 = starts[lv], starts[lv + 1]
        m = r1 - r0
        Jw = np.empty((m, dim))
        for i in range(m):
            for j in range(dim):
                Jw[i, j] = J[r0 + i, j] * isw[j]
        Jh = _mm(Jw, N)
        Jstar = np.empty((dim, m))
        P = np.empty((dim, dim))
        k, w, rank = _level(Jh, m, dim, dkind[lv], da[lv], db[lv], Jstar, P)
        u = u + _mv(Jstar, rdot[r0:r1] - _mv(Jw, u))
        N = N - P
        info[lv, 0], info[lv, 1], info[lv, 2] = k, w, rank
        partial[lv, :] = u
    return u, N


@njit(cache=True)
def _fits(a, lo, hi):
    for i in range(a.size):
        tol = 1e-12 * (1.0 + abs(a[i]))
        if a[i] < lo[i] - tol or a[i] > hi[i] + tol:
            return False
    return True


@njit(cache=True)
def _max_step(a0, a1, lo, hi):
    c = 1.0
    for i in range(a0.size):
        if a1[i] > 0.0:
            c = min(c, (hi[i] - a0[i]) / a1[i])
        elif a1[i] < 0.0:
            c = min(c, (lo[i] - a0[i]) / a1[i])
    return max(0.0, c)


@njit(cache=True)
def _arm_gradient(J_ee, rows, n, anc):
    """w and ∇w of the arm manipulability √det(J Jᵀ), J = J_ee[rows, :n], revolute joints.

    ∂J_i/∂q_k = [ω_k × v_i ; ω_k × ω_i] when joint k is joint i or one of its ancestors,
    else [ω_i × v_k ; 0] (v, ω the columns' linear and angular parts).
    """
    m = rows.size
    J = np.empty((m, n))
    for r in range(m):
        for j in range(n):
            J[r, j] = J_ee[rows[r], j]
    g = np.zeros(n)
    if m > n:
        return 0.0, g
    A = _aat(J)
    L = np.zeros((m, m))
    if not _cholesky(A, m, L):
        return 0.0, g
    w = 1.0
    for i in range(m):
        w *= L[i, i]
    X = np.empty((m, n))
    _chol_solve(L, m, J, X)  # (J Jᵀ)⁻¹ J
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


#: ``ip`` header: nv, n, K, M, planar, use_jla, use_obj, position_limits, m_obj, spare
IP_HEADER = 10
#: ``fp`` header: eps, jla_max, obj_gain, wheel_cap, W (2 × 2, row-major)
FP_HEADER = 8


def out_size(nv: int, K: int, M: int) -> int:
    """Length of the ``out`` array of :func:`step_kernel`."""
    return nv + 3 * M + 3 * K + (K + 1) + 2 + nv


@njit(cache=True)
def step_kernel(J_ee_pin, J_p_pin, T_ee, T_p, arm, phi, ee_T, sph_target, gains, dt,
                ip, fp, anc, J, out):  # fmt: skip
    """One solve of an end-effector / spherical stack (``solve`` with its tasks).

    Args:
        J_ee_pin: World-aligned frame Jacobian of E over Pinocchio's velocity.
        J_p_pin: The same for the platform frame P.
        T_ee: World placement of E (4 × 4) [m].
        T_p: World placement of P (4 × 4) [m].
        arm: Arm positions (n,) [rad].
        phi: Platform heading [rad].
        ee_T: End-effector target (4 × 4) [m].
        sph_target: Spherical targets, one per spherical row [m, rad].
        gains: Gain per task row [1/s].
        dt: Control period [s] (≤ 0: none).
        ip: Packed integers (``IP_HEADER``, then the segments FastSolver writes).
        fp: Packed floats (``FP_HEADER``, then the segments FastSolver writes).
        anc: (n, n) ancestry of the arm joints.
        J: (M, nv) output: the task rows' Jacobian.
        out: Output (``out_size``): qdot, e, rdot, achieved, info (k, w, rank per
            level), term_scale, [scale, objective], weights.
    """
    nv, n, K, M = ip[0], ip[1], ip[2], ip[3]
    planar, use_jla, use_obj = ip[4] != 0, ip[5] != 0, ip[6] != 0
    pos_limits, m_obj = ip[7] != 0, ip[8]
    o_kinds = IP_HEADER
    o_starts = o_kinds + K
    o_rows = o_starts + K + 1
    o_comps = o_rows + M
    o_dkind = o_comps + M
    o_obj = o_dkind + K
    o_vcols = o_obj + m_obj
    kinds = ip[o_kinds:o_starts]
    tstart = ip[o_starts:o_rows]
    trow = ip[o_rows:o_comps]
    comps = ip[o_comps:o_dkind]
    dkind = ip[o_dkind:o_obj]
    obj_rows = ip[o_obj:o_vcols]
    v_cols = ip[o_vcols : o_vcols + nv]
    eps, jla_max, obj_gain, wheel_cap = fp[0], fp[1], fp[2], fp[3]
    da = fp[FP_HEADER : FP_HEADER + K]
    db = fp[FP_HEADER + K : FP_HEADER + 2 * K]
    o = FP_HEADER + 2 * K
    caps = fp[o : o + n]
    q_lo = fp[o + n : o + 2 * n]
    q_hi = fp[o + 2 * n : o + 3 * n]
    jla_lo = fp[o + 3 * n : o + 4 * n]
    jla_hi = fp[o + 4 * n : o + 5 * n]
    # -- the Jacobians over [θ̇.., Ṡ, φ̇] ----------------------------------------------
    J_ee = np.empty((6, nv))
    J_p = np.empty((6, nv))
    for r in range(6):
        for j in range(nv):
            J_ee[r, j] = J_ee_pin[r, v_cols[j]]
            J_p[r, j] = J_p_pin[r, v_cols[j]]
    e = np.zeros(M)
    for i in range(M):
        for j in range(nv):
            J[i, j] = 0.0
    # -- task rows ------------------------------------------------------------------
    for t in range(K):
        r0 = tstart[t]
        if kinds[t] == EE:
            # Luh: ½ vee(R_d Rᵀ − R R_dᵀ)
            Mo = np.zeros((3, 3))
            for a in range(3):
                for b in range(3):
                    for c in range(3):
                        Mo[a, b] += ee_T[a, c] * T_ee[b, c]
            eo = (0.5 * (Mo[2, 1] - Mo[1, 2]), 0.5 * (Mo[0, 2] - Mo[2, 0]),
                  0.5 * (Mo[1, 0] - Mo[0, 1]))  # fmt: skip
            for r in range(tstart[t + 1] - r0):
                row = trow[r0 + r]
                if row < 3:
                    e[r0 + r] = ee_T[row, 3] - T_ee[row, 3]
                else:
                    e[r0 + r] = eo[row - 3]
                for j in range(nv):
                    J[r0 + r, j] = J_ee[row, j]
        else:
            dx = T_ee[0, 3] - T_p[0, 3]
            dy = T_ee[1, 3] - T_p[1, 3]
            dz = 0.0 if planar else T_ee[2, 3] - T_p[2, 3]
            Jd = np.empty((3, nv))
            for a in range(3):
                for j in range(nv):
                    Jd[a, j] = J_ee[a, j] - J_p[a, j]
            if planar:
                Jd[2, :] = 0.0
            D = math.sqrt(dx * dx + dy * dy + dz * dz)
            rho = math.hypot(dx, dy)
            for r in range(tstart[t + 1] - r0):
                c = comps[r0 + r]
                i = r0 + r
                target = sph_target[r]
                if c == 0:  # D
                    e[i] = target - D
                    if D < eps:
                        e[i] = 0.0
                    else:
                        for j in range(nv):
                            J[i, j] = (dx * Jd[0, j] + dy * Jd[1, j] + dz * Jd[2, j]) / D
                elif c == 1:  # alpha
                    e[i] = _wrap(target - _wrap(math.atan2(dy, dx) - phi))
                    if rho < eps:
                        e[i] = 0.0
                    else:
                        for j in range(nv):
                            J[i, j] = (dx * Jd[1, j] - dy * Jd[0, j]) / (rho * rho)
                        J[i, nv - 1] -= 1.0
                else:  # beta
                    e[i] = target - math.atan2(dz, rho)
                    if rho < eps:
                        e[i] = 0.0
                    else:
                        for j in range(nv):
                            grad_rho = (dx * Jd[0, j] + dy * Jd[1, j]) / rho
                            J[i, j] = (rho * Jd[2, j] - dz * grad_rho) / (D * D)
    rdot = gains * e
    # -- priority solve, with joint-limit weights (Eq. 4.24) --------------------------
    partial = np.zeros((K + 1, nv))
    info = np.zeros((K, 3))
    weights = np.ones(nv)
    isw = np.ones(nv)
    u, N = _prioritised(J, rdot, tstart, dkind, da, db, isw, partial, info)
    if use_jla:
        for i in range(n):
            lo, hi, qi = jla_lo[i], jla_hi[i], arm[i]
            grad = 0.0
            if math.isfinite(lo) and math.isfinite(hi):
                r = hi - lo
                a, b = hi - qi, qi - lo
                den = 4.0 * a * a * b * b
                if den != 0.0:
                    grad = r * r * (2.0 * qi - hi - lo) / den
                    if not math.isfinite(grad):
                        grad = math.copysign(math.inf, 2.0 * qi - hi - lo)
                else:
                    grad = math.copysign(math.inf, 2.0 * qi - hi - lo)
            wi = 1.0 + abs(grad) if grad * u[i] > 0.0 else 1.0
            if (qi >= hi and u[i] > 0) or (qi <= lo and u[i] < 0):
                wi = jla_max
            weights[i] = min(wi, jla_max)
        for i in range(nv):
            isw[i] = 1.0 / math.sqrt(weights[i])
        u, N = _prioritised(J, rdot, tstart, dkind, da, db, isw, partial, info)
    n_terms = K
    objective = math.nan
    if use_obj:
        objective, g = _arm_gradient(J_ee, obj_rows, n, anc)
        h = np.zeros(nv)
        for i in range(n):
            h[i] = obj_gain * isw[i] * g[i]
        u = u + _mv(N, h)
        partial[K, :] = u
        n_terms = K + 1
    # -- caps and position limits, lowest-priority terms first --------------------------
    lo_b = np.empty(n)
    hi_b = np.empty(n)
    for i in range(n):
        lo_b[i], hi_b[i] = -caps[i], caps[i]
        if pos_limits and dt > 0.0:
            lo_b[i] = max(lo_b[i], min(0.0, (q_lo[i] - arm[i]) / dt))
            hi_b[i] = min(hi_b[i], max(0.0, (q_hi[i] - arm[i]) / dt))
    keep = 0
    for i in range(n):
        if math.isfinite(lo_b[i]) or math.isfinite(hi_b[i]):
            keep += 1
    has_wheels = math.isfinite(wheel_cap)
    R = keep + (2 if has_wheels else 0)
    A = np.zeros((R, nv))
    lo = np.empty(R)
    hi = np.empty(R)
    r = 0
    for i in range(n):
        if math.isfinite(lo_b[i]) or math.isfinite(hi_b[i]):
            A[r, i] = isw[i]
            lo[r], hi[r] = lo_b[i], hi_b[i]
            r += 1
    if has_wheels:
        for w_i in range(2):
            A[r + w_i, n] = fp[4 + 2 * w_i] * isw[n]
            A[r + w_i, n + 1] = fp[5 + 2 * w_i] * isw[n + 1]
            lo[r + w_i], hi[r + w_i] = -wheel_cap, wheel_cap
    term_scale = np.ones(K + 1)
    scale = 1.0
    if R > 0 and not _fits(_mv(A, u), lo, hi):
        u = partial[0].copy()
        done = False
        for j in range(n_terms - 1, 0, -1):
            base = partial[j - 1]
            a0 = _mv(A, base)
            if _fits(a0, lo, hi):
                c = _max_step(a0, _mv(A, partial[j] - base), lo, hi)
                u = base + c * (partial[j] - base)
                term_scale[j] = c
                done = True
                break
            term_scale[j] = 0.0
        if not done:
            scale = _max_step(np.zeros(R), _mv(A, u), lo, hi)
            u = u * scale
    # -- outputs ----------------------------------------------------------------------
    p = 0
    for i in range(nv):
        out[p + i] = isw[i] * u[i]
    qdot = out[p : p + nv]
    p += nv
    out[p : p + M] = e
    p += M
    out[p : p + M] = rdot
    p += M
    ach = _mv(J, qdot)
    out[p : p + M] = ach
    p += M
    for lv in range(K):
        for c in range(3):
            out[p + 3 * lv + c] = info[lv, c]
    p += 3 * K
    out[p : p + K + 1] = term_scale
    p += K + 1
    out[p], out[p + 1] = scale, objective
    p += 2
    out[p : p + nv] = weights
