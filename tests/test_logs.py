"""Run logs: round trips, partial logs of interrupted runs, metrics from a reloaded log."""

from __future__ import annotations

import re
import time

import numpy as np
import pinocchio as pin
import pytest

import wmra.scenarios.general_stepper as runner_module  # where the general loop calls solve
from wmra.errors import InvalidValueError
from wmra.scenarios import (
    LogError,
    RunLog,
    SineSpec,
    compute_metrics,
    count_reversals,
    get_scenario,
    run,
)

SHORT = {"ee": SineSpec(0.1, y=(-2.3, 2.5)), "track": SineSpec(0.1, y=(0.65, 2.4))}


@pytest.fixture(scope="module")
def short_run():
    return run("pmm-track", "ln", **SHORT)


def test_log_has_the_spec_quantities(short_run):
    log = short_run.log
    assert log.rows == 31 and log.complete  # 20 steps and the speed ramps' 10
    for key in ("ee_pos_des", "ee_rot", "platform", "spherical", "arm", "qdot", "wheel_speed",
                "manip_arm", "manip_ee", "manip_stack"):  # fmt: skip
        assert key in log
    # wheel speeds are the drive's inverse of (S_dot, phi_dot)
    robot = short_run.setup.robot
    n = robot.n
    for k in (3, 10):
        expect = robot.drive.wheel_rates(log["qdot"][k, n], log["qdot"][k, n + 1])
        np.testing.assert_allclose(log["wheel_speed"][k], expect)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_round_trip(short_run, tmp_path, suffix):
    path = short_run.log.save(tmp_path / f"run{suffix}")
    back = RunLog.load(path)
    assert back.meta == short_run.log.meta
    for key, value in short_run.log.arrays.items():
        np.testing.assert_allclose(back[key], value, rtol=0, atol=0)
    assert compute_metrics(back) == short_run.metrics


@pytest.mark.parametrize(("suffix", "every", "on_disk"), [(".csv", 250, 12), (".npz", 5, 10)])
def test_interrupted_run_leaves_a_loadable_partial_log(
    monkeypatch, tmp_path, suffix, every, on_disk
):
    path = tmp_path / f"run{suffix}"
    real_solve = runner_module.solve
    calls = {"n": 0, "seen": None}

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 12:
            time.sleep(0.3)  # let a background checkpoint finish
            calls["seen"] = RunLog.load(path).rows  # what a hard kill would leave now
            raise RuntimeError("motor fault")
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(runner_module, "solve", failing)
    with pytest.raises(RuntimeError, match="motor fault"):
        # the general loop, whose solve is replaced (test_fast.py interrupts the fast one)
        run("pmm-track", "ln", log_path=path, checkpoint_every=every, solver="reference", **SHORT)
    # csv: every row flushed; npz: the last checkpoint (written in the background, so the
    # one at row 10 may still be on its way)
    assert calls["seen"] == on_disk if suffix == ".csv" else calls["seen"] in (5, 10)
    log = RunLog.load(path)
    assert not log.complete and log.rows == 12  # row 0 and the 11 steps that finished
    assert "RuntimeError: motor fault" in log.meta["error"]
    metrics = compute_metrics(log)
    assert metrics["complete"] is False and metrics["steps"] == 11


def test_keyboard_interrupt_also_saves(monkeypatch, tmp_path):
    path = tmp_path / "run.npz"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner_module, "solve", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run("pmm-track", "ln", log_path=path, solver="reference", **SHORT)
    log = RunLog.load(path)
    assert log.rows == 1 and not log.complete


def test_bad_logs_and_names(tmp_path):
    with pytest.raises(InvalidValueError, match=re.escape("valid choices: '.npz', '.csv'")):
        RunLog.load(tmp_path / "run.json")
    with pytest.raises(LogError, match="does not exist"):
        RunLog.load(tmp_path / "missing.npz")
    (tmp_path / "junk.csv").write_text("a,b\n1,2\n")
    with pytest.raises(LogError, match="not a wmra run log"):
        RunLog.load(tmp_path / "junk.csv")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(LogError, match="not a wmra run log"):
        RunLog.load(tmp_path / "other.npz")
    with pytest.raises(InvalidValueError, match="valid choices: 'ee-first-1'"):
        get_scenario("pmm-spherical").with_variant("ee-first-3")
    with pytest.raises(InvalidValueError, match="unknown fields \\['speed'\\]"):
        get_scenario("pmm-spherical").with_variant(None, speed=2)
    with pytest.raises(InvalidValueError, match="valid choices: 'pmm-spherical'"):
        run("pmm-sferical")


def test_count_reversals_ignores_noise():
    speed = np.array([0.1, 0.05, 1e-5, -1e-5, 0.02, -0.03, -0.1, 0.2])
    assert count_reversals(speed) == 2  # + → − at -0.03, − → + at 0.2
    assert count_reversals(np.zeros(5)) == 0


def test_end_effector_orientation_turned_about_one_axis():
    short = {
        "ee": SineSpec(0.3, y=(-0.2, 3.5), z=(-0.25, 3.5)),
        "track": SineSpec(0.3, y=(-0.5, 6.0)),
    }
    result = run("wmra-track", "ln", ee_turn=((0.0, 0.0, 1.0), 0.2), **short)
    log = result.log
    rel = log["ee_rot"][-1] @ log["ee_rot"][0].T
    np.testing.assert_allclose(pin.log3(rel), [0.0, 0.0, 0.2], atol=1e-4)
    assert result.metrics["ee_rot_err_max"] < 1e-4


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_bulk_rows_equal_row_by_row(tmp_path, suffix):
    from wmra.scenarios import LogWriter

    fields = {"t": (), "q": (2,), "R": (2, 2)}
    rng = np.random.default_rng(2)
    rows = {"t": np.arange(23.0), "q": rng.normal(size=(23, 2)), "R": rng.normal(size=(23, 2, 2))}
    one = LogWriter(tmp_path / f"one{suffix}", fields, 4, {"x": 1}, checkpoint_every=5)
    bulk = LogWriter(tmp_path / f"bulk{suffix}", fields, 4, {"x": 1}, checkpoint_every=5)
    for i in range(23):
        one.append({k: v[i] for k, v in rows.items()})
    for a, b in ((0, 3), (3, 3), (3, 11), (11, 23)):  # an empty block; growth past capacity
        bulk.extend({k: v[a:b] for k, v in rows.items()})
    logs = [w.close(True) for w in (one, bulk)]
    for log in [*logs, RunLog.load(tmp_path / f"bulk{suffix}")]:
        assert log.rows == 23
        for k in fields:
            np.testing.assert_allclose(log[k], rows[k], rtol=0, atol=1e-15)
    with pytest.raises(LogError, match=r"miss fields \['R'\]"):
        bulk.extend({"t": rows["t"], "q": rows["q"]})
