"""PointingTask: an axis of the tool kept on a world point (the 'adding a task' walkthrough)."""

from __future__ import annotations

import numpy as np
import pytest

from wmra.errors import DimensionError, InvalidValueError, UnsupportedStackError
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver
from wmra.tasks import EndEffectorTask, PointingTask

DT = 0.05


def _closed_form(kin, point, axis):
    """−(bᵀ d, cᵀ d) by numpy: b, c the tool's other two axes, d the unit direction."""
    T = kin.T_world_ee
    d = point - T.translation
    d = d / np.linalg.norm(d)
    others = [i for i in range(3) if i != "xyz".index(axis)]
    return -T.rotation[:, others].T @ d


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_error_is_the_closed_form(wmra_robot, axis):
    rng = np.random.default_rng(3)
    for _ in range(5):
        kin = wmra_robot.forward(wmra_robot.random_state(rng))
        point = kin.T_world_ee.translation + rng.uniform(-1, 1, 3)
        e = PointingTask(point, axis=axis).compute_error(kin)
        np.testing.assert_allclose(e, _closed_form(kin, point, axis), rtol=0, atol=1e-14)


def test_zero_when_the_axis_points_at_the_point_and_guarded_at_it(wmra_robot):
    kin = wmra_robot.forward(wmra_robot.state())
    T = kin.T_world_ee
    ahead = T.translation + 0.5 * T.rotation[:, 2]  # 0.5 m along the tool's z
    task = PointingTask(ahead)
    np.testing.assert_allclose(task.compute_error(kin), 0.0, atol=1e-15)
    at = PointingTask(T.translation)  # on the point: no direction
    assert not at.compute_error(kin).any() and not at.compute_jacobian(kin).any()


def _stack(robot, kin, point):
    # the tool's position follows its target; its z axis stays on the point
    position = EndEffectorTask(kin.T_world_ee, rows=("x", "y", "z"), gain=1 / DT)
    camera = PointingTask(point, gain=1 / DT)
    return position, camera, Stack([Level(position, SRDamping()), Level(camera, SRDamping())])


def test_fast_path_equals_solve(robots):
    rng = np.random.default_rng(5)
    for name in ("wmra", "tiago"):
        robot = robots[name]
        for _ in range(4):
            state = robot.random_state(rng)
            kin = robot.forward(state)
            point = kin.T_world_ee.translation + rng.uniform(-1, 1, 3)
            position, _, stack = _stack(robot, kin, point)
            T = kin.T_world_ee.homogeneous.copy()
            T[:3, 3] += rng.uniform(-0.02, 0.02, 3)
            position.set_target(T)
            ref, _ = solve(robot, robot.forward(state), stack, dt=DT)
            fast = FastSolver(robot, stack).step(state, DT)
            np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)


def _run(robot, with_camera: bool, steps: int = 60):
    """The tool moves 0.3 m sideways; the largest pointing error over the run [rad]."""
    state = robot.state()
    kin = robot.forward(state)
    T0 = kin.T_world_ee.homogeneous.copy()
    point = T0[:3, 3] + 0.6 * T0[:3, 2]  # the object, 0.6 m along the tool's z
    position, camera, stack = _stack(robot, kin, point)
    if not with_camera:
        stack = Stack([stack.levels[0]])
    fast = FastSolver(robot, stack)
    worst = 0.0
    for k in range(1, steps + 1):
        T = T0.copy()
        T[:3, 3] += np.array([0.0, 0.3 * k / steps, 0.0])
        position.set_target(T)
        state = robot.integrate(state, fast.step(state, DT), DT)
        worst = max(worst, float(np.linalg.norm(camera.compute_error(robot.forward(state)))))
    return worst, float(np.linalg.norm(robot.forward(state).T_world_ee.translation - T[:3, 3]))


def test_the_camera_stays_on_the_object_while_the_tool_moves(wmra_robot):
    kept, tool_err = _run(wmra_robot, with_camera=True)
    lost, _ = _run(wmra_robot, with_camera=False)
    assert tool_err < 1e-3  # level 1 met
    assert kept < 1e-3  # measured: 2.9e-4 rad
    assert lost > 0.05  # without the task the axis drifts off (measured: 0.71)


def test_bad_input_and_what_the_fast_path_covers(wmra_robot):
    with pytest.raises(InvalidValueError, match="valid choices: 'x', 'y', 'z'"):
        PointingTask(axis="w")
    with pytest.raises(InvalidValueError, match="eps must be > 0"):
        PointingTask(eps=0.0)
    with pytest.raises(DimensionError, match=r"shape \(3,\)"):
        PointingTask([1.0, 2.0])
    other = wmra_robot.model.frames[wmra_robot.model.nframes - 2].name
    task = PointingTask([1, 0, 1], frame=other)
    with pytest.raises(UnsupportedStackError, match="end-effector only"):
        FastSolver(wmra_robot, Stack([Level(task)]))
    kin = wmra_robot.forward(wmra_robot.state())
    qdot, _ = solve(wmra_robot, kin, Stack([Level(task)]), dt=DT)  # the general path runs it
    assert np.all(np.isfinite(qdot))
