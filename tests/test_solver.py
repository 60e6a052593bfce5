"""Stack-of-tasks solver: priority, SR-inverse, joint limits, gradient projection, caps."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import wmra
from wmra.objectives import ManipulabilityObjective
from wmra.solver import (
    Level,
    SRDamping,
    Stack,
    damped_inverse,
    pinv,
    solve,
    sr_damping,
    sr_inverse,
    weighted_least_norm,
)
from wmra.tasks import (
    EndEffectorTask,
    PlatformTask,
    SphericalTask,
    Task,
)
from wmra.weightings import JointLimitAvoidance

DT = 0.05


class FixedTask(Task):
    """A task with a given Jacobian and error (for solver tests)."""

    def __init__(self, J, e, gain=1.0):
        self.J = np.asarray(J, dtype=float)
        self.e = np.asarray(e, dtype=float)
        self.units = ("u",) * self.J.shape[0]
        super().__init__(gain=gain, name=f"fixed{self.J.shape[0]}")

    @property
    def dim(self):
        return self.J.shape[0]

    def compute_error(self, kin):
        return self.e

    def compute_jacobian(self, kin):
        return self.J


NO_CAPS = dict(max_joint_speed=None, max_wheel_speed=None)


# -- inverses --------------------------------------------------------------------------
def test_sr_damping_eq_4_9():
    assert sr_damping(0.02, k0=0.5, w0=0.1) == pytest.approx(0.5 * 0.8**2)
    assert sr_damping(0.1, k0=0.5, w0=0.1) == 0.0
    assert sr_damping(0.0, k0=0.5, w0=0.1) == 0.5


def test_sr_inverse_formula():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 5)) * np.array([1, 1, 1e-3])[:, None]
    Jstar, k, w = sr_inverse(J, k0=0.2, w0=10.0)
    assert k > 0 and w == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)))
    np.testing.assert_allclose(Jstar, J.T @ np.linalg.inv(J @ J.T + k * np.eye(3)), atol=1e-12)
    np.testing.assert_allclose(damped_inverse(J, 0.0), pinv(J), atol=1e-9)


def test_weighted_least_norm_minimises_weighted_norm():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(2, 5))
    r = rng.normal(size=2)
    Wq = rng.uniform(0.5, 20.0, size=5)
    q = weighted_least_norm(J, r, Wq)
    np.testing.assert_allclose(J @ q, r, atol=1e-12)
    # KKT of min qᵀWq s.t. Jq = r: q = W⁻¹Jᵀ(J W⁻¹ Jᵀ)⁻¹ r (Eq. 4.20)
    Winv = np.diag(1 / Wq)
    np.testing.assert_allclose(q, Winv @ J.T @ np.linalg.solve(J @ Winv @ J.T, r), atol=1e-12)


# -- strict priority ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def kin_pmm():
    robot = wmra.load_robot("pmm")
    return robot, robot.forward(robot.state())


def test_both_levels_met_when_feasible(kin_pmm):
    robot, kin = kin_pmm
    rng = np.random.default_rng(2)
    J1, J2 = rng.normal(size=(2, 5)), rng.normal(size=(2, 5))
    t1, t2 = FixedTask(J1, rng.normal(size=2)), FixedTask(J2, rng.normal(size=2))
    qdot, report = solve(robot, kin, Stack([t1, t2], **NO_CAPS))
    np.testing.assert_allclose(J1 @ qdot, t1.e, atol=1e-10)
    np.testing.assert_allclose(J2 @ qdot, t2.e, atol=1e-10)
    assert report.gave_way is None and report.gave_way_by == 0.0


def test_infeasible_lower_level_is_least_squares_in_null_space(kin_pmm):
    robot, kin = kin_pmm
    rng = np.random.default_rng(3)
    for _ in range(20):
        J1 = rng.normal(size=(3, 5))
        J2 = rng.normal(size=(3, 5))  # 3 + 3 > 5: infeasible together
        r1, r2 = rng.normal(size=3), rng.normal(size=3)
        t1, t2 = FixedTask(J1, r1), FixedTask(J2, r2)
        qdot, report = solve(robot, kin, Stack([t1, t2], **NO_CAPS))
        np.testing.assert_allclose(J1 @ qdot, r1, atol=1e-10)
        # brute force: min ‖J2 q − r2‖ s.t. J1 q = r1, over q = q1 + Z z (Z null basis)
        q1 = np.linalg.lstsq(J1, r1, rcond=None)[0]
        Z = np.linalg.svd(J1)[2][3:].T
        z = np.linalg.lstsq(J2 @ Z, r2 - J2 @ q1, rcond=None)[0]
        best = np.linalg.norm(J2 @ (q1 + Z @ z) - r2)
        assert np.linalg.norm(J2 @ qdot - r2) == pytest.approx(best, rel=1e-9, abs=1e-12)
        assert report.gave_way == 1
        assert report.gave_way_by == pytest.approx(best, rel=1e-9)


def test_three_levels_keep_strict_priority(kin_pmm):
    robot, kin = kin_pmm
    rng = np.random.default_rng(4)
    J = [rng.normal(size=(2, 5)), rng.normal(size=(2, 5)), rng.normal(size=(2, 5))]
    r = [rng.normal(size=2) for _ in J]
    qdot, report = solve(robot, kin, Stack([FixedTask(a, b) for a, b in zip(J, r)], **NO_CAPS))
    np.testing.assert_allclose(J[0] @ qdot, r[0], atol=1e-10)
    np.testing.assert_allclose(J[1] @ qdot, r[1], atol=1e-10)
    # level 3 has one DoF left: least squares along the joint null space of levels 1-2
    A = np.vstack(J[:2])
    Z = np.linalg.svd(A)[2][4:].T
    q12 = np.linalg.lstsq(A, np.concatenate(r[:2]), rcond=None)[0]
    z = np.linalg.lstsq(J[2] @ Z, r[2] - J[2] @ q12, rcond=None)[0]
    np.testing.assert_allclose(J[2] @ qdot, J[2] @ (q12 + Z @ z), atol=1e-9)
    assert [lv.met for lv in report.levels] == [True, True, False]


def test_terms_keep_first_k_terms(kin_pmm):
    robot, kin = kin_pmm
    rng = np.random.default_rng(5)
    t1, t2 = (
        FixedTask(rng.normal(size=(2, 5)), [1.0, 0.0]),
        FixedTask(rng.normal(size=(2, 5)), [0, 1.0]),
    )
    only_first, rep = solve(robot, kin, Stack([t1, t2], terms=1, **NO_CAPS))
    np.testing.assert_allclose(only_first, pinv(t1.J) @ t1.e, atol=1e-12)
    assert len(rep.levels) == 1
    with pytest.raises(wmra.InvalidValueError, match="terms"):
        Stack([t1, t2], terms=3)


# -- SR-inverse at the PMM's stretched-arm singularity -------------------------------------
def _stretch_run(damping):
    """Platform held (level 1); the end-effector pulled out beyond the arm's reach."""
    robot = wmra.load_robot("pmm")
    state = robot.state(np.deg2rad([0, 30, 30]), [0, 0, 0])
    hold = PlatformTask(gain=1 / DT)
    ee = EndEffectorTask(rows=("x", "y"), gain=1 / DT)
    stack = Stack([Level(hold), Level(ee, damping)], **NO_CAPS)
    p0 = robot.forward(state).T_world_ee.translation.copy()
    speeds = []
    for i in range(80):
        kin = robot.forward(state)
        hold.set_target(state.base[:2])
        ee.set_target(pin.SE3(np.eye(3), p0 + [0.01 * (i + 1), 0, 0]))
        qdot, report = solve(robot, kin, stack, dt=DT)
        speeds.append(np.abs(qdot[:3]).max())
        state = stack.integrate(robot, state, qdot, DT)
    return np.array(speeds), report


