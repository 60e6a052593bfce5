"""Acceleration bounds and braking position limits (wmra.limits), and whole runs under
saturation in the null space that keep every bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmra.errors import InvalidValueError
from wmra.limits import (
    JointAccelerationLimit,
    JointPositionLimit,
    JointSpeedLimit,
    PlatformAccelerationLimit,
    WheelSpeedLimit,
    braking_rate,
    joint_rate_bounds,
)
from wmra.scenarios import run
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver
from wmra.solver.sns import closest_inside
from wmra.tasks import EndEffectorTask, PlatformTask

DT = 0.05


def bounds(q, prev, cap, lo, hi, accel, dt=DT, positions=True):
    out_lo, out_hi = np.empty(len(q)), np.empty(len(q))
    joint_rate_bounds(np.asarray(q, float), np.asarray(prev, float), np.asarray(cap, float),
                      np.asarray(lo, float), np.asarray(hi, float), positions,
                      np.asarray(accel, float), dt, out_lo, out_hi)  # fmt: skip
    return out_lo, out_hi


def test_braking_rate_stops_inside_and_tends_to_the_period_bound():
    a, d = 2.0, 0.1
    v = braking_rate(d, a, DT)
    assert v * DT + v * v / (2 * a) == pytest.approx(d, rel=1e-12)  # just stops at the limit
    assert braking_rate(0.0, a, DT) == 0.0 and braking_rate(-0.1, a, DT) == 0.0
    assert braking_rate(d, math.inf, DT) == d / DT  # no acceleration bound
    assert braking_rate(d, 1e9, DT) == pytest.approx(d / DT, rel=1e-5)


def test_precedence_when_bounds_do_not_meet():
    # moving at 3 rad/s with a cap of 1: slow down as fast as allowed, not to the cap
    lo, hi = bounds([0.0], [3.0], [1.0], [-10.0], [10.0], [4.0])
    assert lo[0] == hi[0] == pytest.approx(3.0 - 4.0 * DT)
    # past the upper limit and moving out: brake at a, the position gives way
    lo, hi = bounds([1.1], [0.5], [2.0], [-1.0], [1.0], [4.0])
    assert lo[0] == hi[0] == pytest.approx(0.5 - 4.0 * DT)
    # at rest inside: the usual box
    lo, hi = bounds([0.0], [0.0], [1.0], [-1.0], [1.0], [math.inf])
    assert (lo[0], hi[0]) == (-1.0, 1.0)
    # without positions or a period only the cap (and no acceleration without a period)
    lo, hi = bounds([0.99], [0.0], [1.0], [-1.0], [1.0], [4.0], dt=-1.0)
    assert (lo[0], hi[0]) == (-1.0, 1.0)


def test_a_joint_driven_at_its_limit_brakes_and_never_crosses():
    """Full speed toward the limit, every period at the upper bound: the joint stops
    inside, its rate changes by at most a dt, and every period's bound can be met."""
    q, v, q_max, a, cap = 0.0, 0.0, 0.5, 3.0, 1.5
    for _ in range(400):
        lo, hi = bounds([q], [v], [cap], [-1.0], [q_max], [a])
        assert lo[0] <= hi[0]
        new = hi[0]
        assert abs(new - v) <= a * DT * (1 + 1e-12)
        assert abs(new) <= cap + 1e-12
        q, v = q + new * DT, new
        assert q <= q_max + 1e-12
    assert q == pytest.approx(q_max, abs=1e-3) and abs(v) < 1e-2


