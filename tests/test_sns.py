"""Saturation in the null space (``Stack(bounds="sns")``, wmra.solver.sns) against a linear
programme solved by HiGHS (scipy.optimize.linprog): each level's task scale is the largest
any velocity inside the bounds can give it, the bounds hold, a level that fits is met
exactly, and a joint at its limit no longer freezes the robot.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog, nnls

from wmra.limits import JointPositionLimit, JointSpeedLimit, WheelSpeedLimit
from wmra.solver import Level, SRDamping, Stack, sns, solve
from wmra.solver.fast import FastSolver
from wmra.tasks import EndEffectorTask

DT = 0.05
PROBLEMS = 1200


def random_problem(rng):
    """J (1-3 levels, some rank-deficient), ṙ, level starts, and bounds lo ≤ A u ≤ hi
    containing 0: a box on every variable (10 % of the sides exactly 0, as a joint at its
    limit) and up to two general rows (as the wheels).
    """
    d = int(rng.integers(2, 10))
    ms = [int(rng.integers(1, d + 1)) for _ in range(int(rng.integers(1, 4)))]
    blocks = []
    for m in ms:
        if m > 1 and rng.random() < 0.25:
            r = int(rng.integers(1, m))
            blocks.append(rng.normal(size=(m, r)) @ rng.normal(size=(r, d)))
        else:
            blocks.append(rng.normal(size=(m, d)))
    J = np.vstack(blocks)
    rdot = rng.normal(size=J.shape[0]) * rng.choice([0.3, 1.0, 3.0])
    starts = np.concatenate([[0], np.cumsum(ms)]).astype(np.int64)
    A = np.vstack([np.eye(d), rng.normal(size=(int(rng.integers(0, 3)), d))])
    R = A.shape[0]
    lo = -rng.uniform(0.0, 1.5, R) * (rng.random(R) > 0.1)
    hi = rng.uniform(0.0, 1.5, R) * (rng.random(R) > 0.1)
    return J, rdot, starts, A, lo, hi


def run_sns(J, rdot, starts, A, lo, hi, row_from=None, in_place=False, give_way=None):
    """sns_levels without damping; ``give_way`` (prev_u, inertia) of level 1's give-way
    (default: none)."""
    d, K, R = J.shape[1], starts.size - 1, A.shape[0]
    prev_u, inertia = (np.zeros(d), np.zeros(d)) if give_way is None else give_way
    row_from = np.zeros(R, dtype=np.int64) if row_from is None else row_from
    u, N = np.empty(d), np.empty((d, d))
    partial, info = np.zeros((K + 1, d)), np.zeros((K, 3))
    scales, side = np.zeros(K), np.zeros((K, R), dtype=np.int64)
    none = np.zeros(K, dtype=np.int64)  # no damping: the level's step is the pseudo-inverse's
    soft = np.zeros(R, dtype=np.bool_)
    status, _ = sns.sns_levels(J, rdot, starts, none, np.zeros(K), np.zeros(K), np.ones(d), A,
                               lo if in_place else lo.copy(), hi if in_place else hi.copy(),
                               soft, partial, info, scales, side, u, N, row_from, prev_u,
                               inertia)  # fmt: skip
    ok = status == sns.MET
    return ok, u, partial, scales


def lp_scale(J_keep, J_task, t, A, lo, hi):
    """max s: J_keep x = 0, J_task x = s t, lo ≤ A x ≤ hi, 0 ≤ s ≤ 1 (HiGHS)."""
    d = J_task.shape[1]
    mk, mt, R = J_keep.shape[0], J_task.shape[0], A.shape[0]
    c = np.zeros(d + 1)
    c[-1] = -1.0
    A_eq = np.vstack([np.hstack([J_keep, np.zeros((mk, 1))]), np.hstack([J_task, -t[:, None]])])
    zero = np.zeros((R, 1))
    A_ub = np.vstack([np.hstack([A, zero]), np.hstack([-A, zero])])
    res = linprog(c, A_ub=A_ub, b_ub=np.concatenate([hi, -lo]), A_eq=A_eq,
                  b_eq=np.zeros(mk + mt), bounds=[(None, None)] * d + [(0, 1)],
                  method="highs")  # fmt: skip
    assert res.status == 0, res.message
    return res.x[-1]


def test_level_scales_are_the_linear_programmes_optimum():
    rng = np.random.default_rng(2016)
    worst = {"bound": 0.0, "scale1": 0.0, "scale2": 0.0, "met": 0.0}
    full, level2 = 0, 0
    for _ in range(PROBLEMS):
        J, rdot, starts, A, lo, hi = random_problem(rng)
        ok, u, partial, scales = run_sns(J, rdot, starts, A, lo, hi)
        assert ok
        a = A @ u
        worst["bound"] = max(worst["bound"], float(np.max(a - hi)), float(np.max(lo - a)))
        J1, r1 = J[: starts[1]], rdot[: starts[1]]
        t1 = J1 @ (np.linalg.pinv(J1, rcond=1e-10) @ r1)  # what level 1 asks for
        s1 = lp_scale(np.zeros((0, J.shape[1])), J1, t1, A, lo, hi)
        worst["scale1"] = max(worst["scale1"], abs(scales[0] - s1))
        if s1 == 1.0:  # it fits: level 1 is met exactly
            full += 1
            worst["met"] = max(worst["met"], float(np.abs(J1 @ partial[0] - t1).max()))
        if starts.size > 2:  # level 2 from level 1's solution, keeping level 1
            u1, J2 = partial[0], J[starts[1] : starts[2]]
            N1 = np.eye(J.shape[1]) - np.linalg.pinv(J1, rcond=1e-10) @ J1
            if np.linalg.matrix_rank(J2 @ N1, tol=1e-8) == 0:
                continue
            du2 = np.linalg.pinv(J2 @ N1, rcond=1e-10) @ (rdot[starts[1] : starts[2]] - J2 @ u1)
            s2 = lp_scale(J1, J2, J2 @ du2, A, lo - A @ u1, hi - A @ u1)
            worst["scale2"] = max(worst["scale2"], abs(scales[1] - s2))
            level2 += 1
    assert worst["bound"] <= 1e-9, worst
    assert worst["scale1"] <= 1e-6, worst
    assert worst["scale2"] <= 1e-6, worst
    assert worst["met"] <= 1e-9, worst
    # the set exercises both outcomes and the lower levels
    assert 0.2 * PROBLEMS < full < 0.9 * PROBLEMS and level2 > 0.3 * PROBLEMS


def test_the_scale_needs_the_saturation():
    """A box that cuts one joint: uniform scaling would stop at 0.5; saturating that joint
    and re-solving on the other meets the task."""
    J = np.array([[1.0, 1.0]])
    rdot = np.array([2.0])
    A, lo, hi = np.eye(2), np.array([-0.5, -5.0]), np.array([0.5, 5.0])
    ok, u, _, scales = run_sns(J, rdot, np.array([0, 1]), A, lo, hi)
    assert ok and scales[0] == 1.0
    np.testing.assert_allclose(u, [0.5, 1.5], atol=1e-12)
    # the other joint capped too: the largest share is (0.5 + 1.0) / 2
    ok, u, _, scales = run_sns(J, rdot, np.array([0, 1]), A, lo, np.array([0.5, 1.0]))
    np.testing.assert_allclose(scales[0], 0.75, atol=1e-12)
    np.testing.assert_allclose(u, [0.5, 1.0], atol=1e-12)


def test_a_saturated_joint_may_leave_the_set_again():
    """Rows that join early can block the optimum; the multipliers let them go."""
    rng = np.random.default_rng(7)
    released = 0
    for _ in range(300):
        J, rdot, starts, A, lo, hi = random_problem(rng)
        J1 = J[: starts[1]]
        t1 = J1 @ (np.linalg.pinv(J1, rcond=1e-10) @ rdot[: starts[1]])
        p = J.shape[1]
        T = np.linalg.svd(J1)[2][: np.linalg.matrix_rank(J1, tol=1e-10)]
        tau = T @ (np.linalg.pinv(J1, rcond=1e-10) @ rdot[: starts[1]])
        side, y = np.zeros(A.shape[0], dtype=np.int64), np.zeros(p)
        s, pivots, optimal = sns.scale_level(T, tau, A, lo, hi, side, y)
        assert optimal
        assert abs(s - lp_scale(np.zeros((0, p)), J1, t1, A, lo, hi)) <= 1e-6
        released += pivots > np.count_nonzero(side) + 1
    assert released > 0  # some problems needed a release to reach their optimum


def test_the_nearest_point_inside_bounds_that_exclude_zero():
    """Where 0 breaks a bound (an acceleration bound around a moving joint) the solve
    starts from the nearest point inside: x = −Σ μ_i n_i with μ ≥ 0 over the rows it
    touches (the projection's optimality condition, checked by NNLS)."""
    rng = np.random.default_rng(3)
    outside = 0
    for _ in range(200):
        d = int(rng.integers(2, 6))
        A = np.vstack([np.eye(d), rng.normal(size=(int(rng.integers(1, 3)), d))])
        c = rng.normal(size=d)  # a point the bounds are built around, away from 0
        half = rng.uniform(0.1, 1.0, A.shape[0])
        lo, hi = A @ c - half, A @ c + half
        x = np.empty(d)
        assert sns.nearest_feasible(A, lo, hi, x)
        if np.all((lo <= 0.0) & (hi >= 0.0)):  # 0 inside after all
            assert not x.any()
            continue
        outside += 1
        a = A @ x
        assert np.all(a <= hi + 1e-9) and np.all(a >= lo - 1e-9)
        at_hi, at_lo = np.abs(a - hi) <= 1e-7, np.abs(a - lo) <= 1e-7
        normals = np.vstack([A[at_hi], -A[at_lo]]).T  # outward normals of the touched rows
        assert normals.shape[1] > 0  # 0 is outside: the nearest point is on the boundary
        mu, residual = nnls(np.ascontiguousarray(normals), -x)
        assert residual <= 1e-6 * (1 + np.linalg.norm(x)), (x, mu)
    assert outside > 150
    crossed = np.array([1.0]), np.array([-1.0])
    assert not sns.nearest_feasible(np.eye(1), *crossed, np.empty(1))


def test_the_nearest_point_of_a_box_needs_no_iterations():
    """Rows of one variable (a joint's speed, position and acceleration rows, of either
    sign and scale, several on one joint) clamp 0 into their intersection. When that
    point meets the other rows too it is the nearest point, with no Dykstra sweeps: the
    projection's optimality condition holds (NNLS, as above), and it is the point the
    iterations find."""
    rng = np.random.default_rng(5)
    taken = 0
    for _ in range(300):
        d = int(rng.integers(2, 7))
        box = np.diag(rng.choice([-1.0, 1.0], d) * rng.uniform(0.2, 3.0, d))
        twice = np.diag(rng.uniform(0.5, 2.0, d))[rng.random(d) < 0.4]  # a second row
        A = np.vstack([box, twice, 0.1 * rng.normal(size=(int(rng.integers(0, 3)), d))])
        c = rng.normal(size=d) * 1.5
        half = rng.uniform(0.05, 1.0, A.shape[0])
        half[d + len(twice) :] *= 8.0  # the other rows mostly leave the box's point alone
        lo, hi = A @ c - half, A @ c + half
        if np.all((lo <= 0.0) & (hi >= 0.0)):
            continue
        x = np.empty(d)
        if not sns.feasible._clamp_to_box(A, lo, hi, x):
            continue
        taken += 1
        a = A @ x
        assert np.all(a <= hi + 1e-12) and np.all(a >= lo - 1e-12)
        at_hi, at_lo = np.abs(a - hi) <= 1e-12, np.abs(a - lo) <= 1e-12
        normals = np.vstack([A[at_hi], -A[at_lo]]).T
        mu, residual = nnls(np.ascontiguousarray(normals), -x)
        assert residual <= 1e-12 * (1 + np.linalg.norm(x)), (A, lo, hi, x)
        y = np.zeros(d)  # the general path from the same bounds
        sns.feasible._dykstra(A, lo, hi, y)
        assert sns.feasible._polish(A, lo, hi, y)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
        z = np.empty(d)
        assert sns.nearest_feasible(A, lo, hi, z)
        np.testing.assert_array_equal(z, x)
    assert taken > 150


def _pushing_task(robot, joint):
    """State with ``joint`` exactly at its upper limit and a tool motion whose least-norm
    solution drives that joint further up."""
    home = robot.state()
    arm = home.arm.copy()
    arm[joint] = robot.upper[joint]
    state = robot.state(arm, home.base)
    kin = robot.forward(state)
    J = kin.J_world_ee[:3]
    d = np.linalg.pinv(J)[joint]
    d /= np.linalg.norm(d)
    T = kin.T_world_ee.copy()
    T.translation = T.translation + 0.005 * d
    return state, kin, EndEffectorTask(T, rows=("x", "y", "z"), gain=1 / DT), 0.005 * d / DT


@pytest.mark.parametrize(("name", "joint"), [("wmra", 1), ("tiago", 0), ("tiago", 3)])
def test_a_joint_at_its_limit_does_not_freeze_the_robot(robots, name, joint):
    robot = robots[name]
    state, kin, task, v = _pushing_task(robot, joint)
    limits = [JointSpeedLimit(), JointPositionLimit(), WheelSpeedLimit()]  # no accelerations
    for bounds, fast in (("seed", False), ("sns", False), ("sns", True)):
        stack = Stack([Level(task, SRDamping())], limits=limits, bounds=bounds)
        if fast:
            solver = FastSolver(robot, stack)
            qdot, report = solver.step(state, DT), solver.report(DT)
        else:
            qdot, report = solve(robot, kin, stack, dt=DT)
        achieved = kin.J_world_ee[:3] @ qdot
        if bounds == "seed":  # the dissertation's policy scales level 1 to a halt
            assert report.scale == 0.0 and np.abs(qdot).max() == 0.0
            continue
        assert report.levels[0].scale == 1.0 and report.levels[0].met
        np.testing.assert_allclose(achieved, v, atol=1e-9 * np.linalg.norm(v))
        assert qdot[joint] <= 1e-12  # the joint holds at its limit
        assert f"{robot.arm_joints[joint]} position (upper)" in report.levels[0].saturated


def test_both_paths_agree_and_report_the_saturated_rows(robots):
    """Plumbing (both paths call sns_levels): the same velocity, scales and labels."""
    robot = robots["tiago"]
    rng = np.random.default_rng(11)
    limits = [JointSpeedLimit(0.3), JointPositionLimit(), WheelSpeedLimit(3.0)]
    seen = 0
    for _ in range(20):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        T = kin.T_world_ee.copy()
        T.translation = T.translation + rng.normal(scale=0.03, size=3)
        task = EndEffectorTask(T, gain=1 / DT)
        stack = Stack([Level(task, SRDamping())], limits=limits, bounds="sns")
        qdot, report = solve(robot, kin, stack, dt=DT)
        solver = FastSolver(robot, stack)
        np.testing.assert_allclose(solver.step(state, DT), qdot, atol=1e-9)
        fast = solver.report(DT)
        assert fast.levels[0].saturated == report.levels[0].saturated
        assert abs(fast.levels[0].scale - report.levels[0].scale) <= 1e-9
        caps = np.abs(qdot[: robot.n]) <= 0.3 + 1e-9
        wheels = np.abs(np.array(robot.drive.wheel_rates(*qdot[robot.n :]))) <= 3.0 + 1e-9
        assert caps.all() and wheels.all()
        seen += bool(report.levels[0].saturated)
    assert seen >= 10


@pytest.mark.parametrize(
    ("name", "variant", "scaled_steps"),
    [("wmra-spherical", "ee-first-all", 0), ("pmm-track", "mm", 0),
     ("tiago-track", "predefined", 200)],
)  # fmt: skip
def test_no_needless_scaling_over_whole_runs(monkeypatch, name, variant, scaled_steps):
    """At every step of a run (general path, SNS with acceleration bounds), level 1's scale
    is the linear programme's: 1 whenever HiGHS can reach 1, else the same to 1e-6 (the
    issue's "no needless scaling"; tiago-track's predefined variant, whose track
    progress and tool cannot both be met, scales level 1 at most of its steps).

    The programme, in the solver's variables u: max s with J₁ u = J₁ u₀ + s J₁ du₁ and
    lo ≤ A u ≤ hi, where u₀ is level 1's start (0, or the bounds' point nearest 0) and
    du₁ the level's unbounded (damped) step from there.
    """
    import importlib

    from wmra.scenarios import run
    from wmra.solver import core

    solve_module = importlib.import_module("wmra.solver.solve")  # the module, not solve()
    steps = []
    original = solve_module._sns

    def recording(J, rdot, starts, damping, isw, bounds, give_way):
        first = bounds[4] == 0  # level 1's rows (a lower level's own limits do not bind it)
        A, lo, hi, soft = (b[first].copy() for b in bounds[:4])
        out = original(J, rdot, starts, damping, isw, bounds, give_way)
        steps.append((J.copy(), rdot.copy(), starts.copy(), damping, isw.copy(), A, lo, hi,
                      soft, out[4][0], out[6]))  # fmt: skip
        return out

    monkeypatch.setattr(solve_module, "_sns", recording)
    run(name, variant, bounds="sns", solver="reference")
    checked = scaled = 0
    for J, rdot, starts, (kinds, a, b), isw, A, lo, hi, soft, scale, relax in steps:
        if relax != 1.0:  # widened bounds: another programme
            continue
        dim, m = isw.size, starts[1]
        u0 = np.empty(dim)
        sns.feasible_start(A, lo.copy(), hi.copy(), soft, u0)
        J1 = J[:m] * isw
        du, P, V = np.empty(dim), np.empty((dim, dim)), np.empty((m, dim))
        core.level_solve(np.ascontiguousarray(J1), m, dim, kinds[0], a[0], b[0],
                         rdot[:m] - J1 @ u0, du, P, V)  # fmt: skip
        t = J1 @ du
        if np.linalg.norm(t) < 1e-12:
            continue
        c = np.zeros(dim + 1)
        c[-1] = -1.0
        up, down = np.isfinite(hi), np.isfinite(lo)  # one-sided rows (the floor's)
        A_ub = np.vstack([np.hstack([A[up], np.zeros((up.sum(), 1))]),
                          np.hstack([-A[down], np.zeros((down.sum(), 1))])])  # fmt: skip
        for slack in (0.0, 1e-9):  # HiGHS' presolve can call u0 on a bound's corner
            res = linprog(  # infeasible; 1e-9 of slack on the rows is far below the 1e-6
                c,
                A_ub=A_ub,
                b_ub=np.concatenate([hi[up], -lo[down]]) + slack,
                A_eq=np.hstack([J1, -t[:, None]]),
                b_eq=J1 @ u0,
                bounds=[(None, None)] * dim + [(0, 1)],
                method="highs",
            )  # fmt: skip
            if res.status == 0:
                break
        assert res.status == 0, res.message
        s_opt = res.x[-1]
        if s_opt >= 1.0 - 1e-9:
            assert scale == pytest.approx(1.0, abs=1e-9)
        else:
            assert abs(scale - s_opt) <= 1e-6, (scale, s_opt)
            scaled += 1
        checked += 1
    assert checked > 0.9 * len(steps) > 0
    # measured: 0 of 1210, 0 of 1510 and 237 of 810 steps had level 1 scaled (808 before
    # the scaled level gave way in task space: it now falls behind less, so is scaled less)
    assert scaled >= scaled_steps


@pytest.mark.parametrize("solver", ["auto", "reference"])
def test_an_ill_conditioned_level_cannot_leave_the_bounds(solver):
    """From this start (bench.robustness, wmra spherical, random #15) level 2 saturates
    nine rows at once near a singular D/α; its least-norm step then had a 1e8 m/s part
    along the rows' weakest direction, outside the null space of level 1 by round-off,
    that the projected rows did not see. The step is now kept in that null space and
    checked against the bounds' own rows."""
    from wmra.scenarios import run

    arm = (-0.5397428737790194, 50.43925180446387, -6.638910491460769, -45.96909887828079,
           26.368578493225268, 33.63596024490837, 50.814279751716406)  # fmt: skip
    r = run("wmra-spherical", "ee-first-all", arm_deg=arm, bounds="sns", accelerations=False,
            solver=solver)  # fmt: skip
    robot, a = r.setup.robot, r.log.arrays
    assert np.abs(a["wheel_speed"]).max() <= robot.drive.max_wheel_speed + 1e-9
    assert np.abs(a["qdot"][:, robot.n :]).max() < 5.0  # m/s, rad/s


def test_level_one_gives_way_keeping_a_variable_near_its_previous_rate():
    """With inertia μ on variable i, level 1's give-way (its task out of reach) is the
    minimiser of ½‖J u − ṙ‖² + ½ε‖u‖² + ½μ (u_i − p_i)² within the bounds (KKT, the
    multipliers by NNLS; ε = 1e-6 without damping, u from 0 since 0 is inside): u_i moves
    toward p_i, and a level that fits, or μ = 0, is as without it."""
    rng = np.random.default_rng(21)
    engaged = 0
    for _ in range(200):
        m, d = int(rng.integers(1, 4)), int(rng.integers(3, 7))
        J = rng.normal(size=(m, d))
        rdot = rng.normal(size=m) * rng.choice([0.3, 5.0])
        A = np.eye(d)
        lo, hi = -rng.uniform(0.05, 1.0, d), rng.uniform(0.05, 1.0, d)
        starts = np.array([0, m])
        i = int(rng.integers(0, d))
        p = np.zeros(d)
        p[i] = rng.uniform(lo[i], hi[i])
        mu = np.zeros(d)
        mu[i] = float(rng.choice([0.5, 8.0, 50.0]))
        ok0, u0, _, s0 = run_sns(J, rdot, starts, A, lo, hi)
        ok, u, _, s = run_sns(J, rdot, starts, A, lo, hi, give_way=(p, mu))
        _, u_off, _, _ = run_sns(J, rdot, starts, A, lo, hi, give_way=(p, np.zeros(d)))
        assert ok and ok0 and s[0] == s0[0]  # the scale is the programme's either way
        np.testing.assert_array_equal(u_off, u0)
        assert np.all(u <= hi + 1e-9) and np.all(u >= lo - 1e-9)
        if s0[0] >= 1.0 - 1e-9:  # the level fits: no give-way
            np.testing.assert_array_equal(u, u0)
            continue
        engaged += 1
        grad = J.T @ (J @ u - rdot) + 1e-6 * u
        grad[i] += mu[i] * (u[i] - p[i])
        up, down = u >= hi - 1e-7, u <= lo + 1e-7
        normals = np.vstack([A[up], -A[down]]).T
        scale = 1 + np.linalg.norm(J.T @ rdot)
        if normals.shape[1] == 0:
            assert np.linalg.norm(grad) <= 1e-7 * scale
        else:
            assert nnls(np.ascontiguousarray(normals), -grad)[1] <= 1e-6 * scale
        assert abs(u[i] - p[i]) <= abs(u0[i] - p[i]) + 1e-9
    assert engaged >= 60