def test_sr_inverse_bounds_joint_speeds_at_the_singularity():
    sr, report = _stretch_run(SRDamping(k0=1.0, w0=0.2))
    plain, _ = _stretch_run(None)
    assert sr.max() < 1.5  # [rad/s]
    assert plain.max() > 20.0
    assert report.singular and report.levels[1].damping > 0.5
    assert report.levels[0].met  # the platform stays put


# -- joint-limit avoidance -------------------------------------------------------------
def _limit_run(jla: bool):
    base = wmra.load_robot("pmm")
    robot = base.with_joint_limits(np.deg2rad([-180, -180, 90]), np.deg2rad([180, 180, 180]))
    state = robot.state(np.deg2rad([0, 60, 100]), [0, 0, 0])
    ee = EndEffectorTask(rows=("x", "y"), gain=1 / DT)
    stack = Stack(
        [ee],
        weighting=JointLimitAvoidance() if jla else None,
        position_limits=False,
        **NO_CAPS,
    )
    p0 = robot.forward(state).T_world_ee.translation.copy()
    lowest, worst = np.inf, 0.0
    for i in range(100):
        ee.set_target(pin.SE3(np.eye(3), p0 + [-0.01 * (i + 1), 0.004 * (i + 1), 0]))
        qdot, report = solve(robot, robot.forward(state), stack, dt=DT)
        state = stack.integrate(robot, state, qdot, DT)
        lowest = min(lowest, state.arm[2])
        worst = max(worst, report.levels[0].error_norm)
    return np.rad2deg(lowest), worst