def test_limit_objects_rows_and_errors(wmra_robot):
    robot, state = wmra_robot, wmra_robot.state()
    prev = np.linspace(-0.3, 0.3, robot.nv)
    rows = JointAccelerationLimit(2.0).rows(robot, state, DT, prev)
    np.testing.assert_allclose(rows.lo, prev[: robot.n] - 0.1)
    np.testing.assert_allclose(rows.hi, prev[: robot.n] + 0.1)
    assert rows.labels == robot.arm_joints
    default = JointAccelerationLimit().accelerations(robot)
    np.testing.assert_allclose(default, robot.velocity_limit / 0.5)
    plat = PlatformAccelerationLimit().rows(robot, state, DT, prev)
    np.testing.assert_allclose(plat.lo, prev[robot.n :] - [0.05, 0.075])
    assert plat.labels == ("platform acceleration", "platform yaw acceleration")
    assert JointAccelerationLimit().rows(robot, state, None, prev).A.shape[0] == 0
    for bad in (lambda: JointAccelerationLimit(-1.0), lambda: JointAccelerationLimit("urdf"),
                lambda: PlatformAccelerationLimit(0.0)):  # fmt: skip
        with pytest.raises(InvalidValueError):
            bad()
    task = EndEffectorTask(robot.forward(state).T_world_ee)
    with pytest.raises(InvalidValueError, match="bounds='sns'"):
        Stack([task], limits=[JointAccelerationLimit()], bounds="seed")
    # the seed policy's default limits carry no acceleration bound; sns's do
    assert not any(isinstance(lim, JointAccelerationLimit) for lim in Stack([task]).limits)
    assert any(isinstance(lim, PlatformAccelerationLimit)
               for lim in Stack([task], bounds="sns").limits)  # fmt: skip


def _moving_stack(robot, state, rng):
    kin = robot.forward(state)
    T = kin.T_world_ee.copy()
    T.translation = T.translation + rng.normal(scale=0.03, size=3)
    ee = EndEffectorTask(T, gain=1 / DT)
    plat = PlatformTask([state.x + 0.1, state.y, state.phi], gain=1 / DT)
    return kin, Stack([Level(ee, SRDamping()), Level(plat, SRDamping())], bounds="sns")


