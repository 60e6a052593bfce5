"""Embedded robots: shipped descriptions, TIAGo from example-robot-data, limits, states."""

from __future__ import annotations

import socket

import numpy as np
import pytest

import wmra
from wmra.models import description_dir, tiago_urdf


def test_descriptions_are_shipped():
    d = description_dir()
    for name in ("diff_drive.xacro", "pmm.urdf.xacro", "wmra.urdf.xacro"):
        assert (d / name).is_file()


def test_tiago_loads_without_network(monkeypatch):
    def no_network(*args, **kwargs):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(socket, "socket", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)
    robot = wmra.load_robot("tiago")
    assert robot.n == 7
    assert tiago_urdf().name == "tiago_no_hand.urdf"


def test_tiago_real_wheel_geometry_and_locks(tiago):
    # tiago_no_hand.urdf: wheel cylinders of radius 0.0985 at y = +-0.2022
    assert tiago.drive.wheel_radius == pytest.approx(0.0985)
    assert tiago.drive.wheel_separation == pytest.approx(0.4044)
    assert tiago.drive.max_wheel_speed == pytest.approx(10.152284264)
    assert tiago.arm_joints == tuple(f"arm_{i}_joint" for i in range(1, 8))
    assert list(tiago.model.names) == ["universe", "platform_planar", *tiago.arm_joints]
    # torso held at 0.15 m: the arm base is 0.15 m above its zero-torso height
    low = wmra.load_robot("tiago", locked_joints={"torso_lift_joint": 0.0})
    z_high = tiago.forward(tiago.state()).T_world_arm_base.translation[2]
    z_low = low.forward(low.state()).T_world_arm_base.translation[2]
    assert z_high - z_low == pytest.approx(0.15, abs=1e-12)
    assert tiago.within_limits(tiago.state())


def test_joint_limits_and_margin(wmra_robot):
    state = wmra_robot.state(np.deg2rad([165, 0, 0, 0, 0, 95, -190]))
    margin = wmra_robot.limit_margin(state)
    np.testing.assert_allclose(np.rad2deg(margin), [5, 170, 170, 170, 170, 5, 10], atol=1e-9)
    assert wmra_robot.within_limits(state)
    outside = wmra_robot.state(np.deg2rad([175, 0, 0, 0, 0, 0, 0]))
    assert not wmra_robot.within_limits(outside)
    np.testing.assert_allclose(
        wmra_robot.clip_to_limits(np.deg2rad([175, 0, 0, 0, 0, -120, 0])),
        np.deg2rad([170, 0, 0, 0, 0, -100, 0]),
    )


def test_with_joint_limits_pick_and_place(wmra_robot):
    """SPEC section 3: the pick-and-place run's limits."""
    q_max = np.deg2rad([270, 170, 170, 170, 170, 100, 200])
    q_min = np.deg2rad([-170, -75, -170, -270, -170, -100, -200])
    robot = wmra_robot.with_joint_limits(q_min, q_max)
    np.testing.assert_allclose(robot.upper, q_max)
    np.testing.assert_allclose(robot.lower, q_min)
    assert robot.within_limits(robot.state(np.deg2rad([200, 0, 0, -200, 0, 0, 0])))
    # the original is unchanged
    np.testing.assert_allclose(np.rad2deg(wmra_robot.upper)[0], 170)
    with pytest.raises(wmra.InvalidValueError, match="lower limit >= upper"):
        wmra_robot.with_joint_limits(q_max, q_min)


def test_state_vector_round_trip(wmra_robot, rng):
    state = wmra_robot.random_state(rng)
    assert wmra.State.from_vector(state.as_vector()) == state
    again = wmra_robot.state_from_configuration(wmra_robot.to_configuration(state))
    np.testing.assert_allclose(again.arm, state.arm)
    np.testing.assert_allclose(again.base[:2], state.base[:2])


def test_kinematics_jacobian_is_read_only(pmm):
    J = pmm.forward(pmm.state()).J_world_ee
    with pytest.raises(ValueError):
        J[0, 0] = 1.0
