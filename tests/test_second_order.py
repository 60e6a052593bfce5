"""The tool's second-order error fed forward (``Stack(second_order=True)``): the gap to
the previous step's first-order prediction, its guard, both paths, and what it does to a
run."""

from __future__ import annotations

import numpy as np
import pytest

import wmra
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver
from wmra.tasks import EndEffectorTask
from wmra.tasks.end_effector import SECOND_ORDER_MAX

DT = 0.05


def _stack(robot, second_order=True, bounds="sns"):
    state = robot.state(np.radians([10, 40, -20, 80, 10, 30, 0]), [0.2, -0.1, 0.3])
    kin = robot.forward(state)
    T = kin.T_world_ee.homogeneous.copy()
    T[:3, 3] += [0.01, -0.004, 0.006]
    ee = EndEffectorTask(T, gain=1 / DT)
    return state, Stack([Level(ee, SRDamping(0.1, 0.001))], bounds=bounds,
                        second_order=second_order)  # fmt: skip


def test_the_gap_lowers_the_position_request(wmra_robot):
    """δ = x − x̂ comes off the position rows' ṙ as δ/dt (not the rotation rows'); the
    report carries δ and the next prediction x + J_pos q̇ dt; the fast step agrees."""
    robot = wmra_robot
    state, stack = _stack(robot)
    kin = robot.forward(state)
    x = kin.T_world_ee.translation
    delta = np.array([4e-4, -2e-4, 1e-4])
    plain, r0 = solve(robot, kin, stack, dt=DT)
    qdot, rep = solve(robot, kin, stack, dt=DT, predicted=x - delta)
    np.testing.assert_allclose(rep.second_order, delta, atol=1e-15)
    np.testing.assert_array_equal(r0.second_order, 0.0)
    desired = rep.levels[0].desired
    np.testing.assert_allclose(desired[:3], r0.levels[0].desired[:3] - delta / DT, atol=1e-12)
    np.testing.assert_allclose(desired[3:], r0.levels[0].desired[3:], atol=1e-15)
    assert np.linalg.norm(qdot - plain) > 1e-4
    np.testing.assert_allclose(rep.predicted_ee, x + kin.J_world_ee[:3] @ qdot * DT, atol=1e-15)
    fast = FastSolver(robot, stack)
    np.testing.assert_allclose(fast.step(state, DT, predicted=x - delta), qdot, atol=1e-10)
    frep = fast.report(DT)
    np.testing.assert_allclose(frep.second_order, delta, atol=1e-15)
    np.testing.assert_allclose(frep.predicted_ee, rep.predicted_ee, atol=1e-12)


def test_the_guard_and_bad_input(wmra_robot):
    """A gap over SECOND_ORDER_MAX (a reset, a drive that did not follow), a stack without
    the option, or no period: nothing fed forward. A malformed prediction is an error."""
    robot = wmra_robot
    _, off = _stack(robot, second_order=False)
    state, stack = _stack(robot)
    kin = robot.forward(state)
    x = kin.T_world_ee.translation
    plain, _ = solve(robot, kin, stack, dt=DT)
    far = x - [SECOND_ORDER_MAX * 1.01, 0.0, 0.0]
    qdot, rep = solve(robot, kin, stack, dt=DT, predicted=far)
    np.testing.assert_array_equal(rep.second_order, 0.0)
    np.testing.assert_array_equal(qdot, plain)
    _, rep = solve(robot, kin, off, dt=DT, predicted=x - 1e-4)
    np.testing.assert_array_equal(rep.second_order, 0.0)
    _, rep = solve(robot, kin, stack, predicted=x - 1e-4)
    assert rep.predicted_ee is None and not np.any(rep.second_order)
    for bad in ([0.0, 0.0], [np.nan, 0.0, 0.0]):
        with pytest.raises(wmra.InvalidValueError, match="predicted"):
            solve(robot, robot.forward(state), stack, dt=DT, predicted=np.array(bad))
        with pytest.raises(wmra.InvalidValueError, match="predicted"):
            FastSolver(robot, stack).step(state, DT, predicted=np.array(bad))
    with pytest.raises(wmra.InvalidValueError, match="second_order"):
        Stack([Level(EndEffectorTask(np.eye(4)))], second_order="yes")


def test_a_run_halves_its_tool_error(scenario_run):
    """pmm-spherical ee-first-all under sns (the scenarios feed it forward by default
    there): the tool within 0.025 mm against 0.052 mm without; both paths the same; seed
    keeps the dissertation's first-order step."""
    on = scenario_run("pmm-spherical", "ee-first-all")
    off = scenario_run("pmm-spherical", "ee-first-all", second_order=False)
    assert on.metrics["ee_pos_err_max"] < 0.03e-3
    assert off.metrics["ee_pos_err_max"] > 0.045e-3
    ref = scenario_run("pmm-spherical", "ee-first-all", solver="reference")
    assert ref.metrics["ee_pos_err_max"] == pytest.approx(on.metrics["ee_pos_err_max"], rel=1e-9)
    sc = wmra.scenarios.get_scenario("pmm-spherical")
    assert sc.feeds_second_order and not sc.with_variant(None, bounds="seed").feeds_second_order
    with pytest.raises(wmra.InvalidValueError, match="second_order"):
        sc.with_variant(None, second_order="on")
