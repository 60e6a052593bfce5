"""The ``wmra`` command: fk (JSON and table), demo, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import wmra
from wmra.cli import _build_parser, main
from wmra.cli._options import _attach_negative_values, _Number
from wmra.cli.hw import _TIME_SCALE


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_fk_json_check_point(capsys):
    code, out, _ = run(
        capsys, "fk", "wmra", "--arm", "45,90,90,90,0,0,90", "--base", "0,0,-14.1", "--json"
    )
    assert code == 0
    doc = json.loads(out)
    assert doc["robot"] == "wmra" and doc["dof"] == 9
    np.testing.assert_allclose(doc["ee"]["position"], [0.6292, 0.3178, 1.1495], atol=2e-4)
    assert np.array(doc["ee"]["rotation"]).shape == (3, 3)
    assert doc["platform"] == {"x": 0.0, "y": 0.0, "phi": pytest.approx(np.deg2rad(-14.1))}
    J = np.array(doc["jacobian"])
    assert J.shape == (6, 9)
    assert doc["manipulability"] == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-9)


def test_fk_table(capsys):
    code, out, _ = run(capsys, "fk", "pmm", "--arm", "0,60,100", "--base", "1,2,-35")
    assert code == 0
    assert "robot pmm: 5 DoF" in out
    assert "end-effector position [m]" in out
    assert "S_dot" in out and "manipulability" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["fk", "r2d2"], "unknown robot 'r2d2'; valid robots: 'pmm', 'wmra', 'tiago'"),
        (["fk", "wmra", "--arm", "1,2,3"], "--arm needs 7 angles"),
        (["fk", "pmm", "--arm", "a,b,c"], "--arm must be comma-separated numbers"),
        (["fk", "pmm", "--base", "0,0"], "--base needs X,Y,PHI_DEG"),
        (["fk", "pmm", "--base", "0,nan,0"], "finite"),
        (["frobnicate"], "invalid choice"),
        (
            ["run", "wmra-spherical", "--bounds", "qp"],
            "invalid choice: 'qp' (choose from 'sns', 'seed', 'both')",
        ),
        (
            ["hw", "run", "wmra-spherical", "--emulate", "--bounds", "qp"],
            "choose from 'sns', 'seed'",
        ),
    ],
)
def test_bad_input_one_line_exit_2(capsys, argv, needle):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_demo_runs_as_installed_command(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "wmra", "demo", "--quiet"],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(Path(wmra.__file__).parents[1])},
    )
    assert proc.returncode == 0, proc.stderr
    assert "wmra-spherical / ee-first-all" in proc.stdout
    lines = dict(ln.split(None, 1) for ln in proc.stdout.splitlines()[1:] if ln.startswith("  "))
    assert float(lines["ee_pos_err_max"]) < 2e-3  # the end-effector is on its path
    # 1200 periods of path and the 0.5 s speed ramps at both ends (half the steps each)
    assert int(lines["steps"]) == 1210
    png = tmp_path / "wmra-demo.png"
    assert png.stat().st_size > 20_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_scenarios_lists_names_and_variants(capsys):
    code, out, _ = run(capsys, "scenarios")
    assert code == 0
    for name in ("pmm-spherical", "wmra-spherical", "pmm-track", "wmra-track", "wmra-pick-place"):
        assert name in out
    for variant in ("ee-first-1", "ee-first-12", "ee-first-all", "platform-first-all"):
        assert variant in out
    assert "predefined, ln, mm (default)" in out


def test_run_says_why_a_level_was_not_met(capsys):
    code, out, _ = run(capsys, "run", "tiago-track", "--variant", "predefined")
    assert code == 0
    why = [line for line in out.splitlines() if line.startswith("level 1 ")]
    assert len(why) == 1 and "not met on 810 of 810 steps" in why[0]
    # upper and lower in near-equal counts: the platform at either end of its bound
    assert re.search(r"held most by platform acceleration \((upper|lower)\) on \d+", why[0])
    code, out, _ = run(capsys, "run", "pmm-track", "--variant", "mm")
    assert code == 0 and "not met on" not in out  # every step met every level


def test_run_json_log_plot(capsys, tmp_path):
    from wmra.scenarios import RunLog

    log, plot = tmp_path / "run.csv", tmp_path / "run.png"
    code, out, _ = run(
        capsys, "run", "pmm-track", "--variant", "ln", "--json", "-", "--quiet",
        "--log", str(log), "--plot", str(plot),
    )  # fmt: skip
    assert code == 0
    doc = json.loads(out)
    assert doc["scenario"] == "pmm-track" and doc["variant"] == "ln" and doc["complete"]
    assert doc["ee_pos_err_max"] < 5e-3 and doc["steps"] == 1510  # with the speed ramps
    back = RunLog.load(log)
    assert back.complete and back.rows == 1511
    assert plot.stat().st_size > 20_000


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "pmm-trak"], "unknown scenario 'pmm-trak'; valid choices: 'pmm-spherical'"),
        (["run", "pmm-track", "--variant", "fast"], "has no variant 'fast'; valid choices:"),
        (["run", "pmm-track", "--log", "x.txt"], "unknown format; valid choices: '.npz', '.csv'"),
        (["run", "pmm-track", "--plot", "x.jpg"], "use a .png name"),
        (["odometry", "square", "--loops", "0"], "argument --loops: must be an integer in [1, 40]"),
        (["odometry", "square", "--plot", "x.jpg"], "use a .png name"),
        (["odometry", "square", "--mode", "fast"], "invalid choice: 'fast'"),
        (["odometry", "obstacle", "--plot", "x.svg"], "use a .png name"),
        (["hw", "run", "pmm-track", "--emulate"], "drives the WMRA-II; scenario 'pmm-track'"),
        (["hw", "run", "wmra-track"], "needs --arm HOST:PORT and --wheels HOST:PORT"),
        (
            ["hw", "run", "wmra-track", "--arm", "box", "--wheels", "b:1"],
            "--arm: must be HOST:PORT",
        ),
        (["hw", "run", "wmra-trak", "--emulate"], "unknown scenario 'wmra-trak'"),
        (
            ["hw", "run", "wmra-track", "--emulate", "--time-scale", "10"],
            "--time-scale paces a wall-clock emulated run: add --emulate --real-time",
        ),
        (
            ["hw", "run", "wmra-track", "--arm", "a:1", "--wheels", "b:1", "--real-time"],
            "--real-time is for --emulate",
        ),
        (
            ["hw", "run", "wmra-track", "--emulate", "--arm", "a:1"],
            "--arm and --wheels, or --emulate, not both",
        ),
    ],
)
def test_run_bad_input_exit_2(capsys, argv, needle):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_closed_pipe_is_not_a_traceback():
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmra", "fk", "tiago", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.read(10)
    proc.stdout.close()
    _, err = proc.communicate(timeout=60)
    assert b"Traceback" not in err


def test_odometry_square_json_document(capsys, tmp_path):
    pytest.importorskip("open3d")
    plot = tmp_path / "square.png"
    code, out, _ = run(
        capsys, "odometry", "square", "--loops", "1", "--side", "0.4", "--rate", "5",
        "--resolution", "0.5", "--quiet", "--json", "-", "--plot", str(plot),
    )  # fmt: skip
    assert code == 0
    doc = json.loads(out)
    assert set(doc) >= {"distance_m", "rotation_deg", "frames", "icp_rate_hz", "methods"}
    assert set(doc["methods"]) == {"encoder", "icp", "icp_optimised", "icp_updated"}
    keys = {"final_pos_err_m", "final_pos_err_pct", "max_pos_err_m", "final_heading_err_deg",
            "heading_err_pct", "ape_rmse_m"}  # fmt: skip
    for m in doc["methods"].values():
        assert set(m) >= keys
    assert doc["distance_m"] == pytest.approx(1.6, abs=0.1) and doc["icp_rate_hz"] == 5.0
    assert plot.stat().st_size > 20_000


def test_odometry_square_graph_online_at_a_given_rate(capsys):
    pytest.importorskip("open3d")
    code, out, _ = run(
        capsys, "odometry", "square", "--loops", "1", "--side", "0.4", "--rate", "5",
        "--resolution", "0.5", "--quiet", "--json", "-", "--mode", "online",
        "--registration", "graph", "--online-rate", "2.5",
    )  # fmt: skip
    assert code == 0
    doc = json.loads(out)
    assert doc["registration"] == "graph" and doc["mode"] == "online"
    assert doc["icp_rate_hz"] == 2.5 and doc["icp_rate"] == "given"
    assert set(doc["nees"]) == {"calibration", "evaluation"}
    assert set(doc["nees"]["calibration"]) == {"encoder", "icp", "fused"}


def test_odometry_checksum_is_the_committed_manifest(capsys):
    pytest.importorskip("open3d")
    code, out, _ = run(capsys, "odometry", "checksum", "--json", "-")
    assert code == 0
    committed = Path(__file__).resolve().parents[1] / "docs/results/odometry-dataset.json"
    assert json.loads(out) == json.loads(committed.read_text())


def test_odometry_obstacle_over_seeds_summarises_them(capsys, monkeypatch):
    pytest.importorskip("open3d")
    import wmra.odometry.obstacle as obstacle

    calls = []

    def fake_run(config, fusion, progress=False):
        seed = config.motion.seed
        calls.append((seed, fusion is not None))
        err = 0.01 * (seed + 1) if fusion is not None else 0.5
        return {"control": "icp_updated" if fusion is not None else "encoder",
                "obstacle_placement_err_m": err, "final_pos_err_m": 2 * err,
                "final_heading_err_deg": 1.0, "obstacle_clearance_m": 0.4, "waypoints": 4,
                "frames": 10, "truth": [], "estimate": [], "grid": None}  # fmt: skip

    monkeypatch.setattr(obstacle, "calibrate_for", lambda config, progress=False: "fusion")
    monkeypatch.setattr(obstacle, "run_obstacle", fake_run)
    code, out, _ = run(capsys, "odometry", "obstacle", "--seeds", "3", "--seed", "4", "--json", "-")
    assert code == 0
    doc = json.loads(out)
    assert calls == [(4, False), (4, True), (5, False), (5, True), (6, False), (6, True)]
    assert [s["seed"] for s in doc["seeds"]] == [4, 5, 6]
    st = doc["summary"]["icp_updated"]["obstacle_placement_err_m"]
    assert st["mean"] == pytest.approx(0.06) and st["sd"] == pytest.approx(0.01)
    assert st["min"] == pytest.approx(0.05) and st["max"] == pytest.approx(0.07)
    assert "truth" not in doc["seeds"][0]["runs"][0]


def test_hw_run_emulated_json_log_and_transcripts(capsys, tmp_path):
    from wmra.scenarios import RunLog

    log = tmp_path / "hw.npz"
    code, out, _ = run(
        capsys, "hw", "run", "wmra-spherical", "--emulate", "--quiet", "--json", "-",
        "--log", str(log),
    )  # fmt: skip
    assert code == 0
    doc = json.loads(out)
    # lock-step virtual time: no overruns, and the same result on any machine under any
    # load (measured: 0.62 mm / 18.7 mm from the pure simulation, as in test_hw)
    assert doc["clock"] == "lock-step" and doc["overruns"] == 0 and doc["time_scale"] == 1.0
    assert doc["sim_vs_hw_ee_max_m"] < 0.0015 and doc["sim_vs_hw_platform_max_m"] < 0.03
    assert doc["faults"] == [] and doc["commands_sent"] > 4840 and doc["steps"] == 1210
    assert RunLog.load(log).complete
    arm = (tmp_path / "hw-arm.tsv").read_text().splitlines()
    assert any(line.split("\t")[1].startswith("JG ") for line in arm[1:])
    assert any(line.split("\t")[1] == "TP ABCDEFG;MG _XQ1" for line in arm[1:])
    # the heartbeat program first: downloaded, started, running before any motion
    commands = [line.split("\t")[1] for line in arm[1:]]
    assert commands[:6] == ["MG _XQ1", "MG _TM", "hbeat=0", "DL <18 lines>", "XQ #WMRAHB,1",
                            "MG _XQ1"]  # fmt: skip
    assert commands.index("BG ABCDEFG") > commands.index("XQ #WMRAHB,1")
    # the transcript's times are the virtual clock's: the last read at 60.5 s of the run,
    # after 0.1 s of set-up (each controller's DL waits 50 ms for a refusal)
    assert float(arm[-3].split("\t")[0]) == pytest.approx(60.6, abs=1e-9)
    assert commands[-2:] == ["ST", "HX1"]  # stopped at the end, then the program halted


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["view"], "give a SCENARIO or --log FILE"),
        (["view", "pmm-track", "--log", "x.npz"], "exactly one"),
        (["view", "nope"], "unknown scenario 'nope'; valid choices:"),
        (["view", "pmm-track", "--screenshot", "a.jpg"], "--screenshot 'a.jpg'"),
        (["view", "pmm-track", "--size", "10x10"], "--size: must be WxH"),
        (["view", "pmm-track", "--fps", "0"], "--fps: must be a finite number > 0"),
        (["view", "--log", "missing.npz"], "does not exist"),
    ],
)
def test_view_rejects_bad_input(capsys, argv, needle):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


# -- numbers on the command line (issue 14, items 3 and 4) ----------------------------------


@pytest.fixture
def no_heavy_command(monkeypatch):
    """Commands that run an experiment or serve forever fail the test if they are reached."""

    def reached(args):
        pytest.fail(f"the command ran: {args}")

    for name in ("odometry._cmd_odometry_square", "odometry._cmd_odometry_obstacle",
                 "odometry._cmd_odometry_replay",
                 "hw._cmd_hw_run", "hw._cmd_hw_emulator", "view._cmd_view"):  # fmt: skip
        monkeypatch.setattr(f"wmra.cli.{name}", reached)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        # odometry square: SquareConfig, the room, the camera, the 100000-frame guard
        (["odometry", "square", "--loops", "-1"], "--loops: must be an integer in [1, 40], got"),
        (["odometry", "square", "--loops", "41"], "--loops: must be an integer in [1, 40], got"),
        (["odometry", "square", "--loops", "1.5"], "--loops: must be an integer in [1, 40]"),
        (["odometry", "square", "--side", "0"], "--side: must be a finite number in (0, 2.2] [m]"),
        (["odometry", "square", "--side", "-2"], "--side: must be a finite number in (0, 2.2] [m]"),
        (["odometry", "square", "--side", "3"], "--side: must be a finite number in (0, 2.2] [m]"),
        (["odometry", "square", "--side", "nan"], "--side: must be a finite number in (0, 2.2]"),
        (["odometry", "square", "--rate", "0"], "--rate: must be a finite number in [2, 30] [Hz]"),
        (["odometry", "square", "--rate", "-5"], "--rate: must be a finite number in [2, 30] [Hz]"),
        (["odometry", "square", "--rate", "1.5"], "--rate: must be a finite number in [2, 30]"),
        (["odometry", "square", "--rate", "60"], "--rate: must be a finite number in [2, 30]"),
        (["odometry", "square", "--rate", "nan"], "--rate: must be a finite number in [2, 30] "
                                                  "[Hz], got 'nan'"),
        (["odometry", "square", "--rate", "inf"], "--rate: must be a finite number in [2, 30]"),
        (["odometry", "square", "--resolution", "0"], "--resolution: must be a finite number in "
                                                      "[0.25, 1], got '0'"),
        (["odometry", "square", "--resolution", "0.2"], "--resolution: must be a finite number in"),
        (["odometry", "square", "--resolution", "1.5"], "--resolution: must be a finite number in"),
        (["odometry", "square", "--resolution", "-0.5"], "--resolution: must be a finite number"),
        (["odometry", "square", "--seed", "-1"], "--seed: must be an integer >= 0, got '-1'"),
        (["odometry", "square", "--seed", "x"], "--seed: must be an integer >= 0, got 'x'"),
        (["odometry", "replay", "x.mcap", "--counts-per-rev", "0"],
         "--counts-per-rev: must be an integer >= 1, got '0'"),
        (["odometry", "replay", "x.mcap", "--counts-per-rev", "1.5"],
         "--counts-per-rev: must be an integer >= 1, got '1.5'"),
        (["odometry", "obstacle", "--rate", "-inf"], "--rate: must be a finite number in [2, 30]"),
        (["odometry", "obstacle", "--resolution", "2"], "--resolution: must be a finite number in "
                                                        "[0.25, 1]"),
        (["odometry", "obstacle", "--seed", "-3"], "--seed: must be an integer >= 0, got '-3'"),
        # hw: axes and ports (wmra.hw.emulator), the time scale (Galil's JG range)
        (["hw", "emulator", "--axes", "0"], "--axes: must be an integer in [1, 8], got '0'"),
        (["hw", "emulator", "--axes", "9"], "--axes: must be an integer in [1, 8], got '9'"),
        (["hw", "emulator", "--axes", "-1"], "--axes: must be an integer in [1, 8], got '-1'"),
        (["hw", "emulator", "--port", "-1"], "--port: must be an integer in [0, 65535] (0: any "
                                             "free port), got '-1'"),
        (["hw", "emulator", "--port", "65536"], "--port: must be an integer in [0, 65535]"),
        (["hw", "run", "wmra-spherical", "--emulate", "--time-scale", "-3"],
         "--time-scale: must be a finite number in (0, 350], got '-3'"),
        (["hw", "run", "wmra-spherical", "--emulate", "--time-scale", "0"],
         "--time-scale: must be a finite number in (0, 350], got '0'"),
        (["hw", "run", "wmra-spherical", "--emulate", "--max-tool-error", "0"],
         "--max-tool-error: must be a finite number in (0, 10000] [mm], got '0'"),
        (["hw", "run", "wmra-spherical", "--emulate", "--max-tool-error", "inf"],
         "--max-tool-error: must be a finite number in (0, 10000] [mm], got 'inf'"),
        (["hw", "run", "wmra-spherical", "--emulate", "--time-scale", "nan"],
         "--time-scale: must be a finite number in (0, 350], got 'nan'"),
        (["hw", "run", "wmra-spherical", "--emulate", "--time-scale", "-inf"],
         "--time-scale: must be a finite number in (0, 350], got '-inf'"),
        (["hw", "run", "wmra-spherical", "--emulate", "--time-scale", "1000"],
         "--time-scale: must be a finite number in (0, 350], got '1000'"),
        (["hw", "run", "wmra-spherical", "--emulate", "--time", "-1e3"],  # abbreviated
         "--time-scale: must be a finite number in (0, 350], got '-1e3'"),
        (["hw", "run", "wmra-spherical", "--arm", "h:0", "--wheels", "h:23"],
         "--arm: must be HOST:PORT with a port in [1, 65535], got 'h:0'"),
        (["hw", "run", "wmra-spherical", "--arm", "h:23", "--wheels", "h:65536"],
         "--wheels: must be HOST:PORT with a port in [1, 65535], got 'h:65536'"),
        (["hw", "run", "wmra-spherical", "--arm", "h:23", "--wheels", "h:-1"],
         "--wheels: must be HOST:PORT with a port in [1, 65535], got 'h:-1'"),
        # view: wmra.viz (frame rate, serving time, headless Chromium's viewport)
        (["view", "pmm-track", "--fps", "-1"], "--fps: must be a finite number > 0 [1/s], got"),
        (["view", "pmm-track", "--fps", "inf"], "--fps: must be a finite number > 0 [1/s]"),
        (["view", "pmm-track", "--fps", "nan"], "--fps: must be a finite number > 0 [1/s]"),
        (["view", "pmm-track", "--duration", "0"], "--duration: must be a finite number > 0 [s]"),
        (["view", "pmm-track", "--duration", "-2"], "--duration: must be a finite number > 0 [s]"),
        (["view", "pmm-track", "--duration", "inf"], "--duration: must be a finite number > 0"),
        (["view", "pmm-track", "--size", "-800x600"], "--size: must be WxH with W and H in "
                                                      "[16, 8192] [px], got '-800x600'"),
        (["view", "pmm-track", "--size", "9000x600"], "--size: must be WxH with W and H in "
                                                      "[16, 8192] [px]"),
        # fk: the lists (degrees and metres) must be finite
        (["fk", "pmm", "--base", "-inf,0,0"], "--base must be finite numbers, got '-inf,0,0'"),
        (["fk", "pmm", "--arm", "-nan,0,0"], "--arm must be finite numbers, got '-nan,0,0'"),
    ],
)  # fmt: skip
def test_numeric_option_out_of_range_one_line_exit_2(capsys, no_heavy_command, argv, needle):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("wmra") and ": error: " in err
    assert needle in err  # names the option and its valid range


@pytest.mark.parametrize(
    ("argv", "arm_deg", "base"),
    [
        (["wmra", "--arm", "-45,90,90,90,0,0,90", "--base", "-1.2,2,-30"],
         [-45, 90, 90, 90, 0, 0, 90], [-1.2, 2, -30]),
        (["pmm", "--base", "-0.5,-0.5,-35"], None, [-0.5, -0.5, -35]),
        (["pmm", "--arm", "-.5,-1e1,100", "--base", "-0,-0.25,-1e-3"], [-0.5, -10, 100],
         [0, -0.25, -1e-3]),
        (["pmm", "--arm=-30,60,100", "--base=-1,-2,-3"], [-30, 60, 100], [-1, -2, -3]),
    ],
)  # fmt: skip
def test_fk_lists_take_a_leading_minus(capsys, argv, arm_deg, base):
    code, out, err = run(capsys, "fk", *argv, "--json")
    assert code == 0, err
    doc = json.loads(out)
    if arm_deg is not None:
        np.testing.assert_allclose(doc["arm"], np.deg2rad(arm_deg), atol=1e-12)
    p = doc["platform"]
    assert (p["x"], p["y"]) == pytest.approx(base[:2])
    assert p["phi"] == pytest.approx(np.radians(base[2]))


def _numeric_options() -> list[tuple[list[str], str]]:
    """(command words, option) for every option of every command with a numeric type."""
    found = []

    def walk(parser, words):
        for option, action in sorted(parser.value_options.items()):
            if option.startswith("--") and isinstance(action.type, _Number):
                found.append((words, option))
        for name, sub in parser.commands.items():
            walk(sub, [*words, name])

    walk(_build_parser(), [])
    return found


NUMERIC_OPTIONS = _numeric_options()


def test_every_numeric_option_is_found():
    assert {(" ".join(w), o) for w, o in NUMERIC_OPTIONS} == {
        ("odometry square", "--loops"), ("odometry square", "--side"),
        ("odometry square", "--rate"), ("odometry square", "--resolution"),
        ("odometry square", "--seed"), ("odometry square", "--online-rate"),
        ("odometry replay", "--counts-per-rev"),
        ("odometry obstacle", "--rate"),
        ("odometry obstacle", "--resolution"), ("odometry obstacle", "--seed"),
        ("odometry obstacle", "--seeds"),
        ("hw emulator", "--axes"), ("hw emulator", "--port"), ("hw run", "--time-scale"),
        ("hw run", "--heartbeat-timeout"), ("hw run", "--exchange-timeout"),
        ("hw run", "--max-tool-error"),
        ("hw check", "--heartbeat-timeout"), ("hw check", "--timeout"),
        ("view", "--fps"), ("view", "--duration"),
        ("sweep", "--starts"), ("sweep", "--seeds"), ("sweep", "--margin"),
        ("sweep", "--around"), ("sweep", "--min-manipulability"), ("sweep", "--min-height"),
        ("sweep", "--seed"), ("sweep", "--loops"), ("sweep", "--side"), ("sweep", "--rate"),
        ("sweep", "--resolution"), ("sweep", "--online-rate"), ("sweep", "--workers"),
        ("sweep", "--tol"),
    }  # fmt: skip


@pytest.mark.parametrize("value", ["-1", "-2.5", "-.5", "-1e3", "-inf", "-nan"])
@pytest.mark.parametrize(("words", "option"), NUMERIC_OPTIONS, ids=lambda x: str(x))
def test_negative_number_reaches_the_range_check(capsys, words, option, value):
    # every numeric option is positive: a negative value must get the range message, not
    # argparse's 'expected one argument' (the parser only: no command runs)
    parser = _build_parser()
    with pytest.raises(SystemExit) as info:
        parser.parse_args(_attach_negative_values(parser, [*words, option, value]))
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}: must be " in err and f"got {value!r}" in err, err
    assert "expected one argument" not in err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["fk", "wmra", "--base", "-1,2,3"], ["fk", "wmra", "--base=-1,2,3"]),
        (["fk", "wmra", "--base=-1,2,3"], ["fk", "wmra", "--base=-1,2,3"]),
        (["fk", "wmra", "--arm", "-.5,1"], ["fk", "wmra", "--arm=-.5,1"]),
        (["hw", "run", "x", "--time", "-3"], ["hw", "run", "x", "--time=-3"]),  # abbreviated
        (["hw", "run", "x", "--arm", "-1"], ["hw", "run", "x", "--arm=-1"]),
        (["odometry", "square", "--json", "-"], ["odometry", "square", "--json", "-"]),
        (["odometry", "square", "--json", "--quiet"], ["odometry", "square", "--json", "--quiet"]),
        (["odometry", "square", "--rate", "-inf"], ["odometry", "square", "--rate=-inf"]),
        (["odometry", "--rate", "-1"], ["odometry", "--rate", "-1"]),  # not an option there
        (["view", "x", "--play", "-1"], ["view", "x", "--play", "-1"]),  # takes no value
        (["run", "--variant", "fk", "--json", "-1.json"], ["run", "--variant", "fk",
                                                           "--json=-1.json"]),
        (["fk", "--", "--base", "-1"], ["fk", "--", "--base", "-1"]),
    ],
)  # fmt: skip
def test_attach_negative_values(argv, expected):
    assert _attach_negative_values(_build_parser(), argv) == expected


def test_time_scale_bound_keeps_jog_speeds_in_galil_range():
    # at the supervisor's caps, every jog speed times the time scale fits Galil's JG range
    from wmra.hw import Wmra2Mapping
    from wmra.hw.galil import LIMITS

    robot, mapping = wmra.load_robot("wmra"), Wmra2Mapping()
    caps = [*robot.velocity_limit, robot.drive.max_wheel_speed, robot.drive.max_wheel_speed]
    axes = [*mapping.arm, *mapping.wheels]
    fastest = max(cap * a.counts_per_rad for cap, a in zip(caps, axes, strict=True))
    assert _TIME_SCALE.hi * fastest <= LIMITS["JG"][1]


@pytest.mark.parametrize(
    ("exc", "needle"),
    [
        (
            ImportError("No module named 'open3d'", name="open3d"),
            "need the 'odometry' extra (open3d is missing): pip install 'wmra[odometry]'",
        ),
        (
            ImportError(
                "libusb-1.0.so.0: cannot open shared object file: No such file or directory",
                name="open3d.cpu.pybind",
            ),
            "cannot load the system library libusb-1.0.so.0 (libusb-1.0.so.0: cannot open "
            "shared object file: No such file or directory); on Debian or Ubuntu: apt-get "
            "install libusb-1.0-0",
        ),
    ],
)
def test_odometry_without_its_extra_or_its_system_library(monkeypatch, capsys, exc, needle):
    import builtins

    real_import = builtins.__import__

    def failing(name, globals=None, locals=None, fromlist=(), level=0):
        if level == 2 and fromlist and "odometry" in fromlist:  # wmra/cli/odometry.py
            raise exc
        return real_import(name, globals, locals, fromlist, level)

    monkeypatch.setattr(builtins, "__import__", failing)
    with pytest.raises(SystemExit) as info:
        main(["odometry", "square", "--loops", "1", "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


@pytest.mark.parametrize("module", ["open3d", "filterpy.kalman"])
def test_odometry_with_one_of_its_packages_missing(monkeypatch, capsys, module):
    """wmra.odometry imports open3d and filterpy only where it uses them; the command
    still says in one line which one is missing, before any work."""
    import sys

    monkeypatch.setitem(sys.modules, module, None)  # an import of it raises ImportError
    with pytest.raises(SystemExit) as info:
        main(["odometry", "square", "--loops", "1", "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert module.split(".")[0] in err and "wmra[odometry]" in err and err.count("\n") == 1


def test_run_takes_the_bounds_policy(capsys):
    assert main(["run", "pmm-spherical", "--variant", "ee-first-1", "--bounds", "sns",
                 "--quiet", "--json", "-"]) == 0  # fmt: skip
    doc = json.loads(capsys.readouterr().out)
    assert doc["bounds"] == "sns" and doc["complete"]
    assert main(["run", "pmm-spherical", "--variant", "ee-first-1", "--quiet", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["bounds"] == "sns"  # the default
    assert main(["run", "pmm-spherical", "--variant", "ee-first-1", "--bounds", "seed",
                 "--quiet", "--json", "-"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["bounds"] == "seed"


def test_run_both_policies_side_by_side(capsys, tmp_path):
    """--bounds both: each variant under seed and sns, both metrics documents, one
    figure of the two (platform speed and acceleration, joint accelerations,
    manipulability, joints against their limits, tool error)."""
    plot = tmp_path / "both.png"
    code, out, _ = run(
        capsys, "run", "pmm-spherical", "--variant", "ee-first-12", "--bounds", "both",
        "--json", "-", "--quiet", "--plot", str(plot),
    )  # fmt: skip
    assert code == 0
    docs = json.loads(out)
    assert [d["bounds"] for d in docs] == ["seed", "sns"]
    assert docs[0]["steps"] == 1800 and docs[1]["steps"] == 1810  # sns: the speed ramps
    # the seed policy lurches (5.3 m/s² at the platform), sns keeps 1 m/s²
    assert docs[0]["ee_pos_err_max"] < 1e-3 and docs[1]["ee_pos_err_max"] < 1e-3
    assert plot.stat().st_size > 20_000 and plot.read_bytes()[:4] == b"\x89PNG"
    code, out, _ = run(capsys, "run", "pmm-spherical", "--variant", "ee-first-12",
                       "--bounds", "both")  # fmt: skip
    assert code == 0 and "ee-first-12 seed" in out and "ee-first-12 sns" in out


def test_hw_run_stops_when_the_tool_passes_max_tool_error(capsys, tmp_path):
    """A limit tighter than the emulated drives follow the simulation (0.2 mm; they
    part by up to 0.36 mm): the run stops every axis, exits 2 with one line saying when
    and why, and keeps its log."""
    from wmra.cli.hw import _TOOL_ERROR_DEFAULT
    from wmra.hw.loop import DEFAULT_MAX_TOOL_ERROR
    from wmra.scenarios import RunLog
    from wmra.scenarios import run as sim_run

    assert _TOOL_ERROR_DEFAULT == DEFAULT_MAX_TOOL_ERROR * 1e3  # the CLI's mm, the loop's m
    log = tmp_path / "hw.npz"
    with pytest.raises(SystemExit) as info:
        main(["hw", "run", "wmra-spherical", "--emulate", "--quiet", "--max-tool-error", "0.2",
              "--log", str(log)])  # fmt: skip
    assert info.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    (line,) = err.strip().splitlines()
    assert line.startswith("wmra: error: tracking lost at t = ") and "(limit 0.2 mm)" in line
    assert " mm from its reference " in line  # the simulation's tool, not the waypoint
    saved = RunLog.load(log)
    assert not saved.complete and saved.meta["faults"][0].startswith("TrackingError: ")
    sim = sim_run("wmra-spherical", second_order=False, progress=False).log
    e = np.linalg.norm(saved["ee_pos"] - sim["ee_pos"][: saved.rows], axis=1)
    assert e[-1] > 2e-4 >= e[:-1].max()
