"""`bench.step_oracle` (issue 16, "no needless scaling"): on one nominal run under
``bounds="sns"`` every step's level-1 scale is the per-step LP oracle's, and the comparison
catches a scale that is off.

No timing is asserted; the run is cut to its first steps to stay short.
"""

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]  # bench/ is not in the wheel: import the checkout's
STEPS = 300
FASTER = {"step": 0.01}  # [m] per period: the path at twice its speed, the caps then bind


@pytest.fixture
def so(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import bench.step_oracle

    return bench.step_oracle


def _agrees(r, steps):
    assert r.error is None, r.error
    assert r.steps == steps
    assert r.violations_full == 0 and r.violations_partial == 0, r.violations
    assert r.damped_violations == 0 and r.oracle_failed == 0, r.damped_details
    # every step accounted for, most compared with the oracle of ṙ
    assert r.compared + r.damped + r.relaxed == r.steps
    assert r.compared >= 0.9 * steps
    assert r.worst_ds <= 1e-6 and r.scaled_solver == r.scaled_oracle


def test_sns_scale_is_the_oracles_at_every_step(so):
    """The nominal pmm-track run under SNS: no step scaled needlessly."""
    r = so.run_case("pmm", "track", "nominal", 0, "sns", max_steps=STEPS)
    _agrees(r, STEPS)


def test_sns_scale_is_the_oracles_where_the_task_is_scaled(so):
    """The same start with the path twice as fast: the caps bind and level 1 is scaled
    at some steps (37 of the first 300 measured), each to the oracle's optimum.
    """
    r = so.run_case("pmm", "track", "nominal", 0, "sns", max_steps=STEPS, overrides=FASTER)
    _agrees(r, STEPS)
    assert r.scaled_oracle >= 20


def test_a_scale_off_by_more_than_the_tolerance_is_counted(so):
    """The mutation check: the faster run with the solver's scale lowered by 1e-5 at every
    step (the comparison's own copy; wmra/ untouched) violates at every compared step,
    in both cases: (a) where the oracle reaches 1, (b) where it is below.
    """
    r = so.run_case("pmm", "track", "nominal", 0, "sns", max_steps=STEPS, overrides=FASTER,
                    scale_hook=lambda k, s: s - 1e-5)  # fmt: skip
    assert r.violations_full + r.violations_partial == r.compared > 0
    assert r.violations_full > 0 and r.violations_partial >= 20
    assert r.first_violation is not None and r.first_violation["step"] >= 1
    assert r.worst_ds == pytest.approx(1e-5, rel=1e-3)


def test_oracle_on_a_small_problem(so):
    """The task u₁ + u₂ = 2 s with |u₁| ≤ 1 and u₂ free: s* = 1 through u₂; u₁ + u₂ = 4 s
    with both within ±1: s* = 0.5, both upper bounds binding.
    """
    J = np.array([[1.0, 1.0]])
    A = np.eye(2)
    free = so.oracle(J, np.array([2.0]), A, np.array([-1.0, -np.inf]), np.array([1.0, np.inf]))
    assert free.status == 0 and free.s == pytest.approx(1.0)
    both = so.oracle(J, np.array([4.0]), A, -np.ones(2), np.ones(2))
    assert both.status == 0 and both.s == pytest.approx(0.5, abs=1e-9)
    assert sorted(both.binding) == [(0, 1), (1, 1)]
    # 0 outside the bounds (u₂ ≥ 0.5): feasible when u₂ is free of the task, infeasible
    # when the task (u₂ = −s) pushes it the other way
    off = so.oracle(np.array([[1.0, 0.0]]), np.array([1.0]), A, np.array([-1.0, 0.5]),
                    np.array([1.0, 1.0]))  # fmt: skip
    assert off.status == 0 and off.s == pytest.approx(1.0)
    stuck = so.oracle(np.array([[0.0, 1.0]]), np.array([-1.0]), A, np.array([-1.0, 0.5]),
                      np.array([1.0, 1.0]))  # fmt: skip
    assert stuck.status == 2


def test_a_blocking_row_independent_only_to_round_off_is_not_saturated(so):
    """bench.step_oracle found one sns step off the optimum (pmm-track, perturb-25 #2,
    step 502: the arm stretched, |ṙ| ≈ 12 m/s): a blocking row passed the independence
    test by round-off, the working set went singular, and the scale came out 6.3e-4
    where the optimum is 0 (a bound left by 8e-4 before the final clamp). The set now
    keeps a row only while it stays solvable (``sns._solvable``)."""
    r = so.run_case("pmm", "track", "perturb-25", 2, "sns", max_steps=520)
    assert r.error is None and r.steps == 520
    assert r.violations_full == 0 and r.violations_partial == 0, r.violations
    assert r.worst_ds <= 1e-6 and r.scaled_oracle >= 100


def test_workers_and_the_rows_file_give_the_runs_of_one_process(so, tmp_path, monkeypatch):
    """Two processes give the same counts in the same order as one; each run's line is
    in the rows file as it finishes; an interrupted command keeps the finished runs."""
    import json

    argv = ["--n", "1", "--robots", "pmm", "--kinds", "track", "--sets", "nominal,perturb-25",
            "--policies", "sns", "--max-steps", "40"]  # fmt: skip
    one, two, lines = tmp_path / "one.json", tmp_path / "two.json", tmp_path / "rows.jsonl"
    assert so.main([*argv, "--json", str(one)]) == 0
    assert so.main([*argv, "--workers", "2", "--rows", str(lines), "--json", str(two)]) == 0
    timing = ("oracle_s", "solve_s")

    def counts(runs):
        return [{k: v for k, v in r.items() if k not in timing} for r in runs]

    a, b = (json.loads(p.read_text(encoding="utf-8")) for p in (one, two))
    assert [r["start_set"] for r in b["runs"]] == ["nominal", "perturb-25"]
    assert counts(a["runs"]) == counts(b["runs"]) and a["runs"][0]["steps"] == 40
    assert b["meta"]["workers"] == 2 and b["meta"]["interrupted"] is False
    rows = [json.loads(line) for line in lines.read_text(encoding="utf-8").splitlines()]
    assert sorted(counts(rows), key=lambda r: r["start_set"]) == counts(b["runs"])
    # interrupted after the first run: that run is kept, summarised, and the exit is 130
    real = so.run_case
    calls = []

    def flaky(*args, **kwargs):
        if calls:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(so, "run_case", flaky)
    cut, cut_rows = tmp_path / "cut.json", tmp_path / "cut.jsonl"
    assert so.main([*argv, "--rows", str(cut_rows), "--json", str(cut)]) == 130
    doc = json.loads(cut.read_text(encoding="utf-8"))
    assert doc["meta"]["interrupted"] is True and len(doc["runs"]) == 1
    assert doc["summary"][0]["runs"] == 1
    assert len(cut_rows.read_text(encoding="utf-8").splitlines()) == 1
