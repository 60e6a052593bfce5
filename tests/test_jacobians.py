"""Every Jacobian against finite differences stepped through ``pinocchio.integrate``.

A column j of a Jacobian over [θ̇_1..θ̇_n, Ṡ, φ̇] is the frame's velocity when only
velocity j is 1; for the platform that is the nonholonomic planar velocity
(v_x, v_y = 0, ω). Central differences: linear part from positions, angular part from
log3(R(+h) R(−h)ᵀ) (world-aligned).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wmra

H = 1e-6
ROBOTS = ["pmm", "wmra", "tiago"]


def fd_frame_jacobian(robot: wmra.MobileManipulator, state: wmra.State, frame: str) -> np.ndarray:
    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id(frame)
    q = robot.to_configuration(state)
    J = np.zeros((6, robot.nv))
    for j in range(robot.nv):
        e = np.zeros(robot.nv)
        e[j] = 1.0
        v = robot.velocity_to_pinocchio(e)
        T = []
        for sign in (+1.0, -1.0):
            qj = pin.integrate(model, q, sign * H * v)
            pin.framesForwardKinematics(model, data, qj)
            T.append(pin.SE3(data.oMf[fid]))
        J[:3, j] = (T[0].translation - T[1].translation) / (2 * H)
        J[3:, j] = pin.log3(T[0].rotation @ T[1].rotation.T) / (2 * H)
    return J


@pytest.mark.parametrize("name", ROBOTS)
def test_end_effector_jacobian_matches_finite_differences(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(7)
    for _ in range(6):
        state = robot.random_state(rng)
        J = robot.forward(state).J_world_ee
        J_fd = fd_frame_jacobian(robot, state, robot.ee_frame)
        np.testing.assert_allclose(J, J_fd, atol=2e-7)


@pytest.mark.parametrize("name", ROBOTS)
def test_platform_and_arm_base_jacobians_match_finite_differences(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(11)
    for _ in range(4):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        J_fd = fd_frame_jacobian(robot, state, robot.platform_frame)
        np.testing.assert_allclose(kin.J_world_platform_pos, J_fd[:3], atol=2e-7)
        J_fd_a = fd_frame_jacobian(robot, state, robot.arm_base_frame)
        np.testing.assert_allclose(kin.jacobian(robot.arm_base_frame), J_fd_a, atol=2e-7)


@pytest.mark.parametrize("name", ROBOTS)
def test_platform_columns_are_vx_and_omega(robots, name):
    """The Ṡ column moves the platform along its heading, never sideways (v_y = 0)."""
    robot = robots[name]
    rng = np.random.default_rng(3)
    state = robot.random_state(rng)
    J_p = robot.forward(state).J_world_platform_pos
    np.testing.assert_allclose(J_p[:, -2], [np.cos(state.phi), np.sin(state.phi), 0], atol=1e-12)
    np.testing.assert_allclose(J_p[:, :-2], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_integrate_is_pinocchio_integrate_of_the_nonholonomic_velocity(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(5)
    for _ in range(10):
        state = robot.random_state(rng)
        qdot = rng.normal(size=robot.nv)
        dt = rng.uniform(0.01, 2.0)
        nxt = robot.integrate(state, qdot, dt)
        q_ref = pin.integrate(
            robot.model, robot.to_configuration(state), robot.velocity_to_pinocchio(qdot) * dt
        )
        ref = robot.state_from_configuration(q_ref)
        np.testing.assert_allclose(nxt.arm, ref.arm, atol=1e-12)
        np.testing.assert_allclose(nxt.base[:2], ref.base[:2], atol=1e-12)
        assert nxt.phi == pytest.approx(state.phi + qdot[-1] * dt, abs=1e-14)  # not wrapped
        np.testing.assert_allclose(np.cos(nxt.phi), np.cos(ref.phi), atol=1e-12)
        np.testing.assert_allclose(np.sin(nxt.phi), np.sin(ref.phi), atol=1e-12)


def test_small_step_moves_end_effector_by_jacobian(wmra_robot):
    """First-order consistency of forward(), integrate() and J_world_ee."""
    robot = wmra_robot
    rng = np.random.default_rng(9)
    state = robot.random_state(rng)
    qdot = rng.normal(size=robot.nv)
    dt = 1e-6
    kin = robot.forward(state)
    p0, J = kin.T_world_ee.translation, kin.J_world_ee.copy()
    p1 = robot.forward(robot.integrate(state, qdot, dt)).T_world_ee.translation
    np.testing.assert_allclose((p1 - p0) / dt, J[:3] @ qdot, atol=1e-5)


def test_manipulability_is_sqrt_det(wmra_robot):
    rng = np.random.default_rng(1)
    kin = wmra_robot.forward(wmra_robot.random_state(rng))
    J = kin.J_world_ee
    singular_values = np.linalg.svd(J, compute_uv=False)
    assert kin.manipulability() == pytest.approx(np.prod(singular_values), rel=1e-10)
    assert wmra.manipulability(J[:, :7]) == pytest.approx(
        np.prod(np.linalg.svd(J[:, :7], compute_uv=False)), rel=1e-10
    )
    assert wmra.manipulability(np.zeros((2, 4))) == 0.0


# ---------------------------------------------------------------------------------------
# Tasks: ė = −J q̇, so d(error)/dq along each velocity direction must equal −J.
# ---------------------------------------------------------------------------------------
from wmra.bases import TrackConstraint  # noqa: E402
from wmra.objectives import ManipulabilityObjective  # noqa: E402
from wmra.tasks import (  # noqa: E402
    EndEffectorTask,
    PlatformTask,
    PointingTask,
    SphericalTask,
    TrackProgressTask,
)
from wmra.trajectories import Arc, Line, SegmentTrack, SineTrack  # noqa: E402


def fd_task_jacobian(robot, state, task, integrate=None, dim=None):
    """−d e/dq by central differences along each velocity direction."""
    integrate = integrate or robot.integrate
    scratch = robot.clone()
    dim = dim or robot.nv
    J = np.zeros((task.dim, dim))
    for j in range(dim):
        e = np.zeros(dim)
        e[j] = 1.0
        ep = task.compute_error(scratch.forward(integrate(state, e, H)))
        em = task.compute_error(scratch.forward(integrate(state, e, -H)))
        J[:, j] = -(ep - em) / (2 * H)
    return J


@pytest.mark.parametrize("name", ROBOTS)
def test_end_effector_task_jacobian(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(21)
    for orientation in ("luh", "log3"):
        task = EndEffectorTask(orientation=orientation)
        for _ in range(3):
            state = robot.random_state(rng)
            kin = robot.forward(state)
            task.set_target_from(kin)  # orientation errors are exact at e = 0
            np.testing.assert_allclose(
                task.compute_jacobian(kin), fd_task_jacobian(robot, state, task), atol=1e-6
            )
    # position rows anywhere (not only at the target)
    task = EndEffectorTask(np.eye(4), rows=("x", "y", "z"))
    state = robot.random_state(rng)
    kin = robot.forward(state)
    np.testing.assert_allclose(
        task.compute_jacobian(kin), fd_task_jacobian(robot, state, task), atol=1e-6
    )


@pytest.mark.parametrize("name", ROBOTS)
def test_spherical_task_jacobian(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(22)
    planar = name == "pmm"
    components = ("D", "alpha") if planar else ("D", "alpha", "beta")
    task = SphericalTask(components, np.zeros(len(components)) + 0.3, planar=planar)
    for _ in range(5):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        np.testing.assert_allclose(
            task.compute_jacobian(kin), fd_task_jacobian(robot, state, task), atol=1e-6
        )


@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("name", ROBOTS)
def test_pointing_task_jacobian(robots, name, axis):
    robot = robots[name]
    rng = np.random.default_rng(25)
    for _ in range(4):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        # a point 0.3-1 m away, anywhere (not only where the axis points)
        point = kin.T_world_ee.translation + rng.uniform(-1.0, 1.0, 3)
        task = PointingTask(point, axis=axis)
        np.testing.assert_allclose(
            task.compute_jacobian(kin), fd_task_jacobian(robot, state, task), atol=1e-6
        )


@pytest.mark.parametrize("name", ROBOTS)
def test_platform_task_jacobian_is_the_platform_velocity(robots, name):
    """Rows [0 … 0 | I₂]: forward displacement and heading change per unit velocity."""
    robot = robots[name]
    rng = np.random.default_rng(23)
    state = robot.random_state(rng)
    J = PlatformTask([1.0, 2.0]).compute_jacobian(robot.forward(state))
    fd = np.zeros((2, robot.nv))
    heading = np.array([np.cos(state.phi), np.sin(state.phi)])
    for j in range(robot.nv):
        e = np.zeros(robot.nv)
        e[j] = 1.0
        a, b = robot.integrate(state, e, H), robot.integrate(state, e, -H)
        fd[0, j] = heading @ (a.base[:2] - b.base[:2]) / (2 * H)
        fd[1, j] = (a.phi - b.phi) / (2 * H)
    np.testing.assert_allclose(J, fd, atol=1e-8)


TRACKS = {
    "sine": (lambda: SineTrack(0.2, -0.5, 1.7, -3.0, 6.0), (0.7, 3.3, 5.9)),  # signed κ
    # lines and arcs: one point inside each piece, away from the curvature jumps
    "segments": (
        lambda: SegmentTrack(
            [0.3, -0.2], 0.4, [Line(1.0), Arc(0.8, math.pi / 3), Arc(1.2, -math.pi / 2), Line(2.0)]
        ),
        (0.5, 1.5, 2.5, 4.5),
    ),
}


@pytest.mark.parametrize("kind", TRACKS)
@pytest.mark.parametrize("name", ROBOTS)
def test_track_column_and_progress_row(robots, name, kind):
    """J B's last column J_S + κ J_φ equals the end-effector's motion along the track."""
    robot = robots[name]
    rng = np.random.default_rng(24)
    make, arclengths = TRACKS[kind]
    track = make()
    constraint = TrackConstraint(track)
    ee = EndEffectorTask(np.eye(4), rows=("x", "y", "z"))
    progress = TrackProgressTask(constraint, 2.0)
    for s in arclengths:
        state = constraint.state_at(robot, robot.random_state(rng).arm, s)
        kin = robot.forward(state)
        B = constraint.basis(kin)
        assert B[-1, -1] == pytest.approx(track.curvature(s))
        for task in (ee, progress):
            fd = fd_task_jacobian(
                robot,
                state,
                task,
                integrate=lambda st, e, h: constraint.integrate(robot, st, e, h),
                dim=robot.nv - 1,
            )
            np.testing.assert_allclose(task.compute_jacobian(kin) @ B, fd, atol=1e-6)


@pytest.mark.parametrize("name", ROBOTS)
def test_task_jacobian_derivatives(robots, name):
    """∂J/∂q_k of the tasks against finite differences of their Jacobians."""
    robot = robots[name]
    rng = np.random.default_rng(25)
    planar = name == "pmm"
    tasks = [
        EndEffectorTask(np.eye(4)),
        SphericalTask(
            ("D", "alpha") if planar else ("D", "alpha", "beta"),
            [0.1, 0.1] if planar else [0.1, 0.1, 0.1],
            planar=planar,
        ),
    ]
    scratch = robot.clone()
    for _ in range(2):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        for task in tasks:
            dJ = task.compute_jacobian_derivative(kin)
            for k in range(robot.nv):
                e = np.zeros(robot.nv)
                e[k] = 1.0
                Jp = task.compute_jacobian(scratch.forward(robot.integrate(state, e, H)))
                Jm = task.compute_jacobian(scratch.forward(robot.integrate(state, e, -H)))
                np.testing.assert_allclose(dJ[:, :, k], (Jp - Jm) / (2 * H), atol=2e-6)


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("measure", ["arm", "ee", "stack"])
@pytest.mark.parametrize("on_track", [False, True])
def test_manipulability_gradient_analytic_equals_fd(robots, name, measure, on_track):
    from wmra.solver import Level, Stack, solve

    robot = robots[name]
    rng = np.random.default_rng(26)
    rows = ("x", "y") if name == "pmm" else ("x", "y", "z", "wx", "wy", "wz")
    constraint = TrackConstraint(SineTrack(0.0, 0.6, 2.5, -3.0, 6.0)) if on_track else None
    planar = name == "pmm"
    sph = SphericalTask(("D", "alpha"), [1.0, 0.2], planar=planar)
    grads = {}
    state = robot.random_state(rng)
    if constraint is not None:
        state = constraint.state_at(robot, state.arm, 2.2)
    for method in ("analytic", "fd"):
        ee = EndEffectorTask(np.eye(4), rows=rows)
        levels = [Level(ee)] if on_track else [Level(ee), Level(sph)]
        stack = Stack(
            levels,
            objective=ManipulabilityObjective(measure, method=method, rows=rows),
            basis=constraint,
            max_joint_speed=None,
            max_wheel_speed=None,
        )
        _, report = solve(robot, robot.forward(state), stack)
        grads[method] = report.gradient
    assert np.linalg.norm(grads["fd"]) > 1e-4  # a real gradient, not a zero
    np.testing.assert_allclose(grads["analytic"], grads["fd"], atol=2e-6)


# -- the user-facing one-liner (wmra.check_jacobians) -------------------------------------
@pytest.mark.parametrize("name", ROBOTS)
def test_check_jacobians_passes_on_the_embedded_robots(robots, name):
    result = wmra.check_jacobians(robots[name], samples=3)
    assert result.ok, str(result)
    assert set(result.errors) == {"ee_link" if name != "tiago" else "arm_tool_link",
                                  "base_link", robots[name].arm_base_frame}  # fmt: skip
    assert max(result.errors.values()) < 1e-7
    # and it agrees with this file's independent finite differences
    state = robots[name].random_state(np.random.default_rng(5))
    J_fd = fd_frame_jacobian(robots[name], state, robots[name].ee_frame)
    J_lib = wmra.check.finite_difference_jacobian(robots[name], state, robots[name].ee_frame)
    np.testing.assert_allclose(J_lib, J_fd, atol=1e-9)


def test_check_jacobians_reports_a_wrong_jacobian(wmra_robot, monkeypatch):
    original = wmra.Kinematics.jacobian

    def wrong(self, frame):
        J = original(self, frame).copy()
        J[:, -1] *= 1.01  # 1 % error in the heading column
        return J

    monkeypatch.setattr(wmra.Kinematics, "jacobian", wrong)
    result = wmra.check_jacobians(wmra_robot, samples=2)
    assert not result.ok
    assert result.errors["ee_link"] > 1e-3
    assert "MISMATCH" in str(result)
    with pytest.raises(wmra.FrameError, match=r"link frames: .*ee_link"):
        wmra.check_jacobians(wmra_robot, ["no_such_frame"])


@pytest.mark.parametrize("name", [*ROBOTS, "mixed"])
@pytest.mark.parametrize("rows", [("x", "y", "z", "wx", "wy", "wz"), ("x", "z")])
def test_manipulability_limit_row_is_the_gradient_of_w(robots, mixed, name, rows):
    """The ManipulabilityLimit's row is ∇w_arm over [θ̇.., Ṡ, φ̇], against central
    differences of w stepped through the robot's integrate (x without y: the heading
    column is not zero); on the mixed robot its prismatic joints' entries too."""
    from wmra.limits import ManipulabilityLimit
    from wmra.robot import manipulability

    if name == "pmm" and "z" in rows:
        rows = ("x", "y") if len(rows) == 6 else ("x",)
    if name == "mixed" and len(rows) == 6:
        rows = ("x", "y", "z", "wx")  # five arm joints
    robot = mixed if name == "mixed" else robots[name]
    rng = np.random.default_rng(31)
    lim = ManipulabilityLimit(1e-3, rows=rows, recovery=0.5)
    idx = [("x", "y", "z", "wx", "wy", "wz").index(r) for r in rows]
    scratch = robot.clone()
    for _ in range(3):
        state = robot.random_state(rng)
        lr = lim.rows(robot, state, 0.05)
        w0 = manipulability(scratch.forward(state).J_world_ee[idx][:, : robot.n])
        fd = np.empty(robot.nv)
        for k in range(robot.nv):
            e = np.zeros(robot.nv)
            e[k] = 1.0
            wp = manipulability(
                scratch.forward(robot.integrate(state, e, H)).J_world_ee[idx][:, : robot.n]
            )
            wm = manipulability(
                scratch.forward(robot.integrate(state, e, -H)).J_world_ee[idx][:, : robot.n]
            )
            fd[k] = (wp - wm) / (2 * H)
        assert np.linalg.norm(fd[: robot.n]) > 1e-4
        np.testing.assert_allclose(lr.A[0], fd, atol=2e-6)
        assert lr.lo[0] == pytest.approx(-(w0 - 1e-3) / 0.5, rel=1e-9)
        assert lr.hi[0] == math.inf and lr.labels == ("arm manipulability",)
