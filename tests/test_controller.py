"""Controller: tasks tied to trajectories, waypoint-error and feed-forward schemes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wmra
from wmra import Binding, Controller
from wmra.solver import Level, SRDamping, Stack
from wmra.tasks import EndEffectorTask, SphericalTask

DT = 0.05
V = np.array([0.1, 0.05])  # end-effector speed [m/s]


def _setup(feedforward: bool, gain: float):
    robot = wmra.load_robot("pmm")
    state = robot.state(np.deg2rad([0, 60, 100]), [0, 0, np.deg2rad(-35)])
    p0 = robot.forward(state).T_world_ee.translation.copy()
    ee = EndEffectorTask(rows=("x", "y"), gain=gain)
    sph = SphericalTask(("D", "alpha"), [1.2, 0.4], planar=True, gain=1.0)
    stack = Stack([Level(ee), Level(sph, SRDamping(0.1, 0.1))])
    bindings = [
        Binding(
            ee,
            target=lambda t: pin.SE3(np.eye(3), p0 + np.r_[V * t, 0.0]),
            velocity=lambda t: V,
        ),
        Binding(sph, target=lambda t: [1.2, 0.4], velocity=lambda t: [0.0, 0.0]),
    ]
    return robot, state, p0, Controller(robot, stack, bindings, dt=DT, feedforward=feedforward)


@pytest.mark.parametrize(
    ("feedforward", "gain", "bound"), [(False, 1 / DT, 3e-4), (True, 2.0, 1e-3)]
)
def test_controller_tracks_a_line(feedforward, gain, bound):
    robot, state, p0, ctrl = _setup(feedforward, gain)
    t = 0.0
    worst = 0.0
    for _ in range(100):
        qdot, report = ctrl.step(state, t)
        state = ctrl.advance(state, qdot)
        t += DT
        p = robot.forward(state).T_world_ee.translation
        worst = max(worst, np.linalg.norm(p[:2] - (p0[:2] + V * t)))
        assert report.levels[0].met
    # measured: 0.11 mm (waypoint scheme), 0.40 mm (feed-forward, gain 2/s): the arc of a
    # step is not the straight line of J q̇
    assert worst < bound
    if not feedforward:
        # the platform level also converges: D and alpha reach their targets
        np.testing.assert_allclose(report.levels[1].error, 0.0, atol=5e-3)


def test_controller_passes_the_previous_command():
    """Under the default acceleration bounds a step from rest moves each joint by at most
    a_max dt; with the last command passed in, the arm keeps its speed."""
    robot, state, _, ctrl = _setup(False, 1 / DT)
    ee = ctrl.stack.levels[0].tasks[0]
    fast = 0.5 * robot.velocity_limit[: robot.n]  # half the caps, well above a_max dt
    target = robot.forward(robot.state(state.arm + fast * DT, state.base)).T_world_ee
    stack = Stack(ctrl.stack.levels, bounds="sns")  # its default acceleration bounds
    ctrl = Controller(robot, stack, [Binding(ee, lambda t: target)], dt=DT)
    previous = np.concatenate([fast, [0.0, 0.0]])
    from_rest, _ = ctrl.step(state, 0.0)
    moving, _ = ctrl.step(state, 0.0, previous=previous)
    a_dt = robot.velocity_limit[: robot.n] / 0.5 * DT  # the default bound: the cap per 0.5 s
    assert np.all(np.abs(from_rest[: robot.n]) <= a_dt + 1e-9)
    assert np.max(np.abs(moving[: robot.n]) - a_dt) > 0.3


def test_controller_is_stateless():
    _, state, _, ctrl = _setup(False, 1 / DT)
    q1, _ = ctrl.step(state, 0.3)
    ctrl.step(state.copy(), 1.7)  # another call in between changes nothing
    q2, _ = ctrl.step(state, 0.3)
    np.testing.assert_array_equal(q1, q2)


def test_controller_rejects_bad_configuration():
    robot = wmra.load_robot("pmm")
    ee = EndEffectorTask(rows=("x", "y"))
    other = EndEffectorTask(rows=("x", "y"))
    with pytest.raises(wmra.InvalidValueError, match="not in the stack"):
        Controller(robot, Stack([ee]), [Binding(other, lambda t: np.eye(4))], dt=DT)
    with pytest.raises(wmra.InvalidValueError, match="dt"):
        Controller(robot, Stack([ee]), dt=0.0)
    with pytest.raises(wmra.InvalidValueError, match="no velocity"):
        Controller(robot, Stack([ee]), [Binding(ee, lambda t: np.eye(4))], dt=DT, feedforward=True)
