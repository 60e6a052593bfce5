"""Every Jacobian against finite differences stepped through ``pinocchio.integrate``.

A column j of a Jacobian over [θ̇_1..θ̇_n, Ṡ, φ̇] is the frame's velocity when only
velocity j is 1; for the platform that is the nonholonomic planar velocity
(v_x, v_y = 0, ω). Central differences: linear part from positions, angular part from
log3(R(+h) R(−h)ᵀ) (world-aligned).
"""

from __future__ import annotations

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
