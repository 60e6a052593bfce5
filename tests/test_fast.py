"""The fast path (FastSolver) against the textbook oracle in tests/oracle.py.

Both paths run the one compiled core (wmra/solver/core.py) and the tasks' shared row
functions, so "fast equals solve" would not check the math: every numerical comparison
here is with the oracle (SVD / pinv, the task rows from the frames, the objective's
gradient by finite differences), whose task rows test_oracle.py checks by finite
differences. Tests that still compare the two paths say why that is plumbing.
"""

from __future__ import annotations

import numpy as np
import oracle
import pinocchio as pin
import pytest

import wmra
from wmra.bases import TrackConstraint
from wmra.objectives import ManipulabilityObjective
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver, UnsupportedStackError
from wmra.solver.report import held_codes
from wmra.solver.stack import default_limits
from wmra.tasks import (
    EndEffectorTask,
    PlatformTask,
    SphericalTask,
    TrackProgressTask,
)
from wmra.trajectories import Arc, Line, SegmentTrack, SineTrack
from wmra.weightings import JointLimitAvoidance

DT = 0.05
# q̇ against the oracle, as in test_oracle.py: |Δq̇|∞ ≤ RTOL ‖q̇‖ + ATOL. The core solves a
# well-conditioned level by Cholesky of Ĵ Ĵᵀ, the oracle by SVD / pinv: both are backward
# stable, so they differ by about κ(Ĵ) ε relative (κ ≲ 1e4 in these states), and the
# oracle's 5-point gradient (h = 1e-3) is good to ~1e-10 relative. A wrong sign, a lost
# projection or another damping factor moves q̇ by far more than 1e-9 ‖q̇‖.
RTOL, ATOL = 1e-9, 1e-12


def assert_velocity(qdot, ref, label):
    err = float(np.abs(qdot - ref).max())
    assert err <= RTOL * np.linalg.norm(ref) + ATOL, f"{label}: |Δq̇| = {err:.3g}"


def check_fast(robot, state, stack, label, dt=DT, fast=None):
    """FastSolver.step at ``state`` and all of its result() against the oracle, and
    solve's q̇ too (it costs little). Returns (fast, the oracle's q̇, its info)."""
    ref, info = oracle.solve(robot, robot.forward(state), stack, dt)
    fast = FastSolver(robot, stack) if fast is None else fast
    assert_velocity(fast.step(state, dt), ref, f"fast {label}")
    qdot, _ = solve(robot, robot.forward(state), stack, dt=dt)
    assert_velocity(qdot, ref, f"general {label}")
    res = fast.result()
    # the rows: the compiled row functions on the kernel's own kinematics against the
    # closed forms on Pinocchio's (the two kinematics agree to 1e-12, see
    # test_compiled_kinematics_match_pinocchio); ṙ = gain e + ff with gains ≤ 400
    J = np.vstack(info["J"])
    np.testing.assert_allclose(
        res.errors, np.concatenate(info["error"]), rtol=0, atol=1e-12, err_msg=label
    )
    np.testing.assert_allclose(fast.J_stack(), J, rtol=0, atol=1e-12, err_msg=label)
    np.testing.assert_allclose(
        res.desired, np.concatenate(info["rdot"]), rtol=1e-12, atol=1e-10, err_msg=label
    )
    # J q̇ and ‖ṙ − J q̇‖ carry q̇'s error times ‖J‖ (≲ 10)
    tol = 1e-8 * (1 + np.linalg.norm(ref))
    np.testing.assert_allclose(res.achieved, J @ ref, rtol=0, atol=tol, err_msg=label)
    residuals = [r for r, _, _ in oracle.level_values(info, ref, dt, stack.tolerance)]
    np.testing.assert_allclose(res.residuals(), residuals, rtol=0, atol=tol, err_msg=label)
    # w = Π of the Cholesky pivots vs Π σ_i: the same √det to round-off; λ = k0 (1 − w/w0)²
    # inherits w's error, amplified by 2 w / (w0 − w); the ranks by the same 1e-10 σ_max cut
    np.testing.assert_allclose(
        res.manipulability, info["manipulability"], rtol=1e-9, atol=1e-12, err_msg=label
    )
    np.testing.assert_allclose(res.damping, info["damping"], rtol=1e-8, atol=1e-12, err_msg=label)
    np.testing.assert_array_equal(res.rank, info["rank"], err_msg=label)
    # Eq. 4.24's weights at the same q (the candidate only picks the branch)
    np.testing.assert_allclose(res.weights, info["weights"], rtol=1e-12, err_msg=label)
    # the caps' factors are ratios of bounds to A q̇: q̇'s relative error
    assert res.scale == pytest.approx(info["scale"], rel=1e-9, abs=1e-12), label
    kept = info["kept"]
    np.testing.assert_allclose(
        res.term_scale[1 : len(kept)], kept[1:], rtol=0, atol=1e-8, err_msg=label
    )
    if stack.uses_objective:
        assert res.objective == pytest.approx(info["objective"], rel=1e-9, abs=1e-14), label
    return fast, ref, info


