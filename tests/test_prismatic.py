"""Robots with prismatic arm joints: degrees and millimetres at the edges, SI inside, and
the fast path for the arm's manipulability.

The robot here is TIAGo with its torso lift (prismatic, 0 … 0.35 m) as an arm joint
instead of locked: the common case of a mobile manipulator with a lift.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import wmra
from wmra.scenarios import build, get_scenario, run
from wmra.sweep import Sweep

TORSO_HOME = [0.15, 0.2, -1.34, -0.2, 1.94, -1.57, 1.37, 0.0]


@pytest.fixture(scope="module")
def tiago_torso() -> wmra.MobileManipulator:
    return wmra.load_robot(
        "tiago",
        arm_joints=["torso_lift_joint"] + [f"arm_{i}_joint" for i in range(1, 8)],
        locked_joints={"head_1_joint": 0.0, "head_2_joint": 0.0},
        home=TORSO_HOME,
    )


def _torso_scenario(name: str, torso_mm: float = 150.0):
    sc = get_scenario(name)
    return dataclasses.replace(sc, arm_deg=(torso_mm, *sc.arm_deg))


def test_edge_units_are_degrees_and_millimetres(mixed):
    """[deg] for revolute and continuous joints, [mm] for prismatic ones, both ways; a
    wrong count names the joints and their units."""
    assert mixed.joint_kinds == ("revolute", "prismatic", "continuous", "prismatic",
                                 "continuous")  # fmt: skip
    assert mixed.edge_units == ("deg", "mm", "deg", "mm", "deg")
    edge = [90.0, 250.0, -45.0, -80.0, 720.0]
    si = mixed.arm_from_edge_units(edge)
    np.testing.assert_allclose(si, [math.pi / 2, 0.25, -math.pi / 4, -0.08, 4 * math.pi],
                               rtol=1e-15)  # fmt: skip
    np.testing.assert_allclose(mixed.arm_to_edge_units(si), edge, rtol=1e-15)
    rows = mixed.arm_to_edge_units(np.vstack([si, 2 * si]))  # a log's rows
    np.testing.assert_allclose(rows[1], 2 * np.asarray(edge), rtol=1e-15)
    with pytest.raises(wmra.DimensionError, match=r"5 finite values.*j2 \[mm\]"):
        mixed.arm_from_edge_units(edge[:4])
    with pytest.raises(wmra.DimensionError, match="finite"):
        mixed.arm_from_edge_units([0.0, math.nan, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("name", ["tiago-track", "tiago-spherical"])
def test_a_scenario_gives_a_lift_in_millimetres_and_runs_on_the_fast_path(tiago_torso, name):
    """``arm_deg`` holds the lift in [mm]; the scenario runs on the fast path (on the
    spherical one, the arm objective's gradient over a prismatic joint, with the
    manipulability floor of wmra-spherical's), uses the lift, and its tool equals the
    general path's. (The spherical run's joints drift apart in the null space, as
    wmra-spherical's do, docs/performance.md, and its tool by 0.3 µm; the track run's
    agree to 1e-9.)
    """
    sc = _torso_scenario(name)
    if name == "tiago-spherical":
        sc = dataclasses.replace(sc, manipulability_floor=1e-3)
    setup = build(sc.with_variant(None), tiago_torso)
    assert setup.state0.arm[0] == pytest.approx(0.15, abs=1e-15)
    np.testing.assert_allclose(setup.state0.arm[1:], np.radians(sc.arm_deg[1:]), rtol=1e-15)
    fast = run(sc, robot=tiago_torso)
    ref = run(sc, robot=tiago_torso, solver="reference")
    assert fast.log.meta["solver"] == "fast" and ref.log.meta["solver"] == "reference"
    assert fast.log.meta["joint_kinds"][0] == "prismatic"
    lift = fast.log["arm"][:, 0]
    assert lift.max() - lift.min() > 0.05  # [m]: the lift takes part
    assert fast.metrics["ee_pos_err_max"] < 1e-4
    # [m]: the spherical run's drift moves its tool by 0.3 µm at most
    tol = 1e-9 if name == "tiago-track" else 1e-6
    np.testing.assert_allclose(fast.log["ee_pos"], ref.log["ee_pos"], rtol=0, atol=tol)
    if name == "tiago-track":
        np.testing.assert_allclose(fast.log["arm"], ref.log["arm"], rtol=0, atol=1e-9)


def test_perturbed_starts_move_a_lift_by_millimetres(tiago_torso):
    """``Sweep.starts(around=10)``: ±10° on the revolute joints and ±10 mm on the lift
    (not ±10° read as 0.17 m), in the points' ``arm_deg``, which build reads back."""
    sc = _torso_scenario("tiago-track")
    sweep = Sweep.starts(sc, 12, around=10.0, seed=3, robot=tiago_torso)
    d = np.array([np.subtract(p.overrides["arm_deg"], sc.arm_deg) for p in sweep.points[1:]])
    assert np.abs(d).max() <= 10.0 + 1e-9
    assert np.abs(d[:, 0]).max() > 5.0 and np.abs(d[:, 1:]).max() > 5.0
    start = dataclasses.replace(sc, arm_deg=sweep.points[1].overrides["arm_deg"])
    arm = build(start.with_variant(None), tiago_torso).state0.arm
    assert abs(arm[0] - 0.15) <= 0.010 + 1e-12  # [m]
    assert arm[0] == pytest.approx(1e-3 * sweep.points[1].overrides["arm_deg"][0], rel=1e-15)


def test_the_run_figure_draws_a_lift_in_millimetres(tiago_torso, monkeypatch, tmp_path):
    """plot_run's joints panel: the lift and its limits in [mm], the arm in [deg]."""
    pytest.importorskip("matplotlib")
    from wmra.viz import plots

    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig) or path)
    log = run(_torso_scenario("tiago-track"), robot=tiago_torso).log
    plots.plot_run(log, tmp_path / "run.png")
    ax = figures[0].axes[5]
    assert ax.get_ylabel() == "joint position [deg, mm]"
    lines = ax.get_lines()
    np.testing.assert_allclose(lines[0].get_ydata(), 1e3 * log["arm"][:, 0], rtol=1e-15)
    assert [ln.get_ydata()[0] for ln in lines[1:3]] == pytest.approx([0.0, 350.0])
    np.testing.assert_allclose(lines[3].get_ydata(), np.degrees(log["arm"][:, 1]), rtol=1e-15)


def test_a_urdf_joint_without_a_velocity_limit_is_named_at_load(mixed, caplog, tmp_path):
    """URDF velocity 0 (or none: continuous joints without a <limit>) leaves a joint
    uncapped; loading says which joints, once, and a fully limited robot says nothing."""
    import logging

    from conftest import MIXED_URDF

    path = tmp_path / "mixed.urdf"
    path.write_text(MIXED_URDF.replace('velocity="1"/>', 'velocity="0"/>', 1))  # j1's
    kwargs = dict(ee_frame="ee_link", arm_joints=["j1", "j2", "j3", "j4", "j5"],
                  wheel_radius=0.1, wheel_separation=0.5, platform_frame="l1")  # fmt: skip
    with caplog.at_level(logging.WARNING, logger="wmra.robot.manipulator"):
        robot = wmra.MobileManipulator.from_urdf(path, **kwargs)
    assert np.isinf(robot.velocity_limit[[0, 2, 4]]).all() and robot.velocity_limit[1] == 1.0
    (record,) = caplog.records
    assert "no velocity limit in the URDF for j1, j3, j5" in record.getMessage()
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="wmra.robot.manipulator"):
        wmra.load_robot("tiago")
    assert not caplog.records