@pytest.mark.parametrize("name", ["pmm", "wmra", "tiago"])
def test_both_paths_bound_the_change_from_the_previous_velocity(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(21)
    acc = robot.velocity_limit / 0.5
    moved = 0
    for _ in range(15):
        state = robot.random_state(rng)
        kin, stack = _moving_stack(robot, state, rng)
        prev = np.concatenate([rng.uniform(-0.5, 0.5, robot.n) * robot.velocity_limit,
                               rng.uniform(-0.05, 0.05, 2)])  # fmt: skip
        qdot, report = solve(robot, kin, stack, dt=DT, previous=prev)
        fast = FastSolver(robot, stack)
        np.testing.assert_allclose(fast.step(state, DT, previous=prev), qdot, atol=1e-9)
        assert fast.report(DT).relaxation == report.relaxation
        assert report.feasible
        change = np.abs(qdot - prev)
        assert np.all(change[: robot.n] <= acc * DT + 1e-9)
        assert change[robot.n] <= 1.0 * DT + 1e-9 and change[robot.n + 1] <= 1.5 * DT + 1e-9
        moved += bool(np.any(change > 1e-6))
    assert moved >= 10


def test_bounds_that_cannot_be_met_are_widened_softest_first(wmra_robot):
    """A yaw rate far above what its acceleration bound lets the wheel caps keep: the
    yaw-acceleration bound is widened, by the least factor, and the report says so."""
    robot, state = wmra_robot, wmra_robot.state()
    kin, stack = _moving_stack(robot, state, np.random.default_rng(2))
    cap = 2.0
    stack = Stack(stack.levels, bounds="sns", limits=[
        JointSpeedLimit(), JointPositionLimit(), WheelSpeedLimit(cap),
        PlatformAccelerationLimit()])  # fmt: skip
    b, r = robot.drive.wheel_separation, robot.drive.wheel_radius
    yaw_max = cap * r / (b / 2)  # the wheels' limit at Ṡ = 0
    prev = np.zeros(robot.nv)
    prev[-1] = yaw_max + 0.5  # faster than the wheels allow
    qdot, report = solve(robot, kin, stack, dt=DT, previous=prev)
    assert report.relaxation > 1.0 and not report.feasible
    assert "widened" in report.summary()
    wheels = np.abs(robot.drive.wheel_rates(*qdot[robot.n :]))
    assert np.all(wheels <= cap + 1e-9)  # the hard bound holds
    # the least widening: the yaw rate only just reaches the wheels' limit
    assert abs(qdot[-1]) == pytest.approx(yaw_max, rel=1e-5)
    fast = FastSolver(robot, stack)
    np.testing.assert_allclose(fast.step(state, DT, previous=prev), qdot, atol=1e-9)
    assert fast.report(DT).relaxation == pytest.approx(report.relaxation, rel=1e-12)


def test_closest_inside_meets_its_optimality_conditions():
    from scipy.optimize import nnls

    rng = np.random.default_rng(8)
    for _ in range(200):
        p = int(rng.integers(2, 7))
        rho = int(rng.integers(1, p + 1))
        T = rng.normal(size=(rho, p)) * rng.uniform(0.05, 2.0, (rho, 1))  # a task's rows
        tau = rng.normal(size=rho) * 3
        eps = 1e-6 if rng.random() < 0.5 else float(rng.uniform(1e-4, 0.5))  # SR damping
        G = np.vstack([np.eye(p), rng.normal(size=(2, p))])
        glo, ghi = -rng.uniform(0.1, 1, G.shape[0]), rng.uniform(0.1, 1, G.shape[0])
        y = np.zeros(p)
        closest_inside(T, tau, G, glo, ghi, y, np.eye(p), True, eps)
        a = G @ y
        assert np.all(a <= ghi + 1e-9) and np.all(a >= glo - 1e-9)
        grad = T.T @ (T @ y - tau) + eps * y
        up, down = a >= ghi - 1e-7, a <= glo + 1e-7
        normals = np.vstack([G[up], -G[down]]).T
        if normals.shape[1] == 0:
            assert np.linalg.norm(grad) <= 1e-7
            continue
        mu, residual = nnls(np.ascontiguousarray(normals), -grad)
        assert residual <= 1e-6 * (1 + np.linalg.norm(tau))


#: wmra-track starts (bench.robustness, seed 16: perturb-25 #0 and random #13) whose arm
#: passes near its singularity on the track [deg]
NEAR_SINGULAR_TRACK_STARTS = (
    (107.66264863415773, -20.599764822218496, -71.47229058655455, -65.88452237274211,
     46.11913673849425, 90.84646561968444, 8.79758531671886),
    (-25.90968973282907, 25.110811862869987, -3.8287639082590266, -62.73924223650561,
     -10.260238143676517, -34.42946661404466, -45.36889789596757),
)  # fmt: skip


@pytest.mark.parametrize("arm_deg", NEAR_SINGULAR_TRACK_STARTS, ids=["perturb-25-0", "random-13"])
def test_a_scaled_level_gives_way_in_task_space_without_thrashing(arm_deg):
    """When a level is scaled, the velocity moves on to the task velocity nearest the asked
    one in the task's space, damped as the level (``closest_inside`` on Ĵ, r and k). In
    the joint space of the row space (the earlier form) these runs thrashed: joints
    reversing at speed between periods at their acceleration bounds, the tool 1.4 m and
    3.5 m off its path where the seed policy loses 0.22 m and 0.86 m.
    """
    sns = run("wmra-track", "mm", arm_deg=arm_deg, bounds="sns")
    seed = run("wmra-track", "mm", arm_deg=arm_deg, bounds="seed")
    qd = sns.log.arrays["qdot"][:, : sns.setup.robot.n]
    fast = np.abs(qd) > 0.2
    reversals = np.sum((qd[1:] * qd[:-1] < 0) & fast[1:] & fast[:-1])
    assert reversals == 0
    assert sns.metrics["ee_pos_err_max"] <= seed.metrics["ee_pos_err_max"] + 1e-3
    assert sns.metrics["joint_acc_max"] <= 3.0 + 1e-6  # its bounds: v_max / 0.5 s


def test_a_whole_run_keeps_every_bound():
    """wmra-spherical, end-effector first, all terms, under saturation in the null space
    with its acceleration bounds: no bound broken in any period, and the tool on its path.
    """
    r = run("wmra-spherical", "ee-first-all", bounds="sns", solver="reference")
    a, robot = r.log.arrays, r.setup.robot
    qdot, arm, n = a["qdot"], a["arm"], robot.n
    assert np.all(arm >= robot.lower - 1e-9) and np.all(arm <= robot.upper + 1e-9)
    assert np.all(np.abs(qdot[:, :n]) <= robot.velocity_limit + 1e-9)
    change = np.abs(np.diff(qdot, axis=0)) / r.setup.scenario.dt
    assert np.all(change[:, :n] <= robot.velocity_limit / 0.5 + 1e-7)
    assert change[:, n].max() <= 1.0 + 1e-7 and change[:, n + 1].max() <= 1.5 + 1e-7
    cap = robot.drive.max_wheel_speed
    assert np.abs(a["wheel_speed"]).max() <= cap + 1e-9
    # the seed policy on the same run lurches: 5.7 m/s² at the platform (issue 16)
    seed = run("wmra-spherical", "ee-first-all", bounds="seed")
    seed_change = np.abs(np.diff(seed.log.arrays["qdot"], axis=0)) / 0.05
    assert seed_change[:, n].max() > 5.0
    assert r.metrics["ee_pos_err_max"] < 1e-3  # measured 0.86 mm (seed 0.53 mm)


def test_the_supervisors_slew_limits_agree_with_the_stack(wmra_robot):
    from wmra.hw.supervisor import DEFAULT_JOINT_ACCEL, Supervisor

    robot = wmra_robot
    task = EndEffectorTask(robot.forward(robot.state()).T_world_ee)
    sup = Supervisor(robot, lambda reason: None, limits=Stack([task], bounds="sns").limits)
    np.testing.assert_allclose(sup.max_joint_accel, robot.velocity_limit / 0.5)
    d = robot.drive
    assert sup.max_wheel_accel == pytest.approx(
        (1.0 + 1.5 * d.wheel_separation / 2) / d.wheel_radius
    )
    seed = Supervisor(robot, lambda reason: None, limits=Stack([task]).limits)
    assert np.all(seed.max_joint_accel == DEFAULT_JOINT_ACCEL)
    # a command within the solver's bounds passes the slew limit unchanged
    sup.arm()
    state = robot.state()
    step = np.zeros(robot.nv)
    step[: robot.n] = 0.9 * robot.velocity_limit / 0.5 * DT
    arm, wheels = sup.command(step, state, DT)
    np.testing.assert_allclose(arm, step[: robot.n])


def _all_variants():
    from wmra.scenarios import SCENARIOS, get_scenario

    return [(name, v) for name in SCENARIOS for v in get_scenario(name).variant_names]


@pytest.mark.parametrize(("name", "variant"), _all_variants())
def test_every_scenario_keeps_its_joint_bounds_under_sns(name, variant):
    """Every run of every scenario under saturation in the null space with acceleration
    bounds (the fast path): no position limit crossed, no speed cap or acceleration bound
    broken, to 1e-9 — the predefined-translation runs, built to fail, included."""
    r = run(name, variant, bounds="sns")
    a, robot, dt = r.log.arrays, r.setup.robot, r.setup.scenario.dt
    n = robot.n
    assert np.all(a["arm"] >= robot.lower) and np.all(a["arm"] <= robot.upper)
    assert np.all(np.abs(a["qdot"][:, :n]) <= robot.velocity_limit + 1e-9)
    change = np.abs(np.diff(a["qdot"][:, :n], axis=0))
    assert np.all(change <= robot.velocity_limit / 0.5 * dt + 1e-9)
    cap = robot.drive.max_wheel_speed
    if cap is not None:
        assert np.abs(a["wheel_speed"]).max() <= cap + 1e-9


def test_ramp_field_resolves_per_policy():
    from wmra.scenarios import get_scenario

    sc = get_scenario("wmra-spherical")
    assert sc.with_variant().ramp_steps == 10  # auto: 0.5 s under sns with accelerations
    assert sc.with_variant(bounds="seed").ramp_steps == 0  # the dissertation's sampling
    assert sc.with_variant(accelerations=False).ramp_steps == 0
    assert sc.with_variant(ramp=0.25).ramp_steps == 5
    assert sc.with_variant(bounds="seed", ramp=1.0).ramp_steps == 20
    for bad in (-0.1, float("nan"), "slow", True):
        with pytest.raises(InvalidValueError, match="ramp must be"):
            sc.with_variant(ramp=bad)


def test_the_ramps_let_the_bounded_robot_start_on_its_path():
    """From rest at the desired 0.1 m/s the accelerations bounds made the tool lag 1.66 mm
    (wmra-track, ln); with the speed ramps it tracks to microns (measured 4 µm)."""
    ramped = run("wmra-track", "ln")
    assert ramped.metrics["ee_pos_err_max"] < 1e-4
    stepped = run("wmra-track", "ln", ramp=0)
    assert stepped.metrics["ee_pos_err_max"] > 1e-3  # measured 1.66 mm


def test_the_gradient_sets_the_free_motion_instead_of_adding_to_it():
    """Under the acceleration bounds the last period's gradient motion is left in the
    freedom of the levels (N u); added to it, the gradient integrated over the periods:
    pmm-track's platform then ran to 1.9 m/s and its tool 0.92 m off its path. Set,
    it moves as under the seed policy (measured 2.01 mm, joints ≤ 0.83 rad/s)."""
    for solver in ("auto", "reference"):
        r = run("pmm-track", "mm", solver=solver)
        assert r.metrics["ee_pos_err_max"] < 2.5e-3
        assert np.abs(r.log["qdot"]).max() < 1.0


def test_a_manipulability_floor_keeps_the_arm_off_the_stretched_elbow():
    """wmra-spherical ee-first-all under sns stretches the arm below the issue's 1e-3
    (measured 6.8e-4; 6e-7, joint 4 at 0°, before the catch-up cap took each step's own
    target speed); with the floor as a bound (1e-3) it keeps w ≥ 1e-3 within
    round-off, the tool within 1 mm, the accelerations within their
    bounds, and the claims of the scenario (the platform falls behind from x ≈ 0.5 m and
    recovers)."""
    from wmra.limits import ManipulabilityLimit

    free = run("wmra-spherical", "ee-first-all", manipulability_floor=None)
    assert free.log["manip_arm"].min() < 0.9e-3
    r = run("wmra-spherical", "ee-first-all")  # the scenario's floor: 1e-3
    assert r.setup.scenario.manipulability_floor == 1e-3
    assert any(isinstance(lim, ManipulabilityLimit) for lim in r.setup.stack.limits)
    ref = run("wmra-spherical", "ee-first-all", solver="reference")
    from wmra._jit import HAVE_NUMBA

    assert r.log.meta["solver"] == ("fast" if HAVE_NUMBA else "reference")
    assert ref.log.meta["solver"] == "reference"
    assert ref.log["manip_arm"].min() >= 1e-3 * (1 - 1e-3)
    assert ref.metrics["ee_pos_err_max"] < 1e-3  # measured 0.40 mm (fast the same)
    w = r.log["manip_arm"]
    assert w.min() >= 1e-3 * (1 - 1e-3)  # measured 1.67e-3
    assert r.metrics["ee_pos_err_max"] < 1e-3  # measured 0.40 mm
    a, n = r.log.arrays, r.setup.robot.n
    change = np.abs(np.diff(a["qdot"], axis=0)) / 0.05
    assert np.all(change[:, :n] <= r.setup.robot.velocity_limit / 0.5 + 1e-7)
    assert change[:, n].max() <= 1.0 + 1e-7
    # the metrics' accelerations are these (the seed policy's lurch: 5.7 m/s²)
    assert r.metrics["platform_acc_max"] == pytest.approx(change[:, n].max(), rel=1e-12)
    assert r.metrics["platform_yaw_acc_max"] == pytest.approx(change[:, n + 1].max(), rel=1e-12)
    assert r.metrics["joint_acc_max"] == pytest.approx(change[:, :n].max(), rel=1e-12)
    pl = np.linalg.norm(a["platform"][:, :2] - a["platform_des"][:, :2], axis=1)
    assert pl.max() > 0.2 and pl[-1] < 0.01
    # not under the seed policy, which assumes q̇ = 0 meets every bound
    seed = get_scenario_stack_error()
    assert "bounds='sns'" in seed


def get_scenario_stack_error() -> str:
    from wmra.limits import ManipulabilityLimit

    with pytest.raises(InvalidValueError) as info:
        Stack([Level(EndEffectorTask(np.eye(4)))], bounds="seed", limits=[ManipulabilityLimit()])
    return str(info.value)


def test_manipulability_limit_rejects_bad_values():
    from wmra.limits import ManipulabilityLimit
    from wmra.scenarios import get_scenario

    for kw in ({"minimum": 0.0}, {"minimum": float("nan")}, {"recovery": 0.0}, {"rows": ("q",)}):
        with pytest.raises(InvalidValueError):
            ManipulabilityLimit(**kw)
    with pytest.raises(InvalidValueError, match="manipulability_floor"):
        get_scenario("wmra-spherical").with_variant(manipulability_floor=-1.0)


def test_catch_up_caps_the_feedback_of_a_task_that_fell_behind():
    """Task.catch_up: |gain e_i| ≤ v_i + √(2 a_i max(|e_i| − v_i dt, 0)); a row one step
    behind (|e| ≤ v dt) is corrected as before, the whole lag otherwise only as fast as it
    can be braked from."""
    from wmra.models import load_robot

    robot = load_robot("wmra")
    state = robot.random_state(np.random.default_rng(2))
    kin = robot.forward(state)
    task = EndEffectorTask(kin.T_world_ee.homogeneous, rows=("x", "y", "z"), gain=1 / DT)
    v, a = np.array([0.1, 0.05, 0.02]), 0.25
    task.catch_up = (v, a)
    e_small = np.array([0.004, -0.0025, 0.001])  # within one step at v
    np.testing.assert_allclose(task.task_velocity(kin, e_small, DT), e_small / DT, rtol=1e-12)
    e_big = np.array([0.3, -0.2, 0.0005])
    expected = np.sign(e_big) * np.minimum(
        np.abs(e_big) / DT, v + np.sqrt(2 * a * np.maximum(np.abs(e_big) - v * DT, 0))
    )
    got = task.task_velocity(kin, e_big, DT)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert abs(got[0]) < 0.2 * abs(e_big[0]) / DT  # 6 m/s asked without the cap
    np.testing.assert_allclose(task.task_velocity(kin, e_big), e_big / DT)  # no period
    task.catch_up = None
    np.testing.assert_allclose(task.task_velocity(kin, e_big, DT), e_big / DT)
    for bad in ((1.0, 0.0), (-1.0, 1.0), ([0.1, 0.1], 1.0), 3.0):
        with pytest.raises(InvalidValueError, match="catch_up"):
            task.catch_up = bad


def test_catch_up_is_the_same_on_both_paths():
    """A spherical level 2 far from its target with the cap: the compiled step gives the
    general solve's velocity and the capped ṙ."""
    from wmra.models import load_robot
    from wmra.tasks import SphericalTask

    robot = load_robot("wmra")
    rng = np.random.default_rng(7)
    for _ in range(5):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        ee = EndEffectorTask(kin.T_world_ee.homogeneous, gain=1 / DT)
        sph = SphericalTask(("D", "alpha"), gain=1 / DT)
        sph.set_target(sph.values(kin) + rng.uniform(-0.4, 0.4, 2))
        sph.catch_up = ([0.1, 0.08], 0.25)
        stack = Stack([Level(ee, SRDamping(0.1, 0.001)), Level(sph)], bounds="sns")
        prev = rng.uniform(-0.05, 0.05, robot.nv)
        q1, rep = solve(robot, kin, stack, dt=DT, previous=prev)
        q2 = FastSolver(robot, stack).step(state, DT, previous=prev)
        np.testing.assert_allclose(q2, q1, rtol=1e-9, atol=1e-11)
        e = rep.levels[1].error
        cap = np.array([0.1, 0.08]) + np.sqrt(
            2 * 0.25 * np.maximum(np.abs(e) - np.array([0.1, 0.08]) * DT, 0)
        )
        np.testing.assert_allclose(
            rep.levels[1].desired, np.sign(e) * np.minimum(np.abs(e) / DT, cap), rtol=1e-12
        )


def test_the_catch_up_speed_is_the_step_s_own_target_motion():
    """Setup.set_targets(k) caps the platform-driving tasks at 1.05 × how fast the step
    into waypoint k moves their targets (angles wrapped), not at the trajectory's largest
    speed; the compiled rollout gets the same per-waypoint speeds."""
    from wmra.scenarios import build, get_scenario
    from wmra.scenarios.compiled_stepper import precomputed_speeds
    from wmra.scenarios.config import AUTO_CATCH_UP

    cases = (("pmm-spherical", "ee-first-all"), ("wmra-spherical", "platform-first-all"))
    for name, variant in cases:
        setup = build(get_scenario(name).with_variant(variant))
        sph = setup.spherical_task
        idx = [("D", "alpha", "beta").index(c) for c in sph.components]
        moves = np.abs(np.diff(setup.spherical_targets[:, idx], axis=0))
        for k in (1, 7, len(moves) // 2, len(moves)):
            setup.set_targets(k)
            v, a = sph.catch_up
            np.testing.assert_allclose(v, 1.05 * moves[k - 1] / setup.scenario.dt, rtol=1e-9)
            assert np.all(a == AUTO_CATCH_UP)
        speeds = setup.catch_up_speeds[sph.name]
        assert speeds.shape == (len(setup.trajectory), len(idx))
        assert speeds[:, 0].min() < 0.5 * speeds[:, 0].max()  # the speeds do change
        if setup.platform_task is not None:
            pose = setup.trajectory.platform_pose
            step = np.linalg.norm(np.diff(pose[:, :2], axis=0), axis=1)
            setup.set_targets(5)
            np.testing.assert_allclose(
                setup.platform_task.catch_up[0][0], 1.05 * step[4] / setup.scenario.dt
            )
        fast = FastSolver(setup.robot, setup.stack)
        packed = precomputed_speeds(setup, fast)
        assert packed.shape[0] == len(setup.trajectory)
        width = len(idx)
        assert any(np.array_equal(packed[:, i : i + width], speeds) for i in range(packed.shape[1]))
        with pytest.raises(InvalidValueError, match="catch-up speeds"):
            fast.pack_speeds([np.zeros((3, 1)) if t is sph else None for t in fast.tasks])
    assert build(get_scenario("pmm-spherical").with_variant(bounds="seed")).catch_up_speeds == {}


def test_a_platform_a_few_millimetres_behind_does_not_swing():
    """pmm-spherical ee-first-all from a perturbed start: where D's targets slow down at
    the reach cap (t ≈ 25.5 s), a cap at the trajectory's largest D speed (0.12 m/s) kept
    asking for it while D was a few mm off; with the tool 80° off the platform's heading
    that drove the acceleration-bounded platform back and forth at ±1.3 m/s for 20 s (16
    reversals). At the step's own target speed it brakes in time: measured 2 reversals,
    ≥ −0.05 m/s and ≤ 0.94 m/s, as the seed policy (2, −0.04, 0.73), the tool within
    0.1 mm; both paths the same."""
    arm_deg = (-6.230082860196007, 77.12090514344204, 87.3954406121752)
    runs = {s: run("pmm-spherical", "ee-first-all", arm_deg=arm_deg, solver=s)
            for s in ("auto", "reference")}  # fmt: skip
    assert runs["auto"].log.meta["solver"] == "fast"
    for r in runs.values():
        m = r.metrics
        assert m["platform_reversals"] <= 2
        assert m["platform_speed_min"] > -0.05
        assert m["platform_speed_max"] < 1.0
        assert m["ee_pos_err_max"] < 1e-4
    np.testing.assert_allclose(runs["auto"].log["qdot"], runs["reference"].log["qdot"], atol=1e-9)


def test_the_wheelchair_does_not_reverse_on_its_way_out_of_the_stretched_arm():
    """wmra-spherical ee-first-all under sns: as the arm leaves its stretched elbow (t ≈
    35 s) level 2's D/α error, 1/dt of 0.4 m, made the acceleration-bounded platform swing
    (0.48 → −0.22 m/s, two reversals); with the catch-up cap on the platform-driving task
    it slows down and goes on (no reversal, Ṡ ≥ 0.005 m/s), the tool within 1 mm."""
    from wmra.scenarios.config import AUTO_CATCH_UP

    capped = run("wmra-spherical", "ee-first-all")
    assert capped.setup.scenario.catch_up == AUTO_CATCH_UP
    assert capped.metrics["platform_reversals"] == 0
    assert capped.metrics["platform_speed_min"] > 0.0
    assert capped.metrics["ee_pos_err_max"] < 1e-3  # measured 0.40 mm
    swinging = run("wmra-spherical", "ee-first-all", gains={"catch_up": None})
    assert swinging.metrics["platform_reversals"] >= 2
    assert swinging.metrics["platform_speed_min"] < -0.1
    assert run("wmra-spherical", "ee-first-all", bounds="seed").setup.scenario.catch_up is None
