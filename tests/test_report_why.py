"""The solve report says why a level was not met: which bound held each saturated row
(a joint's acceleration, speed or position bound), and a cause per level (issue 16)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmra.limits import (
    BOUND_KINDS,
    JointAccelerationLimit,
    JointPositionLimit,
    JointSpeedLimit,
    PlatformAccelerationLimit,
    WheelSpeedLimit,
    braking_rate,
    joint_accelerations,
    joint_caps,
    joint_rate_bounds,
    joint_rate_sources,
)
from wmra.scenarios import run, why_not_met
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver
from wmra.solver.report import held_codes, held_labels
from wmra.tasks import EndEffectorTask, PlatformTask

DT = 0.05


def _sources(q, prev, cap, lo, hi, accel, dt=DT, positions=True):
    args = [np.asarray(x, float) for x in (q, prev, cap, lo, hi)]
    a, b = joint_rate_sources(*args, positions, np.asarray(accel, float), dt)
    return [BOUND_KINDS[k] for k in a], [BOUND_KINDS[k] for k in b]


def test_each_end_of_a_joint_interval_names_what_sets_it():
    # at rest: the acceleration bound on both sides
    assert _sources([0.0], [0.0], [1.0], [-1.0], [1.0], [4.0]) == (["acceleration"],
                                                                   ["acceleration"])  # fmt: skip
    # near the cap: accelerating below, the cap above
    assert _sources([0.0], [0.9], [1.0], [-1.0], [1.0], [4.0]) == (["acceleration"], ["speed"])
    # moving toward the upper limit close to it: braking above
    assert _sources([0.99], [0.1], [1.0], [-1.0], [1.0], [4.0]) == (["acceleration"],
                                                                    ["position"])  # fmt: skip
    # faster than the cap: the acceleration bound's lower end on both sides
    assert _sources([0.0], [3.0], [1.0], [-10.0], [10.0], [4.0]) == (["acceleration"],
                                                                     ["acceleration"])  # fmt: skip
    # no acceleration bound: the cap, and the limit one period away
    assert _sources([0.99], [0.0], [1.0], [-1.0], [1.0], [math.inf]) == (["speed"],
                                                                         ["position"])  # fmt: skip
    # no period: only the cap; no cap either: nothing
    assert _sources([0.99], [0.0], [1.0], [-1.0], [1.0], [4.0], dt=-1.0) == (["speed"],
                                                                             ["speed"])  # fmt: skip
    assert _sources([0.0], [0.0], [math.inf], [-1.0], [1.0], [math.inf], dt=-1.0) == (
        ["unbounded"], ["unbounded"])  # fmt: skip


def test_the_named_bound_is_the_value_of_that_end():
    """On random joints, each end of the interval equals the named kind's own bound on
    one of its sides (the acceleration box, ±cap, or the braking rate toward a limit)."""
    rng = np.random.default_rng(5)
    n = 4000
    q = rng.uniform(-1.2, 1.2, n)
    prev = rng.uniform(-2.5, 2.5, n)
    cap = rng.choice([0.5, 1.0, 2.0, math.inf], n)
    accel = rng.choice([1.0, 4.0, 20.0, math.inf], n)
    q_lo, q_hi = np.full(n, -1.0), np.full(n, 1.0)
    lo, hi = np.empty(n), np.empty(n)
    joint_rate_bounds(q, prev, cap, q_lo, q_hi, True, accel, DT, lo, hi)
    src = joint_rate_sources(q, prev, cap, q_lo, q_hi, True, accel, DT)
    seen = set()
    for i in range(n):
        own = {
            "acceleration": (prev[i] - accel[i] * DT, prev[i] + accel[i] * DT),
            "speed": (-cap[i], cap[i]),
            "position": (
                -braking_rate(q[i] - q_lo[i], accel[i], DT),
                braking_rate(q_hi[i] - q[i], accel[i], DT),
            ),
            "unbounded": (-math.inf, math.inf),
        }
        for end, value in ((0, lo[i]), (1, hi[i])):
            kind = BOUND_KINDS[src[end][i]]
            seen.add((end, kind))
            assert min(abs(value - v) for v in own[kind]) <= 1e-12 * (1 + abs(value)), (
                i, end, kind, value, own[kind])  # fmt: skip
    assert {k for _, k in seen} == {"acceleration", "speed", "position"}


def _check_named_bounds(robot, report, qdot, prev, caps, accel):
    """Every saturated joint's label names a bound its velocity sits on."""
    names = {j: i for i, j in enumerate(robot.arm_joints)}
    checked = 0
    for label in report.levels[0].saturated:
        name, kind, side = label.rsplit(" ", 2)
        if name not in names:
            continue
        i = names[name]
        ends = {  # either end: a joint faster than its cap has both at one end
            "acceleration": (prev[i] - accel[i] * DT, prev[i] + accel[i] * DT),
            "speed": (-caps[i], caps[i]),
        }.get(kind)
        if ends is None:  # position: braking toward the limit on that side
            assert kind == "position", label
            continue
        assert min(abs(qdot[i] - v) for v in ends) <= 1e-9, (label, qdot[i], ends)
        checked += 1
    return checked


