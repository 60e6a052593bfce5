"""The ``wmra`` command: fk (JSON and table), demo, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import wmra
from wmra.cli import main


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
    assert int(lines["steps"]) == 1200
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
    assert doc["ee_pos_err_max"] < 5e-3 and doc["steps"] == 1500
    back = RunLog.load(log)
    assert back.complete and back.rows == 1501
    assert plot.stat().st_size > 20_000


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "pmm-trak"], "unknown scenario 'pmm-trak'; valid choices: 'pmm-spherical'"),
        (["run", "pmm-track", "--variant", "fast"], "has no variant 'fast'; valid choices:"),
        (["run", "pmm-track", "--log", "x.txt"], "unknown format; valid choices: '.npz', '.csv'"),
        (["run", "pmm-track", "--plot", "x.jpg"], "use a .png name"),
        (["odometry", "square", "--loops", "0"], "--loops must be >= 1, got 0"),
        (["odometry", "square", "--plot", "x.jpg"], "use a .png name"),
        (["odometry", "square", "--mode", "fast"], "invalid choice: 'fast'"),
        (["odometry", "obstacle", "--plot", "x.svg"], "use a .png name"),
        (["hw", "run", "pmm-track", "--emulate"], "drives the WMRA-II; scenario 'pmm-track'"),
        (["hw", "run", "wmra-track"], "needs --arm HOST:PORT and --wheels HOST:PORT"),
        (["hw", "run", "wmra-track", "--arm", "box", "--wheels", "b:1"], "--arm must be HOST:PORT"),
        (["hw", "run", "wmra-trak", "--emulate"], "unknown scenario 'wmra-trak'"),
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


def test_hw_run_emulated_json_log_and_transcripts(capsys, tmp_path):
    from wmra.scenarios import RunLog

    log = tmp_path / "hw.npz"
    code, out, _ = run(
        capsys, "hw", "run", "wmra-spherical", "--emulate", "--time-scale", "10", "--quiet",
        "--json", "-", "--log", str(log),
    )  # fmt: skip
    assert code == 0
    doc = json.loads(out)
    assert 0 <= doc["overruns"] < 60  # periods that overran their 5 ms
    # the command's wiring; the tracking precision under emulation is test_hw's claim
    # (3.4-6 mm unloaded; 12 mm seen once on a busy machine)
    assert doc["sim_vs_hw_ee_max_m"] < 0.03 and doc["sim_vs_hw_platform_max_m"] < 0.1
    assert doc["faults"] == [] and doc["commands_sent"] > 4800 and doc["steps"] == 1200
    assert RunLog.load(log).complete
    arm = (tmp_path / "hw-arm.tsv").read_text().splitlines()
    assert any(line.split("\t")[1].startswith("JG ") for line in arm[1:])
    assert any(line.split("\t")[1] == "TP ABCDEFG" for line in arm[1:])
    assert arm[-1].split("\t")[1] == "ST"  # stopped at the end


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["view"], "give a SCENARIO or --log FILE"),
        (["view", "pmm-track", "--log", "x.npz"], "exactly one"),
        (["view", "nope"], "unknown scenario 'nope'; valid choices:"),
        (["view", "pmm-track", "--screenshot", "a.jpg"], "--screenshot 'a.jpg'"),
        (["view", "pmm-track", "--size", "10x10"], "expected WxH"),
        (["view", "pmm-track", "--fps", "0"], "--fps must be > 0"),
        (["view", "--log", "missing.npz"], "does not exist"),
    ],
)
def test_view_rejects_bad_input(capsys, argv, needle):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