def test_joint_limit_avoidance_keeps_joints_inside():
    with_jla, err_jla = _limit_run(True)
    without, err_ln = _limit_run(False)
    assert without < 85.0  # least norm drives joint 3 below its 90 deg limit
    assert with_jla > 92.0  # JLA keeps it inside with margin
    assert err_jla < 0.011 and err_ln < 0.011  # both track the end-effector path


def test_position_limits_are_a_hard_bound():
    # the same run as above without JLA: the rate bound stops joint 3 exactly at 90 deg
    base = wmra.load_robot("pmm")
    robot = base.with_joint_limits(np.deg2rad([-180, -180, 90]), np.deg2rad([180, 180, 180]))
    state = robot.state(np.deg2rad([0, 60, 100]), [0, 0, 0])
    ee = EndEffectorTask(rows=("x", "y"), gain=1 / DT)
    stack = Stack([ee], **NO_CAPS)
    p0 = robot.forward(state).T_world_ee.translation.copy()
    lowest = np.inf
    for i in range(100):
        ee.set_target(pin.SE3(np.eye(3), p0 + [-0.01 * (i + 1), 0.004 * (i + 1), 0]))
        qdot, _ = solve(robot, robot.forward(state), stack, dt=DT)
        state = stack.integrate(robot, state, qdot, DT)
        lowest = min(lowest, state.arm[2])
    assert np.rad2deg(lowest) >= 90.0 - 1e-9
    assert np.rad2deg(lowest) < 90.5  # it did reach the limit: the bound was active


def test_caps_give_up_the_lower_level_first():
    robot = wmra.load_robot("pmm")
    state = robot.state(np.deg2rad([0, 60, 100]), [0, 0, np.deg2rad(-35)])
    kin = robot.forward(state)
    ee = EndEffectorTask(rows=("x", "y"), gain=1 / DT)
    ee.set_target(pin.SE3(np.eye(3), kin.T_world_ee.translation + [0.005, 0.0, 0.0]))
    plat = PlatformTask([1.0, 0.5], gain=1 / DT)  # far: asks for a fast platform
    stack = Stack([ee, plat], max_joint_speed=2.0, max_wheel_speed=5.0)
    qdot, report = solve(robot, kin, stack, dt=DT)
    left, right = robot.drive.wheel_rates(qdot[-2], qdot[-1])
    assert max(abs(left), abs(right)) <= 5.0 + 1e-9
    assert np.all(np.abs(qdot[:3]) <= 2.0 + 1e-9)
    # level 1 exact, level 2 shortened
    np.testing.assert_allclose(report.levels[0].achieved, report.levels[0].desired, atol=1e-9)
    assert report.scale == 1.0 and 0.0 < report.levels[1].scale < 1.0
    assert report.capped


def test_jla_weights_eq_4_23():
    robot = wmra.load_robot("pmm").with_joint_limits([-1.0, -2.0, -1.0], [1.0, 2.0, 3.0])
    state = robot.state([0.5, 0.0, 1.0])
    jla = JointLimitAvoidance()
    g = jla.gradient(robot, state)
    q, lo, hi = 0.5, -1.0, 1.0
    assert g[0] == pytest.approx(
        (hi - lo) ** 2 * (2 * q - hi - lo) / (4 * (hi - q) ** 2 * (q - lo) ** 2)
    )
    assert g[1] == 0.0 and g[2] == pytest.approx(0.0)  # at the middle of their ranges
    w_out = jla.weights(robot, state, np.array([1.0, 0, 0, 0, 0]))  # toward the limit
    w_in = jla.weights(robot, state, np.array([-1.0, 0, 0, 0, 0]))  # away from it
    assert w_out[0] == pytest.approx(1 + abs(g[0])) and w_in[0] == 1.0
    np.testing.assert_array_equal(w_out[3:], [1.0, 1.0])  # platform DoFs


