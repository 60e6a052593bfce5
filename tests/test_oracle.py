"""Both solver paths (solve and FastSolver) against the textbook oracle in tests/oracle.py,
and the tasks' closed-form rows (and their Jacobians, the library's and the oracle's, by
finite differences) against it. tests/test_fast.py checks the rest of the fast path's
output (its result, report, log values and run loop) against the same oracle.
"""

from __future__ import annotations

import inspect
import math
import warnings

import numpy as np
import oracle
import pinocchio as pin
import pytest

from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver, UnsupportedStackError
from wmra.tasks import EndEffectorTask, PlatformTask, SphericalTask, TrackProgressTask
from wmra.trajectories import Arc, Line, SegmentTrack, SineTrack

with warnings.catch_warnings():  # the old names warn while they still work
    warnings.simplefilter("ignore", DeprecationWarning)
    try:
        from wmra.objectives import ManipulabilityObjective
    except ImportError:
        from wmra.tasks import ManipulabilityObjective
    try:
        from wmra.weightings import JointLimitAvoidance
    except ImportError:
        from wmra.tasks import JointLimitAvoidance
    try:
        from wmra.bases import TrackConstraint
    except ImportError:
        from wmra.tasks import TrackConstraint

DT = 0.05
RTOL, ATOL = 1e-9, 1e-12  # velocity: |Δq̇|∞ ≤ RTOL ‖q̇‖ + ATOL
ROWS6 = ("x", "y", "z", "wx", "wy", "wz")
ROBOTS = ["pmm", "wmra", "tiago"]
WEIGHTING = "weighting" if "weighting" in inspect.signature(Stack).parameters else "joint_limits"


def make_stack(levels, jla=False, **kw):
    if jla:
        kw[WEIGHTING] = JointLimitAvoidance()
    return Stack(levels, **kw)


def assert_velocity(qdot, ref, path, label):
    err = float(np.abs(qdot - ref).max())
    assert err <= RTOL * np.linalg.norm(ref) + ATOL, f"{path} {label}: |Δq̇| = {err:.3g}"


def compare(robot, state, stack, label, dt=DT):
    """solve and FastSolver.step at state against the oracle: (q̇, report, oracle info,
    whether FastSolver took the stack)."""
    ref, info = oracle.solve(robot, robot.forward(state), stack, dt)
    qdot, report = solve(robot, robot.forward(state), stack, dt=dt)
    assert_velocity(qdot, ref, "general", label)
    damping = [lv.damping for lv in report.levels]
    np.testing.assert_allclose(damping, info["damping"], rtol=1e-8, atol=1e-12, err_msg=label)
    np.testing.assert_allclose(report.weights, info["weights"], rtol=1e-12, err_msg=label)
    assert report.scale == pytest.approx(info["scale"], rel=1e-9, abs=1e-12), label
    try:
        fast = FastSolver(robot, stack)
    except UnsupportedStackError:
        return qdot, report, info, False
    assert_velocity(fast.step(state, dt), ref, "fast", label)
    return qdot, report, info, True


def gave_way(report):
    """(a term was shortened or dropped, level 1 was scaled uniformly)."""
    scales = [lv.scale for lv in report.levels[1:]] + [report.objective_scale]
    return min(scales) < 1.0, report.scale < 1.0


def offset_target(kin, rng, pos=0.03, rot=0.05):
    T = kin.T_world_ee.homogeneous.copy()
    T[:3, 3] += rng.normal(scale=pos, size=3)
    T[:3, :3] = pin.exp3(rng.normal(scale=rot, size=3)) @ T[:3, :3]
    return T


