"""The one resolved-rate loop that runs every scenario."""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..errors import InvalidValueError, choices
from ..robot import MobileManipulator
from ..solver._kernels import HAVE_NUMBA
from ..solver.fast import FastSolver, UnsupportedStackError
from .build import Setup, build
from .compiled_stepper import CompiledStepper
from .config import Scenario
from .general_stepper import GeneralStepper
from .library import get_scenario
from .log import LogWriter, RunLog
from .metrics import compute_metrics
from .rows import log_fields, log_row, run_meta
from .stepper import Stepper

__all__ = [
    "ROLLOUT_CHUNK",
    "SOLVERS",
    "RunResult",
    "fast_solver",
    "log_fields",
    "log_row",
    "run",
    "run_meta",
    "stepper_for",
]

logger = logging.getLogger(__name__)


@dataclass
class RunResult:
    """What :func:`run` returns.

    Attributes:
        setup: The built scenario (robot, trajectories, stack).
        log: The logged rows.
        metrics: The metrics document (:func:`wmra.scenarios.compute_metrics`).
    """

    setup: Setup
    log: RunLog
    metrics: dict[str, Any]


#: Values of :func:`run`'s ``solver``.
SOLVERS = ("auto", "fast", "reference")


def fast_solver(setup: Setup, solver: str = "auto") -> FastSolver | None:
    """The fast path for a built scenario's stack, or None for the general ``solve``.

    Args:
        setup: The built scenario.
        solver: As for :func:`run` (``"auto"``, ``"fast"``, ``"reference"``).

    Raises:
        UnsupportedStackError: ``solver="fast"`` and the fast path does not cover the stack.
    """
    if solver == "reference":
        return None
    try:
        fast = FastSolver(setup.robot, setup.stack)
    except UnsupportedStackError as exc:
        if solver == "fast":
            raise
        logger.debug("general solve: %s", exc)
        return None
    if solver == "auto" and not HAVE_NUMBA:
        logger.debug("general solve: numba is not installed (the 'fast' extra)")
        return None
    return fast


#: Steps per call of the run loop into its stepper: between calls the run shows progress,
#: checkpoints its log and can be interrupted.
ROLLOUT_CHUNK = 100


def stepper_for(setup: Setup, solver: str = "auto") -> Stepper:
    """The stepper of a built scenario: the compiled one when the fast path covers the
    stack (and ``solver`` allows it), else the general one.
    """
    fast = fast_solver(setup, solver)
    return GeneralStepper(setup) if fast is None else CompiledStepper(setup, fast)


def run(
    scenario: str | Scenario,
    variant: str | None = None,
    *,
    robot: MobileManipulator | None = None,
    log_path: str | Path | None = None,
    progress: bool = False,
    checkpoint_every: int = 250,
    solver: str = "auto",
    **overrides: Any,
) -> RunResult:
    """Run a scenario: waypoint-error resolved-rate control over its sampled trajectories.

    Each step aims every task at the next waypoint (ṙ = gain · (x_{k+1} − x_k), Eq. 9.4),
    solves the stack once and integrates the velocity over one period.

    Args:
        scenario: A name (:func:`wmra.scenarios.scenario_names`) or a :class:`Scenario`.
        variant: Variant name (default: the scenario's default variant).
        robot: A robot to reuse (the scenario's robot with its limits).
        log_path: Write the log there (``.npz`` or ``.csv``), kept loadable throughout.
        progress: Show a tqdm progress bar.
        checkpoint_every: Rows between ``.npz`` checkpoints.
        solver: ``"auto"`` (the fast path, :class:`wmra.solver.fast.FastSolver`, when it
            covers the stack and numba is installed; else the general ``solve``),
            ``"fast"`` (required) or ``"reference"`` (always the general ``solve``).
        **overrides: Scenario fields to override (e.g. ``step=0.01``).

    Returns:
        A :class:`RunResult` with the log and the metrics.
    """
    base = get_scenario(scenario) if isinstance(scenario, str) else scenario
    sc = base.with_variant(variant, **overrides)
    if solver not in SOLVERS:
        raise InvalidValueError(f"unknown solver {solver!r}; valid choices: {choices(SOLVERS)}")
    setup = build(sc, robot)
    robot = setup.robot
    traj = setup.trajectory
    stepper = stepper_for(setup, solver)
    meta = run_meta(setup)
    meta["solver"] = stepper.kind
    fields = log_fields(robot, len(setup.stack.active_levels))
    writer = LogWriter(log_path, fields, len(traj), meta, checkpoint_every)
    label = sc.name + (f"/{sc.variant}" if sc.variant else "")
    logger.info("running %s: %d steps of %.4g s", label, traj.steps, sc.dt)
    state = setup.state0
    writer.append(log_row(setup, 0, state, robot.forward(state), np.zeros(robot.nv), None))
    # load the kernels now, or compile them on their first use ever, saying so on stderr
    # when progress is shown: the bar then counts only steps, and wall_time_s only them
    stepper.prepare((lambda m: tqdm.write(f"{label}: {m}", file=sys.stderr)) if progress else None)
    start = time.perf_counter()
    N = len(traj)
    try:
        with tqdm(
            total=traj.steps, desc=label, unit="step", disable=not progress, leave=False
        ) as bar:
            for k0 in range(1, N, ROLLOUT_CHUNK):
                k1 = min(k0 + ROLLOUT_CHUNK, N)
                stepper.advance(k0, k1, writer)
                bar.update(k1 - k0)
        stepper.finish(label)
    except BaseException as exc:
        wall = time.perf_counter() - start
        writer.close(False, error=f"{type(exc).__name__}: {exc}", wall_time_s=wall)
        logger.error("%s interrupted at row %d: %s", label, writer.rows, exc)
        raise
    wall = time.perf_counter() - start
    log = writer.close(True, wall_time_s=wall)
    metrics = compute_metrics(log)
    logger.info("%s done in %.2f s", label, wall)
    return RunResult(setup=setup, log=log, metrics=metrics)