# -- gradient projection -----------------------------------------------------------------
def test_gradient_projection_raises_manipulability_and_keeps_level_1():
    robot = wmra.load_robot("pmm")
    results = {}
    for use_gpm in (False, True):
        state = robot.state(np.deg2rad([0, 60, 100]), [0, 0, np.deg2rad(-35)])
        ee = EndEffectorTask(rows=("x", "y"), gain=1 / DT)
        objective = ManipulabilityObjective("arm", rows=("x", "y"), gain=10.0)
        stack = Stack([ee], objective=objective if use_gpm else None, **NO_CAPS)
        ln = Stack([ee], **NO_CAPS)
        p0 = robot.forward(state).T_world_ee.translation.copy()
        w = []
        for i in range(120):
            ee.set_target(pin.SE3(np.eye(3), p0 + [0.005 * (i + 1), 0.3 * np.sin(0.02 * i), 0]))
            kin = robot.forward(state)
            qdot, report = solve(robot, kin, stack, dt=DT)
            qdot_ln, _ = solve(robot, kin, ln, dt=DT)
            J1 = ee.compute_jacobian(kin)
            np.testing.assert_allclose(J1 @ qdot, J1 @ qdot_ln, atol=1e-9)
            w.append(wmra.manipulability(kin.J_world_ee[:2, :3]))
            state = stack.integrate(robot, state, qdot, DT)
        results[use_gpm] = np.mean(w)
    # measured: mean w 0.869 (least norm) -> 0.943 (gradient projection, k = 10)
    assert results[True] > results[False] + 0.05


# -- caps and robustness -------------------------------------------------------------------
def test_caps_scale_uniformly(kin_pmm):
    robot, kin = kin_pmm
    t = FixedTask(np.eye(5)[:3], [10.0, -4.0, 1.0])
    qdot, report = solve(robot, kin, Stack([t], max_joint_speed=2.0, max_wheel_speed=None))
    np.testing.assert_allclose(qdot[:3], np.array([10.0, -4.0, 1.0]) * 0.2)
    assert report.scale == pytest.approx(0.2)
    t2 = FixedTask(np.eye(5)[3:], [3.0, 1.0])  # Ṡ = 3 m/s, φ̇ = 1 rad/s
    qdot, report = solve(robot, kin, Stack([t2], max_joint_speed=None, max_wheel_speed=5.0))
    left, right = robot.drive.wheel_rates(qdot[3], qdot[4])
    assert max(abs(left), abs(right)) == pytest.approx(5.0)
    assert qdot[3] / qdot[4] == pytest.approx(3.0)