def free_stacks(robot, kin, name, rng):
    """Stacks like the scenarios' (and harder ones) on a free platform."""
    planar = name == "pmm"
    rows = ("x", "y") if planar else ROWS6
    comps = ("D", "alpha") if planar else ("D", "alpha", "beta")
    T = offset_target(kin, rng)

    def ee(gain=1 / DT):
        return EndEffectorTask(T, rows=rows, gain=gain, name="ee")

    sph = SphericalTask(comps, planar=planar, gain=1 / DT)
    sph.set_target(oracle.spherical(kin, planar)[: len(comps)] + [-0.04, 0.1, 0.05][: len(comps)])
    x, y, phi = kin.state.base
    platform = PlatformTask([x + 0.05 * np.cos(phi + 0.3), y + 0.05 * np.sin(phi + 0.3)], gain=10)
    pursuit = PlatformTask([x - 0.04, y + 0.01, phi + 0.2], lookahead=0.3, gain=10)
    orient = EndEffectorTask(T, rows=("wz",) if planar else ("wx", "wy", "wz"), gain=1 / DT)
    arm = ManipulabilityObjective("arm", gain=5.0, rows=rows)
    sr1, sr2 = SRDamping(0.1, 0.001), SRDamping(0.1, 0.01)
    return {
        "ee-sr": make_stack([Level(ee(), sr1)]),
        "ee-first-1": make_stack([Level(ee(), sr1), Level(sph, sr2)], True, objective=arm, terms=1),
        "ee-first-12": make_stack(
            [Level(ee(), sr1), Level(sph, sr2)], True, objective=arm, terms=2
        ),
        "ee-first-all": make_stack([Level(ee(), sr1), Level(sph, sr2)], True, objective=arm),
        "platform-first": make_stack(
            [Level(platform, sr1), Level([sph, orient], sr2)], True, objective=arm
        ),
        "pursuit": make_stack([Level(pursuit), Level(ee(), 0.01)]),
        "ee-measure": make_stack(
            [Level(ee(), 0.01), Level(sph)], objective=ManipulabilityObjective("ee", rows=rows)
        ),
        "stack-measure": make_stack(
            [Level(ee(), sr1)], True, objective=ManipulabilityObjective("stack", gain=2.0)
        ),
        # more rows than the null space left: Ĵ_2 rank-deficient, pseudo-inverse by rank
        "overdetermined": make_stack([Level(ee()), Level([sph, platform])]),
        "damped": make_stack([Level(ee(), SRDamping(0.2, 50.0)), Level(sph, SRDamping(0.2, 50.0))]),
        "slow": make_stack(  # small caps: the lower terms give way
            [Level(ee(), sr1), Level(sph, sr2)],
            objective=arm,
            max_joint_speed=0.05,
            max_wheel_speed=0.5,
        ),
        "slow-12": make_stack(
            [Level(ee(), sr1), Level(sph, sr2)], max_joint_speed=0.05, max_wheel_speed=0.5
        ),
        "stiff": make_stack(  # level 1 alone beyond the caps: scaled uniformly
            [Level(ee(gain=400.0), sr1), Level(sph, sr2)], True, objective=arm
        ),
        "no-limits": make_stack(
            [Level(sph), Level(ee())],
            max_joint_speed=None,
            max_wheel_speed=None,
            position_limits=False,
        ),
    }


