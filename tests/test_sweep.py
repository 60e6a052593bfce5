"""Sweeps (issue 18): points, results file, resume, and runs on a 2-worker LocalCluster."""

from __future__ import annotations

import json
import math
import os
import signal

import numpy as np
import pytest

from wmra.errors import InvalidValueError, WmraError
from wmra.scenarios import get_scenario, run
from wmra.sweep import (
    NOMINAL,
    Point,
    ResultsFile,
    StartConditions,
    Sweep,
    SweepError,
    read_results,
    run_sweep,
    summarize,
)
from wmra.sweep.points import random_start, start_rng

COARSE = {"step": 0.02}  # tiago-track in 210 steps


def _metrics_close(a: dict, b: dict, tol: float = 1e-12) -> None:
    assert a.keys() == b.keys()
    for k, va in a.items():
        vb = b[k]
        if isinstance(va, float) and isinstance(vb, float):
            if math.isnan(va):
                assert math.isnan(vb), k
            else:
                assert abs(va - vb) <= tol * max(1.0, abs(va)), (k, va, vb)
        else:
            assert va == vb, k


def _same_path(a: dict, b: dict) -> None:
    """Rows comparable to 1e-12 ran on the same path; a worker process can differ from
    this one only when numba is hidden from this process alone (the no-numba check)."""
    if a["solver"] != b["solver"]:
        pytest.skip(f"this process runs {a['solver']!r}, the workers {b['solver']!r}")


def _keys_in_file(path) -> list[str]:
    lines = path.read_text().splitlines()
    return [json.loads(line)["key"] for line in lines[1:]]


# ----------------------------------------------------------------------------- points


def test_starts_depend_on_seed_and_index_only():
    a = Sweep.starts("tiago-track", 4, seed=7, overrides=COARSE)
    b = Sweep.starts("tiago-track", 8, seed=7, overrides=COARSE)
    c = Sweep.starts("tiago-track", 4, seed=8, overrides=COARSE)
    assert a.points[0].key == NOMINAL and a.points[0].overrides == {}
    assert [p.params() for p in a.points] == [p.params() for p in b.points[:5]]
    assert all(p.params() != q.params() for p, q in zip(a.points[1:], c.points[1:], strict=True))
    starts = {tuple(p.overrides["arm_deg"]) for p in b.points[1:]}
    assert len(starts) == 8  # each start its own draw


def test_random_starts_meet_their_conditions():
    sc = get_scenario("tiago-track").with_variant(None)
    cond = StartConditions(margin=0.3, min_manipulability=0.03, min_height=0.35)
    sweep = Sweep.starts(sc, 6, seed=2, conditions=cond)
    from wmra.robot import manipulability
    from wmra.scenarios import build

    setup = build(sc)
    robot, base, rows = setup.robot, setup.state0.base, setup.ee_task.row_index
    lo, hi = robot.lower, robot.upper
    for p in sweep.points[1:]:
        arm = np.radians(p.overrides["arm_deg"])
        inner = (lo + 0.3 * (hi - lo) <= arm) & (arm <= hi - 0.3 * (hi - lo))
        assert inner[np.isfinite(lo)].all()
        kin = robot.forward(robot.state(arm, base))
        assert kin.T_world_ee.translation[2] >= 0.35
        assert manipulability(kin.J_world_ee[rows][:, : robot.n]) >= 0.03


def test_random_start_gives_up_with_a_clear_error():
    with pytest.raises(SweepError, match="lower them"):
        Sweep.starts("tiago-track", 1, conditions=StartConditions(min_manipulability=10.0))
    sc = get_scenario("tiago-track").with_variant(None)
    from wmra.scenarios import build

    setup = build(sc)
    got = random_start(
        start_rng(0, "random", 0),
        setup.robot,
        setup.state0.base,
        setup.ee_task.row_index,
        StartConditions(min_height=5.0),
        max_attempts=3,
    )
    assert got is None


def test_perturbed_starts_stay_within_the_amplitude():
    sc = get_scenario("tiago-track").with_variant(None)
    sweep = Sweep.starts(sc, 5, around=10.0, seed=1)
    for p in sweep.points[1:]:
        d = np.asarray(p.overrides["arm_deg"]) - np.asarray(sc.arm_deg)
        assert np.abs(d).max() <= 10.0 + 1e-9
        assert np.abs(d).max() > 1.0