def _stacks(robot, kin, name):
    rows = ("x", "y") if name == "pmm" else ("x", "y", "z", "wx", "wy", "wz")
    planar = name == "pmm"
    ee = EndEffectorTask(kin.T_world_ee, rows=rows, gain=1 / DT)
    comps = ("D", "alpha") if planar else ("D", "alpha", "beta")
    sph = SphericalTask(comps, gain=1 / DT, planar=planar)
    sph.set_target(sph.values(kin) + np.array([-0.08, 0.1, 0.05][: len(comps)]))
    obj = ManipulabilityObjective("arm", gain=5.0, rows=rows)
    x, y, phi = kin.state.base
    # a waypoint ahead and to the left, one behind (the platform backs up), one on the spot
    platform = PlatformTask([x + 0.05 * np.cos(phi + 0.3), y + 0.05 * np.sin(phi + 0.3), phi])
    pursuit = PlatformTask([x - 0.04, y + 0.01, phi + 0.2], lookahead=0.3)
    orient_rows = tuple(r for r in rows if r.startswith("w")) or ("wz",)
    orient = EndEffectorTask(kin.T_world_ee, rows=orient_rows, gain=1 / DT, name="orient")
    ff_ee = EndEffectorTask(kin.T_world_ee, rows=rows, gain=2.0)
    ff_ee.feedforward = np.linspace(-0.02, 0.03, len(rows))
    return {
        "ln": Stack([Level(ee)]),
        "sr": Stack([Level(ee, SRDamping(0.1, 0.05))]),
        "const": Stack([Level(ee, 0.01)]),
        "priority2": Stack([Level(ee, SRDamping(0.1, 0.001)), Level(sph, SRDamping(0.1, 0.5))]),
        "gpm": Stack([Level(ee, SRDamping(0.1, 0.001)), Level(sph, 0.0)], objective=obj),
        "all": Stack(
            [Level(ee, SRDamping(0.1, 0.001)), Level(sph, SRDamping(0.1, 0.01))],
            objective=obj,
            weighting=JointLimitAvoidance(),
        ),
        "terms1": Stack([Level(ee), Level(sph)], objective=obj, terms=1),
        "slow": Stack(  # caps that bind: the lower terms give up first
            [Level(ee, SRDamping(0.1, 0.001)), Level(sph)],
            objective=obj,
            max_joint_speed=0.05,
            max_wheel_speed=0.5,
        ),
        "no_caps": Stack(
            [Level(sph), Level(ee)],
            max_joint_speed=None,
            max_wheel_speed=None,
            position_limits=False,
        ),
        # platform first, the spherical rows and the orientation sharing level 2
        "platform_first": Stack(
            [Level(platform, SRDamping(0.1, 0.001)), Level([sph, orient], SRDamping(0.1, 0.01))],
            objective=obj,
            weighting=JointLimitAvoidance(),
        ),
        "pursuit": Stack([Level(pursuit), Level(ee)]),
        "feedforward": Stack([Level(ff_ee, SRDamping(0.1, 0.001)), Level(sph)]),
    }


@pytest.mark.parametrize("name", ["pmm", "wmra", "tiago"])
def test_fast_step_matches_the_oracle(robots, name):
    """Every field of FastResult, on stacks test_oracle.py's free stacks do not have
    (constant damping, feed-forward, a waypoint heading, terms=1 without damping)."""
    robot = robots[name]
    rng = np.random.default_rng(4)
    checked = 0
    for trial in range(8):
        state = robot.random_state(rng)
        if trial == 0:  # a joint at its limit: the position bound and the JLA weights bite
            arm = state.arm.copy()
            arm[1] = robot.upper[1]
            state = wmra.State(arm, state.base)
        kin = robot.forward(state)
        T0 = kin.T_world_ee.homogeneous.copy()
        stacks = _stacks(robot, kin, name)
        # targets away from the current pose (and turned), so every level has work to do
        for label, stack in stacks.items():
            for lv in stack.levels:
                task = lv.tasks[0]
                if isinstance(task, EndEffectorTask):
                    T = T0.copy()
                    T[:3, 3] += rng.normal(scale=0.02, size=3)
                    T[:3, :3] = pin.exp3(rng.normal(scale=0.03, size=3)) @ T[:3, :3]
                    task.set_target(T)
            check_fast(robot, state, stack, f"{label} #{trial}")
            checked += 1
    assert checked == 8 * 12


def test_caps_bind_in_the_slow_stack(wmra_robot):
    robot = wmra_robot
    state = robot.random_state(np.random.default_rng(2))
    kin = robot.forward(state)
    stack = _stacks(robot, kin, "wmra")["slow"]
    T = kin.T_world_ee.homogeneous.copy()
    T[:3, 3] += [0.05, 0.0, 0.0]
    stack.levels[0].tasks[0].set_target(T)
    fast = FastSolver(robot, stack)
    qdot = fast.step(state, DT)
    assert np.abs(qdot[: robot.n]).max() == pytest.approx(0.05, rel=1e-9)  # at the cap
    assert fast.result().term_scale[1:].min() < 1.0  # a lower term gave way


def test_unsupported_stacks_say_what(wmra_robot):
    robot = wmra_robot
    kin = robot.forward(robot.state())
    ee = EndEffectorTask(kin.T_world_ee)
    progress = TrackProgressTask(TrackConstraint(SineTrack(0.0, 0.1, 1.0, 0.0, 3.0)), 0.0)
    with pytest.raises(UnsupportedStackError, match="TrackProgressTask"):
        FastSolver(robot, Stack([Level([ee, progress])]))
    sph = SphericalTask(("D", "alpha"))
    stack_obj = ManipulabilityObjective("stack")
    with pytest.raises(UnsupportedStackError, match="spherical rows"):
        FastSolver(robot, Stack([Level(ee), Level(sph)], objective=stack_obj))
    with pytest.raises(UnsupportedStackError, match="analytic gradient"):
        FastSolver(robot, Stack([Level(ee)], objective=ManipulabilityObjective("ee", method="fd")))

    class Wavy(SineTrack):  # a track type the kernel does not know
        pass

    with pytest.raises(UnsupportedStackError, match="Wavy is not covered; covered tracks"):
        FastSolver(robot, Stack([Level(ee)], basis=TrackConstraint(Wavy(0, 0.1, 1, 0, 3))))
    with pytest.raises(UnsupportedStackError, match="orientation"):
        FastSolver(robot, Stack([Level(EndEffectorTask(kin.T_world_ee, orientation="log3"))]))
    fast = FastSolver(robot, Stack([Level(ee)]))
    with pytest.raises(wmra.InvalidValueError, match="non-finite"):
        fast.step(wmra.State(np.full(robot.n, np.nan), [0, 0, 0]), DT)
    with pytest.raises(wmra.InvalidValueError, match="arm values"):
        fast.step(wmra.State(np.zeros(3), [0, 0, 0]), DT)
    state = wmra.State(np.zeros(robot.n), [0, 0, 0])
    for bad in (np.nan, np.inf):  # checked in the kernel: NaN bounds would fit anything
        prev = np.zeros(robot.nv)
        prev[robot.n] = bad
        for policy in ("seed", "sns"):
            bounded = FastSolver(robot, Stack([Level(ee)], bounds=policy))
            with pytest.raises(wmra.InvalidValueError, match="previous must be 9 finite"):
                bounded.step(state, DT, previous=prev)
    with pytest.raises(wmra.InvalidValueError, match="previous must be 9 finite"):
        fast.step(state, DT, previous=np.zeros(3))


