"""Limits at a priority level (``Level(limits=...)``): they bind that level, the levels
below and the gradient, never the levels above; where those left a row outside its
bounds, the lower levels do not take it further out.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_sns import random_problem, run_sns

import wmra
from wmra.limits import JointSpeedLimit, ManipulabilityLimit, WheelSpeedLimit
from wmra.scenarios import run
from wmra.solver import Level, Stack
from wmra.solver.fast import FastSolver, UnsupportedStackError
from wmra.tasks import EndEffectorTask, SphericalTask


def test_a_staged_row_leaves_the_levels_above_alone():
    """On random two-level problems with one row staged at level 2: level 1's solution is
    the solution without that row, and level 2 keeps the row where level 1 left it or
    inside its bounds. The row binds level 2 on part of the problems (else the test would
    not see it)."""
    rng = np.random.default_rng(23)
    checked = bound = eased = 0
    for _ in range(1200):
        J, rdot, starts, A, lo, hi = random_problem(rng)
        if starts.size != 3 or A.shape[0] < 2:
            continue
        R = A.shape[0]
        row_from = np.zeros(R, dtype=np.int64)
        row_from[-1] = 1
        ok, u, partial, scales = run_sns(J, rdot, starts, A, lo, hi, row_from)
        ok0, _, partial0, scales0 = run_sns(J, rdot, starts, A[:-1], lo[:-1], hi[:-1])
        if not (ok and ok0):
            continue
        checked += 1
        np.testing.assert_allclose(partial[0], partial0[0], rtol=0, atol=1e-10)
        assert scales[0] == pytest.approx(scales0[0], abs=1e-10)
        a1, a = A[-1] @ partial[0], A[-1] @ u
        assert a >= min(lo[-1], a1) - 1e-9
        assert a <= max(hi[-1], a1) + 1e-9
        free = run_sns(J, rdot, starts, A[:-1], lo[:-1], hi[:-1])[1]
        if not (min(lo[-1], a1) - 1e-9 <= A[-1] @ free <= max(hi[-1], a1) + 1e-9):
            bound += 1  # without the row, level 2 would have taken it out
        # the bounds the gradient term then reads: the row's eased to where level 1 left it
        lo2, hi2 = lo.copy(), hi.copy()
        run_sns(J, rdot, starts, A, lo2, hi2, row_from, in_place=True)
        assert lo2[-1] == min(lo[-1], a1) and hi2[-1] == max(hi[-1], a1)
        eased += not lo[-1] <= a1 <= hi[-1]
    assert checked > 100
    assert bound > 10
    assert eased > 10  # level 1 left the row outside its bounds


def test_the_stack_places_level_limits(wmra_robot):
    ee = EndEffectorTask(np.eye(4))
    sph = SphericalTask(("D", "alpha"), [1.0, 0.0])
    floor = ManipulabilityLimit(1e-3)
    stack = Stack([Level(ee), Level(sph, limits=(floor,))], bounds="sns")
    assert floor in stack.limits
    assert stack.first_level(floor) == 1
    assert all(stack.first_level(lim) == 0 for lim in stack.limits if lim is not floor)
    cut = Stack([Level(ee), Level(sph, limits=(floor,))], bounds="sns", terms=1)
    assert cut.first_level(floor) == 1  # the gradient term only: one active level
    assert FastSolver(wmra_robot, stack).plan.manip_from == 1
    copied = copy.deepcopy(stack)  # the level's limit is found by identity in the copy too
    assert copied.first_level(copied.levels[1].limits[0]) == 1
    with pytest.raises(wmra.InvalidValueError, match="joint kinds"):
        Level(sph, limits=(JointSpeedLimit(),))
    with pytest.raises(wmra.InvalidValueError, match="bounds='sns'"):
        Stack([Level(ee), Level(sph, limits=(ManipulabilityLimit(1e-3),))], bounds="seed")
    with pytest.raises(wmra.InvalidValueError, match="once"):
        Stack([Level(ee, limits=(floor,)), Level(sph, limits=(floor,))], bounds="sns")


def test_the_fast_path_stages_only_the_floor(wmra_robot):
    ee = EndEffectorTask(np.eye(4))
    sph = SphericalTask(("D", "alpha"), [1.0, 0.0])
    stack = Stack([Level(ee), Level(sph, limits=(WheelSpeedLimit(1.0),))], bounds="sns")
    with pytest.raises(UnsupportedStackError, match="a level's own limits"):
        FastSolver(wmra_robot, stack)


def test_the_floor_below_the_tool_keeps_the_tool(scenario_run):
    """wmra-spherical perturb-10 #0 under sns: with the floor binding every level, level 1
    was scaled near it and the tool fell 8.4 mm behind (docs/robustness.md, example 4);
    on the second level only, the tool stays on its path and the arm still above the floor
    (both paths alike). The nominal run keeps the issue's target: w ≥ 1e-3, ≤ 1 mm."""
    from bench.robustness import POLICIES, case_robot, make_start

    start = make_start(16, "wmra", "spherical", "perturb-10", 0)
    robot = case_robot("wmra", "spherical")
    runs = [
        run(
            "wmra-spherical",
            "ee-first-all",
            robot=robot,
            arm_deg=start.arm_deg,
            solver=solver,
            **POLICIES["sns"],
        )
        for solver in ("fast", "reference")
    ]
    for r in runs:
        assert r.metrics["ee_pos_err_max"] < 0.6e-3
        assert r.metrics["manip_arm_min"] > 1.5e-3
    assert runs[0].metrics["ee_pos_err_max"] == pytest.approx(
        runs[1].metrics["ee_pos_err_max"], rel=1e-9
    )
    # the floor on every level (Scenario.manipulability_floor_level = 0): level 1 scaled
    every = run("wmra-spherical", "ee-first-all", robot=robot, arm_deg=start.arm_deg,
                manipulability_floor_level=0, **POLICIES["sns"])  # fmt: skip
    assert every.metrics["ee_pos_err_max"] > 5e-3  # measured: 8.4 mm
    assert every.metrics["manip_arm_min"] >= 1e-3 - 1e-9
    with pytest.raises(wmra.InvalidValueError, match="manipulability_floor_level"):
        run("wmra-spherical", "ee-first-all", manipulability_floor_level=2)
    nominal = scenario_run("wmra-spherical", "ee-first-all")
    assert nominal.metrics["ee_pos_err_max"] < 1e-3
    assert nominal.metrics["manip_arm_min"] >= 1e-3
