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

from .._jit import HAVE_NUMBA, drop_stale_cache, njit
from ..tasks import end_effector, platform, pointing, spherical, track_progress
from ..tasks.end_effector import end_effector_rows
from ..tasks.platform import PLATFORM_TARGET, platform_rows
from ..tasks.pointing import pointing_rows
from ..tasks.spherical import spherical_rows
from ..tasks.track_progress import progress_rows
from . import core, plan
from .core import aat as _aat
from .core import cholesky as _cholesky
from .core import give_way as _give_way
from .core import joint_limit_weights as _joint_limit_weights
from .core import lower_times as _lower_times
from .core import mv as _mv
from .core import prioritised as _prioritised
from .core import tri_inverse as _tri_inverse
from .plan import unpack

# this file's kernels compile core's functions into themselves: a change there must
# recompile them (numba checks only this file's stamp)
drop_stale_cache(
    __file__,
    [core.__file__, __file__, end_effector.__file__, platform.__file__, spherical.__file__,
     track_progress.__file__, pointing.__file__, plan.__file__],
)  # fmt: skip

__all__ = [
    "CF_JOINT",
    "CI_HEADER",
    "EE_TARGET",
    "HAVE_NUMBA",
    "KINDS",
    "PLATFORM_TARGET",
    "fk_kernel",
    "fk_step_kernel",
    "kin_size",
    "out_layout",
    "out_size",
    "row_size",
    "run_kernel",
    "step_kernel",
    "track_eval",
]

# task kinds, and the number of target values each reads from ``tgt``
#: task kinds, each the branch of the task loop that calls that kind's row function (the
#: codes are the task modules' own ``KIND``)
EE, SPHERICAL, PLATFORM, PROGRESS = end_effector.KIND, spherical.KIND, platform.KIND, \
    track_progress.KIND  # fmt: skip
