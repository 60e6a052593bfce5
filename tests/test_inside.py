"""The nearest task velocity inside the bounds (``wmra.solver.inside.closest_inside``):
its range-space steps and multipliers against textbook numpy, and its optimality with
the rows a robot's bounds have (a joint's position, speed and acceleration rows are
parallel; rows that a projection onto the levels' freedom empties)."""

import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import nnls

from wmra.solver import core, inside
from wmra.solver.inside import closest_inside


def bound_rows(rng, p, n_extra):
    """A box (each variable's rows three times, scaled, as position/speed/acceleration
    bounds on one joint give), some general rows and a zero row."""
    eye = np.eye(p)
    rows = [eye, 2.0 * eye, -0.5 * eye, rng.normal(size=(n_extra, p)), np.zeros((1, p))]
    G = np.vstack(rows)
    return G[rng.permutation(G.shape[0])]


def test_the_multipliers_are_the_least_norm_least_squares_ones():
    rng = np.random.default_rng(5)
    for _ in range(300):
        p = int(rng.integers(2, 9))
        k = int(rng.integers(1, p))
        base = rng.normal(size=(k, p))
        picks = rng.integers(0, k, size=int(rng.integers(1, 2 * k + 2)))
        M = base[picks] * rng.choice([-2.0, -1.0, 0.5, 1.0, 3.0], size=(picks.size, 1))
        if rng.random() < 0.3:
            M = np.vstack([M, np.zeros((1, p))])
        q = rng.normal(size=p)
        expected = np.linalg.lstsq(M.T, -q, rcond=None)[0]
        np.testing.assert_allclose(inside._multipliers(M, q), expected, rtol=1e-8, atol=1e-9)


def _step(L, M, q, dim):
    """inside._constrained_step on the rows M: their basis in w = Lᵀ s (B = M L⁻ᵀ)."""
    B = np.linalg.solve(L, M.T).T if M.shape[0] else np.zeros((0, q.size))
    Q, _, r = core.row_space(np.ascontiguousarray(B))
    Qf = np.zeros((q.size, q.size))
    Qf[:r] = Q
    step = np.full(q.size, np.nan)
    inside._constrained_step(L, Qf, r, q, dim, step)
    return step


