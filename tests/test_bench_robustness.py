"""`python -m bench.robustness` (issue 16) in its smallest form: the summary's structure,
starts that a seed reproduces, and a run that raises kept as a row.

No timing is asserted; one robot, one kind, one start per set.
"""

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]  # bench/ is not in the wheel: import the checkout's


@pytest.fixture
def rb(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import bench.robustness

    return bench.robustness


def test_smallest_run_writes_rows_and_a_paired_summary(rb, tmp_path, capsys):
    out = tmp_path / "robustness.json"
    argv = ["--n", "1", "--robots", "pmm", "--kinds", "spherical,pick-place", "--json", str(out)]
    assert rb.main(argv) == 0
    table = capsys.readouterr().out
    assert "| pmm | spherical | random | sns |" in table
    assert "not defined: pmm/pick-place" in table
    doc = json.loads(out.read_text(encoding="utf-8"))
    rows, summary = doc["rows"], doc["summary"]
    assert len(rows) == len(rb.SETS) * len(rb.POLICIES)
    assert rows == sorted(rows, key=rb.sort_key)
    assert doc["meta"]["seed"] == 16 and doc["meta"]["not_defined"] == ["pmm/pick-place"]
    for r in rows:
        assert r["error"] is None, r["error"]
        assert r["within_1mm"] == (r["err_max"] <= 1e-3)
        assert (r["class"] is None) == r["within_1mm"]
        # a failed run says why in its reports' words (a level not met on some step)
        assert ("why" in r) == (not r["within_1mm"])
        assert r.get("why", "level ").startswith("level ")
        # and what held level 1 most as the tool first fell behind
        assert ("cause" in r) == (not r["within_1mm"])
        assert r.get("cause", "met") in rb.CAUSES
        assert r["limit_crossing_rows"] >= 0 and 0.0 <= r["scale_min"] <= 1.0
    # one group per start set and policy, and one per policy over all sets
    assert len(summary) == (len(rb.SETS) + 1) * len(rb.POLICIES)
    nominal = {r["policy"]: r["err_max"] for r in rows if r["start_set"] == "nominal"}
    for s in summary:
        assert s["runs"] == (len(rb.POOLED) if s["start_set"] == "all" else 1)
        assert 0 <= s["within_1mm"] <= s["runs"]
        # the second bound: max(1 mm, 2× the same policy's nominal error)
        bound = max(1e-3, 2 * nominal[s["policy"]])
        assert s["nominal_bound"] == pytest.approx(bound, rel=1e-12)
        group = [r for r in rows if r["policy"] == s["policy"]
                 and (r["start_set"] == s["start_set"]
                      or (s["start_set"] == "all" and r["start_set"] in rb.POOLED))]  # fmt: skip
        assert s["within_nominal_bound"] == sum(r["err_max"] <= bound for r in group)
        assert s["within_nominal_bound"] >= s["within_1mm"]
        assert sum(s["causes"].values()) == s["runs"] - s["within_1mm"]
        if s["policy"] == "seed":
            assert "paired" not in s
        else:
            assert s["paired"] == s["runs"]
            assert s["worse_than_seed_by_1mm"] + s["better_than_seed_by_1mm"] <= s["paired"]


def test_a_failed_run_says_why_in_its_reports_words(rb, tmp_path):
    """PMM track's first ±25° start loses the tool under sns (level 1 scaled to 0 by the
    bounds, the stretched 3R arm): its row carries why_not_met's line, counted from its
    own log; a run within 1 mm has none."""
    out = tmp_path / "r.json"
    argv = ["--n", "1", "--robots", "pmm", "--kinds", "track", "--sets", "nominal,perturb-25",
            "--policies", "sns", "--json", str(out)]  # fmt: skip
    assert rb.main(argv) == 0
    rows = {r["start_set"]: r for r in json.loads(out.read_text(encoding="utf-8"))["rows"]}
    assert "why" not in rows["nominal"] and rows["nominal"]["within_1mm"]
    why = rows["perturb-25"]["why"]
    assert not rows["perturb-25"]["within_1mm"]
    assert why.startswith("level 1 ee: not met on ") and "scaled on " in why
    assert "held most by " in why and why.count(" on ") >= 3
    # its cause: the bound family that held level 1 most in the rows up to the first
    # over 1 mm, recounted here from the run's own log
    row = rows["perturb-25"]
    start = rb.make_start(16, "pmm", "track", "perturb-25", 0)
    log = rb.run("pmm-track", "mm", robot=rb.case_robot("pmm", "track"),
                 arm_deg=start.arm_deg, **rb.POLICIES["sns"]).log  # fmt: skip
    k1 = row["first_row_over_1mm"]
    count = {}
    for k in range(max(1, k1 - rb.WINDOW), k1 + 1):
        if log["level_met"][k, 0] < 0.5 and log["level_scale"][k, 0] < 1:
            fams = set()
            for i, code in enumerate(log["held"][k, 0]):
                if code:
                    fams.add(("joint " + ("", "acceleration", "speed", "position")[int(abs(code))])
                             if i < 3 else ("wheel speed", "wheel speed", "platform acceleration",
                             "platform yaw acceleration", "track extent",
                             "arm manipulability")[i - 3])  # fmt: skip
            for f in fams:
                count[f] = count.get(f, 0) + 1
    assert count and row["cause"] == max(count, key=lambda c: (count[c], -rb.CAUSES.index(c)))


def test_a_seed_gives_the_same_starts_and_random_starts_meet_their_rules(rb):
    for start_set in rb.POOLED:
        a = rb.make_start(16, "wmra", "track", start_set, 3)
        assert a == rb.make_start(16, "wmra", "track", start_set, 3)
        assert a != rb.make_start(17, "wmra", "track", start_set, 3)
        assert a != rb.make_start(16, "wmra", "track", start_set, 4)
    robot = rb.case_robot("wmra", "track")
    span = robot.upper - robot.lower
    for i in range(3):
        s = rb.make_start(16, "wmra", "track", "random", i)
        arm = np.radians(s.arm_deg)
        assert np.all(arm >= robot.lower + rb.RANDOM_MARGIN * span)
        assert np.all(arm <= robot.upper - rb.RANDOM_MARGIN * span)
        assert s.tool_z >= rb.MIN_TOOL_HEIGHT and s.manip_arm >= rb.MIN_MANIP
        p = rb.make_start(16, "wmra", "track", "perturb-10", i)
        nominal = np.array(rb.nominal_arm_deg("wmra", "track"))
        assert np.all(np.abs(np.array(p.arm_deg) - nominal) <= 10.0 + 1e-9)


def test_a_run_that_raises_is_a_row(rb):
    start = rb.Start(arm_deg=(0.0, 0.0), attempts=1, tool_z=None, manip_arm=None)  # 2 of 3
    row = rb.run_job(rb.Job("pmm", "spherical", "random", 0, "seed", start))
    assert row["class"] == "error" and row["error"]
    none = rb.Start(None, rb.MAX_ATTEMPTS, None, None, "no start found")
    assert rb.run_job(rb.Job("pmm", "spherical", "random", 0, "sns", none))["class"] == "error"


def test_worse_than_seed_is_split_by_margin_and_by_the_seed_runs_accelerations(rb, tmp_path):
    out = tmp_path / "r.json"
    argv = ["--n", "1", "--robots", "pmm", "--kinds", "spherical", "--policies", "seed,sns",
            "--json", str(out)]  # fmt: skip
    assert rb.main(argv) == 0
    rows = json.loads(out.read_text(encoding="utf-8"))["rows"]
    for r in rows:  # the seed policy bounds no acceleration: its start from rest is left out
        assert r["acc_bound_ratio_after_start"] >= 0.0
    seed = {r["start_set"]: r for r in rows if r["policy"] == "seed"}
    sns = {r["start_set"]: r for r in rows if r["policy"] == "sns"}
    # perturb-10: 2 mm worse, seed within the bounds; perturb-25: 6 cm worse, seed at 3x
    # them; random: 2 mm better
    for name, delta, ratio in (("perturb-10", 2e-3, 0.5), ("perturb-25", 0.06, 3.0),
                               ("random", -2e-3, 0.5)):  # fmt: skip
        seed[name]["err_max"] = 0.01
        seed[name]["acc_bound_ratio_after_start"] = ratio
        sns[name]["err_max"] = 0.01 + delta
    pooled = next(s for s in rb.summarize(rows) if (s["start_set"], s["policy"]) == ("all", "sns"))
    assert (pooled["worse_than_seed_by_1mm"], pooled["better_than_seed_by_1mm"]) == (2, 1)
    assert (pooled["worse_than_seed_by_5mm"], pooled["worse_than_seed_by_50mm"]) == (1, 1)
    assert pooled["worse_than_seed_in_bounds"] == 1
    assert "| 2 / 1 | 1 / 1 / 1 |" in rb.summary_table([pooled])


def test_catch_up_override_reaches_only_the_acceleration_bounded_policy(rb):
    """``--catch-up A`` sets Gains.catch_up of the sns runs (the policy whose default cap
    it replaces) and leaves seed and sns-noacc alone. On a PMM ±25° start a cap of 0.25
    lets the tool fall 0.82 m behind (the default, 0.02: 0.50 mm)."""
    start = rb.make_start(16, "pmm", "spherical", "perturb-25", 14)
    rows = {(pol, a): rb.run_job(rb.Job("pmm", "spherical", "perturb-25", 14, pol, start, a))
            for pol in rb.POLICIES for a in (None, 0.25)}  # fmt: skip
    for pol in ("seed", "sns-noacc"):
        assert rows[pol, 0.25]["err_max"] == rows[pol, None]["err_max"]
    assert rows["sns", None]["err_max"] < 1e-3
    assert rows["sns", 0.25]["err_max"] > 0.1
    with pytest.raises(SystemExit, match="catch-up"):
        rb.main(["--quick", "--catch-up", "0"])


def test_the_record_reads_the_platform_s_columns(rb):
    """run_record's platform measures come from the log's Ṡ and φ̇ columns (after the
    arm's n), the yaw rate included."""
    from wmra.scenarios import run

    r = run("pmm-spherical", "ee-first-all", step=0.05)
    log, n = r.log.arrays, r.setup.robot.n
    rec = rb.run_record(log, r.setup)
    assert rec["platform_yaw_rate_max"] == np.abs(log["qdot"][:, n + 1]).max() > 0.01
    # rocking: a made-up Ṡ at ±1 m/s² (a bound's worth) reversing every period, then still
    dt = r.setup.scenario.dt
    fake = {**log, "qdot": log["qdot"].copy()}
    fake["qdot"][:, n] = 0.0
    fake["qdot"][1:12:2, n] = 1.0 * dt  # six bumps: 12 accelerations of ±1 m/s², 11 reversals
    assert rb.run_record(fake, r.setup)["platform_acc_flips"] == 11
    fake["qdot"][1:12:2, n] = 0.4 * dt  # under half the bound: not counted
    assert rb.run_record(fake, r.setup)["platform_acc_flips"] == 0
    m = r.metrics
    assert rec["platform_lin_acc_max"] == pytest.approx(m["platform_acc_max"], rel=1e-12)
    assert rec["platform_yaw_acc_max"] == pytest.approx(m["platform_yaw_acc_max"], rel=1e-12)


def test_the_mounted_arms_are_their_urdfs_on_the_synthetic_base(rb):
    """example-robot-data's arms on the synthetic base (bench/mounted.py): their own
    joints, limits and velocity limits, the base's wheels capped, Jacobians that match
    finite differences, and a start that meets the random set's rules."""
    import wmra
    from bench.mounted import MOUNTS, WHEEL, mounted_robot

    panda = mounted_robot("panda")
    assert panda.arm_joints == MOUNTS["panda"].arm_joints and panda.n == 7
    np.testing.assert_allclose(panda.upper[3], -0.0698)  # the Panda's elbow never reaches 0
    np.testing.assert_allclose(panda.velocity_limit[4:], 2.61)
    assert panda.drive.max_wheel_speed == WHEEL[2]
    assert wmra.check_jacobians(panda).ok
    kinova = mounted_robot("kinova")
    assert kinova.joint_kinds.count("continuous") == 3
    home = np.radians(rb.mounted_home("kinova", "spherical"))
    lo, hi = kinova.lower, kinova.upper
    span = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    inside = np.isinf(lo) | ((home >= lo + rb.RANDOM_MARGIN * span - 1e-9)
                             & (home <= hi - rb.RANDOM_MARGIN * span + 1e-9))  # fmt: skip
    assert inside.all()
    assert rb.mounted_home("kinova", "spherical") == rb.mounted_home("kinova", "spherical")


def test_a_mounted_arm_runs_through_the_benchmark(rb, tmp_path, capsys):
    out = tmp_path / "arms.json"
    argv = ["--n", "1", "--robots", "z1", "--kinds", "spherical", "--sets", "nominal,random",
            "--policies", "sns", "--json", str(out)]  # fmt: skip
    assert rb.main(argv) == 0
    assert "| z1 | spherical | random | sns |" in capsys.readouterr().out
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert [r["error"] for r in doc["rows"]] == [None, None]
    assert doc["meta"]["mounted"]["z1"]["urdf"] == "z1_description/urdf/z1.urdf"
    with pytest.raises(SystemExit, match="unknown robots"):
        rb.main(["--robots", "baxter"])
