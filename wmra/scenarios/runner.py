"""The one resolved-rate loop that runs every scenario."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from .. import __version__
from ..base import arc_increment
from ..errors import InvalidValueError, choices
from ..robot import Kinematics, MobileManipulator, State, manipulability
from ..solver._kernels import HAVE_NUMBA
from ..solver.fast import FastSolver, UnsupportedStackError
from ..solver.report import SolveReport
from ..solver.solve import solve, stack_jacobian
from .build import Setup, build
from .config import Scenario
from .library import get_scenario
from .log import LogWriter, RunLog
from .metrics import compute_metrics

__all__ = ["SOLVERS", "RunResult", "fast_solver", "log_fields", "log_row", "run", "run_meta"]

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


def log_fields(robot: MobileManipulator, levels: int) -> dict[str, tuple[int, ...]]:
    """Fields of a run log and the shape of one row (SPEC section 8's logged quantities).

    Row k is waypoint k: the state reached after step k, its desired values, and the
    velocity and solver report of the step that reached it (row 0: the start, zeros).
    """
    n = robot.n
    return {
        "t": (),  # [s]
        "progress": (),  # end-effector path parameter [m]
        "ee_pos_des": (3,),  # [m]
        "ee_rot_des": (3, 3),
        "ee_pos": (3,),  # [m]
        "ee_rot": (3, 3),
        "platform_des": (3,),  # x, y [m], phi [rad]
        "platform": (3,),
        "spherical_des": (3,),  # D [m], alpha, beta [rad] (D capped)
        "spherical": (3,),
        "track_s": (),  # platform arc length along its path / track [m]
        "arm": (n,),  # [rad]
        "qdot": (n + 2,),  # [rad/s.., m/s, rad/s]
        "wheel_speed": (2,),  # left, right [rad/s]
        "manip_arm": (),
        "manip_ee": (),
        "manip_stack": (),
        "level_met": (levels,),
        "level_residual": (levels,),
        "level_damping": (levels,),
        "singular": (),
        "scale": (),
        "limit_margin": (),  # smallest distance to a joint limit [rad]
    }


def _spherical_now(ee: np.ndarray, pose: np.ndarray, height: float, planar: bool) -> np.ndarray:
    """One row of :func:`spherical_targets` (no cap), in scalars: D, α, β [m, rad, rad]."""
    dx, dy, dz = ee[0] - pose[0], ee[1] - pose[1], ee[2] - height
    rho = math.hypot(dx, dy)
    D = rho if planar else math.sqrt(dx * dx + dy * dy + dz * dz)
    alpha = (math.atan2(dy, dx) - pose[2] + math.pi) % (2 * math.pi) - math.pi
    beta = 0.0 if planar else math.atan2(dz, rho)
    return np.array([D, alpha, beta])


def log_row(
    setup: Setup,
    k: int,
    state: State,
    kin: Kinematics,
    qdot: np.ndarray,
    report: SolveReport | None,
    *,
    values: tuple[np.ndarray, np.ndarray, np.ndarray, float, float] | None = None,
) -> dict[str, Any]:
    """One log row: waypoint k, the state reached, the velocity and report that led there.

    ``values`` = (met, residual, damping, singular, scale) stands in for the report (the
    fast path's :meth:`~wmra.solver.fast.FastSolver.log_values`).
    """
    T = kin.T_world_ee
    B = None if setup.constraint is None else setup.constraint.basis(kin)
    J_ee = kin.J_world_ee[setup.ee_task._index]
    levels = len(setup.stack.active_levels)
    if values is None and report is None:
        values = (np.ones(levels), np.zeros(levels), np.zeros(levels), 0.0, 1.0)
    elif values is None:
        values = (
            np.array([lv.met for lv in report.levels], dtype=float),
            np.array([lv.residual for lv in report.levels]),
            np.array([lv.damping for lv in report.levels]),
            float(report.singular),
            report.scale,
        )
    return _row(
        setup, k, state, T.translation, T.rotation, float(kin.T_world_platform.translation[2]),
        J_ee, J_ee if B is None else J_ee @ B, stack_jacobian(setup.stack, kin, B), qdot,
        values,
    )  # fmt: skip


def _row(
    setup: Setup,
    k: int,
    state: State,
    ee_pos: np.ndarray,
    ee_rot: np.ndarray,
    platform_z: float,
    J_ee: np.ndarray,
    J_ee_solver: np.ndarray,
    J_stack: np.ndarray,
    qdot: np.ndarray,
    values: tuple[np.ndarray, np.ndarray, np.ndarray, float, float],
) -> dict[str, Any]:
    """The log row's fields from the kinematics of ``state``, however they were computed.

    ``J_ee``: the end-effector task's rows of J_world_ee; ``J_ee_solver``: the same in the
    solver's space (× B on a track); ``J_stack``: the active levels stacked, likewise.
    """
    robot, traj, sc = setup.robot, setup.trajectory, setup.scenario
    n = robot.n
    pose = np.array([state.x, state.y, state.phi])
    s_actual = setup.track.arclength_of(state.x, state.y)
    if setup.constraint is not None and setup.progress_task is None:
        # free translation: the desired platform pose is the track at the platform's own s
        platform_des = setup.track.pose(s_actual)
    else:
        platform_des = traj.platform_pose[k]
    met, residual, damping, singular, scale = values
    return {
        "t": k * sc.dt,
        "progress": traj.progress[k],
        "ee_pos_des": traj.ee_position[k],
        "ee_rot_des": traj.ee_rotation[k],
        "ee_pos": ee_pos,
        "ee_rot": ee_rot,
        "platform_des": platform_des,
        "platform": pose,
        "spherical_des": setup.spherical_targets[k],
        "spherical": _spherical_now(ee_pos, pose, platform_z, sc.planar),
        "track_s": s_actual,
        "arm": state.arm,
        "qdot": qdot,
        "wheel_speed": np.array(robot.drive.wheel_rates(qdot[n], qdot[n + 1])),
        "manip_arm": manipulability(J_ee[:, :n]),
        "manip_ee": manipulability(J_ee_solver),
        "manip_stack": manipulability(J_stack),
        "level_met": met,
        "level_residual": residual,
        "level_damping": damping,
        "singular": singular,
        "scale": scale,
        "limit_margin": float(np.min(robot.limit_margin(state))),
    }


def run_meta(setup: Setup) -> dict[str, Any]:
    """The metadata stored with a run's log."""
    sc, robot = setup.scenario, setup.robot
    return {
        "scenario": sc.name,
        "variant": sc.variant,
        "robot": sc.robot,
        "n": robot.n,
        "dt": sc.dt,
        "steps": setup.trajectory.steps,
        "levels": [lv.name for lv in setup.stack.active_levels],
        "lower": robot.lower.tolist(),
        "upper": robot.upper.tolist(),
        "ee_rows": list(sc.ee_rows),
        "control": sc.control,
        "config": sc.describe(),
        "wmra_version": __version__,
        "pinocchio_version": pin.__version__,
    }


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


def _precomputed_targets(setup: Setup) -> tuple[np.ndarray, np.ndarray | None]:
    """Every waypoint's end-effector target (N, 4, 4) and capped spherical rows."""
    traj = setup.trajectory
    N = len(traj)
    ee = np.zeros((N, 4, 4))
    ee[:, :3, :3] = traj.ee_rotation
    ee[:, :3, 3] = traj.ee_position
    ee[:, 3, 3] = 1.0
    task = setup.spherical_task
    if task is None:
        return ee, None
    idx = [("D", "alpha", "beta").index(c) for c in task.components]
    rows = np.array(setup.spherical_targets[:, idx], dtype=float)
    if "D" in task.components and task.d_max is not None:  # as SphericalTask.set_target
        i = task.components.index("D")
        a = task.components.index("alpha") if "alpha" in task.components else None
        if callable(task.d_max):
            caps = np.array([float(task.d_max(r[a] if a is not None else 0.0)) for r in rows])
        else:
            caps = np.full(N, float(task.d_max))
        rows[:, i] = np.minimum(rows[:, i], caps)
    return ee, rows


def _fast_row(
    setup: Setup,
    fast: FastSolver,
    k: int,
    state: State,
    qdot: np.ndarray,
    values: tuple[np.ndarray, np.ndarray, np.ndarray, float, float],
) -> dict[str, Any]:
    """:func:`log_row` from the fast path's kinematics of ``state`` (its last step)."""
    T, P = fast.T_world_ee, fast.T_world_platform
    J_ee = fast.J_world_ee()[setup.ee_task._index]
    return _row(
        setup, k, state, T[:3, 3], T[:3, :3], float(P[2, 3]), J_ee, J_ee, fast.J_stack(),
        qdot, values,
    )  # fmt: skip


def _run_fast(
    setup: Setup,
    fast: FastSolver,
    writer: LogWriter,
    label: str,
    progress: bool,
    start: float,
) -> RunResult:
    """The run loop on the fast path (spherical control without a track basis).

    Targets come precomputed, and the platform moves by the exact arc
    (:func:`wmra.base.arc_increment`, as :meth:`MobileManipulator.integrate`). Row k is
    logged after step k + 1's solve, whose Pinocchio pass is at the state of row k, so
    the kinematics are computed once per step. An interrupted run therefore loses the
    last row as well.
    """
    robot, traj, sc = setup.robot, setup.trajectory, setup.scenario
    n, dt = robot.n, sc.dt
    ee_targets, sph_targets = _precomputed_targets(setup)
    state = setup.state0
    pending: tuple | None = None
    try:
        with tqdm(
            total=traj.steps, desc=label, unit="step", disable=not progress, leave=False
        ) as bar:
            for k in range(1, len(traj)):
                qdot = fast.step(
                    state,
                    dt,
                    ee_target=ee_targets[k],
                    spherical_target=None if sph_targets is None else sph_targets[k],
                )
                if pending is not None:  # the kinematics just computed are those of row k-1
                    writer.append(_fast_row(setup, fast, *pending))
                values = fast.log_values()
                x, y, phi = state.base
                dx, dy, dphi = arc_increment(qdot[n] * dt, qdot[n + 1] * dt, phi)
                state = State(state.arm + qdot[:n] * dt, (x + dx, y + dy, phi + dphi))
                pending = (k, state, qdot, values)
                bar.update()
            if pending is not None:  # the last row's kinematics
                last_sph = None if sph_targets is None else sph_targets[-1]
                fast.step(state, dt, ee_target=ee_targets[-1], spherical_target=last_sph)
                writer.append(_fast_row(setup, fast, *pending))
    except BaseException as exc:
        wall = time.perf_counter() - start
        writer.close(False, error=f"{type(exc).__name__}: {exc}", wall_time_s=wall)
        logger.error("%s interrupted at row %d: %s", label, writer.rows, exc)
        raise
    setup.set_targets(len(traj) - 1)  # leave the tasks at the last waypoint, as run() does
    wall = time.perf_counter() - start
    log = writer.close(True, wall_time_s=wall)
    metrics = compute_metrics(log)
    logger.info("%s done in %.2f s", label, wall)
    return RunResult(setup=setup, log=log, metrics=metrics)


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
    fast = fast_solver(setup, solver)
    meta = run_meta(setup)
    meta["solver"] = "fast" if fast is not None else "reference"
    fields = log_fields(robot, len(setup.stack.active_levels))
    writer = LogWriter(log_path, fields, len(traj), meta, checkpoint_every)
    label = sc.name + (f"/{sc.variant}" if sc.variant else "")
    logger.info("running %s: %d steps of %.4g s", label, traj.steps, sc.dt)
    state = setup.state0
    kin = robot.forward(state)
    writer.append(log_row(setup, 0, state, kin, np.zeros(robot.nv), None))
    start = time.perf_counter()
    if fast is not None:
        return _run_fast(setup, fast, writer, label, progress, start)
    try:
        with tqdm(
            total=traj.steps, desc=label, unit="step", disable=not progress, leave=False
        ) as bar:
            for k in range(1, len(traj)):
                setup.set_targets(k)
                values = None
                if fast is not None:
                    qdot, report = fast.step(state, sc.dt), None
                    values = fast.log_values()
                else:
                    qdot, report = solve(robot, kin, setup.stack, dt=sc.dt)
                state = setup.stack.integrate(robot, state, qdot, sc.dt)
                kin = robot.forward(state)
                writer.append(log_row(setup, k, state, kin, qdot, report, values=values))
                bar.update()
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