def test_grid_product_and_dotted_fields():
    sweep = Sweep.grid("tiago-track", ["gains.gpm=0,2", "step=0.01,0.02,0.04"])
    keys = [p.key for p in sweep.points]
    assert keys[0] == NOMINAL and len(keys) == 7
    assert "gains.gpm=2.0|step=0.04" in keys
    sc = sweep.scenario
    from wmra.sweep import apply_overrides

    changed = apply_overrides(sc, sweep.points[-1].overrides)
    assert changed.gains.gpm == 2.0 and changed.step == 0.04
    assert changed.gains.k0 == sc.gains.k0  # the rest of the nested field kept


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("gains.gmp=1", "valid choices: 'gains.task'"),
        ("gian.gpm=1", "unknown scenario field 'gian'"),
        ("gains.gpm=x", "not a number"),
        ("step=0,-1", "step must be > 0"),
        ("gains.measure=arm,bogus", "unknown manipulability measure 'bogus'"),
        ("arm_deg=1", "not a field a grid sweeps"),
        ("step", "expected FIELD=V1,V2"),
    ],
)
def test_bad_grids_are_refused_before_any_run(spec, match):
    with pytest.raises(InvalidValueError, match=match):
        Sweep.grid("tiago-track", [spec])


# ----------------------------------------------------------------------- results file


def test_a_point_that_raises_is_an_error_row(tmp_path):
    sc = get_scenario("tiago-track").with_variant(None, **COARSE)
    sweep = Sweep(
        (Point(NOMINAL), Point("bad", {"ee_rows": ("q",)}), Point("good", {"step": 0.04})),
        scenario=sc,
    )
    result = run_sweep(sweep, tmp_path / "r.jsonl", workers=0)
    by_key = {r["key"]: r for r in result.rows}
    assert by_key["bad"]["status"] == "error"
    assert "InvalidValueError" in by_key["bad"]["error"] and "'q'" in by_key["bad"]["error"]
    assert by_key["good"]["status"] == "ok" and by_key[NOMINAL]["status"] == "ok"
    direct = run(sc, step=0.04).metrics
    assert by_key["good"]["metrics"]["ee_pos_err_max"] == direct["ee_pos_err_max"]
    s = summarize(sweep, result.rows)
    assert (s["ok"], s["errors"]) == (1, 1)


