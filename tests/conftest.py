"""Shared fixtures: each embedded robot is built once per test session."""

from __future__ import annotations

import numpy as np
import pytest

import wmra


@pytest.fixture(scope="session")
def pmm() -> wmra.MobileManipulator:
    return wmra.load_robot("pmm")


@pytest.fixture(scope="session")
def wmra_robot() -> wmra.MobileManipulator:
    return wmra.load_robot("wmra")


@pytest.fixture(scope="session")
def tiago() -> wmra.MobileManipulator:
    return wmra.load_robot("tiago")


@pytest.fixture(scope="session")
def robots(pmm, wmra_robot, tiago) -> dict[str, wmra.MobileManipulator]:
    return {"pmm": pmm, "wmra": wmra_robot, "tiago": tiago}


#: revolute, prismatic and continuous joints, aligned and unaligned, on a diff drive
MIXED_URDF = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base_footprint"/>
  <link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/><link name="ee_link"/>
  <joint name="j1" type="revolute">
    <parent link="base_footprint"/><child link="l1"/>
    <origin xyz="0.1 -0.05 0.4" rpy="0.1 -0.2 0.3"/><axis xyz="0.3 -0.5 0.8"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.1 0.2" rpy="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.3" effort="1" velocity="1"/>
  </joint>
  <joint name="j3" type="continuous">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="0 0.4 -0.1"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="j4" type="prismatic">
    <parent link="l3"/><child link="l4"/>
    <origin xyz="0 0 0.15"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.1" upper="0.1" effort="1" velocity="1"/>
  </joint>
  <joint name="j5" type="continuous">
    <parent link="l4"/><child link="ee_link"/>
    <origin xyz="0.1 0.02 -0.03" rpy="-0.3 0.2 0.9"/><axis xyz="1 1 0"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="session")
def mixed(tmp_path_factory) -> wmra.MobileManipulator:
    """A robot whose arm mixes unaligned revolute and prismatic joints, an aligned
    prismatic and continuous ones (``MIXED_URDF``)."""
    path = tmp_path_factory.mktemp("mixed") / "mixed.urdf"
    path.write_text(MIXED_URDF)
    return wmra.MobileManipulator.from_urdf(
        path, ee_frame="ee_link", arm_joints=["j1", "j2", "j3", "j4", "j5"],
        wheel_radius=0.1, wheel_separation=0.5, platform_frame="l1", name="mixed",
    )  # fmt: skip


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20161213)


@pytest.fixture(scope="session")
def scenario_run():
    """``scenario_run(name, variant, **overrides)``: each scenario variant (with its
    overrides, e.g. ``bounds="seed"``) is run once per session."""
    from wmra.scenarios import get_scenario, run, scenario_robot

    robots: dict[tuple[str, str], wmra.MobileManipulator] = {}
    results: dict[tuple[object, ...], object] = {}

    def get(name: str, variant: str | None = None, **overrides: object):
        key = (name, variant, tuple(sorted(overrides.items())))
        if key not in results:
            sc = get_scenario(name)
            rkey = (sc.robot, sc.joint_limits)
            if rkey not in robots:
                robots[rkey] = scenario_robot(sc)
            results[key] = run(sc, variant, robot=robots[rkey], **overrides)
        return results[key]

    return get
