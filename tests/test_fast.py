"""The fast path (FastSolver) returns what the general solve returns, to round-off."""

from __future__ import annotations

import numpy as np
import pytest

import wmra
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver, UnsupportedStackError
from wmra.tasks import (
    EndEffectorTask,
    JointLimitAvoidance,
    ManipulabilityObjective,
    PlatformTask,
    SphericalTask,
)

DT = 0.05


def _stacks(robot, kin, name):
    rows = ("x", "y") if name == "pmm" else ("x", "y", "z", "wx", "wy", "wz")
    planar = name == "pmm"
    ee = EndEffectorTask(kin.T_world_ee, rows=rows, gain=1 / DT)
    comps = ("D", "alpha") if planar else ("D", "alpha", "beta")
    sph = SphericalTask(comps, gain=1 / DT, planar=planar)
    sph.set_target(sph.values(kin) + np.array([-0.08, 0.1, 0.05][: len(comps)]))
    obj = ManipulabilityObjective("arm", gain=5.0, rows=rows)
    return {
        "ln": Stack([Level(ee)]),
        "sr": Stack([Level(ee, SRDamping(0.1, 0.05))]),
        "const": Stack([Level(ee, 0.01)]),
        "priority2": Stack([Level(ee, SRDamping(0.1, 0.001)), Level(sph, SRDamping(0.1, 0.5))]),
        "gpm": Stack([Level(ee, SRDamping(0.1, 0.001)), Level(sph, 0.0)], objective=obj),
        "all": Stack(
            [Level(ee, SRDamping(0.1, 0.001)), Level(sph, SRDamping(0.1, 0.01))],
            objective=obj,
            joint_limits=JointLimitAvoidance(),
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
    }


@pytest.mark.parametrize("name", ["pmm", "wmra", "tiago"])
def test_fast_equals_solve(robots, name):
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
        # targets away from the current pose, so every level has work to do
        for label, stack in stacks.items():
            for lv in stack.levels:
                task = lv.tasks[0]
                if isinstance(task, EndEffectorTask):
                    T = T0.copy()
                    T[:3, 3] += rng.normal(scale=0.02, size=3)
                    task.set_target(T)
            fast = FastSolver(robot, stack)
            qdot = fast.step(state, DT)
            ref, report = solve(robot, robot.forward(state), stack, dt=DT)
            np.testing.assert_allclose(qdot, ref, atol=1e-9, rtol=1e-7, err_msg=label)
            res = fast.result()
            levels = report.levels
            np.testing.assert_allclose(res.damping, [lv.damping for lv in levels], atol=1e-12)
            np.testing.assert_allclose(
                res.manipulability, [lv.manipulability for lv in levels], rtol=1e-7, atol=1e-12
            )
            np.testing.assert_array_equal(res.rank, [lv.rank for lv in levels])
            np.testing.assert_allclose(res.residuals(), [lv.residual for lv in levels], atol=1e-8)
            np.testing.assert_allclose(res.errors, np.concatenate([lv.error for lv in levels]))
            np.testing.assert_allclose(res.weights, report.weights, rtol=1e-9)
            assert res.scale == pytest.approx(report.scale, abs=1e-12)
            if stack.uses_objective:
                assert res.objective == pytest.approx(report.objective, rel=1e-9, abs=1e-14)
            checked += 1
    assert checked == 8 * 9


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
    with pytest.raises(UnsupportedStackError, match="PlatformTask"):
        FastSolver(robot, Stack([Level(ee), Level(PlatformTask([0.0, 0.0, 0.0]))]))
    with pytest.raises(UnsupportedStackError, match="'arm' manipulability"):
        FastSolver(robot, Stack([Level(ee)], objective=ManipulabilityObjective("stack")))
    with pytest.raises(UnsupportedStackError, match="orientation"):
        FastSolver(robot, Stack([Level(EndEffectorTask(kin.T_world_ee, orientation="log3"))]))
    fast = FastSolver(robot, Stack([Level(ee)]))
    with pytest.raises(wmra.InvalidValueError, match="non-finite"):
        fast.step(wmra.State(np.full(robot.n, np.nan), [0, 0, 0]), DT)
    with pytest.raises(wmra.InvalidValueError, match="arm values"):
        fast.step(wmra.State(np.zeros(3), [0, 0, 0]), DT)


def test_report_matches_solve(wmra_robot):
    robot = wmra_robot
    state = robot.random_state(np.random.default_rng(9))
    kin = robot.forward(state)
    stack = _stacks(robot, kin, "wmra")["all"]
    fast = FastSolver(robot, stack)
    fast.step(state, DT)
    rep = fast.report(DT)
    _, ref = solve(robot, robot.forward(state), stack, dt=DT)
    assert [lv.name for lv in rep.levels] == [lv.name for lv in ref.levels]
    for a, b in zip(rep.levels, ref.levels, strict=True):
        assert a.units == b.units and a.met == b.met and a.rank == b.rank
        np.testing.assert_allclose(a.error_after, b.error_after, atol=1e-10)
        assert a.scale == pytest.approx(b.scale, abs=1e-12)
    assert rep.objective == pytest.approx(ref.objective, rel=1e-9)
    assert rep.objective_scale == pytest.approx(ref.objective_scale, abs=1e-12)
    assert rep.singular == ref.singular and rep.capped == ref.capped


def test_scenario_run_fast_equals_reference(tiago):
    from wmra.scenarios import run

    fast = run("tiago-spherical", "ee-first-all", robot=tiago, solver="fast")
    ref = run("tiago-spherical", "ee-first-all", robot=tiago, solver="reference")
    assert fast.log.meta["solver"] == "fast" and ref.log.meta["solver"] == "reference"
    # the fast loop (precomputed targets, kinematics shared with the next solve) writes the
    # same log, field by field
    assert fast.log.rows == ref.log.rows == 801
    for field in ref.log.arrays:
        np.testing.assert_allclose(fast.log[field], ref.log[field], atol=1e-9, err_msg=field)
    np.testing.assert_array_equal(fast.log["level_met"], ref.log["level_met"])
    # and leaves the tasks at the last waypoint, as the reference loop does
    np.testing.assert_allclose(
        fast.setup.ee_task.target.translation, fast.setup.trajectory.ee_position[-1]
    )
    for key in ("ee_pos_err_max", "platform_pos_err_max", "manip_arm_mean", "singular_steps"):
        assert fast.metrics[key] == pytest.approx(ref.metrics[key], rel=1e-9, abs=1e-12), key
    # platform-first uses a PlatformTask: "auto" falls back, "fast" says why
    auto = run("tiago-spherical", "platform-first-all", robot=tiago)
    assert auto.log.meta["solver"] == "reference"
    with pytest.raises(UnsupportedStackError, match="PlatformTask"):
        run("tiago-spherical", "platform-first-all", robot=tiago, solver="fast")
    with pytest.raises(wmra.InvalidValueError, match="valid choices"):
        run("tiago-spherical", robot=tiago, solver="numba")


def test_log_values_match_the_report(wmra_robot):
    robot = wmra_robot
    state = robot.random_state(np.random.default_rng(12))
    kin = robot.forward(state)
    stack = _stacks(robot, kin, "wmra")["slow"]
    fast = FastSolver(robot, stack)
    fast.step(state, DT)
    met, residual, damping, singular, scale = fast.log_values()
    rep = fast.report(DT)
    np.testing.assert_array_equal(met, [float(lv.met) for lv in rep.levels])
    np.testing.assert_allclose(residual, [lv.residual for lv in rep.levels], rtol=1e-12)
    np.testing.assert_array_equal(damping, [lv.damping for lv in rep.levels])
    assert singular == float(rep.singular) and scale == rep.scale


def test_interrupted_fast_run_leaves_a_loadable_log(tiago, tmp_path, monkeypatch):
    from wmra.scenarios import RunLog, run

    path = tmp_path / "run.csv"
    real_step = FastSolver.step
    calls = {"n": 0}

    def failing(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 13:
            raise RuntimeError("motor fault")
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(FastSolver, "step", failing)
    with pytest.raises(RuntimeError, match="motor fault"):
        run("tiago-spherical", "ee-first-all", robot=tiago, log_path=path)
    log = RunLog.load(path)
    # row 0, then row k is written after solve k + 1: solves 2..12 wrote rows 1..11
    assert not log.complete and log.rows == 12
    assert log.meta["solver"] == "fast" and "motor fault" in log.meta["error"]
    assert np.all(np.isfinite(log["ee_pos"]))