def test_the_range_space_step_is_the_null_space_one():
    rng = np.random.default_rng(6)
    for _ in range(300):
        p = int(rng.integers(2, 9))
        Bm = rng.normal(size=(p, p))
        H = Bm @ Bm.T + rng.uniform(1e-3, 1.0) * np.eye(p)
        L = np.linalg.cholesky(H)
        k = int(rng.integers(0, p))
        base = rng.normal(size=(k, p))
        M = np.vstack([base, 2.0 * base[: k // 2], np.zeros((int(rng.integers(0, 2)), p))])
        q = rng.normal(size=p)
        step = _step(L, M, q, p)
        Z = null_space(M) if M.shape[0] else np.eye(p)
        expected = -Z @ np.linalg.solve(Z.T @ H @ Z, Z.T @ q)
        np.testing.assert_allclose(step, expected, rtol=1e-8, atol=1e-10)
        if M.shape[0]:
            assert np.abs(M @ step).max() <= 1e-12 * (1 + np.abs(M).max() * np.abs(step).max())
    # dependent rows that are not parallel: the step of their span's constraints
    H, q = np.diag([1.0, 2.0, 4.0]), np.ones(3)
    dependent = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    np.testing.assert_allclose(_step(np.linalg.cholesky(H), dependent, q, 3), [0, 0, -0.25],
                               atol=1e-15)  # fmt: skip
    # as many independent constraints as the dimension they lie in: no step
    assert not _step(np.eye(3), np.eye(3)[:2], q, 2).any()


@pytest.mark.parametrize("free", [True, False])
def test_closest_inside_is_optimal_with_parallel_and_emptied_rows(free):
    rng = np.random.default_rng(7 + free)
    for _ in range(200):
        p = int(rng.integers(2, 8))
        if free:
            N = np.eye(p)
        else:  # the freedom a level above leaves: a projector of rank 1..p-1
            Q = np.linalg.qr(rng.normal(size=(p, p)))[0][:, : int(rng.integers(1, p))]
            N = Q @ Q.T
        rho = int(rng.integers(1, p + 1))
        T = rng.normal(size=(rho, p)) @ N  # the level's rows lie in range N
        tau = rng.normal(size=rho) * 3
        eps = 1e-6 if rng.random() < 0.5 else float(rng.uniform(1e-4, 0.5))
        G = bound_rows(rng, p, 2) @ N
        R = G.shape[0]
        glo, ghi = -rng.uniform(0.05, 1, R), rng.uniform(0.05, 1, R)
        y = np.zeros(p)
        closest_inside(T, tau, G, glo, ghi, y, N, free, eps)
        a = G @ y
        assert np.all(a <= ghi + 1e-9) and np.all(a >= glo - 1e-9)
        assert np.abs(y - N @ y).max() <= 1e-9  # it stays in the levels' freedom
        grad = N @ (T.T @ (T @ y - tau) + max(eps, 1e-6) * y)
        up, down = a >= ghi - 1e-7, a <= glo + 1e-7
        normals = np.vstack([G[up], -G[down]]).T
        if normals.shape[1] == 0:
            assert np.linalg.norm(grad) <= 1e-7 * (1 + np.linalg.norm(tau))
            continue
        _, residual = nnls(np.ascontiguousarray(normals), -grad)
        assert residual <= 1e-6 * (1 + np.linalg.norm(tau))


def test_the_row_space_is_orthonormal_and_rebuilds_the_rows():
    """``wmra.solver.core.row_space``: M = C Q with Q orthonormal; a row counts as a
    direction unless its part outside the earlier rows' span is below RANK_TOL (parallel
    and emptied rows)."""
    rng = np.random.default_rng(11)
    for _ in range(300):
        p = int(rng.integers(2, 9))
        k = int(rng.integers(1, p + 1))
        base = rng.normal(size=(k, p))
        M = np.vstack([base, 2.0 * base[: k // 2], np.zeros((int(rng.integers(0, 2)), p))])
        M = M[rng.permutation(M.shape[0])]
        Q, C, r = core.row_space(M)
        assert r == np.linalg.matrix_rank(M)
        np.testing.assert_allclose(Q @ Q.T, np.eye(r), atol=1e-12)
        np.testing.assert_allclose(C @ Q, M, atol=1e-12)
    # two rows 1e-6 apart in angle are two constraints, 1e-12 apart one
    for gap, rank in ((1e-6, 2), (1e-12, 1)):
        M = np.array([[1.0, 0.0, 0.0], [1.0, gap, 0.0]])
        assert core.row_space(M)[2] == rank


def _textbook_gradient_term(A, lo, hi, u, N, h):
    """The term as its docstring says, in numpy: hold the rows at a bound that the term
    pushes out, project h onto the null space of the held rows inside range N, repeat
    while a new row is pushed; then the largest c in [0, 1] that fits."""
    a0 = A @ u
    held = np.zeros(A.shape[0], dtype=bool)
    hp = h.copy()
    while True:
        a1 = A @ hp
        top = np.abs(a1).max()
        tol = 1e-9 * (1.0 + np.abs(a0))
        pushed = (np.abs(a1) > 1e-10 * top) & (
            ((a1 > 0) & (a0 >= hi - tol)) | ((a1 < 0) & (a0 <= lo + tol))
        )
        new = pushed & ~held
        if not new.any():
            break
        held |= new
        G = A[held] @ N
        hp = h - np.linalg.pinv(G, rcond=1e-10) @ (G @ h)
    a1 = A @ hp
    top = np.abs(a1).max()
    c = 1.0
    for i in np.flatnonzero(np.abs(a1) > 1e-10 * top):
        c = min(c, ((hi[i] if a1[i] > 0 else lo[i]) - a0[i]) / a1[i])
    return hp, max(0.0, c)


def test_the_gradient_term_leaves_the_held_rows_and_keeps_the_rest():
    """Rows at a bound that the gradient term would push out are taken out of its
    directions (not the whole term shortened to nothing), with parallel rows and rows
    a level above has used up, against the numpy textbook form."""
    rng = np.random.default_rng(12)
    moving = 0
    for _ in range(300):
        p = int(rng.integers(2, 8))
        N = np.eye(p)
        if rng.random() < 0.5:
            Qn = np.linalg.qr(rng.normal(size=(p, p)))[0][:, : int(rng.integers(1, p + 1))]
            N = Qn @ Qn.T
        A = bound_rows(rng, p, 2)
        R = A.shape[0]
        u = rng.normal(size=p) * 0.3
        a0 = A @ u
        lo, hi = a0 - rng.uniform(0.05, 1, R), a0 + rng.uniform(0.05, 1, R)
        at, upper = rng.random(R) < 0.3, rng.random(R) < 0.5  # some rows sit at a bound
        hi[at & upper] = a0[at & upper]
        lo[at & ~upper] = a0[at & ~upper]
        h = N @ rng.normal(size=p)
        hp, c = inside.gradient_term(A, lo, hi, u, N, h)
        hp_ref, c_ref = _textbook_gradient_term(A, lo, hi, u, N, h)
        np.testing.assert_allclose(hp, hp_ref, atol=1e-10)
        np.testing.assert_allclose(c * hp, c_ref * hp_ref, atol=1e-10)  # c: only where hp ≠ 0
        a = A @ (u + c * hp)
        assert np.all(a <= hi + 1e-9) and np.all(a >= lo - 1e-9)
        moving += c * np.linalg.norm(hp) > 1e-3
    assert moving > 100  # most terms still move something