@pytest.mark.parametrize("name", ["wmra", "tiago"])
def test_both_paths_name_the_bound_that_held_each_joint(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(31)
    caps = 0.6 * robot.velocity_limit
    accel = robot.velocity_limit / 0.5
    limits = [JointSpeedLimit(caps), JointPositionLimit(), JointAccelerationLimit(accel),
              WheelSpeedLimit(), PlatformAccelerationLimit()]  # fmt: skip
    checked, kinds = 0, set()
    for _ in range(25):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        T = kin.T_world_ee.copy()
        T.translation = T.translation + rng.normal(scale=0.05, size=3)
        stack = Stack([Level(EndEffectorTask(T, gain=1 / DT), SRDamping())], limits=limits,
                      bounds="sns")  # fmt: skip
        prev = np.concatenate([rng.uniform(-0.7, 0.7, robot.n) * robot.velocity_limit,
                               rng.uniform(-0.05, 0.05, 2)])  # fmt: skip
        qdot, report = solve(robot, kin, stack, dt=DT, previous=prev)
        fast = FastSolver(robot, stack)
        np.testing.assert_allclose(fast.step(state, DT, previous=prev), qdot, atol=1e-9)
        assert fast.report(DT).levels[0].saturated == report.levels[0].saturated
        # the solver's own held row: the labels' codes, on both paths
        held = held_codes(robot.arm_joints, report.levels[0].saturated)
        np.testing.assert_array_equal(report.levels[0].held, held)
        np.testing.assert_array_equal(fast.report(DT).levels[0].held, held)
        checked += _check_named_bounds(robot, report, qdot, prev, caps, accel)
        kinds |= {lab.rsplit(" ", 2)[1] for lab in report.levels[0].saturated}
    assert checked >= 20
    assert {"acceleration", "speed"} <= kinds


def test_a_joint_at_its_limit_is_named_by_its_position_bound(wmra_robot):
    robot = wmra_robot
    arm = robot.state().arm.copy()
    arm[1] = robot.upper[1]
    state = robot.state(arm)
    kin = robot.forward(state)
    J = kin.J_world_ee[:3]
    d = np.linalg.pinv(J)[1] / np.linalg.norm(np.linalg.pinv(J)[1])
    T = kin.T_world_ee.copy()
    T.translation = T.translation + 0.005 * d
    task = EndEffectorTask(T, rows=("x", "y", "z"), gain=1 / DT)
    limits = [JointSpeedLimit(), JointPositionLimit(), WheelSpeedLimit()]  # from rest: no ramp
    stack = Stack([Level(task, SRDamping())], limits=limits, bounds="sns")
    for report in (solve(robot, kin, stack, dt=DT)[1], _fast_report(robot, stack, state)):
        assert f"{robot.arm_joints[1]} position (upper)" in report.levels[0].saturated
        assert report.levels[0].why == "met" and report.why == "every level met"


def _fast_report(robot, stack, state, previous=None):
    fast = FastSolver(robot, stack)
    fast.step(state, DT, previous=previous)
    return fast.report(DT)


def _far_stack(robot, state, bounds, limits):
    kin = robot.forward(state)
    T = kin.T_world_ee.copy()
    T.translation = T.translation + np.array([0.3, -0.2, 0.1])
    plat = PlatformTask([state.x + 0.5, state.y, state.phi], gain=1 / DT)
    levels = [Level(EndEffectorTask(T, rows=("x", "y", "z"), gain=1 / DT), SRDamping()),
              Level(plat, SRDamping())]  # fmt: skip
    return kin, Stack(levels, limits=limits, bounds=bounds)


def test_why_names_the_bounds_that_scaled_a_level(wmra_robot):
    robot, state = wmra_robot, wmra_robot.state()
    limits = [JointSpeedLimit(0.2), JointPositionLimit(), WheelSpeedLimit(1.0)]
    kin, stack = _far_stack(robot, state, "sns", limits)
    for report in (solve(robot, kin, stack, dt=DT)[1], _fast_report(robot, stack, state)):
        level = report.levels[0]
        assert level.scale < 0.5 and not level.met
        assert level.why.startswith(f"scaled to {level.scale:.3g} by the bounds at ")
        assert all(label in level.why for label in level.saturated)
        assert any(" speed (" in label for label in level.saturated)
        assert report.why == f"level 1 end_effector: {level.why}"
        assert "GAVE WAY: scaled to" in report.summary()
    # the seed policy scales the whole solution to its caps instead
    kin, stack = _far_stack(robot, state, "seed", limits)
    report = solve(robot, kin, stack, dt=DT)[1]
    assert report.levels[0].why == f"scaled to {report.scale:.3g} by the speed caps"


def test_why_names_a_singularity_and_a_level_left_without_directions(wmra_robot):
    robot, state = wmra_robot, wmra_robot.state()
    kin = robot.forward(state)
    T = kin.T_world_ee.copy()
    T.translation = T.translation + np.array([0.02, 0.0, 0.01])
    # damping on from a manipulability above the level's: the level reads as near a singularity
    damped = Stack([Level(EndEffectorTask(T, gain=1 / DT), SRDamping(k0=0.1, w0=10.0))],
                   limits=[], bounds="sns")  # fmt: skip
    for report in (solve(robot, kin, damped, dt=DT)[1], _fast_report(robot, damped, state)):
        level = report.levels[0]
        assert level.damping > 0.0 and not level.met
        assert level.why == f"damped near a singularity (w = {level.manipulability:.2g})"
    # a second level wanting another tool position: level 1's 6 rows leave it only the
    # directions the tool does not see
    T2 = kin.T_world_ee.copy()
    T2.translation = T2.translation + np.array([0.0, 0.02, 0.0])
    two = Stack([Level(EndEffectorTask(T, gain=1 / DT)),
                 Level(EndEffectorTask(T2, rows=("x", "y", "z"), gain=1 / DT))],
                limits=[], bounds="sns")  # fmt: skip
    for report in (solve(robot, kin, two, dt=DT)[1], _fast_report(robot, two, state)):
        second = report.levels[1]
        assert report.levels[0].met and not second.met and second.rank < 3
        assert second.why.endswith(f"{second.rank} of its 3 directions left by the levels above")
        assert report.why.startswith("level 2 ")


def test_held_codes_and_labels_round_trip(wmra_robot):
    joints = wmra_robot.arm_joints
    saturated = (f"{joints[3]} acceleration (upper)", f"{joints[0]} position (lower)",
                 f"{joints[6]} speed (lower)", "left wheel speed (upper)",
                 "platform yaw acceleration (lower)", "arm manipulability (lower)",
                 "some user limit (upper)")  # fmt: skip
    held = held_codes(joints, saturated)
    assert held.shape == (len(joints) + 6,)
    assert held[3] == 1 and held[0] == -3 and held[6] == -2 and held[7] == 1
    assert held[10] == -1 and held[12] == -1 and np.count_nonzero(held) == 6
    assert set(held_labels(joints, held)) == set(saturated[:-1])  # a user's row has no slot
    # the solver's rows give the same codes without the labels' text
    from wmra.solver.solve import held_row

    labels = [(j, "acceleration", "position") for j in joints]
    labels[6] = (joints[6], "speed", "speed")
    labels += [("left wheel speed", "", ""), ("platform yaw acceleration", "", ""),
               ("arm manipulability", "", ""), ("some user limit", "", "")]  # fmt: skip
    side = np.zeros(len(labels))  # rows 0-6 the joints, then wheel, yaw, floor, user
    side[[3, 8]] = 1  # joint 4 at its upper end (position), the yaw acceleration's upper
    side[[0, 6, 7, 9, 10]] = -1
    out = held_row(wmra_robot, side, labels)
    assert out[3] == 3 and out[0] == -1 and out[6] == -2  # position, acceleration, speed
    assert out[7] == -1 and out[10] == 1 and out[12] == -1  # left wheel, yaw, floor slots
    assert np.count_nonzero(out) == 6  # the user's row has no slot
    assert set(held_labels(joints, out)) == {
        f"{joints[3]} position (upper)", f"{joints[0]} acceleration (lower)",
        f"{joints[6]} speed (lower)", "left wheel speed (lower)",
        "platform yaw acceleration (upper)", "arm manipulability (lower)"}  # fmt: skip


@pytest.fixture(scope="module")
def predefined_runs():
    """tiago-track's predefined variant under sns (its track progress and tool cannot both
    be met, so level 1 is scaled and held often), on both paths."""
    return run("tiago-track", "predefined", solver="fast", progress=False), run(
        "tiago-track", "predefined", solver="reference", progress=False
    )


def test_both_paths_log_what_held_each_level(predefined_runs):
    fast, ref = (r.log for r in predefined_runs)
    np.testing.assert_array_equal(fast["held"], ref["held"])
    # the paths' kinematics differ by round-off (1e-15); since level 1's give-way keeps
    # the platform's speed (TrackConstraint.give_way_inertia) the arms part by up to
    # 1e-9 rad in this run (w down to 1.3e-5), its scales, the optima of a programme on
    # that near-singular Jacobian, by up to 3.2e-7 and the manipulabilities by 1.4e-11
    # (1e-9 and 1e-12 before the inertia)
    np.testing.assert_allclose(fast["arm"], ref["arm"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(fast["level_scale"], ref["level_scale"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast["level_manip"], ref["level_manip"], rtol=1e-9, atol=1e-10)
    assert np.count_nonzero(fast["held"]) > 300 and (fast["level_scale"][1:] < 1).sum() > 100


def test_under_seed_level_1_logs_the_uniform_scale():
    """The dissertation's policy scales the whole solution: level 1's logged scale is that
    factor on both paths (tiago-track predefined is scaled on 14 steps), and nothing is held."""
    for solver in ("fast", "reference"):
        log = run("tiago-track", "predefined", solver=solver, progress=False, bounds="seed").log
        np.testing.assert_allclose(log["level_scale"][:, 0], log["scale"], rtol=0, atol=1e-12)
        assert (log["level_scale"][1:, 0] < 1).sum() >= 10 and not log["held"].any()


def test_a_logged_joint_code_names_the_bound_its_velocity_sits_on(predefined_runs):
    """Each joint the log says was held: its commanded rate is on that bound (the
    acceleration box around the last rate, its cap, or its braking rate toward a limit)."""
    result = predefined_runs[0]
    log, robot, stack = result.log, result.setup.robot, result.setup.stack
    n, dt = robot.n, log.meta["dt"]
    caps = joint_caps(stack.limits, robot)
    accel = joint_accelerations(stack.limits, robot)
    held, qdot, arm = log["held"][:, 0, :n], log["qdot"][:, :n], log["arm"]
    counted = {1: 0, 2: 0, 3: 0}
    for k, j in zip(*np.nonzero(held[1:]), strict=True):
        k += 1  # row k: the step from row k - 1's state, after row k - 1's rate
        code, v, prev = held[k, j], qdot[k, j], qdot[k - 1, j]
        q = arm[k - 1, j]
        ends = {
            1: (prev - accel[j] * dt, prev + accel[j] * dt),
            2: (-caps[j], caps[j]),
            3: (-braking_rate(q - robot.lower[j], accel[j], dt),
                braking_rate(robot.upper[j] - q, accel[j], dt)),
        }[abs(int(code))]  # fmt: skip
        assert min(abs(v - e) for e in ends) <= 1e-9 * (1 + abs(v)), (k, j, code, v, ends)
        counted[abs(int(code))] += 1
    assert counted[3] > 20  # the arm_6 joint at its lower limit


def test_why_not_met_counts_the_log(predefined_runs):
    log = predefined_runs[0].log
    lines = why_not_met(log)
    assert len(lines) == 1  # one level
    met, scale = log["level_met"][1:, 0], log["level_scale"][1:, 0]
    off = met < 0.5
    scaled = off & (scale < 1)
    damped = off & (log["level_damping"][1:, 0] > 0)
    assert lines[0].startswith(f"level 1 {log.meta['levels'][0]}: not met on {off.sum()} of "
                               f"{met.size} steps")  # fmt: skip
    assert f"scaled on {scaled.sum()} (down to {scale[scaled].min():.3g})" in lines[0]
    assert f"damped near a singularity on {damped.sum()}" in lines[0]
    # the most frequent bound, counted here from the codes
    held = log["held"][1:, 0][scaled]
    counts = {}
    for row in held:
        for lab in held_labels(tuple(log.meta["arm_joints"]), row):
            counts[lab] = counts.get(lab, 0) + 1
    best = max(counts, key=counts.get)
    assert f"held most by {best} on {counts[best]}" in lines[0]
    # a run that meets every level says nothing
    assert why_not_met(run("pmm-track", "mm", solver="fast", progress=False).log) == []


def test_why_tells_the_joint_limit_weights_from_a_singularity():
    """A TIAGo track start (the robustness set's perturb-25 #12) whose tool falls 91 mm
    behind with level 1 never scaled: its damping read the weighted Jacobian, whose
    manipulability the joint-limit weights of a joint at 3 mrad from its limit took to
    4e-4 while the tool's own stayed at 0.24. The stretched arm of wmra-spherical is a
    singularity of the kinematics instead."""
    from bench.robustness import case_robot, make_start

    start = make_start(16, "tiago", "track", "perturb-25", 12)
    log = run("tiago-track", robot=case_robot("tiago", "track"), arm_deg=start.arm_deg,
              progress=False).log  # fmt: skip
    (line,) = why_not_met(log)
    damped = log["level_damping"][1:, 0] > 0
    weighted = damped & (log["manip_ee"][1:] > 100 * log["level_manip"][1:, 0])
    assert weighted.sum() > 150 and "scaled" not in line
    assert f"damped by the joint-limit weights on {weighted.sum()} " in line
    assert f"damped near a singularity on {(damped & ~weighted).sum()} " in line or (
        damped == weighted).all()  # fmt: skip
    (line,) = why_not_met(run("wmra-spherical", "ee-first-all", progress=False).log)
    assert "damped near a singularity on " in line and "joint-limit weights" not in line


def test_a_step_damped_by_the_joint_limit_weights_says_so_on_both_paths():
    """The TIAGo start above at t = 28 s: level 1's weighted manipulability 5e-4, 0.25
    without the weights (its Jacobian in the solver's space, the track basis at κ̄). A
    stack without the weighting has no such value, and its damping is off there."""
    from bench.robustness import case_robot, make_start

    start = make_start(16, "tiago", "track", "perturb-25", 12)
    result = run("tiago-track", robot=case_robot("tiago", "track"), arm_deg=start.arm_deg,
                 progress=False)  # fmt: skip
    setup, robot, log = result.setup, result.setup.robot, result.log
    k = 560
    state = setup.constraint.state_at(robot, log["arm"][k - 1], float(log["track_s"][k - 1]))
    setup.set_targets(k)
    kin = robot.forward(state)
    prev = log["qdot"][k - 1]
    _, ref = solve(robot, kin, setup.stack, dt=DT, previous=prev)
    fast = _fast_report(robot, setup.stack, state, previous=prev)
    for report in (ref, fast):
        level = report.levels[0]
        assert level.damping > 0 and level.unweighted_manipulability > 100 * level.manipulability
        assert level.why == (f"damped by the joint-limit weights (w = {level.manipulability:.2g}"
                             f", {level.unweighted_manipulability:.2g} without them)")  # fmt: skip
    assert fast.levels[0].unweighted_manipulability == pytest.approx(
        ref.levels[0].unweighted_manipulability, rel=1e-9)  # fmt: skip
    assert ref.levels[0].unweighted_manipulability == pytest.approx(0.254, abs=1e-3)
    bare = Stack(setup.stack.levels, basis=setup.stack.basis, limits=setup.stack.limits,
                 bounds="sns")  # fmt: skip
    _, plain = solve(robot, kin, bare, dt=DT, previous=prev)
    assert plain.levels[0].unweighted_manipulability is None
    assert "joint-limit weights" not in plain.levels[0].why


def _cause_log(met, scale, held, damping, manip_ee, level_manip, *, bounds="sns"):
    """A two-joint run log of one level ("ee", under joint-limit avoidance): row 0 the
    start, then one row per step."""
    from wmra.scenarios import RunLog

    k = len(met)
    arrays = {
        "level_met": np.array(met, float)[:, None],
        "level_scale": np.array(scale, float)[:, None],
        "held": np.array(held, float)[:, None, :],
        "level_damping": np.array(damping, float)[:, None],
        "manip_ee": np.array(manip_ee, float),
        "level_manip": np.array(level_manip, float)[:, None],
        "t": 0.05 * np.arange(k),
    }
    meta = {"n": 2, "bounds": bounds, "levels": ["ee"], "config": {"avoid_limits": True}}
    return RunLog(arrays, meta)


def test_level_cause_names_the_bound_family_that_held_a_level_most():
    from wmra.errors import InvalidValueError
    from wmra.scenarios import CAUSES, level_cause

    z = [0.0] * 8  # slots: 2 joints, then ROW_ORDER (wheels, platform acc., yaw, extent, floor)
    acc_j2 = [0, -1, 0, 0, 0, 0, 0, 0]  # joint 2 at its acceleration bound (lower)
    pos_j1 = [3, 0, 0, 0, 0, 0, 0, 0]  # joint 1 at its position bound (upper)
    plat = [0, 0, 0, 0, 1, 0, 0, 0]  # the platform's acceleration (upper)
    wheels = [0, 0, 1, -1, 0, 0, 0, 0]  # both wheels: counted once, as "wheel speed"
    rows = [  # met, scale, held, damping, manip_ee, level_manip
        (1, 1, z, 0, 0.2, 0.2),  # row 0: the start
        (0, 0.5, acc_j2, 0, 0.2, 0.2),
        (0, 0.4, [-1, 2, 0, 0, 1, 0, 0, 0], 0, 0.2, 0.2),  # joint acc. + speed, platform
        (0, 0.3, plat, 0, 0.2, 0.2),
        (1, 1, acc_j2, 0, 0.2, 0.2),  # met: not counted, whatever its codes
        (0, 0.2, pos_j1, 0, 0.2, 0.2),
        (0, 1, z, 0.05, 0.3, 1e-3),  # damped, weighted (0.3 > 100 × 1e-3)
        (0, 1, z, 0.05, 0.3, 0.01),  # damped near a singularity
        (0, 1, z, 0.05, 0.3, 0.02),
        (0, 1, z, 0.0, 0.3, 0.3),  # neither scaled nor damped: no directions left
        (0, 0.9, wheels, 0, 0.2, 0.2),
        (0, 0.9, z, 0, 0.2, 0.2),  # scaled, but by no row the log slots
    ]
    log = _cause_log(*zip(*rows, strict=True))
    assert level_cause(log, [1, 2, 3]) == "joint acceleration"  # 2 against 2 platform: tie
    assert level_cause(log, [3, 4]) == "platform acceleration"
    assert level_cause(log, [4]) == "met" and level_cause(log, []) == "met"
    assert level_cause(log, [5]) == "joint position"
    assert level_cause(log, [6]) == "joint-limit weights"
    assert level_cause(log, [6, 7, 8]) == "singularity"
    assert level_cause(log, [9]) == "rank"
    assert level_cause(log, [10]) == "wheel speed"
    assert level_cause(log, [11]) == "other bound"
    assert level_cause(log, [2, 3, 5]) == "platform acceleration"  # 2 against 1 and 1
    assert all(level_cause(log, [k]) in CAUSES for k in range(1, len(rows)))
    # the seed policy's uniform factor: the speed caps, whatever the codes say
    seed = _cause_log(*zip(*rows, strict=True), bounds="seed")
    assert level_cause(seed, [1, 2, 3, 5]) == "speed caps"
    assert level_cause(seed, [6, 7, 8]) == "singularity"
    # without joint-limit avoidance the damping is a singularity's
    log.meta["config"] = {"avoid_limits": False}
    assert level_cause(log, [6]) == "singularity"
    with pytest.raises(InvalidValueError, match="row 0 is the start"):
        level_cause(log, [0, 1])
    with pytest.raises(InvalidValueError, match="rows must lie in 1 to 11"):
        level_cause(log, [12])
    with pytest.raises(InvalidValueError, match="valid 0 to 0"):
        level_cause(log, [1], level=1)
