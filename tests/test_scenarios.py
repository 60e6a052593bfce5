"""The dissertation's qualitative claims (SPEC section 8), as numbers measured on our runs.

Each scenario variant runs once per session (conftest ``scenario_run``). Thresholds were
chosen from measurement (docs/results.md) with margin, and each was checked to fail when
the idea is broken (second level or gradient term disabled).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmra.scenarios import SCENARIOS, build, get_scenario

#: Every claim is checked under both bounds policies: "seed", the dissertation's (its
#: reproduction, docs/results.md), and "sns", the default (saturation in the null space
#: with acceleration bounds and the speed ramps). Where a number differs between them the
#: threshold is per policy, and where a claim does not hold under "sns" the test says
#: so and docs/results.md says why.
POLICIES = ("seed", "sns")


@pytest.fixture(params=POLICIES)
def claim_run(request, scenario_run):
    """``claim_run(name, variant)``: the run under one policy (``claim_run.policy``)."""

    def get(name: str, variant: str | None = None):
        return scenario_run(name, variant, bounds=request.param)

    get.policy = request.param  # type: ignore[attr-defined]
    return get


def _errors(result):
    log = result.log
    ee = np.linalg.norm(log["ee_pos"] - log["ee_pos_des"], axis=1)
    pl = np.linalg.norm(log["platform"][:, :2] - log["platform_des"][:, :2], axis=1)
    return log["progress"], ee, pl


def _first_x_above(x, err, threshold):
    i = np.flatnonzero(err > threshold)
    return x[i[0]] if i.size else math.inf


# -- set-up ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "heading_deg"),
    [
        ("pmm-spherical", -35.0),
        ("pmm-track", 40.0),
        ("wmra-spherical", -14.1),
        ("wmra-track", -14.7),
    ],
)
def test_initial_heading_is_the_track_tangent(name, heading_deg):
    # SPEC section 8: this is how the dissertation's initial headings arise
    setup = build(get_scenario(name).with_variant())
    assert math.degrees(setup.state0.phi) == pytest.approx(heading_deg, abs=0.5)


def test_paths_start_at_the_initial_end_effector():
    setup = build(get_scenario("wmra-track").with_variant())
    # the dissertation's d_y = 842.6 mm, d_z = 610 mm (§8.3.2.4)
    np.testing.assert_allclose(setup.trajectory.ee_position[0, 1:], [0.8426, 0.610], atol=1e-3)
    spherical = build(get_scenario("wmra-spherical").with_variant(bounds="seed"))
    traj = spherical.trajectory
    assert traj.steps == 1200  # x to 6000 mm in 5 mm steps
    # the default's speed ramps: 0.5 s at each end cost half their 10 steps each
    ramped = build(get_scenario("wmra-spherical").with_variant()).trajectory
    assert ramped.steps == 1210
    np.testing.assert_allclose(ramped.ee_position[[0, -1]], traj.ee_position[[0, -1]])
    np.testing.assert_allclose(traj.ee_position[0, 1:], [0.3177, 1.150], atol=1e-3)
    # every scenario's waypoint 0 is where its robot starts
    for name in SCENARIOS:
        setup = build(get_scenario(name).with_variant())
        kin = setup.robot.forward(setup.state0)
        np.testing.assert_allclose(setup.trajectory.ee_position[0], kin.T_world_ee.translation)


# -- pmm-spherical (§5.6) ------------------------------------------------------------------
def test_pmm_spherical_term_1_tracks_ee_platform_wanders(claim_run):
    r = claim_run("pmm-spherical", "ee-first-1")
    m = r.metrics
    assert m["ee_pos_err_max"] < 5e-4  # measured 1.4e-5 m
    assert m["platform_pos_err_max"] > 1.0  # measured 2.2 m: nothing holds the platform
    # the arm stretches: its manipulability falls to a fraction of the start value
    # (measured 0.06 of 0.74 under seed, 0.18 under sns: the acceleration bounds slow it)
    w = r.log["manip_arm"]
    assert w.min() < {"seed": 0.15, "sns": 0.25}[claim_run.policy] * w[0]


def test_pmm_spherical_terms_12_platform_follows_until_infeasible(claim_run):
    r = claim_run("pmm-spherical", "ee-first-12")
    x, ee, pl = _errors(r)
    x_platform = x - x[0]  # both trajectories advance by the same x step
    assert ee.max() < 5e-4  # level 1 always (measured 4.3e-5 m)
    assert pl[x_platform < 2.0].max() < 1e-3  # level 2 met while feasible
    start = _first_x_above(x_platform, pl, 0.05)
    assert 2.0 < start < 3.5  # the dissertation's infeasible stretch starts at x ≈ 3 m
    assert pl.max() > 1.0  # then the platform gives way by metres (measured 2.19 m)
    assert 0.6 < r.metrics["level2_met_fraction"] < 0.95  # measured 0.84


def test_pmm_spherical_all_terms_highest_manipulability(claim_run):
    w = {v: claim_run("pmm-spherical", v).metrics["manip_arm_mean"] for v in
         ("ee-first-1", "ee-first-12", "ee-first-all")}  # fmt: skip
    # measured 0.393, 0.719, 0.763 (seed); 0.528, 0.715, 0.763 (sns)
    assert w["ee-first-all"] > 1.03 * w["ee-first-12"]
    assert w["ee-first-all"] > {"seed": 1.5, "sns": 1.3}[claim_run.policy] * w["ee-first-1"]
    assert claim_run("pmm-spherical", "ee-first-all").metrics["ee_pos_err_max"] < 5e-4


def test_pmm_spherical_platform_first_keeps_the_platform(claim_run):
    r = claim_run("pmm-spherical", "platform-first-all")
    x, ee, pl = _errors(r)
    assert pl.max() < 1e-3  # measured 3e-6 m
    assert ee.max() > 0.5  # the end-effector gives way (measured 1.54 m) ...
    assert ee[x - x[0] < 2.0].max() < 2e-3  # ... only where the pair is infeasible


# -- wmra-spherical (§8.3.1, §9.6.1) ---------------------------------------------------------
def test_wmra_spherical_ee_first_exact_ee_platform_error_where_infeasible(claim_run):
    r = claim_run("wmra-spherical", "ee-first-all")
    m = r.metrics
    assert m["ee_pos_err_max"] < 2e-3  # measured 0.53 mm
    assert m["ee_rot_err_max"] < 5e-3  # measured 1.3 mrad
    x, _, pl = _errors(r)
    x_platform = x - x[0]
    start = _first_x_above(x_platform, pl, 0.05)
    assert 0.3 < start < 1.0  # the dissertation: from x ≈ 500 mm
    assert pl.max() > 0.2  # measured 0.47 m
    assert pl[-1] < 0.01  # recovered by the end (measured 1.2 mm)
    assert m["joint_limit_margin_min"] > 0.0


def test_wmra_spherical_all_terms_highest_manipulability(claim_run):
    w = {v: claim_run("wmra-spherical", v).metrics["manip_arm_mean"] for v in
         ("ee-first-1", "ee-first-12", "ee-first-all")}  # fmt: skip
    # measured 0.0325, 0.0377, 0.0409 (seed); 0.0410, 0.0376, 0.0420 (sns): all terms
    # still highest, but by 2.4 % over term 1 alone (which keeps the arm bent) where the
    # seed policy gains 26 % (docs/results.md)
    assert w["ee-first-all"] > 1.03 * w["ee-first-12"]
    assert w["ee-first-all"] > {"seed": 1.1, "sns": 1.02}[claim_run.policy] * w["ee-first-1"]


def test_wmra_spherical_platform_first_keeps_the_wheelchair(claim_run):
    m = claim_run("wmra-spherical", "platform-first-all").metrics
    assert m["platform_pos_err_max"] < 1e-3  # measured 4e-6 m
    assert m["ee_pos_err_max"] > 0.1  # measured 0.25 m
    assert m["joint_limit_margin_min"] > 0.0


# -- track scenarios (§6.4, §8.3.2, §9.6.2) ------------------------------------------------
@pytest.mark.parametrize(
    ("name", "fail", "ok", "rot_ok", "manip_gain"),
    [
        ("pmm-track", 0.5, 5e-3, None, 1.01),  # measured 2.86 m; 1.3 / 2.0 mm; 1.020
        ("wmra-track", 0.1, 1e-3, 1e-3, 1.02),  # measured 0.60 m; 4 / 7 µm; 1.042
        # measured 1.42 m (seed), 23.7 mm (sns: no freeze at the joint limit); 2.5 / 1.4 mm
        ("wmra-pick-place", 0.02, 5e-3, 5e-3, 1.02),
    ],
)
def test_track_predefined_fails_ln_and_mm_track(claim_run, name, fail, ok, rot_ok, manip_gain):
    pre = claim_run(name, "predefined").metrics
    ln = claim_run(name, "ln").metrics
    mm = claim_run(name, "mm").metrics
    assert pre["ee_pos_err_max"] > fail
    for m in (ln, mm):
        assert m["ee_pos_err_max"] < ok
        if rot_ok is not None:
            assert m["ee_rot_err_max"] < rot_ok
        assert m["platform_pos_err_max"] < 1e-9  # on its track by construction
    assert mm["manip_stack_mean"] > manip_gain * ln["manip_stack_mean"]
    for m in (pre, ln, mm):
        assert m["joint_limit_margin_min"] >= -1e-9  # position limits hold


def test_pmm_track_platform_speed_varies_and_reverses(claim_run):
    for v in ("ln", "mm"):
        m = claim_run("pmm-track", v).metrics
        assert m["platform_speed_min"] < -0.05 and m["platform_speed_max"] > 0.5
        assert m["platform_reversals"] >= 2  # measured 6 (ln), 7 (mm)


def test_wmra_track_predefined_error_mostly_in_xy(claim_run):
    log = claim_run("wmra-track", "predefined").log
    d = log["ee_pos"] - log["ee_pos_des"]
    assert np.abs(d[:, :2]).max() > 2 * np.abs(d[:, 2]).max()
    mm = claim_run("wmra-track", "mm").metrics
    ln = claim_run("wmra-track", "ln").metrics
    assert mm["platform_speed_max"] >= ln["platform_speed_max"]


def test_pick_place_predefined_stops_at_a_joint_limit(claim_run):
    r = claim_run("wmra-pick-place", "predefined")
    assert r.metrics["joint_limit_margin_min"] == pytest.approx(0.0, abs=1e-6)
    assert r.metrics["platform_speed_max"] < 0.05  # the predefined, steady wheelchair


# -- TIAGo (bring your own robot; not a dissertation experiment) ---------------------------
def test_tiago_spherical_keeps_the_tool_on_its_path(claim_run):
    ee_first = claim_run("tiago-spherical", "ee-first-all").metrics
    term_1 = claim_run("tiago-spherical", "ee-first-1").metrics
    # the stated bound (docs/bring-your-own-robot.md): 0.5 mm, 5 mrad; measured 0.09 mm
    assert ee_first["ee_pos_err_max"] < 5e-4
    assert ee_first["ee_rot_err_max"] < 5e-3
    # the second level keeps the base near its track: measured 0.084 m vs 0.45 m alone
    assert ee_first["platform_pos_err_max"] < 0.5 * term_1["platform_pos_err_max"]
    assert ee_first["joint_limit_margin_min"] >= 0.0
    base_first = claim_run("tiago-spherical", "platform-first-all").metrics
    assert base_first["platform_pos_err_max"] < 1e-3  # measured 4 µm
    assert base_first["ee_pos_err_max"] > 0.1  # measured 0.24 m: the path is out of reach


def test_tiago_track_solves_the_base_speed(claim_run):
    for variant in ("ln", "mm"):
        m = claim_run("tiago-track", variant).metrics
        # the stated bound: 0.5 mm; measured 0.012 / 0.020 mm
        assert m["ee_pos_err_max"] < 5e-4, variant
        assert m["platform_pos_err_max"] < 1e-6, variant  # on the track by construction
        assert m["joint_limit_margin_min"] >= 0.0, variant
    ln = claim_run("tiago-track", "ln").metrics
    mm = claim_run("tiago-track", "mm").metrics
    assert mm["manip_stack_mean"] > 1.1 * ln["manip_stack_mean"]  # measured 0.666 vs 0.521
    assert claim_run("tiago-track", "predefined").metrics["ee_pos_err_max"] > 0.2  # 0.51 m


def test_metrics_table_puts_variants_side_by_side(claim_run):
    from wmra.scenarios import METRIC_KEYS, metrics_table

    docs = [claim_run("tiago-track", v).metrics for v in ("ln", "mm")]
    lines = metrics_table(docs).splitlines()
    assert lines[0] == "tiago-track"
    assert lines[1].split() == ["ln", "mm"]
    rows = {ln.split()[0]: ln.split()[1:] for ln in lines[2:]}
    assert list(rows) == list(METRIC_KEYS)
    assert [float(x) for x in rows["ee_pos_err_max"]] == pytest.approx(
        [d["ee_pos_err_max"] for d in docs], rel=1e-5
    )
    assert rows["steps"] == [str(docs[0]["steps"])] * 2
    single = metrics_table(docs[1]).splitlines()
    assert single[0] == "tiago-track / mm" and single[1].split()[0] == METRIC_KEYS[0]