def test_each_spherical_task_carries_its_own_parameters(wmra_robot):
    """Two spherical tasks (one planar, one not; other guard distances) on the fast path:
    each task's floats travel in its own target segment."""
    robot = wmra_robot
    state = robot.random_state(np.random.default_rng(4))
    kin = robot.forward(state)
    ee = EndEffectorTask(kin.T_world_ee, rows=("x", "y", "z"), gain=1 / DT)
    flat = SphericalTask(("D", "alpha"), [0.9, 0.3], planar=True, eps=1e-6, gain=1 / DT)
    tall = SphericalTask(("beta",), [0.2], eps=1e-9, gain=1 / DT)
    stack = Stack([Level(ee, SRDamping()), Level([flat, tall], SRDamping())])
    check_fast(robot, state, stack, "flat and tall")  # the oracle reads each task's own
    # and the parameters matter: the same task measured in 3-D has another D error
    spatial = SphericalTask(("D", "alpha"), [0.9, 0.3], gain=1 / DT)
    kin = robot.forward(state)
    assert abs(flat.compute_error(kin)[0] - spatial.compute_error(kin)[0]) > 1e-3


def test_a_users_task_runs_on_the_general_path_and_the_fast_path_says_why(wmra_robot):
    from wmra.tasks import Task

    class Height(Task):  # e = z_d − z of the end effector, no compiled rows
        units = ("m",)

        def __init__(self, z):
            super().__init__(gain=1 / DT, name="height")
            self.z = z

        @property
        def dim(self):
            return 1

        def compute_error(self, kin):
            return np.array([self.z - kin.T_world_ee.translation[2]])

        def compute_jacobian(self, kin):
            return kin.J_world_ee[2:3]

    robot = wmra_robot
    state = robot.state()
    stack = Stack([Level(Height(1.0))])
    kin = robot.forward(state)
    qdot, report = solve(robot, kin, stack, dt=DT)
    e = report.levels[0].error[0]
    assert abs(e) > 0.01 and (kin.J_world_ee[2] @ qdot) * e > 0  # it moves the tool to z_d
    with pytest.raises(UnsupportedStackError, match=r"'height' \(Height\) has no compiled rows"):
        FastSolver(robot, stack)


def test_report_matches_the_oracle(wmra_robot):
    """FastSolver.report: the level reports (errors, predicted errors, met, scales) and the
    caps' and damping flags, from the oracle's solve."""
    robot = wmra_robot
    state = robot.random_state(np.random.default_rng(9))
    kin = robot.forward(state)
    stacks = _stacks(robot, kin, "wmra")
    T0 = kin.T_world_ee.homogeneous
    flags = set()
    # a small step on "all", a large one on "slow" (over the caps), the platform first
    for label, offset in (("all", 0.004), ("slow", 0.03), ("platform_first", None)):
        stack = stacks[label]
        if offset is not None:
            T = T0.copy()
            T[:3, 3] += offset * np.array([1.0, -0.7, 0.3])
            stack.levels[0].tasks[0].set_target(T)
        fast, ref, info = check_fast(robot, state, stack, label)
        rep = fast.report(DT)
        levels = stack.active_levels
        assert [lv.name for lv in rep.levels] == [lv.name for lv in levels]
        tol = 1e-8 * (1 + np.linalg.norm(ref))  # J q̇'s error, as in check_fast
        kept = [info["scale"], *info["kept"][1 : len(levels)]]
        values = oracle.level_values(info, ref, DT, stack.tolerance)
        for i, (a, lv, e, (residual, met, after)) in enumerate(
            zip(rep.levels, levels, info["error"], values, strict=True)
        ):
            assert a.units == tuple(u for t in lv.tasks for u in t.units)
            assert a.met == met and a.rank == info["rank"][i], (label, i)
            np.testing.assert_allclose(a.error, e, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a.error_after, after, rtol=0, atol=tol * DT)
            assert a.residual == pytest.approx(residual, abs=tol)
            assert a.scale == pytest.approx(kept[i], abs=1e-8), (label, i)
        assert rep.objective == pytest.approx(info["objective"], rel=1e-9)
        objective_scale = info["kept"][-1] if stack.uses_objective else 1.0
        assert rep.objective_scale == pytest.approx(objective_scale, abs=1e-8)
        np.testing.assert_allclose(
            rep.qdot_reduced, info["reduced"], rtol=0, atol=RTOL * np.linalg.norm(ref) + ATOL
        )
        assert rep.singular == any(lam > 0 for lam in info["damping"])
        capped = info["scale"] < 1 or min(info["kept"]) < 1
        assert rep.capped == capped
        flags |= {("singular", rep.singular), ("capped", rep.capped)}
    # the flags were seen both ways
    assert flags == {(f, v) for f in ("singular", "capped") for v in (True, False)}


def logged_steps(log, every):
    """Some steps of a run to check: the first two, every ``every``-th, the last, and
    the first damped, capped and unmet ones (if any)."""
    ks = {1, 2, log.rows - 1, *range(every, log.rows, every)}
    for flags in (log["singular"] > 0, log["scale"] < 1, log["level_met"].min(axis=1) < 1):
        ks |= set(np.flatnonzero(flags[1:])[:1] + 1)
    return sorted(ks)


def check_steps_against_solve(result, ks):
    """Steps ``ks`` of a compiled run's log against the general ``solve`` (any policy):
    step k solved at row k − 1's state, from row k − 1's velocity (the acceleration
    bounds), toward waypoint k gives row k's q̇ to round-off. Under SNS whole logs of the
    two loops may part where a run cannot meet a level (the saturated set changes from
    one period to the next, and round-off decides a near tie), so the step is the unit
    compared there. With ``Stack(second_order=True)`` step k − 1's prediction of the
    tool is rebuilt from row k − 2 and row k − 1's q̇."""
    from wmra.solver import solve

    setup, log = result.setup, result.log
    robot, stack, dt = setup.robot, setup.stack, setup.scenario.dt
    for k in ks:
        predicted = None  # step k − 1's prediction of the tool (Stack(second_order=True))
        if k >= 2 and stack.second_order:
            kin = robot.forward(robot.state(log["arm"][k - 2], log["platform"][k - 2]))
            predicted = kin.T_world_ee.translation + kin.J_world_ee[:3] @ log["qdot"][k - 1] * dt
        before = robot.state(log["arm"][k - 1], log["platform"][k - 1])
        setup.set_targets(k)
        previous = log["qdot"][k - 1] if k >= 2 else np.zeros(robot.nv)
        ref, _ = solve(robot, robot.forward(before), stack, dt=dt, previous=previous,
                       predicted=predicted)  # fmt: skip
        assert_velocity(log["qdot"][k], ref, f"step {k}")