def test_resume_skips_done_points_and_drops_a_torn_line(tmp_path):
    out = tmp_path / "r.jsonl"
    sweep = Sweep.starts("tiago-track", 4, seed=3, overrides=COARSE)
    seen: list[str] = []

    def stop_after_two(row, client):
        seen.append(row["key"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, workers=0, on_row=stop_after_two)
    assert _keys_in_file(out) == seen
    with out.open("a") as f:
        f.write('{"key": "start-00')  # a write cut short by a crash
    again = run_sweep(sweep, out, workers=0)
    assert (again.ran, again.skipped) == (3, 2)
    assert sorted(_keys_in_file(out)) == sorted(p.key for p in sweep.points)
    assert [r["key"] for r in again.rows] == [p.key for p in sweep.points]
    header, rows = read_results(out)
    assert header["fingerprint"] == sweep.fingerprint() and len(rows) == 5
    more = Sweep.starts("tiago-track", 6, seed=3, overrides=COARSE)  # extending the sweep
    grown = run_sweep(more, out, workers=0)
    assert (grown.ran, grown.skipped) == (2, 5)


def test_a_results_file_of_another_sweep_is_refused(tmp_path):
    out = tmp_path / "r.jsonl"
    run_sweep(Sweep.starts("tiago-track", 1, seed=3, overrides=COARSE), out, workers=0)
    before = out.read_bytes()
    with pytest.raises(SweepError, match="holds another sweep"):
        run_sweep(Sweep.starts("tiago-track", 1, seed=3, overrides={"step": 0.04}), out, workers=0)
    assert out.read_bytes() == before
    (tmp_path / "x.jsonl").write_text("hello\n")
    with pytest.raises(SweepError, match="not a wmra sweep results file"):
        ResultsFile(tmp_path / "x.jsonl", Sweep.starts("tiago-track", 1, overrides=COARSE))


def test_auto_batch():
    from wmra.sweep.runner import MAX_BATCH, TASKS_PER_WORKER, auto_batch

    assert auto_batch(9, 2) == 1
    assert auto_batch(200, 2) == 200 // (2 * TASKS_PER_WORKER)
    assert auto_batch(100_000, 2) == MAX_BATCH


def test_errors_are_wmra_errors():
    assert issubclass(SweepError, WmraError)
    with pytest.raises(InvalidValueError, match="at most one"):
        run_sweep(
            Sweep.starts("tiago-track", 1, overrides=COARSE),
            "x.jsonl",
            workers=2,
            scheduler="tcp://127.0.0.1:1",
        )


# ------------------------------------------------------------------------------- CLI


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["tiago-track", "--set", "gains.gmp=1"], "valid choices: 'gains.task'"),
        (["tiago-track", "--set", "step=0.01,-1"], "step must be > 0"),
        (["tiago-track", "--starts", "2", "--set", "step=0.01,0.02"], "one value per field"),
        (["tiago-track", "--starts", "2", "--seeds", "2"], "exactly one of"),
        (["tiago-track"], "exactly one of"),
        (["tiago-track", "--seeds", "2"], "wmra sweep odometry-square --seeds N"),
        (["odometry-square", "--starts", "2"], "sweeps over --seeds N"),
        (["tiago-trak", "--starts", "2"], "valid choices: 'pmm-spherical'"),
        (["tiago-track", "--starts", "0"], "--starts: must be an integer >= 1"),
        (
            ["tiago-track", "--starts", "2", "--margin", "0.5"],
            "must be a finite number in [0, 0.5)",
        ),
        (["tiago-track", "--starts", "2", "--margin", "0.1", "--around", "5"], "not both"),
        (["tiago-track", "--starts", "2", "--scheduler", "nowhere"], "tcp://HOST:PORT"),
        (
            ["tiago-track", "--starts", "2", "--scheduler", "tcp://h:1", "--workers", "2"],
            "not both",
        ),
        (["tiago-track", "--starts", "2", "--plot", "x.svg"], "use a .png name"),
    ],
)
def test_cli_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, argv, needle):
    from wmra.cli import main

    out = tmp_path / "r.jsonl"
    with pytest.raises(SystemExit) as info:
        main(["sweep", *argv, "--out", str(out), "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


def test_cli_unreachable_scheduler_starts_nothing(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    import wmra.sweep.runner as runner
    from wmra.cli import main

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT", 0.5)
    out = tmp_path / "r.jsonl"
    with pytest.raises(SystemExit) as info:
        main(
            "sweep tiago-track --starts 1 --set step=0.02 --scheduler tcp://127.0.0.1:1 "
            "--quiet".split()
            + ["--out", str(out)]
        )
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in err and err.count("\n") == 1
    assert not out.exists()


def test_cli_without_the_sweep_extra(tmp_path, capsys, monkeypatch):
    import sys

    from wmra.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(SystemExit) as info:
        main(["sweep", "tiago-track", "--starts", "1", "--out", str(tmp_path / "r.jsonl")])
    assert info.value.code == 2
    assert "pip install 'wmra[sweep]'" in capsys.readouterr().err
    # in this process, a sweep needs no Dask
    argv = "sweep tiago-track --starts 1 --set step=0.02 --workers 0 --quiet".split()
    assert main([*argv, "--out", str(tmp_path / "r.jsonl")]) == 0


def test_cli_sweep_summary_json_and_plot(tmp_path, capsys):
    from wmra.cli import main

    out, png = tmp_path / "g.jsonl", tmp_path / "g.png"
    argv = "sweep tiago-track --set gains.gpm=0,5 --set step=0.02,0.04 --workers 0".split()
    argv += ["--out", str(out), "--plot", str(png), "--json", "-"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (doc["points"], doc["ok"], doc["ran"], doc["skipped"]) == (4, 4, 5, 0)
    direct = run("tiago-track", step=0.04, gains={"gpm": 5.0}).metrics["ee_pos_err_max"]
    cell = next(p for p in doc["per_point"] if p["key"] == "gains.gpm=5.0|step=0.04")
    assert cell["err_m"] == direct
    assert doc["within_tol"] == sum(p["err_m"] <= 1e-3 for p in doc["per_point"])
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000
    assert main(argv[:-2] + ["--quiet"]) == 0  # again: every point done
    assert len(_keys_in_file(out)) == 5


# ------------------------------------------------------------------- on a LocalCluster


pytest.importorskip("distributed")


def test_local_cluster_rows_equal_the_sequential_run(tmp_path):
    seq = run_sweep(
        Sweep.starts("tiago-track", 8, seed=5, overrides=COARSE), tmp_path / "seq.jsonl", workers=0
    )
    for n, batch in ((1, None), (2, None), (2, 4)):  # each sweep afresh: starts from the seed
        sweep = Sweep.starts("tiago-track", 8, seed=5, overrides=COARSE)
        par = run_sweep(sweep, tmp_path / f"par{n}-{batch}.jsonl", workers=n, batch=batch)
        assert par.workers == n and par.ran == 9
        assert [r["key"] for r in par.rows] == [r["key"] for r in seq.rows]
        for a, b in zip(seq.rows, par.rows, strict=True):
            assert a["params"] == b["params"] and b["status"] == "ok"
            _same_path(a, b)
            _metrics_close(a["metrics"], b["metrics"])
        assert seq.rows[0]["worker"] not in {r["worker"] for r in par.rows}


def test_a_killed_worker_loses_no_point_and_repeats_none(tmp_path):
    out = tmp_path / "r.jsonl"
    sweep = Sweep.starts("tiago-track", 8, seed=6, overrides={"step": 0.004})
    killed: list[int] = []

    def kill_a_busy_worker(row, client):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        if busy:
            pids = client.run(os.getpid, workers=busy[:1])
            pid = next(iter(pids.values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    result = run_sweep(sweep, out, workers=2, on_row=kill_a_busy_worker)
    assert killed, "no worker was busy when the first row came back"
    keys = _keys_in_file(out)
    assert sorted(keys) == sorted(p.key for p in sweep.points)  # each point once
    assert all(r["status"] == "ok" for r in result.rows)
    direct = run(sweep.scenario, arm_deg=sweep.points[3].overrides["arm_deg"])
    if direct.log.meta["solver"] == result.rows[3]["solver"]:  # see _same_path
        expected = {k: v for k, v in direct.metrics.items() if k in result.rows[3]["metrics"]}
        _metrics_close(result.rows[3]["metrics"], expected)


def test_interrupt_on_dask_keeps_rows_and_resume_runs_the_rest(tmp_path):
    out = tmp_path / "r.jsonl"
    sweep = Sweep.starts("tiago-track", 6, seed=4, overrides=COARSE)
    count = []

    def interrupt(row, client):
        count.append(row["key"])
        if len(count) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, workers=2, on_row=interrupt)
    first = _keys_in_file(out)
    assert first == count
    again = run_sweep(sweep, out, workers=2)
    assert again.ran == len(sweep.points) - 3 and again.skipped == 3
    assert sorted(_keys_in_file(out)) == sorted(p.key for p in sweep.points)


def test_odometry_seeds_share_one_calibration_and_match_direct_runs(tmp_path, monkeypatch):
    pytest.importorskip("open3d")
    from wmra.odometry import SquareConfig, calibration_config, evaluate, run_square

    tiny = SquareConfig(side=0.5, speed=0.3, turn_rate=0.8, rate_hz=5, resolution=0.25)
    sweep = Sweep.seeds(2, seed=3, config=tiny)
    out = tmp_path / "odo.jsonl"
    result = run_sweep(sweep, out, workers=2)
    assert [r["key"] for r in result.rows] == ["seed-0003", "seed-0004"]
    cache = tmp_path / "odo.jsonl.calibration.pkl"
    assert cache.exists()  # a resumed sweep reuses it
    calibration = run_square(
        calibration_config(sweep.odometry.config), modes=("offline",), registrations=("keyframe",)
    )
    assert calibration.config.seed == 1003
    for row in result.rows:
        square = run_square(
            replace_seed(tiny, row["params"]["seed"]),
            modes=("offline",),
            registrations=("keyframe",),
        )
        doc = evaluate(calibration, square, "offline", "keyframe")
        for method, values in doc["methods"].items():
            for name, x in values.items():
                got = row["metrics"][f"{method}.{name}"]
                assert got == x, (method, name)  # bitwise, across processes
    s = summarize(sweep, result.rows)
    enc = [r["metrics"]["encoder.final_pos_err_m"] for r in result.rows]
    assert s["methods"]["encoder"]["final_pos_err_m"]["mean"] == pytest.approx(np.mean(enc))
    assert s["methods"]["encoder"]["final_pos_err_m"]["sd"] == pytest.approx(np.std(enc, ddof=1))
    import wmra.sweep.runner as runner

    def recompute(sweep):
        raise AssertionError("the calibration run was redone")

    monkeypatch.setattr(runner, "odometry_calibration", recompute)
    more = run_sweep(Sweep.seeds(3, seed=3, config=tiny), out, workers=0)
    assert (more.ran, more.skipped) == (1, 2) and more.rows[2]["status"] == "ok"
    with pytest.raises(InvalidValueError, match="fixed online_rate_hz"):
        Sweep.seeds(2, config=tiny, mode="online")


def test_odometry_seeds_with_several_pipelines_name_their_metrics(tmp_path):
    pytest.importorskip("open3d")
    from wmra.odometry import SquareConfig, calibration_config, evaluate, run_square

    tiny = SquareConfig(side=0.5, speed=0.3, turn_rate=0.8, rate_hz=5, resolution=0.25,
                        online_rate_hz=2.5)  # fmt: skip
    sweep = Sweep.seeds(1, seed=2, config=tiny, mode=("offline", "online"),
                        registration=("keyframe", "graph"))  # fmt: skip
    row = run_sweep(sweep, tmp_path / "odo.jsonl", workers=0).rows[0]
    assert row["status"] == "ok", row.get("error")
    keep = {"modes": ("offline", "online"), "registrations": ("keyframe", "graph")}
    calibration = run_square(calibration_config(sweep.odometry.config), **keep)
    square = run_square(replace_seed(tiny, 2), **keep)
    m = row["metrics"]
    for mode, reg in sweep.odometry.pipelines:
        doc = evaluate(calibration, square, mode, reg)
        for method, values in doc["methods"].items():
            key = f"{mode}/{reg}/{method}.final_pos_err_m"
            if method == "encoder" or (mode, method) == ("offline", "icp_updated"):
                assert key not in m
                continue
            # the ICP's sums run on one thread (wmra.odometry.threads): bitwise the same
            assert m[key] == values["final_pos_err_m"], key
        nees = doc["nees"]["calibration"]["fused"]["mean"]
        assert m[f"{mode}/{reg}/nees_calibration_fused_mean"] == nees
    assert m["encoder.final_pos_err_m"] == pytest.approx(
        doc["methods"]["encoder"]["final_pos_err_m"], rel=1e-12
    )
    paths = m["paths"]
    assert set(paths) == {"truth", "encoder", "offline/keyframe", "offline/graph",
                          "online/keyframe", "online/graph"}  # fmt: skip
    assert len(paths["truth"]) == len({*range(0, len(square.t), 10), len(square.t) - 1})
    assert paths["truth"][-1] == pytest.approx(square.truth[-1, :2].tolist(), abs=1e-4)
    s = summarize(sweep, [row])
    assert "offline/graph/icp_optimised" in s["methods"] and "encoder" in s["methods"]
    with pytest.raises(InvalidValueError, match="valid choices"):
        Sweep.seeds(1, config=tiny, registration=("keyframe", "loops"))


def replace_seed(config, seed):
    import dataclasses

    return dataclasses.replace(config, seed=seed)


def test_a_sweep_on_a_scheduler_given_by_address(tmp_path):
    import distributed

    sweep = Sweep.starts("tiago-track", 3, seed=5, overrides=COARSE)
    seq = run_sweep(sweep, tmp_path / "seq.jsonl", workers=0)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        result = run_sweep(sweep, tmp_path / "r.jsonl", scheduler=cluster.scheduler_address)
        assert result.workers == 2
        with distributed.Client(cluster) as client:  # still up: the sweep closed only its own
            assert len(client.scheduler_info()["workers"]) == 2
    for a, b in zip(seq.rows, result.rows, strict=True):
        _same_path(a, b)
        _metrics_close(a["metrics"], b["metrics"])
