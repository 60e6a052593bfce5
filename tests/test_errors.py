"""Bad input raises a WmraError subclass whose message names the problem and the choices."""

from __future__ import annotations

import numpy as np
import pytest

import wmra
from wmra.models import description_dir


def test_unknown_robot_lists_choices():
    with pytest.raises(wmra.UnknownRobotError, match=r"'pmm', 'wmra', 'tiago'"):
        wmra.load_robot("r2d2")


def test_missing_file(tmp_path):
    with pytest.raises(wmra.ModelError, match="not found"):
        wmra.MobileManipulator.from_urdf(
            tmp_path / "nope.urdf",
            ee_frame="ee",
            arm_joints=["j"],
            wheel_radius=0.1,
            wheel_separation=0.5,
        )


def test_malformed_xacro(tmp_path):
    bad = tmp_path / "bad.urdf.xacro"
    bad.write_text('<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro"><link name="a">')
    with pytest.raises(wmra.ModelError, match=r"bad\.urdf\.xacro"):
        wmra.MobileManipulator.from_urdf(
            bad, ee_frame="a", arm_joints=["j"], wheel_radius=0.1, wheel_separation=0.5
        )


def test_undefined_xacro_property(tmp_path):
    bad = tmp_path / "undef.urdf.xacro"
    bad.write_text(
        '<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<link name="a"><visual><geometry><sphere radius="${nope}"/></geometry></visual></link>'
        "</robot>"
    )
    with pytest.raises(wmra.ModelError, match="nope"):
        wmra.MobileManipulator.from_urdf(
            bad, ee_frame="a", arm_joints=["j"], wheel_radius=0.1, wheel_separation=0.5
        )


def test_malformed_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(wmra.ModelError, match="malformed XML"):
        wmra.MobileManipulator.from_urdf(
            bad, ee_frame="a", arm_joints=["j"], wheel_radius=0.1, wheel_separation=0.5
        )


def test_not_a_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<html/>")
    with pytest.raises(wmra.ModelError, match="not a URDF"):
        wmra.MobileManipulator.from_urdf(
            bad, ee_frame="a", arm_joints=["j"], wheel_radius=0.1, wheel_separation=0.5
        )


PMM = description_dir() / "pmm.urdf.xacro"
PMM_KW = dict(wheel_joints=("wheel_left_joint", "wheel_right_joint"))


def test_unknown_arm_joint_lists_joints():
    with pytest.raises(wmra.JointError, match=r"unknown arm joint 'joint_9'.*'joint_1'"):
        wmra.MobileManipulator.from_urdf(
            PMM, ee_frame="ee_link", arm_joints=["joint_1", "joint_9"], **PMM_KW
        )


def test_unknown_frame_lists_frames():
    with pytest.raises(wmra.FrameError, match=r"unknown frame 'tool0'.*'ee_link'"):
        wmra.MobileManipulator.from_urdf(
            PMM, ee_frame="tool0", arm_joints=["joint_1", "joint_2", "joint_3"], **PMM_KW
        )


def test_unknown_locked_and_wheel_joints():
    arm = ["joint_1", "joint_2", "joint_3"]
    with pytest.raises(wmra.JointError, match="unknown locked joint 'torso'"):
        wmra.MobileManipulator.from_urdf(
            PMM, ee_frame="ee_link", arm_joints=arm, locked_joints={"torso": 0.1}, **PMM_KW
        )
    with pytest.raises(wmra.JointError, match="unknown wheel joint 'left'"):
        wmra.MobileManipulator.from_urdf(
            PMM, ee_frame="ee_link", arm_joints=arm, wheel_joints=("left", "right")
        )
    with pytest.raises(wmra.ModelError, match="wheel geometry is unknown"):
        wmra.MobileManipulator.from_urdf(PMM, ee_frame="ee_link", arm_joints=arm)
    with pytest.raises(wmra.JointError, match="both as arm joint and locked"):
        wmra.MobileManipulator.from_urdf(
            PMM, ee_frame="ee_link", arm_joints=arm, locked_joints={"joint_1": 0.0}, **PMM_KW
        )


def test_locked_joint_outside_limits():
    with pytest.raises(wmra.InvalidValueError, match="outside its limits"):
        wmra.load_robot("tiago", locked_joints={"torso_lift_joint": 1.0})


def test_wrong_vector_lengths(pmm):
    with pytest.raises(wmra.DimensionError, match=r"2 arm values, robot .pmm. has 3 arm joints"):
        pmm.state([0.0, 0.0])
    with pytest.raises(wmra.DimensionError, match=r"\(x, y, phi\)"):
        pmm.state([0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(wmra.DimensionError, match="5 values"):
        pmm.integrate(pmm.state(), np.zeros(4), 0.1)
    with pytest.raises(wmra.DimensionError, match="arm joints"):
        pmm.forward(wmra.State(np.zeros(7), np.zeros(3)))


def test_non_finite_values(pmm):
    with pytest.raises(wmra.InvalidValueError, match="finite"):
        pmm.forward(wmra.State([0.0, np.nan, 0.0], [0, 0, 0]))
    with pytest.raises(wmra.InvalidValueError, match="finite"):
        pmm.integrate(pmm.state(), [0, 0, 0, np.inf, 0], 0.1)


def test_stale_kinematics(pmm):
    k1 = pmm.forward(pmm.state())
    pmm.forward(pmm.state(base=[1.0, 0.0, 0.0]))
    with pytest.raises(wmra.StaleKinematicsError, match="forward"):
        _ = k1.T_world_ee


def test_errors_share_one_root():
    for exc in (
        wmra.ModelError,
        wmra.UnknownRobotError,
        wmra.FrameError,
        wmra.JointError,
        wmra.DimensionError,
        wmra.InvalidValueError,
        wmra.StaleKinematicsError,
    ):
        assert issubclass(exc, wmra.WmraError)