def check_logged_steps(result, ks):
    """Steps ``ks`` of a run's log against the oracle: step k solved at row k − 1's state
    toward waypoint k gives row k's q̇ and level values, integrating that q̇ over dt gives
    row k's state, and row k's pose and manipulabilities are Pinocchio's at that state."""
    setup, log = result.setup, result.log
    robot, stack, dt = setup.robot, setup.stack, setup.scenario.dt
    n, B_of = robot.n, (lambda kin: None if stack.basis is None else stack.basis.basis(kin))
    for k in ks:
        before = robot.state(log["arm"][k - 1], log["platform"][k - 1])
        setup.set_targets(k)
        ref, info = oracle.solve(robot, robot.forward(before), stack, dt)
        qdot = log["qdot"][k]
        assert_velocity(qdot, ref, f"step {k}")
        tol = 1e-8 * (1 + np.linalg.norm(ref))  # J q̇'s error, as in check_fast
        values = oracle.level_values(info, ref, dt, stack.tolerance)
        np.testing.assert_allclose(log["level_residual"][k], [v[0] for v in values], atol=tol)
        np.testing.assert_array_equal(log["level_met"][k], [float(v[1]) for v in values])
        np.testing.assert_allclose(log["level_damping"][k], info["damping"], rtol=1e-8, atol=1e-12)
        assert log["singular"][k] == any(lam > 0 for lam in info["damping"])
        assert log["scale"][k] == pytest.approx(info["scale"], rel=1e-9, abs=1e-12)
        # the exact arc / the track at s + Ṡ dt, from the logged q̇: round-off only
        after = oracle.step(robot, stack, before, qdot, dt)
        np.testing.assert_allclose(log["arm"][k], after.arm, rtol=0, atol=1e-12)
        np.testing.assert_allclose(log["platform"][k], after.base, rtol=0, atol=1e-11)
        kin = robot.forward(robot.state(log["arm"][k], log["platform"][k]))
        T = kin.T_world_ee
        np.testing.assert_allclose(log["ee_pos"][k], T.translation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(log["ee_rot"][k], T.rotation, rtol=0, atol=1e-12)
        J_ee, B = kin.J_world_ee[setup.ee_task.row_index], B_of(kin)
        J_stack = np.vstack(
            [oracle.rows(kin, t)[1] for lv in stack.active_levels for t in lv.tasks]
        )
        manips = [
            J_ee[:, :n],
            J_ee if B is None else J_ee @ B,
            J_stack if B is None else J_stack @ B,
        ]
        for field, J in zip(("manip_arm", "manip_ee", "manip_stack"), manips, strict=True):
            # the library's √det(J Jᵀ) (Cholesky pivots of J Jᵀ) is good to ~κ(J)² ε
            sv = np.linalg.svd(J, compute_uv=False)
            rel = 1e-9 + 10 * np.finfo(float).eps * (sv[0] / sv[-1]) ** 2
            w = oracle.manipulability(J)
            assert log[field][k] == pytest.approx(w, rel=rel, abs=1e-15), (field, k)
    setup.set_targets(log.rows - 1)  # as the run left them


@pytest.mark.parametrize("bounds", ["seed", "sns"])
@pytest.mark.parametrize("variant", ["ee-first-all", "platform-first-all"])
def test_scenario_run_fast_equals_reference(tiago, variant, bounds):
    """A spherical run on the compiled loop, some of its steps against the oracle (the
    textbook seed policy); and its log equal to the reference loop's, under either
    policy. The latter is plumbing, not math (both loops call the one core): the compiled
    loop's precomputed targets, its own kinematics and integration and its bulk log rows
    give the log the general loop writes."""
    from wmra.scenarios import run

    fast = run("tiago-spherical", variant, robot=tiago, solver="fast", bounds=bounds)
    ref = run("tiago-spherical", variant, robot=tiago, solver="reference", bounds=bounds)
    assert fast.log.meta["solver"] == "fast" and ref.log.meta["solver"] == "reference"
    # the run leaves the tasks at the last waypoint, as the reference loop does
    np.testing.assert_allclose(
        fast.setup.ee_task.target.translation, fast.setup.trajectory.ee_position[-1]
    )
    if bounds == "seed":
        check_logged_steps(fast, logged_steps(fast.log, 100))
    else:
        check_steps_against_solve(fast, logged_steps(fast.log, 100))
    assert fast.log.rows == ref.log.rows == (801 if bounds == "seed" else 811)  # ramps
    for field in ref.log.arrays:
        np.testing.assert_allclose(fast.log[field], ref.log[field], atol=1e-9, err_msg=field)
    np.testing.assert_array_equal(fast.log["level_met"], ref.log["level_met"])
    for key in ("ee_pos_err_max", "platform_pos_err_max", "manip_arm_mean", "singular_steps"):
        assert fast.metrics[key] == pytest.approx(ref.metrics[key], rel=1e-9, abs=1e-12), key


@pytest.mark.parametrize(
    ("scenario", "variant"),
    [("tiago-track", "ln"), ("tiago-track", "mm"), ("tiago-track", "predefined"),
     ("wmra-pick-place", "mm")],
)  # fmt: skip
@pytest.mark.parametrize("bounds", ["seed", "sns"])
def test_track_run_fast_equals_reference(robots, scenario, variant, bounds):
    """A track run on the compiled loop, some of its steps against the oracle (seed);
    and its log equal to the reference loop's under either policy (plumbing, as in
    test_scenario_run_fast_equals_reference: the compiled loop keeps s and κ(s) itself
    and integrates along the compiled track)."""
    from wmra.scenarios import get_scenario, run

    robot = robots[get_scenario(scenario).robot]
    # every 4th waypoint of the track scenarios' path: a shorter run, the same tracks
    kw = {"robot": robot, "step": 0.02, "bounds": bounds}
    fast = run(scenario, variant, solver="fast", **kw)
    ref = run(scenario, variant, solver="reference", **kw)
    assert fast.log.meta["solver"] == "fast" and ref.log.meta["solver"] == "reference"
    assert fast.log.rows == ref.log.rows > 50
    if bounds == "seed":
        check_logged_steps(fast, logged_steps(fast.log, 40))
    else:
        check_steps_against_solve(fast, logged_steps(fast.log, 40))
        if variant == "predefined":  # fails to track (its claim): the logs part at row 70
            return
    for field in ref.log.arrays:
        np.testing.assert_allclose(fast.log[field], ref.log[field], atol=1e-9, err_msg=field)
    np.testing.assert_array_equal(fast.log["level_met"], ref.log["level_met"])
    for key in ("ee_pos_err_max", "manip_ee_mean", "platform_speed_max"):
        assert fast.metrics[key] == pytest.approx(ref.metrics[key], rel=1e-9, abs=1e-12), key


def test_runs_fall_back_to_the_general_solve(tiago, monkeypatch):
    from wmra.scenarios import run, runner

    def uncovered(robot, stack, **kwargs):
        raise UnsupportedStackError("not covered (a test)")

    monkeypatch.setattr(runner, "FastSolver", uncovered)
    auto = run("tiago-track", "ln", robot=tiago, step=0.1)
    assert auto.log.meta["solver"] == "reference"
    with pytest.raises(UnsupportedStackError, match="a test"):
        run("tiago-track", "ln", robot=tiago, solver="fast", step=0.1)
    with pytest.raises(wmra.InvalidValueError, match="valid choices"):
        run("tiago-spherical", robot=tiago, solver="numba")


def test_log_values_match_the_oracle(wmra_robot):
    """FastSolver.log_values (what the compiled loop logs) against the oracle, on the slow
    stack (caps bind, level 2 gives way); and equal to what report() reads from the same
    step, which is plumbing: two read-outs of one kernel output."""
    robot = wmra_robot
    state = robot.random_state(np.random.default_rng(12))
    kin = robot.forward(state)
    stack = _stacks(robot, kin, "wmra")["slow"]
    fast, ref, info = check_fast(robot, state, stack, "slow")
    met, residual, damping, singular, scale, level_scale, level_manip, held = fast.log_values()
    values = oracle.level_values(info, ref, DT, stack.tolerance)
    tol = 1e-8 * (1 + np.linalg.norm(ref))  # J q̇'s error, as in check_fast
    np.testing.assert_array_equal(met, [float(m) for _, m, _ in values])
    np.testing.assert_allclose(residual, [r for r, _, _ in values], rtol=0, atol=tol)
    np.testing.assert_allclose(damping, info["damping"], rtol=1e-8, atol=1e-12)
    assert singular == float(any(lam > 0 for lam in info["damping"]))
    assert scale == pytest.approx(info["scale"], rel=1e-9, abs=1e-12)
    assert min(met) == 0.0 and max(residual) > 0.01  # a level gave way
    rep = fast.report(DT)
    np.testing.assert_array_equal(met, [float(lv.met) for lv in rep.levels])
    np.testing.assert_allclose(residual, [lv.residual for lv in rep.levels], rtol=1e-12)
    np.testing.assert_array_equal(damping, [lv.damping for lv in rep.levels])
    assert singular == float(rep.singular) and scale == rep.scale
    np.testing.assert_array_equal(level_scale, [lv.scale for lv in rep.levels])
    np.testing.assert_array_equal(level_manip, [lv.manipulability for lv in rep.levels])
    np.testing.assert_array_equal(
        held, [held_codes(robot.arm_joints, lv.saturated) for lv in rep.levels]
    )


def test_interrupted_fast_run_leaves_a_loadable_log(tiago, tmp_path, monkeypatch):
    from wmra.scenarios import RunLog, compiled_stepper, run, runner

    chunk = runner.ROLLOUT_CHUNK
    # (solver="fast": the compiled loop even without numba, as plain Python)
    # Ctrl-C during the third chunk: the two chunks before it are logged, each to the
    # row whose kinematics its last step computed
    path = tmp_path / "run.csv"
    real = FastSolver.rollout
    calls = {"n": 0}

    def interrupted(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(FastSolver, "rollout", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run("tiago-spherical", "ee-first-all", robot=tiago, log_path=path, solver="fast")
    log = RunLog.load(path)
    assert not log.complete and log.rows == 2 * chunk
    assert log.meta["solver"] == "fast" and "KeyboardInterrupt" in log.meta["error"]
    assert np.all(np.isfinite(log["ee_pos"])) and np.all(log["manip_arm"] > 0)
    monkeypatch.setattr(FastSolver, "rollout", real)
    full = run("tiago-spherical", "ee-first-all", robot=tiago, solver="fast")
    for field in ("arm", "ee_pos", "manip_stack", "track_s"):
        np.testing.assert_array_equal(log[field], full.log[field][: log.rows], err_msg=field)

    # a non-finite target stops the compiled loop at its step; every row before it is kept
    bad = chunk + 37
    real_targets = compiled_stepper.precomputed_targets

    def poisoned(setup, fast):
        table = real_targets(setup, fast).copy()
        table[bad, 3] = np.nan  # the end-effector target's x
        return table

    monkeypatch.setattr(compiled_stepper, "precomputed_targets", poisoned)
    path = tmp_path / "run.npz"
    with pytest.raises(wmra.InvalidValueError, match=f"non-finite velocity at step {bad}"):
        run("tiago-spherical", "ee-first-all", robot=tiago, log_path=path, solver="fast")
    log = RunLog.load(path)
    assert not log.complete and log.rows == bad
    np.testing.assert_array_equal(log["arm"], full.log["arm"][:bad])
    np.testing.assert_array_equal(log["manip_ee"], full.log["manip_ee"][:bad])


def test_targets_gains_and_feedforward_are_read_at_every_step(wmra_robot):
    robot = wmra_robot
    state = robot.random_state(np.random.default_rng(21))
    kin = robot.forward(state)
    stack = _stacks(robot, kin, "wmra")["platform_first"]
    fast = FastSolver(robot, stack)
    fast.step(state, DT)
    platform, (sph, orient) = stack.levels[0].tasks[0], stack.levels[1].tasks
    rng = np.random.default_rng(5)
    for change in range(4):
        if change == 0:
            T = kin.T_world_ee.homogeneous.copy()
            T[:3, :3] = pin.exp3(np.array([0.03, 0.05, 0.02])) @ T[:3, :3]
            orient.set_target(T)
        elif change == 1:
            sph.set_target(sph.target + rng.normal(scale=0.03, size=sph.dim))
            platform.set_target(platform.target + np.array([0.02, -0.01]))
        elif change == 2:
            sph.gain, platform.gain = 3.0, 7.0
            # the waypoint is now within the heading radius: "on the spot"
            platform.heading_radius = 1.5 * np.linalg.norm(platform.target - state.base[:2])
        else:
            orient.feedforward = [0.01, -0.02, 0.03]
        # the same FastSolver: it must read the changed targets, gains and feed-forwards
        check_fast(robot, state, stack, f"change {change}", fast=fast)


def test_compiled_kinematics_match_pinocchio(robots, mixed):
    import pinocchio as pin

    from wmra.solver import _kernels as K  # noqa: N812 - the kernels' namespace
    from wmra.solver.chain import compile_chain

    kinds = {mixed.model.joints[j].shortname() for j in mixed._joint_ids}
    # unaligned revolute and prismatic, aligned prismatic and continuous, unaligned continuous
    assert kinds == {
        "JointModelRevoluteUnaligned", "JointModelPZ", "JointModelRUBY",
        "JointModelPrismaticUnaligned", "JointModelRevoluteUnboundedUnaligned",
    }  # fmt: skip
    rng = np.random.default_rng(8)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for robot in [*robots.values(), mixed]:
        chain = compile_chain(robot)
        kin = np.zeros(K.kin_size(robot.nv))
        data = robot.model.createData()
        nv = robot.nv
        for _ in range(10):
            state = wmra.State(rng.uniform(-2.5, 2.5, robot.n), rng.uniform(-3, 3, 3))
            K.fk_kernel(chain.ci, chain.cf, state.arm, state.base, kin)
            q = robot.to_configuration(state)
            pin.computeJointJacobians(robot.model, data, q)
            for f, fid in enumerate((robot._ee_id, robot._platform_id)):
                T = pin.updateFramePlacement(robot.model, data, fid).homogeneous
                J = pin.getFrameJacobian(robot.model, data, fid, lwa)[:, robot._v_cols]
                np.testing.assert_allclose(kin[16 * f : 16 * f + 16].reshape(4, 4), T, atol=1e-12)
                Jk = kin[32 + 6 * nv * f : 32 + 6 * nv * (f + 1)].reshape(6, nv)
                np.testing.assert_allclose(Jk, J, atol=1e-12, err_msg=robot.name)
    # and the solve on it matches the oracle's
    state = mixed.random_state(rng)
    kin0 = mixed.forward(state)
    T = kin0.T_world_ee.homogeneous.copy()
    T[:3, 3] += [0.02, -0.01, 0.03]
    sph = SphericalTask(("D", "alpha", "beta"), gain=1 / DT)
    sph.set_target(sph.values(kin0) + 0.05)
    stack = Stack([Level(EndEffectorTask(T, gain=1 / DT), SRDamping(0.1, 0.001)), Level(sph)])
    for kinematics in ("compiled", "pinocchio"):
        fast = FastSolver(mixed, stack, kinematics=kinematics)
        check_fast(mixed, state, stack, kinematics, fast=fast)
    with pytest.raises(wmra.InvalidValueError, match="valid choices"):
        FastSolver(mixed, stack, kinematics="numba")


def test_prismatic_joints_arm_gradient_and_floor_on_the_fast_path(mixed):
    """On an arm with prismatic joints the fast path covers the arm objective's analytic
    gradient and the manipulability floor: the step equals the oracle's (its gradient by
    finite differences), free and on a track, and the kernel's floor row equals the
    general path's (whose gradient test_jacobians checks by finite differences)."""
    import importlib

    from wmra.limits import ManipulabilityLimit
    from wmra.solver import _kernels
    from wmra.solver.plan import unpack

    general = importlib.import_module("wmra.solver.solve")
    robot = mixed
    rows = ("x", "y", "z", "wx")
    rng = np.random.default_rng(12)
    track = TrackConstraint(SineTrack(0.0, 0.6, 2.5, -3.0, 6.0), "point")  # the oracle's κ(s)
    for basis in (None, track):
        for _ in range(4):
            state = robot.random_state(rng)
            if basis is not None:
                state = basis.state_at(robot, state.arm, 1.3)
            kin = robot.forward(state)
            T = kin.T_world_ee.homogeneous.copy()
            T[:3, 3] += rng.normal(scale=0.01, size=3)
            obj = ManipulabilityObjective("arm", gain=4.0, rows=rows)
            ee = EndEffectorTask(T, rows=("x", "y", "z"), gain=1 / DT)
            stack = Stack([Level(ee, SRDamping(0.1, 0.001))], objective=obj, basis=basis)
            check_fast(robot, state, stack, f"arm objective, basis {basis}")
            g_fd = oracle.gradient(robot, state, stack)
            assert min(abs(g_fd[1]), abs(g_fd[3])) > 1e-3  # the prismatic j2 and j4 move w
            limits = [*default_limits(max_joint_acceleration="default"),
                      ManipulabilityLimit(0.01, rows=rows)]  # fmt: skip
            floored = Stack([Level(ee)], objective=obj, basis=basis, bounds="sns",
                            limits=limits)  # fmt: skip
            fast = FastSolver(robot, floored)
            p = unpack(fast._ip, fast._fp)
            kin = robot.forward(state)  # check_fast ran forward() since
            B = None if basis is None else basis.basis(kin)
            dim = robot.nv if B is None else robot.nv - 1
            isw = np.ones(dim)
            prev = rng.uniform(-0.1, 0.1, robot.nv)
            A1, lo1, _, labels, _, _ = general._bound_rows(robot, kin, floored, B, isw, DT, prev)
            kappa = 0.0 if B is None else float(B[-1, -1])
            J_ee = np.ascontiguousarray(kin.J_world_ee)
            w, g = _kernels._floor_gradient(J_ee, p, fast._anc, dim, kappa)
            assert labels[-1][0] == "arm manipulability" and w > 0
            np.testing.assert_allclose(g, A1[-1], rtol=0, atol=1e-10)
            qdot, _ = solve(robot, kin, floored, dt=DT, previous=prev)
            np.testing.assert_allclose(fast.step(state, DT, previous=prev), qdot, atol=1e-9)


SEGMENTS = [Line(1.0), Arc(0.8, np.pi / 3), Arc(1.2, -np.pi / 2), Line(2.0)]
TRACKS = {
    "sine": lambda: SineTrack(0.2, -0.5, 1.7, -3.0, 6.0),
    "segments": lambda: SegmentTrack([0.3, -0.2], 0.4, SEGMENTS),
}


def test_compiled_tracks_match_the_tracks():
    from wmra.solver.compiled_track import compile_track

    rng = np.random.default_rng(3)
    for name, make in TRACKS.items():
        track = make()
        compiled = compile_track(track)
        # inside, at the ends and beyond them (clipped)
        for s in [*rng.uniform(0.0, track.length, 200), 0.0, track.length, -0.3, track.length + 1]:
            x, y, h, kappa, dkappa = compiled.eval(s)
            np.testing.assert_allclose([x, y, h], track.pose(s), atol=1e-12, err_msg=name)
            inside = min(max(s, 0.0), track.length)
            assert kappa == pytest.approx(track.curvature(inside), abs=1e-12), name
            assert dkappa == pytest.approx(track.curvature_rate(inside), abs=1e-11), name
        # and they are each other's derivatives: (x, y)' = (cos h, sin h), h' = κ, κ' = dκ/ds
        # (central differences, h = 1e-5: truncation ~1e-10 · the third derivative; away
        # from a segment track's joints, where κ jumps)
        d = 1e-5
        joints = np.cumsum([0.0, *(p.length for p in SEGMENTS)]) if name == "segments" else []
        for s in rng.uniform(0.01, track.length - 0.01, 50):
            if np.any(np.abs(np.asarray(joints) - s) < 2 * d):
                continue
            plus, minus = np.array(compiled.eval(s + d)), np.array(compiled.eval(s - d))
            x, y, h, kappa, dkappa = compiled.eval(s)
            np.testing.assert_allclose(
                (plus - minus)[:4] / (2 * d),
                [np.cos(h), np.sin(h), kappa, dkappa],
                atol=1e-7,
                err_msg=f"{name} at s = {s}",
            )


def _track_stacks(robot, kin, constraint, name):
    rows = ("x", "y") if name == "pmm" else ("x", "y", "z", "wx", "wy", "wz")
    ee = EndEffectorTask(kin.T_world_ee, rows=rows, gain=1 / DT)
    s0 = constraint.arclength(kin.state)
    progress = TrackProgressTask(constraint, s0 + 0.004, gain=1 / DT)
    sr = SRDamping(0.1, 0.001)
    mm = {m: ManipulabilityObjective(m, gain=2.0, rows=rows) for m in ("arm", "ee", "stack")}
    return {
        "ln": Stack([Level(ee)], basis=constraint),
        "jla": Stack([Level(ee, sr)], weighting=JointLimitAvoidance(), basis=constraint),
        "mm_stack": Stack([Level(ee, sr)], objective=mm["stack"], basis=constraint),
        "mm_ee": Stack([Level(ee, sr)], objective=mm["ee"], basis=constraint),
        "mm_arm": Stack([Level(ee, sr)], objective=mm["arm"], basis=constraint),
        "predefined": Stack([Level([ee, progress], sr)], basis=constraint),
        "two_levels": Stack([Level(ee, sr), Level(progress)], objective=mm["ee"], basis=constraint),
        "slow": Stack(
            [Level(ee, sr)],
            objective=mm["stack"],
            max_joint_speed=0.05,
            max_wheel_speed=0.3,
            basis=constraint,
        ),
        # the "ee" and "stack" measures without a basis (the stack with platform rows)
        "ee_free": Stack([Level(ee, sr)], objective=mm["ee"]),
        "stack_free": Stack(
            [Level(ee, sr), Level(PlatformTask([0.1, 0.0]))], objective=mm["stack"]
        ),
    }


@pytest.mark.parametrize("track", TRACKS)
@pytest.mark.parametrize("name", ["pmm", "wmra", "tiago"])
def test_fast_on_a_track_matches_the_oracle(robots, name, track):
    """FastResult on a track basis (κ(s) from the compiled track) against the oracle, on
    stacks test_oracle.py's track stacks do not have (every measure, the progress row on
    level 2, JLA on a track; the "ee" and "stack" measures without a basis)."""
    robot = robots[name]
    constraint = TrackConstraint(TRACKS[track](), "point")  # the oracle's κ(s), Eq. 6.1
    rng = np.random.default_rng(17)
    checked = 0
    for _ in range(6):
        s = rng.uniform(0.2, constraint.track.length - 0.2)
        state = constraint.state_at(robot, robot.random_state(rng).arm, s)
        kin = robot.forward(state)
        T0 = kin.T_world_ee.homogeneous.copy()
        for label, stack in _track_stacks(robot, kin, constraint, name).items():
            T = T0.copy()
            T[:3, 3] += rng.normal(scale=0.02, size=3)
            T[:3, :3] = pin.exp3(rng.normal(scale=0.03, size=3)) @ T[:3, :3]
            stack.levels[0].tasks[0].set_target(T)
            fast, ref, info = check_fast(robot, state, stack, label)
            np.testing.assert_allclose(
                fast.report(DT).qdot_reduced,
                info["reduced"],
                rtol=0,
                atol=RTOL * np.linalg.norm(ref) + ATOL,
                err_msg=label,
            )
            checked += 1
    assert checked == 6 * 10


def test_rollout_and_step_check_their_arrays(wmra_robot):
    """The kernels do not check bounds, so the Python side checks every shape."""
    from wmra.scenarios import build, get_scenario
    from wmra.scenarios.compiled_stepper import precomputed_speeds, precomputed_targets

    setup = build(get_scenario("wmra-spherical").with_variant("ee-first-all"), wmra_robot)
    fast = FastSolver(setup.robot, setup.stack)
    targets = precomputed_targets(setup, fast)
    N, width = len(targets), fast.rollout_width()
    arm, base = setup.state0.arm.copy(), fast.track_base(setup.state0)
    rows = np.zeros((N, width))
    good = {"arm": arm, "base": base, "targets": targets, "dt": DT, "log_rows": [0, 1, 2],
            "rows": rows}  # fmt: skip
    bad = {
        "rows": np.zeros((N - 1, width)),
        "base": np.zeros(7),
        "arm": np.zeros(wmra_robot.n + 1),
        "targets": targets[:, :-1],
        "log_rows": [0, 6],
    }
    for name, value in bad.items():
        with pytest.raises(wmra.InvalidValueError, match=name if name != "targets" else "targets"):
            fast.rollout(1, 5, **{**good, name: value})
    with pytest.raises(wmra.InvalidValueError, match="k0 <= k1"):
        fast.rollout(0, 5, **good)
    with pytest.raises(wmra.InvalidValueError, match="k0 <= k1"):
        fast.rollout(1, N + 2, **good)
    assert fast.rollout(1, 5, **good) == 5  # and the good call runs
    speeds = precomputed_speeds(setup, fast)  # the catch-up speeds per waypoint
    fresh = {**good, "arm": arm.copy(), "base": base.copy(), "rows": np.zeros_like(rows)}
    for wrong in (speeds[:-1], speeds[:, :-1], -speeds, speeds * np.nan):
        with pytest.raises(wmra.InvalidValueError, match="speeds"):
            fast.rollout(1, 5, **{**fresh, "speeds": np.ascontiguousarray(wrong)})
    assert fast.rollout(1, 5, **fresh, speeds=speeds) == 5
    with pytest.raises(wmra.InvalidValueError, match="targets need shape"):
        fast.step(setup.state0, DT, targets=targets[0, :-1])
    # step 1 of the rollout solved at the start toward waypoint 1: step() with that row
    qdot = fast.step(setup.state0, DT, targets=targets[1])
    np.testing.assert_allclose(rows[1, fast.rollout_layout()["qdot"]], qdot, rtol=0, atol=1e-15)


def test_the_plan_crosses_into_the_kernel_by_name(wmra_robot):
    """unpack(*pack(plan)) gives every field back: the layout lives in those two only."""
    from wmra.solver.plan import Plan, pack, unpack

    robot = wmra_robot
    kin = robot.forward(robot.state())
    sph = SphericalTask(("D", "alpha"), [0.9, 0.3])
    stack = Stack(
        [Level(EndEffectorTask(kin.T_world_ee), SRDamping()), Level(sph, 0.01)],
        objective=ManipulabilityObjective("arm", gain=2.0),
        weighting=JointLimitAvoidance(max_weight=1e6),
    )
    plan = FastSolver(robot, stack).plan
    assert plan.levels == 2 and plan.rows == 8 and plan.use_weighting and plan.use_objective
    assert plan.weight_max == 1e6 and plan.objective_gain == 2.0
    back = unpack(*pack(plan))
    assert type(back).__name__ == "Plan" and back._fields == Plan._fields
    for name in Plan._fields:
        a, b = getattr(plan, name), getattr(back, name)
        np.testing.assert_array_equal(np.asarray(b), np.asarray(a), err_msg=name)


def test_manipulability_floor_rows_are_the_general_paths(robots):
    """The kernel's manipulability floor row (``_kernels._bound_rows``) is the general
    path's (``ManipulabilityLimit.rows`` through ``solve._bound_rows``) to round-off, on
    random states of each robot, free and on a track; and a floor run on the compiled
    loop keeps the floor."""
    import importlib

    from wmra.limits import ManipulabilityLimit
    from wmra.solver import _kernels
    from wmra.solver.plan import unpack

    general = importlib.import_module("wmra.solver.solve")
    rng = np.random.default_rng(41)
    for name, robot in robots.items():
        rows = ("x", "y") if name == "pmm" else ("x", "y", "z", "wx", "wy", "wz")
        for track in (None, TrackConstraint(SineTrack(0.0, 0.6, 2.5, -3.0, 6.0))):
            ee = EndEffectorTask(np.eye(4), rows=rows)
            limits = [
                *default_limits(max_joint_acceleration="default",
                                max_platform_acceleration=(1.0, 1.5)),
                ManipulabilityLimit(0.05, rows=rows),
            ]  # fmt: skip
            stack = Stack([Level(ee)], bounds="sns", basis=track, limits=limits)
            fast = FastSolver(robot, stack)
            p = unpack(fast._ip, fast._fp)
            for _ in range(3):
                state = robot.random_state(rng)
                if track is not None:
                    state = track.state_at(robot, state.arm, 2.2)
                kin = robot.forward(state)
                B = None if track is None else track.basis(kin)
                dim = robot.nv if B is None else robot.nv - 1
                isw = rng.uniform(0.5, 1.5, dim)
                prev = rng.uniform(-0.1, 0.1, robot.nv)
                A1, lo1, hi1, labels, soft, _ = general._bound_rows(
                    robot, kin, stack, B, isw, 0.05, prev
                )
                kappa = 0.0 if track is None else float(B[-1, -1])
                J_ee = np.ascontiguousarray(kin.J_world_ee)
                w, g = _kernels._floor_gradient(J_ee, p, fast._anc, dim, kappa)
                s_now = 0.0 if track is None else 2.2  # (no extent in these limits)
                A2, lo2, hi2 = _kernels._bound_rows(
                    state.arm.copy(), prev, 0.05, p, isw, dim, kappa, s_now, np.inf, w, g
                )
                assert labels[-1] == ("arm manipulability", "", "") and soft[-1]
                np.testing.assert_allclose(A2, A1, rtol=0, atol=1e-10)
                np.testing.assert_allclose(lo2, lo1, rtol=0, atol=1e-12)
                assert hi2[-1] == hi1[-1] == np.inf


@pytest.mark.parametrize(
    ("floor_rows", "objective_rows"),
    [(("x", "y", "z"), ("x", "y", "z")), (("x", "y", "z", "wx", "wy", "wz"), ("x", "y", "z"))],
)
def test_an_arm_objective_beside_a_floor_is_the_general_paths(wmra_robot, floor_rows,
                                                              objective_rows):  # fmt: skip
    """The kernel takes the arm objective's gradient from the manipulability floor's
    when both measure the same rows, and computes its own when they do not: the step,
    its objective value and its report equal the general path's either way."""
    from wmra.limits import ManipulabilityLimit

    robot = wmra_robot
    rng = np.random.default_rng(8)
    for _ in range(4):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        T = kin.T_world_ee.copy()
        T.translation = T.translation + rng.normal(scale=0.01, size=3)
        limits = [*default_limits(max_joint_acceleration="default"),
                  ManipulabilityLimit(1e-4, rows=floor_rows)]  # fmt: skip
        stack = Stack(
            [Level(EndEffectorTask(T, gain=1 / DT))],
            objective=ManipulabilityObjective("arm", gain=3.0, rows=objective_rows),
            bounds="sns",
            limits=limits,
        )
        prev = rng.uniform(-0.05, 0.05, robot.nv)
        qdot, report = solve(robot, kin, stack, dt=DT, previous=prev)
        fast = FastSolver(robot, stack)
        np.testing.assert_allclose(fast.step(state, DT, previous=prev), qdot, rtol=0, atol=1e-9)
        assert fast.report(DT).objective == pytest.approx(report.objective, rel=1e-12)