POINTING = pointing.KIND
KINDS = frozenset((EE, SPHERICAL, PLATFORM, PROGRESS, POINTING))
EE_TARGET = 16  # T_world_target, row-major [m]
# manipulability measures of the objective
ARM, EE_MEASURE, STACK = 0, 1, 2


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
def _arm_gradient(J_ee, rows, n, anc, dim, use_basis, kappa):
    """w and ∇w (over the solver's dim directions) of the arm manipulability √det(J Jᵀ),
    J = J_ee[rows, :n], revolute joints.

    ∂J_i/∂q_k = [ω_k × v_i ; ω_k × ω_i] when joint k is joint i or one of its ancestors,
    else [ω_i × v_k ; 0] (v, ω the columns' linear and angular parts). The platform's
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
def _measure_gradient(Jm, src, J_ee, rotcol, anc, use_basis, kappa, dkappa):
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


def out_layout(nv: int, K: int, M: int) -> dict[str, slice]:
    """The fields of :func:`step_kernel`'s ``out`` array, in the order ``_solve`` writes
    them: q̇ (nv), per row e, ṙ and J q̇ (M each), per level (k, w, rank) (3 K), each
    term's scale (K + 1), level 1's uniform scale, the objective's value, the weights
    (the solver's dim, padded to nv). The one decoder of ``out``
    (:meth:`wmra.solver.fast.FastSolver.result`, ``log_values``).
    """
    sizes = {"qdot": nv, "error": M, "desired": M, "achieved": M, "info": 3 * K,
             "term_scale": K + 1, "scale": 1, "objective": 1, "weights": nv}  # fmt: skip
    layout, p = {}, 0
    for name, size in sizes.items():
        layout[name] = slice(p, p + size)
        p += size
    return layout


def out_size(nv: int, K: int, M: int) -> int:
    """Length of the ``out`` array of :func:`step_kernel`."""
    return out_layout(nv, K, M)["weights"].stop


@njit(cache=True)
def step_kernel(J_ee_pin, J_p_pin, T_ee, T_p, arm, base, tgt, gff, dt, ip, fp, anc, J, out):
    """One solve from Pinocchio's kinematics: :func:`_solve` on the Jacobians' columns
    ``v_cols`` (``J_ee_pin``, ``J_p_pin``: world-aligned, over Pinocchio's velocity).
    """
    v_cols = unpack(ip, fp).v_cols
    nv = v_cols.size
    J_ee = np.empty((6, nv))
    J_p = np.empty((6, nv))
    for r in range(6):
        for j in range(nv):
            J_ee[r, j] = J_ee_pin[r, v_cols[j]]
            J_p[r, j] = J_p_pin[r, v_cols[j]]
    return _solve(J_ee, J_p, T_ee, T_p, arm, base, tgt, gff, dt, ip, fp, anc, J, out)


@njit(cache=True)
def _solve(J_ee, J_p, T_ee, T_p, arm, base, tgt, gff, dt, ip, fp, anc, J, out):
    """One solve of an end-effector / spherical / platform stack (``solve`` with its
    tasks); True when the velocity is finite.

    Args:
        J_ee: World-aligned Jacobian of E over ``[θ̇.., Ṡ, φ̇]`` (6 × nv).
        J_p: The same for the platform frame P.
        T_ee: World placement of E (4 × 4) [m].
        T_p: World placement of P (4 × 4) [m].
        arm: Arm positions (n,) [rad].
        base: Platform pose (x, y, φ) [m, m, rad]; with a track basis also the arc length
            s [m], the curvature κ(s) [1/m] and dκ/ds [1/m²].
        tgt: Every task's target, in task order (``EE_TARGET`` values for an end-effector
            task, one per row for a spherical task, ``PLATFORM_TARGET`` for a platform
            task).
        gff: (2, M): gain [1/s] and feed-forward [row units / s] per task row.
        dt: Control period [s] (≤ 0: none).
        ip: The plan's integers (:func:`wmra.solver.plan.pack`).
        fp: The plan's floats.
        anc: (nv, nv): velocity column k moves with (is, or is an ancestor of) column c.
        J: (M, nv) output: the task rows' Jacobian (full velocity space).
        out: Output (``out_size``): qdot, e, rdot, achieved, info (k, w, rank per
            level), term_scale, [scale, objective], weights (the solver's dim, padded).

    With a track basis the solve runs in ``[θ̇.., Ṡ]`` on J B, B = [[I, 0], [0, 1],
    [0, κ]] (``TrackConstraint``), and q̇ = B q̇_AS.
    """
    p = unpack(ip, fp)  # the plan, by name
    nv, n, K, M, T, m_obj = p.nv, p.n, p.levels, p.rows, p.tasks, p.objective_size
    use_jla, use_obj, pos_limits, use_basis = p.use_weighting, p.use_objective, \
        p.use_positions, p.use_basis  # fmt: skip
    kinds, tstart, lstart, rowp, tgt_start = p.kinds, p.task_rows, p.level_rows, \
        p.row_param, p.target_start  # fmt: skip
    dkind, da, db, obj_rows, rotcol = p.damping_kind, p.damping_a, p.damping_b, \
        p.objective_rows, p.rot_cols  # fmt: skip
    jla_max, obj_gain, wheel_cap, W = p.weight_max, p.objective_gain, p.wheel_cap, \
        p.wheel_matrix  # fmt: skip
    caps, q_lo, q_hi, jla_lo, jla_hi = p.caps, p.q_lo, p.q_hi, p.weight_lo, p.weight_hi
    measure = p.measure
    phi = base[2]
    dim = nv - 1 if use_basis else nv
    s_now = base[3] if use_basis else 0.0
    kappa = base[4] if use_basis else 0.0
    dkappa = base[5] if use_basis else 0.0
    e = np.empty(M)  # every row function writes all of its rows of e and J
    # -- task rows: each task kind's compiled row function (its own file) -------------
    for t in range(T):
        r0, r1, g0 = tstart[t], tstart[t + 1], tgt_start[t]
        e_t, J_t, p_t = e[r0:r1], J[r0:r1], rowp[r0:r1]
        if kinds[t] == EE:
            end_effector_rows(T_ee, J_ee, tgt[g0 : g0 + 16].reshape((4, 4)), p_t, e_t, J_t)
        elif kinds[t] == PLATFORM:
            platform_rows(tgt[g0 : g0 + PLATFORM_TARGET], base, e_t, J_t)
        elif kinds[t] == PROGRESS:
            progress_rows(tgt[g0], s_now, n, e_t, J_t)
        elif kinds[t] == POINTING:
            pointing_rows(T_ee, J_ee, tgt[g0 : g0 + 4], p_t, e_t, J_t)
        elif kinds[t] == SPHERICAL:  # targets, then planar and eps
            m = r1 - r0
            spherical_rows(T_ee, T_p, J_ee, J_p, phi, p_t, tgt[g0 : g0 + m], tgt[g0 + m] != 0.0,
                           tgt[g0 + m + 1], e_t, J_t)  # fmt: skip
    rdot = np.empty(M)
    for i in range(M):
        rdot[i] = gff[1, i] + gff[0, i] * e[i]
    # -- the solver's space: J B on a track (Eq. 6.4) ---------------------------------
    if use_basis:
        Js = np.empty((M, dim))
        for i in range(M):
            for j in range(n):
                Js[i, j] = J[i, j]
            Js[i, n] = J[i, n] + kappa * J[i, n + 1]
    else:
        Js = J
    # -- priority solve, with joint-limit weights (Eq. 4.24) --------------------------
    partial = np.zeros((K + 1, dim))
    info = np.zeros((K, 3))
    weights = np.ones(dim)
    isw = np.ones(dim)
    u = np.empty(dim)
    N = np.empty((dim, dim))
    _prioritised(Js, rdot, lstart, dkind, da, db, isw, partial, info, u, N)
    if use_jla:  # Eq. 4.24 decided on the unweighted candidate
        _joint_limit_weights(arm, u, jla_lo, jla_hi, jla_max, weights)
        for i in range(dim):
            isw[i] = 1.0 / math.sqrt(weights[i])
        _prioritised(Js, rdot, lstart, dkind, da, db, isw, partial, info, u, N)
    n_terms = K
    objective = math.nan
    if use_obj:
        if measure == ARM:
            objective, g = _arm_gradient(J_ee, obj_rows, n, anc, dim, use_basis, kappa)
        else:
            if measure == STACK:
                Jm = J
            else:
                Jm = np.empty((m_obj, nv))
                for i in range(m_obj):
                    for j in range(nv):
                        Jm[i, j] = J_ee[obj_rows[i], j]
            objective, g = _measure_gradient(Jm, obj_rows, J_ee, rotcol, anc, use_basis,
                                             kappa, dkappa)  # fmt: skip
        h = np.zeros(dim)
        for i in range(g.size):
            h[i] = obj_gain * isw[i] * g[i]
        u = u + _mv(N, h)
        for j in range(dim):
            partial[K, j] = u[j]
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
    A = np.zeros((R, dim))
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
            if use_basis:  # the wheels of Ṡ and φ̇ = κ Ṡ
                A[r + w_i, n] = (W[w_i, 0] + W[w_i, 1] * kappa) * isw[n]
            else:
                A[r + w_i, n] = W[w_i, 0] * isw[n]
                A[r + w_i, n + 1] = W[w_i, 1] * isw[n + 1]
            lo[r + w_i], hi[r + w_i] = -wheel_cap, wheel_cap
    term_scale = np.ones(K + 1)
    u, scale = _give_way(A, lo, hi, u, partial, n_terms, term_scale)
    # -- outputs ----------------------------------------------------------------------
    p = 0
    for i in range(dim):
        out[p + i] = isw[i] * u[i]
    if use_basis:
        out[p + n + 1] = kappa * out[p + n]
    qdot = out[p : p + nv]
    p += nv
    ach = _mv(J, qdot)
    for i in range(M):
        out[p + i] = e[i]
        out[p + M + i] = rdot[i]
        out[p + 2 * M + i] = ach[i]
    p += 3 * M
    for lv in range(K):
        for c in range(3):
            out[p + 3 * lv + c] = info[lv, c]
    p += 3 * K
    for i in range(K + 1):
        out[p + i] = term_scale[i]
    p += K + 1
    out[p], out[p + 1] = scale, objective
    p += 2
    for i in range(nv):
        out[p + i] = weights[i] if i < dim else 1.0
    finite = True
    for i in range(nv):
        if not math.isfinite(qdot[i]):
            finite = False
    return finite


# -- compiled kinematics ---------------------------------------------------------------
# joint types of a compiled chain
J_NONE, J_REVOLUTE, J_PRISMATIC, J_PLANAR = 0, 1, 2, 3
#: ``ci`` header: joints (universe included), E's parent joint, P's parent joint, nv
CI_HEADER = 4
#: floats per joint in ``cf``: placement R (row-major), p, axis
CF_JOINT = 15


def kin_size(nv: int) -> int:
    """Length of the ``kin`` buffer: T_ee, T_p (4 × 4 each), J_ee, J_p (6 × nv each)."""
    return 32 + 12 * nv


@njit(cache=True)
def _fk(ci, cf, arm, base, kin):
    """Forward kinematics of a compiled chain into ``kin``: T_ee, T_p, J_ee, J_p.

    The same quantities as ``pin.computeJointJacobians`` + ``updateFramePlacement`` +
    ``getFrameJacobian(LOCAL_WORLD_ALIGNED)`` on the chain's Pinocchio model, with the
    Jacobians over ``[θ̇.., Ṡ, φ̇]`` (``tests/test_fast.py`` compares them).

    ``oMi = oMparent · placement · M(q)``: M is a rotation by θ about the joint's axis
    (revolute), a translation by its length along the axis (prismatic), or
    ``[R_z(φ), (x, y, 0)]`` (the planar base). A column of the world-aligned Jacobian at a
    frame's origin p_f for a joint frame (R_i, p_i) and local axis a: rotational
    ``[ω × (p_f − p_i); ω]`` with ω = R_i a; translational ``[R_i a; 0]``.
    """
    nj, f_ee, f_p, nv = ci[0], ci[1], ci[2], ci[3]
    R = np.empty((nj, 3, 3))
    p = np.empty((nj, 3))
    for a in range(3):
        p[0, a] = 0.0
        for b in range(3):
            R[0, a, b] = 1.0 if a == b else 0.0
    Rl = np.empty((3, 3))
    for j in range(1, nj):
        parent, typ, ai = (
            ci[CI_HEADER + 3 * j],
            ci[CI_HEADER + 3 * j + 1],
            ci[CI_HEADER + 3 * j + 2],
        )
        o = CF_JOINT * j
        # parent · placement
        for a in range(3):
            t = p[parent, a]
            for c in range(3):
                t += R[parent, a, c] * cf[o + 9 + c]
            p[j, a] = t
            for b in range(3):
                t = 0.0
                for c in range(3):
                    t += R[parent, a, c] * cf[o + 3 * c + b]
                R[j, a, b] = t
        if typ == J_REVOLUTE or typ == J_PLANAR:
            if typ == J_REVOLUTE:
                th = arm[ai]
                ux, uy, uz = cf[o + 12], cf[o + 13], cf[o + 14]
            else:
                th = base[2]
                ux, uy, uz = 0.0, 0.0, 1.0
                for a in range(3):  # the translation (x, y, 0) in the joint's parent frame
                    p[j, a] += R[j, a, 0] * base[0] + R[j, a, 1] * base[1]
            c_, s_ = math.cos(th), math.sin(th)
            v = 1.0 - c_
            # Rodrigues: R(u, θ) = c I + s [u]× + (1 − c) u uᵀ
            Rl[0, 0] = c_ + ux * ux * v
            Rl[0, 1] = ux * uy * v - uz * s_
            Rl[0, 2] = ux * uz * v + uy * s_
            Rl[1, 0] = uy * ux * v + uz * s_
            Rl[1, 1] = c_ + uy * uy * v
            Rl[1, 2] = uy * uz * v - ux * s_
            Rl[2, 0] = uz * ux * v - uy * s_
            Rl[2, 1] = uz * uy * v + ux * s_
            Rl[2, 2] = c_ + uz * uz * v
            for a in range(3):
                r0, r1, r2 = R[j, a, 0], R[j, a, 1], R[j, a, 2]
                for b in range(3):
                    R[j, a, b] = r0 * Rl[0, b] + r1 * Rl[1, b] + r2 * Rl[2, b]
        elif typ == J_PRISMATIC:
            d = arm[ai]
            for a in range(3):
                p[j, a] += d * (R[j, a, 0] * cf[o + 12] + R[j, a, 1] * cf[o + 13]
                                + R[j, a, 2] * cf[o + 14])  # fmt: skip
    # frames E and P
    o_f = CF_JOINT * nj
    for f in range(2):
        jf = f_ee if f == 0 else f_p
        of = o_f + 12 * f
        ok = 16 * f
        for a in range(3):
            t = p[jf, a]
            for c in range(3):
                t += R[jf, a, c] * cf[of + 9 + c]
            kin[ok + 4 * a + 3] = t
            for b in range(3):
                t = 0.0
                for c in range(3):
                    t += R[jf, a, c] * cf[of + 3 * c + b]
                kin[ok + 4 * a + b] = t
        kin[ok + 12], kin[ok + 13], kin[ok + 14], kin[ok + 15] = 0.0, 0.0, 0.0, 1.0
    # Jacobian columns
    o_c = CI_HEADER + 3 * nj
    o_ax = o_f + 24
    for f in range(2):
        ok = 32 + 6 * nv * f
        pfx, pfy, pfz = kin[16 * f + 3], kin[16 * f + 7], kin[16 * f + 11]
        for c in range(nv):
            jc, rot, sup = ci[o_c + 4 * c], ci[o_c + 4 * c + 1], ci[o_c + 4 * c + 2 + f]
            if sup == 0:
                for r in range(6):
                    kin[ok + r * nv + c] = 0.0
                continue
            ax, ay, az = cf[o_ax + 3 * c], cf[o_ax + 3 * c + 1], cf[o_ax + 3 * c + 2]
            wx = R[jc, 0, 0] * ax + R[jc, 0, 1] * ay + R[jc, 0, 2] * az
            wy = R[jc, 1, 0] * ax + R[jc, 1, 1] * ay + R[jc, 1, 2] * az
            wz = R[jc, 2, 0] * ax + R[jc, 2, 1] * ay + R[jc, 2, 2] * az
            if rot != 0:
                rx, ry, rz = pfx - p[jc, 0], pfy - p[jc, 1], pfz - p[jc, 2]
                kin[ok + c] = wy * rz - wz * ry
                kin[ok + nv + c] = wz * rx - wx * rz
                kin[ok + 2 * nv + c] = wx * ry - wy * rx
                kin[ok + 3 * nv + c] = wx
                kin[ok + 4 * nv + c] = wy
                kin[ok + 5 * nv + c] = wz
            else:
                kin[ok + c] = wx
                kin[ok + nv + c] = wy
                kin[ok + 2 * nv + c] = wz
                kin[ok + 3 * nv + c] = 0.0
                kin[ok + 4 * nv + c] = 0.0
                kin[ok + 5 * nv + c] = 0.0


@njit(cache=True)
def fk_kernel(ci, cf, arm, base, kin):
    """:func:`_fk` alone (for tests and for a log's last row)."""
    _fk(ci, cf, arm, base, kin)


@njit(cache=True)
def fk_step_kernel(arm, base, tgt, gff, dt, ip, fp, anc, ci, cf, J, out, kin):
    """One step on a compiled chain: :func:`_fk` at (arm, base), then :func:`_solve`;
    True when the velocity is finite.
    """
    nv = ci[3]
    _fk(ci, cf, arm, base, kin)
    T_ee = kin[0:16].reshape((4, 4))
    T_p = kin[16:32].reshape((4, 4))
    J_ee = kin[32 : 32 + 6 * nv].reshape((6, nv))
    J_p = kin[32 + 6 * nv : 32 + 12 * nv].reshape((6, nv))
    return _solve(J_ee, J_p, T_ee, T_p, arm, base, tgt, gff, dt, ip, fp, anc, J, out)


@njit(cache=True)
def _manip(J, rows, cols, use_basis, kappa):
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


def row_size(n: int, nv: int, K: int) -> int:
    """Width of one row of :func:`run_kernel`'s ``rows``: arm (n), base (3), qdot (nv),
    met, residual, damping (K each), singular, scale, ee_pos (3), ee_rot (9, row-major),
    platform z, manip_arm, manip_ee, manip_stack.
    """
    return n + 3 + nv + 3 * K + 2 + 16


@njit(cache=True)
def run_kernel(k0, k1, arm, base, targets, gff, dt, tol, log_rows, ip, fp, anc, ci, cf, J, out,
               kin, rows, tk, tf):  # fmt: skip
    """Steps k0 … k1 − 1 of a run on a compiled chain, every row into ``rows``.

    Step k solves at the state of row k − 1 toward waypoint k, logs row k − 1's
    kinematics (they are those of that state), then integrates one period: arm by
    Euler, the platform along the exact arc (``wmra.base.arc_increment``), and logs
    row k's state, velocity and level values. Step k = N (``len(targets)``, the
    waypoints) only logs the last row's kinematics. ``arm`` and ``base`` carry the state
    in and out; ``targets`` (N, len(tgt)) is every waypoint's ``tgt``.

    On a track (``tk``, ``tf``: :func:`track_eval`'s track) ``base`` is (x, y, φ, s, κ,
    dκ/ds, clamps): the platform advances by s += Ṡ dt, clipped to the track (each clip
    counted in ``base[6]``), and its pose is the track's at s (``TrackConstraint``).

    Returns:
        k1, or the first step whose velocity is not finite (its row is not written, the
        row before it is complete).
    """
    plan = unpack(ip, fp)
    n, nv, K, M = plan.n, plan.nv, plan.levels, plan.rows
    use_basis = plan.use_basis
    dim = nv - 1 if use_basis else nv
    lstart = plan.level_rows
    n_way = targets.shape[0]
    o_val = n + 3 + nv
    o_kin = o_val + 3 * K + 2
    all_rows = np.arange(M)
    # False typed as a run-time bool: the literal would compile a second _manip
    arm_only = use_basis and False
    T_ee = kin[0:16].reshape((4, 4))
    T_p = kin[16:32].reshape((4, 4))
    J_ee = kin[32 : 32 + 6 * nv].reshape((6, nv))
    J_p = kin[32 + 6 * nv : 32 + 12 * nv].reshape((6, nv))
    for k in range(k0, k1):
        # fk_step_kernel's two calls, not fk_step_kernel itself: a run then compiles no
        # step kernel (every compiled function is optimised again inside each caller)
        _fk(ci, cf, arm, base, kin)
        finite = _solve(J_ee, J_p, T_ee, T_p, arm, base, targets[min(k, n_way - 1)], gff, dt,
                        ip, fp, anc, J, out)  # fmt: skip
        # row k − 1's kinematics
        r = rows[k - 1]
        for a in range(3):
            r[o_kin + a] = kin[4 * a + 3]
            for b in range(3):
                r[o_kin + 3 + 3 * a + b] = kin[4 * a + b]
        r[o_kin + 12] = kin[16 + 11]
        kappa = base[4] if use_basis else 0.0
        r[o_kin + 13] = _manip(J_ee, log_rows, n, arm_only, 0.0)
        r[o_kin + 14] = _manip(J_ee, log_rows, dim, use_basis, kappa)
        r[o_kin + 15] = _manip(J, all_rows, dim, use_basis, kappa)
        if k == n_way:
            return k1
        if not finite:
            return k
        r = rows[k]
        for i in range(n):
            arm[i] += out[i] * dt
        if use_basis:  # along the track (TrackConstraint.integrate)
            s_new = base[3] + out[n] * dt
            if s_new < 0.0 or s_new > tf[0]:
                base[6] += 1.0
                s_new = min(max(s_new, 0.0), tf[0])
            x, y, h, kap, dkap = track_eval(tk, tf, s_new)
            base[0], base[1], base[2], base[3], base[4], base[5] = x, y, h, s_new, kap, dkap
        else:
            half = 0.5 * (out[n + 1] * dt)  # as arc_increment(Ṡ dt, φ̇ dt, φ)
            chord = out[n] * dt * (math.sin(half) / half if half != 0.0 else 1.0)
            mid = base[2] + half
            base[0] += chord * math.cos(mid)
            base[1] += chord * math.sin(mid)
            base[2] += out[n + 1] * dt
        for i in range(n):
            r[i] = arm[i]
        for i in range(3):
            r[n + i] = base[i]
        for i in range(nv):
            r[n + 3 + i] = out[i]
        singular = 0.0
        p_info = nv + 3 * M
        for lv in range(K):
            res, nrm = 0.0, 0.0
            for i in range(lstart[lv], lstart[lv + 1]):
                d = out[nv + M + i] - out[nv + 2 * M + i]
                res += d * d
                nrm += out[nv + M + i] * out[nv + M + i]
            res, nrm = math.sqrt(res), math.sqrt(nrm)
            damping = out[p_info + 3 * lv]
            r[o_val + lv] = 1.0 if res <= tol * (1.0 + nrm) else 0.0
            r[o_val + K + lv] = res
            r[o_val + 2 * K + lv] = damping
            if damping > 0.0:
                singular = 1.0
        r[o_val + 3 * K] = singular
        r[o_val + 3 * K + 1] = out[p_info + 3 * K + K + 1]
    return k1


# -- compiled tracks ---------------------------------------------------------------------
# track kinds
TRACK_SINE, TRACK_SEGMENTS = 0, 1
#: floats of a segment track's piece: s0, x0, y0, heading0, length, radius (0: line),
#: sign, centre x, centre y
SEGMENT_FLOATS = 9


@njit(cache=True)
def _sine_speed(tf, x):
    d1 = tf[4] * tf[5] * math.cos(tf[5] * x)
    return math.sqrt(1.0 + d1 * d1)


@njit(cache=True)
def _sine_s_of_x(tf, nk, x):
    """``GraphTrack.s_of_x`` of a sine track: the knot table plus an 8-point
    Gauss-Legendre integral over the last piece.
    """
    x = min(max(x, tf[1]), tf[2])
    o_k = 22
    o_s = o_k + nk
    # searchsorted(knots, x, "right") - 1, at most nk - 2
    lo, hi = 0, nk
    while lo < hi:
        mid = (lo + hi) // 2
        if tf[o_k + mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    i = min(lo - 1, nk - 2)
    a = tf[o_k + i]
    half, mid_x = 0.5 * (x - a), 0.5 * (x + a)
    t = 0.0
    for j in range(8):
        t += tf[14 + j] * _sine_speed(tf, mid_x + half * tf[6 + j])
    return tf[o_s + i] + half * t


@njit(cache=True)
def _interp(x, xp, fp):
    """Piecewise-linear interpolation of (xp, fp) at a scalar x, clamped at both ends.

    xp non-decreasing and finite (the track's arc-length table); at a repeated xp the
    last of its values counts, as in ``np.interp``. It evaluates the segment's
    line as ``slope (x − xp[j]) + fp[j]``, the formula ``np.interp`` uses, so the result
    is the same to the last bit, without the array machinery numba compiles for it.
    """
    n = xp.size
    if math.isnan(x):
        return x
    if x < xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1  # invariant: xp[lo] <= x < xp[hi]; lo ends at the last such index
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if xp[lo] == x:
        return fp[lo]
    slope = (fp[hi] - fp[lo]) / (xp[hi] - xp[lo])
    return slope * (x - xp[lo]) + fp[lo]


@njit(cache=True)
def _sine_x_of_s(tf, nk, s):
    """``GraphTrack.x_of_s``: Newton on s_of_x from the table's linear interpolation."""
    s = min(max(s, 0.0), tf[0])
    o_k = 22
    o_s = o_k + nk
    x = _interp(s, tf[o_s : o_s + nk], tf[o_k : o_k + nk])
    for _ in range(8):
        step = (_sine_s_of_x(tf, nk, x) - s) / _sine_speed(tf, x)
        x = min(max(x - step, tf[1]), tf[2])
        if abs(step) < 1e-14:
            break
    return x


@njit(cache=True)
def track_eval(tk, tf, s):
    """(x, y, heading, κ, dκ/ds) of a compiled track at arc length s (clipped)
    [m, m, rad, 1/m, 1/m²], as the track's ``pose``, ``curvature`` and
    ``curvature_rate``.
    """
    if tk[0] == TRACK_SINE:
        x = _sine_x_of_s(tf, tk[1], s)
        d, a, w = tf[3], tf[4], tf[5]
        sn, cs = math.sin(w * x), math.cos(w * x)
        f0 = d + a * sn
        d1, d2, d3 = a * w * cs, -a * w * w * sn, -a * w * w * w * cs
        g = 1.0 + d1 * d1
        kappa = d2 / g**1.5
        dkappa = (d3 / g**1.5 - 3.0 * d1 * d2 * d2 / g**2.5) / math.sqrt(g)
        return x, f0, math.atan(d1), kappa, dkappa
    n_pieces = tk[1]
    s = min(max(s, 0.0), tf[0])
    k = 0
    for j in range(n_pieces):  # the last piece starting at or before s
        if tf[1 + SEGMENT_FLOATS * j] <= s:
            k = j
    o = 1 + SEGMENT_FLOATS * k
    s0, x0, y0, h0, r, sign, cx, cy = (tf[o], tf[o + 1], tf[o + 2], tf[o + 3], tf[o + 5],
                                       tf[o + 6], tf[o + 7], tf[o + 8])  # fmt: skip
    sigma = s - s0
    if r == 0.0:
        return x0 + sigma * math.cos(h0), y0 + sigma * math.sin(h0), h0, 0.0, 0.0
    h = h0 + sign * sigma / r
    return cx + sign * r * math.sin(h), cy - sign * r * math.cos(h), h, sign / r, 0.0
