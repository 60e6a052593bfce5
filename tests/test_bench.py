"""`python -m bench` when a contender cannot be loaded (issue 14): one line says what is
missing, its rows come out as n/a, wmra's own rows still run and the exit code is 0.

No timing is asserted; the bench runs on one robot with one block of one call.
"""

import json
import subprocess
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]  # bench/ is not in the wheel: import the checkout's
ENSUREPIP = (
    "Error: Command '['/x/placo-venv/bin/python', '-m', 'ensurepip', '--upgrade', "
    "'--default-pip']' returned non-zero exit status 1."
)


@pytest.fixture
def bench(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import bench.__main__
    import bench.contenders
    import bench.placo_env

    return bench


@pytest.fixture
def no_venv(monkeypatch, tmp_path):
    """An empty placo cache, and `python -m venv` failing as on a Python without ensurepip."""
    monkeypatch.setenv("WMRA_BENCH_CACHE", str(tmp_path / "cache"))
    real_run = subprocess.run

    def run(cmd, *args, **kwargs):
        if isinstance(cmd, list) and cmd[1:3] == ["-m", "venv"]:
            if kwargs.get("check"):
                raise subprocess.CalledProcessError(1, cmd, "", ENSUREPIP)
            return subprocess.CompletedProcess(cmd, 1, "", f"{ENSUREPIP}\n")
        return real_run(cmd, *args, **kwargs)

    monkeypatch.setattr(subprocess, "run", run)


def test_missing_pink_and_placo_are_reported_and_wmra_rows_still_run(
    bench, no_venv, monkeypatch, tmp_path, capsys
):
    monkeypatch.setitem(sys.modules, "pink", None)  # `import pink` raises ImportError
    out = tmp_path / "bench.json"
    argv = ["--robots", "pmm", "--blocks", "1", "--per-block", "1", "--json", str(out)]
    assert bench.__main__.main(argv) == 0
    err = capsys.readouterr().err.splitlines()
    assert [ln for ln in err if ln.startswith("pink:")] == [
        "pink: not installed (no module pink) — pip install 'wmra[bench]'"
    ]
    placo = [ln for ln in err if ln.startswith("placo:")]
    assert len(placo) == 1
    assert placo[0].startswith("placo: its venv could not be created: python -m venv: Error:")
    assert "ensurepip" in placo[0]
    doc = json.loads(out.read_text())
    assert set(doc["meta"]["missing"]) == {"pink", "placo"}
    assert doc["meta"]["placo"] is None
    rows = {(r["library"], r["step"]): r for r in doc["rows"]}
    pink, placo = rows["pink", "pink_solve_ik"], rows["placo", "placo_solve"]
    assert (pink["min_us"], pink["median_us"]) == (None, None)
    assert pink["missing"] == "pip install 'wmra[bench]'"
    assert (placo["min_us"], placo["missing"]) == (None, "placo's venv")
    ours = [r for r in doc["rows"] if r["library"] in ("pinocchio", "wmra", "wmra-reference")]
    assert {r["step"] for r in ours} >= {"floor", "ln", "priority2_gpm_analytic"}
    assert all(r["min_us"] > 0 and "missing" not in r for r in ours)
    table = [ln.split() for ln in err if " pink_solve_ik " in ln or " placo_solve " in ln]
    assert [t[4:] for t in table] == [
        ["n/a", "(missing:", "pip", "install", "'wmra[bench]')"],
        ["n/a", "(missing:", "placo's", "venv)"],
    ]


def test_pink_without_its_qp_solver_names_the_extra(bench, monkeypatch):
    monkeypatch.setitem(sys.modules, "pink", types.ModuleType("pink"))
    qpsolvers = types.ModuleType("qpsolvers")
    qpsolvers.available_solvers = ["osqp"]
    monkeypatch.setitem(sys.modules, "qpsolvers", qpsolvers)
    with pytest.raises(bench.contenders.MissingContenderError) as info:
        bench.contenders.require_pink("quadprog")
    assert str(info.value) == (
        "pink: its QP solver quadprog is not installed — pip install 'wmra[bench]'"
    )


def test_placo_pip_failure_is_one_line_with_pips_reason(bench, monkeypatch, tmp_path):
    monkeypatch.setenv("WMRA_BENCH_CACHE", str(tmp_path))
    calls = []

    def run(cmd, stdin=None):
        calls.append(cmd)
        if "pip" not in cmd:
            return subprocess.CompletedProcess(cmd, 0, "", "")
        stderr = (
            "WARNING: Retrying (Retry(total=4)) after connection broken\n"
            "ERROR: Could not find a version that satisfies the requirement placo==0.10.2\n"
            "ERROR: No matching distribution found for placo==0.10.2\n"
        )
        return subprocess.CompletedProcess(cmd, 1, "", stderr)

    monkeypatch.setattr(bench.placo_env, "_run", run)
    with pytest.raises(bench.contenders.MissingContenderError) as info:
        bench.placo_env.placo_python()
    assert str(info.value) == (
        "placo: its venv could not be created: pip install placo==0.10.2: ERROR: No matching "
        "distribution found for placo==0.10.2 — see bench/placo_env.py, or run with --no-placo"
    )
    assert "\n" not in str(info.value)
    assert calls[0][1:3] == ["-m", "venv"]


def test_a_multi_line_reason_is_one_line(bench):
    why = bench.contenders.MissingContenderError("x", "first\n  second", "do y")
    assert str(why) == "x: first second — do y"
    assert why.missing == "do y"