@st.composite
def random_stack(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    levels = []
    for _ in range(draw(st.integers(1, 3))):
        m = draw(st.integers(1, 4))
        J = rng.normal(size=(m, 5)) * draw(st.sampled_from([1.0, 1e-8, 1e3]))
        rank_deficiency = draw(st.sampled_from(["none", "zero_row", "repeat", "zero"]))
        if rank_deficiency == "zero_row":
            J[0] = 0.0
        elif rank_deficiency == "repeat" and m > 1:
            J[1] = J[0]
        elif rank_deficiency == "zero":
            J[:] = 0.0
        e = rng.normal(size=m) * draw(st.sampled_from([1.0, 1e3]))
        damping = draw(st.sampled_from([None, 0.01, SRDamping(0.1, 0.05)]))
        levels.append(Level(FixedTask(J, e), damping))
    caps = draw(st.sampled_from([None, 0.5, 3.0]))
    wheel = draw(st.sampled_from([None, 2.0]))
    return levels, caps, wheel


@settings(max_examples=150, deadline=None)
@given(random_stack())
def test_random_stacks_are_finite_and_capped(kin_pmm, drawn):
    robot, kin = kin_pmm
    levels, caps, wheel = drawn
    qdot, report = solve(robot, kin, Stack(levels, max_joint_speed=caps, max_wheel_speed=wheel))
    assert np.all(np.isfinite(qdot))
    if caps is not None:
        assert np.abs(qdot[:3]).max() <= caps * (1 + 1e-12)
    if wheel is not None:
        left, right = robot.drive.wheel_rates(qdot[3], qdot[4])
        assert max(abs(left), abs(right)) <= wheel * (1 + 1e-12)
    assert all(np.all(np.isfinite(lv.achieved)) for lv in report.levels)


# -- bad input -------------------------------------------------------------------------
def test_bad_targets_and_shapes(kin_pmm):
    robot, kin = kin_pmm
    with pytest.raises(wmra.InvalidValueError, match="finite"):
        EndEffectorTask(np.full((4, 4), np.nan))
    with pytest.raises(wmra.DimensionError, match=r"\(4, 4\)"):
        EndEffectorTask(np.eye(3))
    with pytest.raises(wmra.InvalidValueError, match="'x', 'y', 'z'"):
        EndEffectorTask(rows=("x", "roll"))
    with pytest.raises(wmra.InvalidValueError, match="finite"):
        PlatformTask([np.inf, 0.0])
    with pytest.raises(wmra.DimensionError, match=r"\(2,\)"):
        SphericalTask(("D", "alpha"), [1.0])
    with pytest.raises(wmra.InvalidValueError, match="'D', 'alpha', 'beta'"):
        SphericalTask(("D", "gamma"))
    with pytest.raises(wmra.InvalidValueError, match="'luh', 'log3'"):
        EndEffectorTask(orientation="quaternion")
    with pytest.raises(wmra.InvalidValueError, match="'arm', 'ee', 'stack'"):
        ManipulabilityObjective("whole")
    with pytest.raises(wmra.InvalidValueError, match="gain"):
        EndEffectorTask(gain=-1.0)
    task = EndEffectorTask(frame="no_such_frame")
    with pytest.raises(wmra.FrameError, match="unknown frame 'no_such_frame'"):
        solve(robot, kin, Stack([task]))
    with pytest.raises(wmra.DimensionError, match="feed-forward needs 2 values"):
        PlatformTask().feedforward = [1.0, 2.0, 3.0]


def test_spherical_target_cap_eq_5_17():
    from wmra.tasks import reach_limit

    d_max = reach_limit(l_max=1.8, l_a=0.4)
    assert d_max(0.0) == pytest.approx(2.2)
    assert d_max(np.pi / 2) == pytest.approx(np.sqrt(1.8**2 - 0.4**2))
    task = SphericalTask(("D", "alpha"), [5.0, np.pi / 2], d_max=d_max)
    assert task.target[0] == pytest.approx(np.sqrt(1.8**2 - 0.4**2))
    assert SphericalTask(("D",), [3.0], d_max=2.0).target[0] == 2.0


def test_reach_sphere_is_eq_5_17_in_three_dimensions():
    from wmra.tasks import reach_limit, reach_sphere
    from wmra.trajectories.dual import spherical_targets

    planar, sphere = reach_limit(1.8, 0.4), reach_sphere(1.8, (0.4, 0.0, 0.0))
    for alpha in np.linspace(-3.0, 3.0, 13):
        assert sphere(alpha, 0.0) == pytest.approx(planar(alpha), rel=1e-12)
    a = np.array([0.5, 0.3, 0.25])
    bound = reach_sphere(0.9, tuple(a))
    rng = np.random.default_rng(1)
    for alpha, beta in rng.uniform([-np.pi, -1.2], [np.pi, 1.2], (50, 2)):
        u = np.array([np.cos(beta) * np.cos(alpha), np.cos(beta) * np.sin(alpha), np.sin(beta)])
        d = bound(alpha, beta)
        assert d > 0 and np.linalg.norm(d * u - a) == pytest.approx(0.9, rel=1e-12)
    # the trajectory's targets take the cap at their own α and β
    E, P = np.array([[3.0, 0.0, 1.0]]), np.zeros((1, 3))
    D, alpha, beta = spherical_targets(E, P, 0.0, bound)[0]
    assert D == pytest.approx(bound(alpha, beta)) and beta > 0.3
    with pytest.raises(wmra.InvalidValueError):
        reach_sphere(0.5, (0.5, 0.3, 0.25))  # the shoulder outside its own reach


def test_spherical_guards_give_zero_rows_not_nan():
    robot = wmra.load_robot("wmra")
    kin = robot.forward(robot.state())
    # with a guard distance larger than the arm, every row is in its guarded region
    task = SphericalTask(("D", "alpha", "beta"), [1.0, 0.5, 0.2], eps=10.0)
    np.testing.assert_array_equal(task.compute_jacobian(kin), 0.0)
    np.testing.assert_array_equal(task.compute_error(kin), 0.0)
    qdot, report = solve(robot, kin, Stack([task]))
    assert np.all(np.isfinite(qdot)) and report.levels[0].rank == 0


def test_alpha_error_is_wrapped():
    robot = wmra.load_robot("wmra")
    kin = robot.forward(robot.state())
    task = SphericalTask(("alpha",), [0.0])
    alpha = task.values(kin)[0]
    task.set_target([alpha + 2 * np.pi - 0.1])
    assert task.compute_error(kin)[0] == pytest.approx(-0.1)


def test_platform_task_lookahead_follows_the_path():
    robot = wmra.load_robot("pmm")
    task = PlatformTask(lookahead=0.2)
    # waypoint 5 mm ahead on a path heading +x, the platform 1 cm to its right
    task.set_target([0.005, 0.0, 0.0])
    kin = robot.forward(robot.state(robot.home, [0.0, -0.01, 0.0]))
    along, ang = task.compute_error(kin)
    assert along == pytest.approx(0.005)
    assert ang == pytest.approx(np.arctan2(0.01, 0.2))  # steer back toward the path
    # the plain bearing to the same waypoint is 63° — the ill-conditioning lookahead avoids
    plain = PlatformTask([0.005, 0.0, 0.0]).compute_error(kin)[1]
    assert np.degrees(plain) == pytest.approx(63.4, abs=0.1)
    with pytest.raises(wmra.InvalidValueError, match="lookahead must be > 0"):
        PlatformTask(lookahead=0.0)


def _svd_prioritised(Js, rdots, dampings, isw):
    """The recursion by the SVD alone, in numpy (the textbook route)."""
    dim = isw.size
    u, N, info = np.zeros(dim), np.eye(dim), []
    for J, r, (k0, w0, const) in zip(Js, rdots, dampings, strict=True):
        Jw = J * isw
        Jh = Jw @ N
        U, s, Vt = np.linalg.svd(Jh, full_matrices=False)
        w = float(np.prod(s)) if J.shape[0] <= dim else 0.0
        k = const if const is not None else (k0 * (1 - w / w0) ** 2 if w < w0 else 0.0)
        rank = int(np.sum(s > 1e-10 * max(s[0], 1.0)))
        inv = s / (s * s + k) if k > 0 else np.r_[1.0 / s[:rank], np.zeros(s.size - rank)]
        u = u + (Vt.T * inv) @ U.T @ (r - Jw @ u)
        N = N - Vt[:rank].T @ Vt[:rank]
        info.append((k, w, rank))
    return u, N, info


def test_core_solve_by_cholesky_equals_the_svd_route():
    """The core's level solve (Cholesky where its factor proves the level well-conditioned,
    else the SVD) matches the SVD route, and near-singular levels get the same rank."""
    from wmra.solver import core
    from wmra.solver.solve import damping_kinds

    rng = np.random.default_rng(8)
    for trial in range(40):
        dim = int(rng.integers(5, 12))
        sizes = [int(rng.integers(1, 4)), int(rng.integers(1, 4))]
        Js = [rng.normal(size=(m, dim)) for m in sizes]
        if trial % 4 == 0:  # a rank-deficient second level: falls back to the SVD
            Js[1][-1] = Js[1][0] * (1 + 1e-13)
        if trial % 4 == 1:  # nearly singular first level, damped
            Js[0][-1] = Js[0][0] + 1e-7 * rng.normal(size=dim)
        rdots = [rng.normal(size=m) for m in sizes]
        levels = (
            Level(FixedTask(Js[0], rdots[0]), SRDamping(0.1, 0.5)),
            Level(FixedTask(Js[1], rdots[1]), 0.01),
        )
        isw = rng.uniform(0.5, 2.0, size=dim)
        starts = np.array([0, sizes[0], sum(sizes)], dtype=np.int64)
        u, N = np.empty(dim), np.empty((dim, dim))
        info, partial = np.zeros((2, 3)), np.zeros((3, dim))
        kinds, a, b = damping_kinds(levels)
        core.prioritised(np.vstack(Js), np.concatenate(rdots), starts, kinds, a, b, isw,
                         partial, info, u, N)  # fmt: skip
        ref = _svd_prioritised(Js, rdots, [(0.1, 0.5, None), (0, 0, 0.01)], isw)
        np.testing.assert_allclose(u, ref[0], atol=1e-9, rtol=1e-9)
        np.testing.assert_allclose(N, ref[1], atol=1e-9)
        np.testing.assert_allclose(partial[1], u, rtol=0, atol=0)
        for (k, wf, rank), (k_ref, w_ref, rank_ref) in zip(info, ref[2], strict=True):
            assert rank == rank_ref and k == pytest.approx(k_ref, abs=1e-12)
            assert wf == pytest.approx(w_ref, rel=1e-9, abs=1e-12)  # round-off when singular
