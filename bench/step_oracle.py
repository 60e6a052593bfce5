"""Per-step LP oracle of level 1's task scale (issue 16, target "no needless scaling").

Usage::

    python -m bench.step_oracle [--n 5] [--seed 16] [--sets nominal,perturb-25]
                                [--robots wmra,tiago,pmm] [--kinds spherical,track,pick-place]
                                [--policies sns,seed] [--max-steps N] [--workers 1]
                                [--rows FILE] [--json FILE|-]

The default runs the nominal start and 5 starts perturbed by ±25° of (wmra, spherical),
(wmra, track), (tiago, track), (pmm, track) and (wmra, pick-place) under both policies:
60 runs, about 87 000 steps, about 5 min on one core (3.4 ms per step: 2.6 in the
oracle, 0.8 in the solver). The whole robustness set (every case, n = 50) would take
about 5 h (the CLI prints its estimate).

At every step of a run (the general path, :func:`wmra.solver.solve`, stepped as
:class:`wmra.scenarios.general_stepper.GeneralStepper` does) the step's own level-1 rows
J and desired rates ṙ, and its bounds lo ≤ A u ≤ hi, are rebuilt with the solver's own
helpers (``wmra.solver.solve._level_terms``, ``_bound_rows``; the joint weights from the
report) in the solver's variables u (q̇ = B W^(−½) u), and HiGHS
(:func:`scipy.optimize.linprog`) solves

    s* = max s   subject to   J u = J u₀ + s (ṙ − J u₀),   lo ≤ A u ≤ hi,   0 ≤ s ≤ 1

where u₀ is level 1's start: 0 when 0 meets the bounds (then J u = s ṙ, the issue's
programme), else the point of the bounds nearest 0 (:func:`wmra.solver.sns.feasible_start`,
where ``bounds="sns"`` starts; its scale interpolates from there; at s = 1 both forms
ask J u = ṙ). A step *violates* when (a) s* = 1 (to 1e-9) but the solver's level-1 scale
is < 1 − 1e-6, or (b) s* < 1 and |scale − s*| > 1e-6.

Steps not compared with ṙ, counted apart:

- ``relaxed``: the solver widened the bounds (``report.relaxation`` > 1): another
  programme;
- ``damped``: level 1's SR damping was on, so the solver scales the damped step
  du = Ĵ*(ṙ − J u₀), not ṙ; those steps are compared with the programme whose target
  is J (u₀ + du) instead (``damped_violations``, information only).

``oracle_infeasible`` counts the compared steps where 0 is outside the bounds and no
s ∈ [0, 1] has J u = s ṙ inside them (the issue's programme from 0 is infeasible; the
comparison then uses the form from u₀, where s = 0 is always feasible).
``rank_deficient`` counts compared steps where J lost rank (ṙ is then projected onto
range J, as the solver's least-norm step does).

``--workers N`` runs N processes (the runs come back in the same order, so the output
does not depend on N). ``--rows FILE`` appends each run's counts to FILE as one JSON
line as soon as it finishes; an interrupted command (Ctrl-C) keeps those lines, writes
the summary of the finished runs (``meta.interrupted``) and exits with 130.

Starts are :mod:`bench.robustness`'s (``make_start``, seed 16 by default), on its robots
(``case_robot``). The table goes to stdout, the progress bar to stderr.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import multiprocessing
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linprog
from tqdm import tqdm

from wmra.robot import Kinematics, MobileManipulator
from wmra.scenarios import build, get_scenario
from wmra.solver import core, sns
from wmra.solver.report import SolveReport
from wmra.solver.solve import (
    _apply_second_order,
    _bound_rows,
    _level_terms,
    damping_kinds,
    row_label,
    solve,
    turn_cap,
)
from wmra.solver.stack import Stack

from ._io import write_json
from .robustness import (
    ALL_ROBOTS,
    CASES,
    KINDS,
    POLICIES,
    ROBOTS,
    SETS,
    _git_state,
    _library,
    case_robot,
    make_start,
    numerics,
)

#: ``f(step, scale) -> scale``: what the comparison reads instead of the solver's scale
ScaleHook = Callable[[int, float], float]
#: the oracle reaches s = 1 within this
FULL_TOL = 1e-9
#: the solver's scale below 1 − this when s* = 1 is case (a)
SCALE_TOL = 1e-6
#: a damping factor above this counts the step as damped
DAMPING_ON = 0.0
#: singular values of J below this × σ_max (σ_max at least 1) count as zero (core.RANK_TOL)
RANK_TOL = core.RANK_TOL
#: a marginal above this (relative to 1) marks a bound row as binding
BINDING_TOL = 1e-9
#: HiGHS tolerances (tighter than its 1e-7 defaults: the comparison is to 1e-6)
HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
#: the cases issue 16's brief asks for (robot, kind)
DEFAULT_CASES = (
    ("wmra", "spherical"),
    ("wmra", "track"),
    ("tiago", "track"),
    ("pmm", "track"),
    ("wmra", "pick-place"),
)
#: violating steps kept per run, with their details
KEEP_VIOLATIONS = 5


@dataclass
class StepProblem:
    """Level 1's programme of one step, in the solver's variables u (dim).

    Attributes:
        J: Level 1's rows J B W^(−½) (m × dim) [row units per u unit].
        rdot: Level 1's desired rates ṙ (m) [row units / s].
        A: Bound rows on u (R × dim).
        lo: Lower bounds (R), may be −inf.
        hi: Upper bounds (R), may be +inf.
        labels: Row labels (R), as ``_bound_rows`` gives them under ``bounds="sns"``: (name,
            what sets its lower bound, its upper bound).
        soft: Which rows are soft (R).
        u0: Level 1's start (dim): 0, or the bounds' point nearest 0.
        zero_inside: Whether u = 0 meets the bounds.
        damped_target: The task rates of the damped step at s = 1, J (u₀ + du) (m)
            [row units / s], du = Ĵ*(ṙ − J u₀) the level's SR-damped step.
        damping: Level 1's damping factor k as the level solve computes it.
        rank: Numerical rank of J.
    """

    J: np.ndarray
    rdot: np.ndarray
    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    labels: list[tuple[str, str, str]]
    soft: np.ndarray
    u0: np.ndarray
    zero_inside: bool
    damped_target: np.ndarray
    damping: float
    rank: int


@dataclass
class OracleResult:
    """One programme's answer.

    Attributes:
        status: HiGHS' status (0: optimal, 2: infeasible, other: failure).
        s: The optimum s* (nan unless status 0).
        u: An optimal u (None unless status 0).
        binding: Indices of the bound rows with a nonzero marginal, with their side
            (+1 upper, −1 lower).
    """

    status: int
    s: float
    u: np.ndarray | None
    binding: list[tuple[int, int]] = field(default_factory=list)


@dataclass
class RunCounts:
    """One run's counts (see the module docstring for each category).

    Attributes:
        robot, kind, start_set, index, policy: The run.
        steps: Steps solved.
        compared: Steps compared with the oracle of ṙ (not relaxed, not damped).
        damped: Steps with level 1 damped (not relaxed).
        relaxed: Steps whose bounds the solver widened.
        oracle_infeasible: Compared steps where the issue's programme from 0 is infeasible.
        zero_outside: Compared steps where 0 is outside the bounds.
        rank_deficient: Compared steps where J lost rank.
        oracle_failed: Steps where HiGHS did not report an optimum (not compared).
        scaled_oracle: Compared steps with s* < 1.
        scaled_solver: Compared steps with the solver's scale < 1 − 1e-6.
        violations_full: Case (a) steps.
        violations_partial: Case (b) steps.
        damped_violations: Damped steps violating against the damped target's programme.
        worst_ds: Largest |scale − s*| over the compared steps.
        worst_ds_damped: The same over the damped steps (damped target).
        first_violation: The first violating step's details, or None.
        violations: Up to :data:`KEEP_VIOLATIONS` violating steps' details.
        damped_details: Up to :data:`KEEP_VIOLATIONS` damped violating steps' details.
        oracle_s: Seconds spent in the oracle (rebuilding the rows and HiGHS) [s].
        solve_s: Seconds spent in the solver and the integration [s].
        error: The exception text if the run raised.
    """

    robot: str
    kind: str
    start_set: str
    index: int
    policy: str
    steps: int = 0
    compared: int = 0
    damped: int = 0
    relaxed: int = 0
    oracle_infeasible: int = 0
    zero_outside: int = 0
    rank_deficient: int = 0
    oracle_failed: int = 0
    scaled_oracle: int = 0
    scaled_solver: int = 0
    violations_full: int = 0
    violations_partial: int = 0
    damped_violations: int = 0
    worst_ds: float = 0.0
    worst_ds_damped: float = 0.0
    first_violation: dict[str, Any] | None = None
    violations: list[dict[str, Any]] = field(default_factory=list)
    damped_details: list[dict[str, Any]] = field(default_factory=list)
    oracle_s: float = 0.0
    solve_s: float = 0.0
    error: str | None = None


def step_problem(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    report: SolveReport,
    dt: float,
    previous: np.ndarray,
) -> StepProblem:
    """Level 1's rows and the bounds of one step, as the solver built them.

    Args:
        robot: The robot.
        kin: The kinematics the step was solved at.
        stack: The stack (its tasks aimed at the step's waypoint).
        report: The step's report (for its joint weights and its track travel).
        dt: Control period [s].
        previous: The velocity passed to the solve as ``previous`` [rad/s, m/s, rad/s].
    """
    level = stack.active_levels[0]
    B = None if stack.basis is None else stack.basis.basis(kin, report.travel)
    _, J_full, rdot = _level_terms(level, kin)
    if np.any(report.second_order):  # the request as the step made it (Stack.second_order)
        _apply_second_order(robot, level, rdot, report.second_order, dt)
    J_q = J_full if B is None else J_full @ B
    inv_sqrt_w = 1.0 / np.sqrt(np.asarray(report.weights, dtype=float))
    J = np.ascontiguousarray(J_q * inv_sqrt_w[None, :])
    labelled = stack
    if stack.bounds != "sns":  # _bound_rows labels rows under "sns" only; same rows
        labelled = copy.copy(stack)
        labelled.bounds = "sns"
    s_cap = turn_cap(stack, robot, kin.state, dt, previous)  # on a track: its turns ahead
    A, lo, hi, labels, soft, row_from = _bound_rows(
        robot, kin, labelled, B, inv_sqrt_w, dt, previous, s_cap
    )
    first = row_from == 0  # level 1's rows (a lower level's own limits do not bind it)
    A, lo, hi, soft = np.ascontiguousarray(A[first]), lo[first], hi[first], soft[first]
    labels = [lab for lab, f in zip(labels, first, strict=True) if f]
    dim = inv_sqrt_w.size
    u0 = np.zeros(dim)
    zero_inside = bool(lo.size == 0 or core.fits(A @ u0, lo, hi))
    if not zero_inside and stack.bounds == "sns":
        sns.feasible_start(A, lo.copy(), hi.copy(), soft.astype(np.bool_), u0)
    kinds, a, b = damping_kinds(stack.active_levels[:1])
    m = J.shape[0]
    du, P, V = np.empty(dim), np.empty((dim, dim)), np.empty((m, dim))
    k, _, rank = core.level_solve(J, m, dim, kinds[0], a[0], b[0], rdot - J @ u0, du, P, V)
    # the damped step's task rates at s = 1, from the start: J (u₀ + du)
    return StepProblem(J, rdot, A, lo, hi, labels, soft, u0, zero_inside, J @ (u0 + du),
                       float(k), int(rank))  # fmt: skip


def oracle(
    J: np.ndarray,
    target: np.ndarray,
    A: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    u0: np.ndarray | None = None,
) -> OracleResult:
    """max s with J u = J u₀ + s (target − J u₀), lo ≤ A u ≤ hi, 0 ≤ s ≤ 1 (HiGHS).

    Args:
        J: Task rows (m × dim).
        target: The task rates asked for at s = 1 (m) [row units / s].
        A: Bound rows (R × dim).
        lo: Lower bounds (R), −inf for none.
        hi: Upper bounds (R), +inf for none.
        u0: The start (dim), default 0 (then J u = s target).
    """
    dim = J.shape[1]
    u0 = np.zeros(dim) if u0 is None else u0
    d = target - J @ u0
    c = np.zeros(dim + 1)
    c[-1] = -1.0
    up, down = np.flatnonzero(np.isfinite(hi)), np.flatnonzero(np.isfinite(lo))
    rows = np.concatenate([up, down])
    sides = np.concatenate([np.ones(up.size, int), -np.ones(down.size, int)])
    A_ub = np.vstack([A[up], -A[down]])
    A_ub = np.hstack([A_ub, np.zeros((A_ub.shape[0], 1))])
    b_ub = np.concatenate([hi[up], -lo[down]])
    A_eq = np.hstack([J, -d[:, None]])
    res = linprog(
        c,
        A_ub=A_ub if rows.size else None,
        b_ub=b_ub if rows.size else None,
        A_eq=A_eq,
        b_eq=J @ u0,
        bounds=[(None, None)] * dim + [(0.0, 1.0)],
        method="highs",
        options=HIGHS_OPTIONS,
    )
    if res.status != 0:
        return OracleResult(int(res.status), math.nan, None)
    marg = np.asarray(res.ineqlin.marginals) if rows.size else np.zeros(0)
    binding = [(int(rows[i]), int(sides[i])) for i in np.flatnonzero(np.abs(marg) > BINDING_TOL)]
    return OracleResult(0, float(res.x[-1]), np.asarray(res.x[:-1]), binding)


def _projected(J: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v projected onto range J (the least-norm solve's J J⁺ v)."""
    U, S, _ = np.linalg.svd(J, full_matrices=False)
    r = int(np.sum(S > RANK_TOL * max(S[0] if S.size else 0.0, 1.0)))
    return U[:, :r] @ (U[:, :r].T @ v)


def _violates(scale: float, s_opt: float) -> str | None:
    """The violation case: ``"full"`` (a), ``"partial"`` (b) or None."""
    if s_opt >= 1.0 - FULL_TOL:
        return "full" if scale < 1.0 - SCALE_TOL else None
    return "partial" if abs(scale - s_opt) > SCALE_TOL else None


def _label(prob: StepProblem, i: int, side: int) -> str:
    """Bound row i's label with its side, as the report's saturated rows name it, e.g.
    ``"elbow acceleration (upper)"``.
    """
    return row_label(prob.labels[i] if i < len(prob.labels) else (f"row {i}", "", ""), side)


def _details(
    k: int, scale: float, res: OracleResult, prob: StepProblem, report: SolveReport, kind: str
) -> dict[str, Any]:
    """A violating step's record: the scales, the binding rows and the solver's saturated set."""
    a0 = prob.A @ prob.u0
    return {
        "step": k,
        "case": kind,
        "solver_scale": scale,
        "oracle_scale": res.s,
        "binding": [_label(prob, i, sd) for i, sd in res.binding],
        "solver_saturated": list(report.levels[0].saturated),
        "zero_inside": prob.zero_inside,
        "damping": report.levels[0].damping,
        "u0_rows_at_bound": int(np.sum((a0 >= prob.hi - 1e-9) | (a0 <= prob.lo + 1e-9))),
    }


def run_case(
    robot_name: str,
    kind: str,
    start_set: str,
    index: int,
    policy: str,
    *,
    seed: int = 16,
    max_steps: int | None = None,
    scale_hook: ScaleHook | None = None,
    overrides: dict[str, Any] | None = None,
) -> RunCounts:
    """Run one (robot, kind, start set, index, policy) and compare every step's level-1
    scale with the oracle.

    Args:
        robot_name: ``pmm``, ``wmra``, ``tiago`` or ``srs7``.
        kind: ``spherical``, ``track`` or ``pick-place``.
        start_set: A :mod:`bench.robustness` start set (``nominal``, ``perturb-25``, …).
        index: The start's index in its set.
        policy: A :data:`bench.robustness.POLICIES` key (``sns``, ``seed``, ``sns-noacc``).
        seed: The starts' seed.
        max_steps: Stop after this many steps (None: the whole run).
        scale_hook: ``f(k, scale) -> scale`` applied to the solver's scale before the
            comparison (for mutation checks of the comparison; None: as reported).
        overrides: Scenario fields to override (e.g. ``{"step": 0.01}`` [m] for a
            faster path); None: the case's own.

    Returns:
        The run's :class:`RunCounts`.
    """
    out = RunCounts(robot_name, kind, start_set, index, policy)
    start = make_start(seed, robot_name, kind, start_set, index)
    if start.arm_deg is None:
        out.error = start.error
        return out
    scenario, variant = CASES[robot_name, kind]
    robot = case_robot(robot_name, kind)
    cfg = get_scenario(scenario).with_variant(
        variant, arm_deg=start.arm_deg, **POLICIES[policy], **(overrides or {})
    )
    setup = build(cfg, robot)
    stack, dt = setup.stack, cfg.dt
    state = setup.state0
    kin = robot.forward(state)
    qdot = np.zeros(robot.nv)
    last = len(setup.trajectory)
    if max_steps is not None:
        last = min(last, max_steps + 1)
    try:
        predicted = None  # where the last step put the tool (Stack(second_order=True))
        for k in range(1, last):
            t0 = time.perf_counter()
            setup.set_targets(k)
            previous = qdot
            qdot, report = solve(robot, kin, stack, dt=dt, previous=previous,
                                 predicted=predicted)  # fmt: skip
            predicted = report.predicted_ee
            t1 = time.perf_counter()
            _compare(out, k, robot, kin, stack, report, dt, previous, scale_hook)
            t2 = time.perf_counter()
            state = stack.integrate(robot, state, qdot, dt)
            kin = robot.forward(state)
            out.steps += 1
            out.solve_s += t1 - t0 + time.perf_counter() - t2
            out.oracle_s += t2 - t1
    except Exception as exc:  # a run that raises is counted up to there
        out.error = f"{type(exc).__name__}: {exc}"
    return out


def _compare(
    out: RunCounts,
    k: int,
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    report: SolveReport,
    dt: float,
    previous: np.ndarray,
    scale_hook: ScaleHook | None,
) -> None:
    """One step's comparison, added to ``out``."""
    scale = float(report.levels[0].scale)
    if scale_hook is not None:
        scale = float(scale_hook(k, scale))
    if report.relaxation > 1.0:
        out.relaxed += 1
        return
    prob = step_problem(robot, kin, stack, report, dt, previous)
    damped = report.levels[0].damping > DAMPING_ON
    if damped:
        res = oracle(prob.J, prob.damped_target, prob.A, prob.lo, prob.hi, prob.u0)
        if res.status != 0:
            out.oracle_failed += 1
            return
        out.damped += 1
        out.worst_ds_damped = max(out.worst_ds_damped, abs(scale - res.s))
        kind = _violates(scale, res.s)
        if kind is not None:
            out.damped_violations += 1
            if len(out.damped_details) < KEEP_VIOLATIONS:
                out.damped_details.append(_details(k, scale, res, prob, report, kind))
        return
    target = prob.rdot
    if prob.rank < prob.J.shape[0]:
        out.rank_deficient += 1
        target = prob.J @ prob.u0 + _projected(prob.J, prob.rdot - prob.J @ prob.u0)
    res = oracle(prob.J, target, prob.A, prob.lo, prob.hi, prob.u0)
    if res.status != 0:
        out.oracle_failed += 1
        return
    out.compared += 1
    if not prob.zero_inside:
        out.zero_outside += 1
        from_zero = oracle(prob.J, target, prob.A, prob.lo, prob.hi)
        out.oracle_infeasible += from_zero.status == 2
    out.scaled_oracle += res.s < 1.0 - FULL_TOL
    out.scaled_solver += scale < 1.0 - SCALE_TOL
    out.worst_ds = max(out.worst_ds, abs(scale - res.s))
    kind = _violates(scale, res.s)
    if kind is None:
        return
    if kind == "full":
        out.violations_full += 1
    else:
        out.violations_partial += 1
    if len(out.violations) < KEEP_VIOLATIONS:
        out.violations.append(_details(k, scale, res, prob, report, kind))
    if out.first_violation is None:
        out.first_violation = out.violations[0]


# ------------------------------------------------------------------------------------ table

SUMMED = ("steps", "compared", "damped", "relaxed", "oracle_infeasible", "zero_outside",
          "rank_deficient", "oracle_failed", "scaled_oracle", "scaled_solver",
          "violations_full", "violations_partial", "damped_violations")  # fmt: skip


def summarize(rows: list[RunCounts]) -> list[dict[str, Any]]:
    """One row per robot × kind × policy: the counts summed, the worst |Δs|, the runs
    with a violation and the first violating step of the first such run.
    """
    groups: dict[tuple[str, str, str], list[RunCounts]] = {}
    for r in rows:
        groups.setdefault((r.robot, r.kind, r.policy), []).append(r)
    out = []
    for (rb, kd, pol), rs in groups.items():
        s: dict[str, Any] = {"robot": rb, "kind": kd, "policy": pol, "runs": len(rs)}
        for key in SUMMED:
            s[key] = sum(getattr(r, key) for r in rs)
        s["errors"] = sum(r.error is not None for r in rs)
        s["worst_ds"] = max(r.worst_ds for r in rs)
        s["worst_ds_damped"] = max(r.worst_ds_damped for r in rs)
        s["runs_violating"] = sum(r.violations_full + r.violations_partial > 0 for r in rs)
        first = next((r for r in rs if r.first_violation is not None), None)
        s["first_violation"] = (
            None
            if first is None
            else {"start_set": first.start_set, "index": first.index, **first.first_violation}
        )
        steps = max(s["steps"], 1)
        s["oracle_ms_per_step"] = 1e3 * sum(r.oracle_s for r in rs) / steps
        s["solve_ms_per_step"] = 1e3 * sum(r.solve_s for r in rs) / steps
        out.append(s)
    order = {p: i for i, p in enumerate(POLICIES)}
    out.sort(key=lambda s: (ALL_ROBOTS.index(s["robot"]), KINDS.index(s["kind"]),
                            order[s["policy"]]))  # fmt: skip
    return out


def table(summary: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table."""
    head = ("| robot | kind | policy | runs | steps | compared | damped | relaxed | 0 outside "
            "| infeasible | s*<1 | (a) full | (b) partial | runs viol. | worst \\|Δs\\| "
            "| damped viol. | oracle ms/step | first violation |\n"
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
            "---:|---|\n")  # fmt: skip
    lines = []
    for s in summary:
        fv = s["first_violation"]
        first = (
            "–"
            if fv is None
            else f"{fv['start_set']}#{fv['index']} step {fv['step']}: "
            f"{fv['solver_scale']:.6g} vs {fv['oracle_scale']:.6g}"
        )
        lines.append(
            f"| {s['robot']} | {s['kind']} | {s['policy']} | {s['runs']} | {s['steps']} "
            f"| {s['compared']} | {s['damped']} | {s['relaxed']} | {s['zero_outside']} "
            f"| {s['oracle_infeasible']} | {s['scaled_oracle']} | {s['violations_full']} "
            f"| {s['violations_partial']} | {s['runs_violating']} | {s['worst_ds']:.2g} "
            f"| {s['damped_violations']} | {s['oracle_ms_per_step']:.2f} | {first} |"
        )
    return head + "\n".join(lines) + "\n"


def _csv(text: str, valid: tuple[str, ...] | list[str], what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in valid]
    if bad:
        raise SystemExit(f"unknown {what} {bad}; valid: {', '.join(valid)}")
    return items


def _steps_of(robot_name: str, kind: str) -> int:
    """Steps of a case's run (its trajectory's length − 1)."""
    scenario, variant = CASES[robot_name, kind]
    cfg = get_scenario(scenario).with_variant(variant)
    return len(build(cfg, case_robot(robot_name, kind)).trajectory) - 1


def full_set_estimate(ms_per_step: float, n: int = 50) -> dict[str, Any]:
    """Runs, steps and the single-core time [s] of the whole robustness set (every case of
    its default robots, the four start sets with ``n`` starts each but one nominal, every
    policy) at ``ms_per_step`` [ms] per step (solve + oracle).
    """
    runs_per_case = (1 + 3 * n) * len(POLICIES)
    cases = [(rb, kd) for rb, kd in CASES if rb in ROBOTS]  # its default set
    steps = sum(_steps_of(rb, kd) * runs_per_case for rb, kd in cases)
    return {"runs": runs_per_case * len(cases), "steps": steps,
            "seconds": steps * ms_per_step / 1e3}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the oracle comparison; the table on stdout (stderr with ``--json -``)."""
    parser = argparse.ArgumentParser(
        prog="python -m bench.step_oracle", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--n", type=int, default=5, help="starts per non-nominal set (default 5)")
    parser.add_argument("--seed", type=int, default=16, help="seed of the starts (default 16)")
    parser.add_argument("--sets", default="nominal,perturb-25")
    parser.add_argument("--robots", default=None, help="default: the brief's five cases")
    parser.add_argument("--kinds", default=None, help="default: the brief's five cases")
    parser.add_argument("--policies", default="sns,seed")
    parser.add_argument("--max-steps", type=int, default=None, help="steps per run at most")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument(
        "--rows",
        metavar="FILE",
        help="append each run's counts to FILE as a JSON line as it finishes (kept if "
        "the command is interrupted)",
    )
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    sets = _csv(args.sets, SETS, "start sets")
    policies = _csv(args.policies, list(POLICIES), "policies")
    if args.robots is None and args.kinds is None:
        cases = list(DEFAULT_CASES)
    else:
        robots = _csv(args.robots or ",".join(ROBOTS), ALL_ROBOTS, "robots")
        kinds = _csv(args.kinds or ",".join(KINDS), KINDS, "kinds")
        cases = [(rb, kd) for rb in robots for kd in kinds if (rb, kd) in CASES]
    if args.n < 1:
        raise SystemExit("--n must be ≥ 1")
    if args.workers < 1:
        raise SystemExit("--workers must be ≥ 1")
    jobs = [
        (rb, kd, st, i, pol)
        for rb, kd in cases
        for st in sets
        for i in range(1 if st == "nominal" else args.n)
        for pol in policies
    ]
    git_start = _git_state()
    t0 = time.perf_counter()
    rows, interrupted = _run_jobs(jobs, args)
    wall = time.perf_counter() - t0
    summary = summarize(rows)
    steps = sum(r.steps for r in rows)
    ms = 1e3 * sum(r.oracle_s + r.solve_s for r in rows) / max(steps, 1)
    estimate = full_set_estimate(ms)
    out = sys.stderr if args.json == "-" else sys.stdout
    out.write(table(summary))
    out.write(
        f"\n{len(rows)} runs, {steps} steps in {wall:.1f} s "
        f"({1e3 * sum(r.oracle_s for r in rows) / max(steps, 1):.2f} ms/step in the oracle, "
        f"{1e3 * sum(r.solve_s for r in rows) / max(steps, 1):.2f} ms/step in the solver)\n"
        f"the full robustness set (n = 50, every case and policy): {estimate['runs']} runs, "
        f"{estimate['steps']} steps, ≈ {estimate['seconds'] / 3600:.1f} h on one core\n"
    )
    for r in rows:
        if r.error:
            out.write(f"error: {r.robot}/{r.kind} {r.start_set}#{r.index} {r.policy}: {r.error}\n")
    doc = {
        "meta": {
            "command": "python -m bench.step_oracle "
            + " ".join(sys.argv[1:] if argv is None else argv),
            "seed": args.seed,
            "n": args.n,
            "sets": sets,
            "policies": policies,
            "cases": [f"{rb}/{kd}" for rb, kd in cases],
            "wall_s": wall,
            "workers": args.workers,
            "interrupted": interrupted,
            "full_set_estimate": estimate,
            "machine": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            **numerics(),
            "git": git_start,
            # the tree changed while the runs ran: the rows may mix library versions
            "git_changed_during_run": _library(_git_state()) != _library(git_start),
        },
        "summary": summary,
        "runs": [asdict(r) for r in rows],
    }
    write_json(args.json, doc)
    if interrupted:
        out.write(f"interrupted: {len(rows)} of {len(jobs)} runs compared\n")
        return 130
    return 0


def _job(job: tuple[str, str, str, int, str, int, int | None]) -> RunCounts:
    """One run of :func:`main`'s jobs (a module-level function, for the pool)."""
    rb, kd, st, i, pol, seed, max_steps = job
    return run_case(rb, kd, st, i, pol, seed=seed, max_steps=max_steps)


def _run_jobs(
    jobs: list[tuple[str, str, str, int, str]], args: argparse.Namespace
) -> tuple[list[RunCounts], bool]:
    """Run the jobs (in ``args.workers`` processes), each run's counts appended to
    ``args.rows`` as it finishes; returns them in the jobs' order, and whether a
    KeyboardInterrupt cut the work short (then only the finished runs).
    """
    order = {job: k for k, job in enumerate(jobs)}
    full = [(*job, args.seed, args.max_steps) for job in jobs]
    rows: list[RunCounts] = []
    bar = tqdm(total=len(jobs), desc="step oracle", unit="run", file=sys.stderr)
    sink = open(args.rows, "a", encoding="utf-8") if args.rows else None
    interrupted = False

    def done(row: RunCounts) -> None:
        rows.append(row)
        if sink is not None:
            sink.write(json.dumps(asdict(row), sort_keys=True) + "\n")
            sink.flush()
        bar.set_postfix_str(f"{row.robot}/{row.kind} {row.start_set}#{row.index} {row.policy}")
        bar.update()

    try:
        if args.workers > 1:
            ctx = multiprocessing.get_context("spawn" if sys.platform == "darwin" else "fork")
            with ctx.Pool(args.workers) as pool:
                for row in pool.imap_unordered(_job, full, chunksize=1):
                    done(row)
        else:
            for job in full:
                done(_job(job))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        if sink is not None:
            sink.close()
    rows.sort(key=lambda r: order[r.robot, r.kind, r.start_set, r.index, r.policy])
    return rows, interrupted


if __name__ == "__main__":
    sys.exit(main())