@pytest.mark.parametrize("name", ROBOTS)
def test_free_platform_stacks_match_the_oracle(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(20161213)
    shortened = scaled = damped = fast_checked = 0
    for trial in range(6):
        state = robot.random_state(rng)
        if trial == 0:  # a joint at its limit: the position bound and max_weight bite
            arm = state.arm.copy()
            arm[1] = robot.upper[1]
            state = robot.state(arm, state.base)
        kin = robot.forward(state)
        for label, stack in free_stacks(robot, kin, name, rng).items():
            dt = None if trial == 5 else DT  # no period: no position bound
            _, report, info, fast = compare(robot, state, stack, f"{label} #{trial}", dt)
            s, u = gave_way(report)
            shortened, scaled = shortened + s, scaled + u
            damped += any(lam > 0 for lam in info["damping"])
            fast_checked += fast
    assert shortened and scaled and damped  # the bounds policy and SR damping were exercised
    assert fast_checked == 6 * 14


def test_near_singular_states_are_damped(robots):
    cases = [  # robot, arm, level whose projected Jacobian is (near) singular
        ("pmm", [0.0, 1e-3, 1e-3], 1),  # stretched: D cannot grow
        ("wmra", np.full(7, 0.01), 0),  # next to the all-zero singularity
        ("tiago", [1.5, 0.0, 0.0, 1e-3, 0.0, 1e-3, 0.0], 1),  # D/α/β rank-deficient
    ]
    rng = np.random.default_rng(3)
    for name, arm, level in cases:
        robot = robots[name]
        state = robot.state(arm, [0.3, 0.2, 0.4])
        stacks = free_stacks(robot, robot.forward(state), name, rng)
        # no objective: at an arm singularity √det has a kink, which the oracle's
        # finite-difference gradient (step 1e-3) straddles
        for label in ("ee-first-12", "slow-12"):
            _, report, info, fast = compare(robot, state, stacks[label], f"{name} {label}")
            assert report.levels[level].damping > 0.02 and info["damping"][level] > 0.02
            assert report.levels[level].manipulability < 1e-3 and fast


def track_stacks(robot, kin, constraint, name, rng):
    planar = name == "pmm"
    rows = ("x", "y") if planar else ROWS6
    ee = EndEffectorTask(offset_target(kin, rng), rows=rows, gain=1 / DT, name="ee")
    s = constraint.arclength(kin.state)
    progress = TrackProgressTask(constraint, s + 0.05, gain=1 / DT)
    sph = SphericalTask(("D", "alpha"), planar=planar, gain=1 / DT)
    sph.set_target(oracle.spherical(kin, planar)[:2] + [-0.03, 0.1])
    sr = SRDamping(0.1, 0.001)
    stack_mm = ManipulabilityObjective("stack", gain=1.0, rows=rows)
    ee3 = EndEffectorTask(ee.target, rows=("x", "y") if planar else ("x", "y", "z"), gain=1 / DT)
    kw = {"basis": constraint}
    return {
        "ln": make_stack([Level(ee, sr)], True, **kw),
        "mm": make_stack([Level(ee, sr)], True, objective=stack_mm, **kw),
        "ee-mm": make_stack(
            [Level(ee, sr)], objective=ManipulabilityObjective("ee", gain=2.0, rows=rows), **kw
        ),
        "predefined": make_stack([Level([ee, progress], sr)], True, **kw),
        "two-level": make_stack(
            [Level(ee3, sr), Level(sph, 0.01)],
            objective=ManipulabilityObjective("arm", rows=rows),
            **kw,
        ),
        "slow": make_stack(
            [Level(ee, sr)],
            True,
            objective=stack_mm,
            max_joint_speed=0.05,
            max_wheel_speed=0.3,
            **kw,
        ),
    }


@pytest.mark.parametrize("name", ROBOTS)
def test_track_stacks_match_the_oracle(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(6)
    tracks = [
        SineTrack(0.0, 0.3, 2.0, -1.0, 6.0),
        SegmentTrack((0.0, 0.0), 0.2, [Line(1.0), Arc(1.2, 0.9), Line(1.0), Arc(0.8, -0.6)]),
    ]
    shortened = fast_checked = 0
    for track in tracks:
        constraint = TrackConstraint(track, "point")  # the oracle's basis: κ(s), Eq. 6.1
        for trial in range(3):
            s = rng.uniform(0.3, track.length - 0.3)
            state = constraint.state_at(robot, robot.random_state(rng).arm, s)
            stacks = track_stacks(robot, robot.forward(state), constraint, name, rng)
            for label, stack in stacks.items():
                _, report, _, fast = compare(robot, state, stack, f"{label} {track!r} #{trial}")
                shortened += sum(gave_way(report))
                fast_checked += fast
    assert shortened and fast_checked == 2 * 3 * 6


@pytest.mark.parametrize(
    "scenario", ["pmm-spherical", "wmra-spherical", "pmm-track", "wmra-track",
                 "wmra-pick-place", "tiago-spherical", "tiago-track"],
)  # fmt: skip
def test_scenario_stacks_match_the_oracle(scenario):
    from wmra.scenarios import build, get_scenario

    sc = get_scenario(scenario)
    for variant in sc.variants:
        setup = build(sc.with_variant(variant, bounds="seed"))  # the oracle's policy
        robot, stack, state = setup.robot, setup.stack, setup.state0
        # from waypoint 1 (at 0 every task is met and Eq. 4.24's outward test reads
        # round-off); the later, skipped waypoints make large errors, so the caps bind
        for k in (1, 2, 3, 6, 12, 30):
            setup.set_targets(k)
            qdot, _, _, fast = compare(robot, state, stack, f"{variant} @{k}", setup.scenario.dt)
            assert fast
            state = stack.integrate(robot, state, qdot, setup.scenario.dt)


def test_arm_measure_on_rows_that_turn_with_the_platform(wmra_robot):
    robot = wmra_robot
    rng = np.random.default_rng(3)
    state = robot.random_state(rng)
    kin = robot.forward(state)
    ee = EndEffectorTask(offset_target(kin, rng), rows=("x", "y", "z"), gain=5.0)
    # w of rows not closed under a turn about z (x without y) depends on the heading φ
    for rows in (("x", "z"), ("y", "wx", "wz")):
        obj = ManipulabilityObjective("arm", gain=1.0, rows=rows)
        compare(robot, state, make_stack([Level(ee)], objective=obj), f"arm {rows}")
    # on a curved track the Ṡ direction turns the heading by κ
    constraint = TrackConstraint(SineTrack(0.0, 0.3, 2.0, -1.0, 6.0), "point")  # as the oracle
    state = constraint.state_at(robot, state.arm, 2.5)
    ee = EndEffectorTask(offset_target(robot.forward(state), rng), rows=("x", "y", "z"), gain=5.0)
    obj = ManipulabilityObjective("arm", gain=1.0, rows=("x", "z"))
    stack = make_stack([Level(ee)], objective=obj, basis=constraint)
    ref, _ = oracle.solve(robot, robot.forward(state), stack, DT)
    qdot, _ = solve(robot, robot.forward(state), stack, dt=DT)
    # the oracle's 5-point gradient (h = 1e-3) is good to about 1.5e-9 here, the library's
    # own finite differences agree with the analytic gradient to 2.7e-10
    np.testing.assert_allclose(qdot, ref, rtol=0, atol=1e-8 * np.linalg.norm(ref))
    fast = FastSolver(robot, stack).step(state, DT)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-8 * np.linalg.norm(ref))
    assert abs(qdot[robot.n]) > 1e-3  # the gradient moves the platform along the track


def test_gradient_and_objective_match_the_oracle(robots):
    rng = np.random.default_rng(8)
    for name, robot in robots.items():
        state = robot.random_state(rng)
        stacks = free_stacks(robot, robot.forward(state), name, rng)
        for label in ("ee-first-all", "ee-measure", "stack-measure"):
            stack = stacks[label]
            _, report = solve(robot, robot.forward(state), stack, dt=DT)
            g = oracle.gradient(robot, state, stack)
            np.testing.assert_allclose(report.gradient, g, rtol=1e-8, atol=1e-9, err_msg=label)
            w = oracle.measure(stack, robot.forward(state), None)
            assert report.objective == pytest.approx(w, rel=1e-12), label


# -- the inputs the oracle takes from the library: limits' rows, joint weights ------------
def effective_bounds(A, lo, hi):
    """Per distinct row of A, the intersection of its bounds."""
    out = {}
    for a, low, high in zip(A, lo, hi):
        key = tuple(np.round(a, 12) + 0.0)
        old = out.get(key, (-math.inf, math.inf))
        out[key] = (max(old[0], low), min(old[1], high))
    return {k: v for k, v in out.items() if np.isfinite(v).any()}


@pytest.mark.parametrize("name", ROBOTS)
def test_limit_rows_are_the_textbook_bounds(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(2)
    ee = EndEffectorTask(robot.forward(robot.state()).T_world_ee)
    for trial in range(4):
        state = robot.random_state(rng)
        if trial == 0:
            arm = state.arm.copy()
            arm[0], arm[2] = robot.upper[0], robot.lower[2] - 0.01  # at and beyond
            state = robot.state(arm, state.base)
        for kw, dt in [
            ({}, DT),
            ({}, None),
            ({"max_joint_speed": 0.3, "max_wheel_speed": 2.0}, DT),
        ]:
            stack = make_stack([Level(ee)], **kw)
            got = effective_bounds(*oracle.bounds(robot, stack, state, dt))
            want = effective_bounds(
                *oracle.textbook_bounds(
                    robot, state, dt, stack.joint_caps(robot), stack.wheel_cap(robot)
                )
            )
            assert got.keys() == want.keys()
            for key, value in want.items():
                np.testing.assert_allclose(got[key], value, rtol=1e-14)


@pytest.mark.parametrize("name", ROBOTS)
def test_joint_limit_weights_are_eq_4_24(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(5)
    lo, hi = robot.lower, robot.upper
    capped = 0
    for trial in range(10):
        jla = JointLimitAvoidance(max_weight=1e8 if trial % 2 else 50.0)
        state = robot.random_state(rng)
        q, qdot = state.arm.copy(), rng.normal(size=robot.nv)
        if trial < 4:  # at, beyond and next to the limits, moving in and out
            q[0], q[1], q[2] = hi[0], lo[1] - 0.01, hi[2] - 1e-4
            state = robot.state(q, state.base)
        want = oracle.jla_weights(jla, robot, state, qdot)
        if trial >= 4:  # inside the limits: Eq. 4.24 as written, capped
            dH = (hi - lo) ** 2 * (2 * q - hi - lo) / (4 * (hi - q) ** 2 * (q - lo) ** 2)
            w = np.where(dH * qdot[: robot.n] > 0, 1 + np.abs(dH), 1.0)
            np.testing.assert_allclose(want[: robot.n], np.minimum(w, jla.max_weight))
        np.testing.assert_allclose(jla.weights(robot, state, qdot), want, rtol=1e-12)
        capped += want.max() == jla.max_weight
    assert capped  # the cap and the at-limit rule were exercised


# -- task rows in closed form, and their Jacobians by finite differences -----------------
@pytest.mark.parametrize("name", ROBOTS)
def test_task_errors_match_the_closed_forms(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(11)
    for _ in range(8):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        T = offset_target(kin, rng, pos=0.3, rot=0.6)
        rows = tuple(rng.permutation(ROWS6)[: rng.integers(1, 7)])
        e = EndEffectorTask(T, rows=rows).compute_error(kin)
        np.testing.assert_allclose(e, oracle.ee_error(kin, T, rows), atol=1e-13)
        for comps, planar in [(("D", "alpha", "beta"), False), (("alpha", "D"), True)]:
            task = SphericalTask(comps, planar=planar)
            order = [("D", "alpha", "beta").index(c) for c in comps]
            value = oracle.spherical(kin, planar)[order]
            np.testing.assert_allclose(task.values(kin), value, atol=1e-13)
            target = value + rng.normal(scale=0.5, size=len(comps))
            task.set_target(target)
            want = target - value
            want[comps.index("alpha")] = oracle.wrap(want[comps.index("alpha")])
            np.testing.assert_allclose(task.compute_error(kin), want, atol=1e-13)
        for ahead in (1.0, -1.0):  # a waypoint ahead, one behind (the platform backs up)
            turn = state.phi + rng.normal(scale=0.5) + (0.0 if ahead > 0 else math.pi)
            xy = state.base[:2] + 0.5 * np.array([np.cos(turn), np.sin(turn)])
            e = PlatformTask(xy).compute_error(kin)
            np.testing.assert_allclose(e, oracle.platform_error(state, xy), atol=1e-13)
            assert np.sign(e[0]) == ahead
            heading = rng.uniform(-3, 3)
            e = PlatformTask([*xy, heading], lookahead=0.3).compute_error(kin)
            want = oracle.platform_error(state, xy, heading, lookahead=0.3)
            np.testing.assert_allclose(e, want, atol=1e-13)
            for radius in (0.4, 0.6):  # the waypoint beyond, then within the heading radius
                e = PlatformTask([*xy, heading], heading_radius=radius).compute_error(kin)
                want = oracle.platform_error(state, xy, heading, radius=radius)
                np.testing.assert_allclose(e, want, atol=1e-13)


def fd_columns(robot, state, value, h=1e-6):
    """d value / d q_k along each velocity direction k, central differences."""
    cols = []
    for k in range(robot.nv):
        e = np.eye(robot.nv)[k]
        plus = value(robot.forward(robot.integrate(state, e, h)))
        minus = value(robot.forward(robot.integrate(state, e, -h)))
        cols.append((plus - minus) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("name", ROBOTS)
def test_task_jacobians_are_the_derivatives_of_the_closed_forms(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(13)
    for _ in range(4):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        T = kin.T_world_ee.homogeneous.copy()
        ee = EndEffectorTask(T)
        J = ee.compute_jacobian(kin).copy()
        J_oracle = oracle.rows(kin, ee)[1].copy()
        # e = p_d − p, and at R = R_d the Luh error moves as −ω: J = −∂e/∂q
        J_fd = -fd_columns(robot, state, lambda k, T=T: oracle.ee_error(k, T))
        np.testing.assert_allclose(J, J_fd, atol=2e-7)
        np.testing.assert_allclose(J_oracle, J_fd, atol=2e-7)
        for planar in (False, True):
            comps = ("D", "alpha") if planar else ("D", "alpha", "beta")
            task = SphericalTask(comps, planar=planar)
            kin = robot.forward(state)
            J, J_oracle = task.compute_jacobian(kin).copy(), oracle.rows(kin, task)[1]
            ref = oracle.spherical(kin, planar)[: len(comps)]

            def unwrapped(k, ref=ref, planar=planar):
                v = oracle.spherical(k, planar)[: ref.size]
                v[1] = ref[1] + oracle.wrap(v[1] - ref[1])
                return v

            J_fd = fd_columns(robot, state, unwrapped)
            np.testing.assert_allclose(J, J_fd, atol=2e-7)
            np.testing.assert_allclose(J_oracle, J_fd, atol=2e-7)


def test_track_basis_is_the_derivative_of_the_track(wmra_robot):
    robot, n, h = wmra_robot, wmra_robot.n, 1e-6
    rng = np.random.default_rng(4)
    for track in [
        SineTrack(0.0, 0.3, 2.0, -1.0, 6.0),
        SegmentTrack((0.0, 0.0), 0.2, [Line(1.0), Arc(1.2, 0.9), Line(1.0), Arc(0.8, -0.6)]),
    ]:
        constraint = TrackConstraint(track)
        for _ in range(4):
            s = rng.uniform(0.3, track.length - 0.3)
            arm = robot.random_state(rng).arm
            state = constraint.state_at(robot, arm, s)
            B = constraint.basis(robot.forward(state))
            plus, minus = (constraint.state_at(robot, arm, s + d).base for d in (h, -h))
            dpose = (plus - minus) / (2 * h)  # (ẋ, ẏ, φ̇) per unit Ṡ along the track
            np.testing.assert_allclose(dpose[:2], [np.cos(state.phi), np.sin(state.phi)], atol=1e-8)
            np.testing.assert_allclose(B[n + 1, n], dpose[2], atol=1e-7)
            np.testing.assert_allclose(B[:n, :n], np.eye(n))
            np.testing.assert_allclose(B[n:, :n], 0.0)
            assert B[n, n] == 1.0
            progress = TrackProgressTask(constraint, 1.0)
            e_plus, e_minus = (
                progress.compute_error(robot.forward(constraint.state_at(robot, arm, s + d)))
                for d in (h, -h)
            )
            J = progress.compute_jacobian(robot.forward(state)) @ B
            np.testing.assert_allclose(J[0, n], -(e_plus - e_minus)[0] / (2 * h), atol=1e-8)
