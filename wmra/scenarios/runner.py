"""The one resolved-rate loop that runs every scenario."""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from .. import __version__
from ..errors import InvalidValueError, choices
from ..robot import Kinematics, MobileManipulator, State, manipulability
from ..solver._kernels import HAVE_NUMBA
from ..solver.fast import FastSolver, UnsupportedStackError, task_target
from ..solver.report import SolveReport
from ..solver.solve import solve, stack_jacobian
from ..trajectories.dual import spherical_targets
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
    """One log row from the kinematics of ``state``: :func:`_rows` on a block of one.

    ``J_ee``: the end-effector task's rows of J_world_ee; ``J_ee_solver``: the same in the
    solver's space (× B on a track); ``J_stack``: the active levels stacked, likewise.
    """
    n = setup.robot.n
    met, residual, damping, singular, scale = values
    manips = [manipulability(J_ee[:, :n]), manipulability(J_ee_solver), manipulability(J_stack)]
    block = _rows(
        setup, k, state.arm[None], state.base[None], np.asarray(qdot, float)[None],
        np.asarray(ee_pos, float)[None], np.asarray(ee_rot, float)[None],
        np.array([platform_z]), np.array([manips]),
        (np.asarray(met, float)[None], np.asarray(residual, float)[None],
         np.asarray(damping, float)[None], np.array([singular]), np.array([scale])),
    )  # fmt: skip
    return {key: value[0] for key, value in block.items()}


def _rows(
    setup: Setup,
    k0: int,
    arm: np.ndarray,
    base: np.ndarray,
    qdot: np.ndarray,
    ee_pos: np.ndarray,
    ee_rot: np.ndarray,
    platform_z: np.ndarray,
    manips: np.ndarray,
    values: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> dict[str, np.ndarray]:
    """Log rows k0 … k0 + m − 1 (every field (m, *shape)) from their states and kinematics.

    Args:
        setup: The built scenario.
        k0: Waypoint of the first row.
        arm: (m, n) arm positions [rad].
        base: (m, 3) platform poses [m, m, rad].
        qdot: (m, n + 2) the velocities that led there.
        ee_pos: (m, 3) E's position [m].
        ee_rot: (m, 3, 3) E's rotation.
        platform_z: (m,) P's height [m].
        manips: (m, 3) manipulabilities of the arm, of the end-effector task in the
            solver's space, and of the stack.
        values: (m, K) met, residual, damping per level; (m,) singular, scale.
    """
    robot, traj, sc = setup.robot, setup.trajectory, setup.scenario
    n, m = robot.n, len(arm)
    ks = np.arange(k0, k0 + m)
    s_actual = setup.track.arclength_of_many(base[:, 0], base[:, 1])
    if setup.constraint is not None and setup.progress_task is None:
        # free translation: the desired platform pose is the track at the platform's own s
        platform_des = setup.track.poses(s_actual)
    else:
        platform_des = traj.platform_pose[ks]
    met, residual, damping, singular, scale = values
    left, right = robot.drive.wheel_rates(qdot[:, n], qdot[:, n + 1])
    return {
        "t": ks * sc.dt,
        "progress": traj.progress[ks],
        "ee_pos_des": traj.ee_position[ks],
        "ee_rot_des": traj.ee_rotation[ks],
        "ee_pos": ee_pos,
        "ee_rot": ee_rot,
        "platform_des": platform_des,
        "platform": base,
        "spherical_des": setup.spherical_targets[ks],
        "spherical": spherical_targets(ee_pos, base, platform_z, planar=sc.planar),
        "track_s": s_actual,
        "arm": arm,
        "qdot": qdot,
        "wheel_speed": np.column_stack([left, right]),
        "manip_arm": manips[:, 0],
        "manip_ee": manips[:, 1],
        "manip_stack": manips[:, 2],
        "level_met": met,
        "level_residual": residual,
        "level_damping": damping,
        "singular": singular,
        "scale": scale,
        "limit_margin": np.min(np.minimum(arm - robot.lower, robot.upper - arm), axis=1),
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


def _precomputed_targets(setup: Setup, fast: FastSolver) -> np.ndarray:
    """Every waypoint's targets for every task of the fast path, packed (N, width):
    what :meth:`Setup.set_targets` would give each task, as :func:`task_target` lays it out.
    """
    traj = setup.trajectory
    N = len(traj)
    values = []
    for task in fast.tasks:
        if task is setup.ee_task or task is setup.orientation_task:
            ee = np.zeros((N, 4, 4))
            ee[:, :3, :3] = traj.ee_rotation
            ee[:, :3, 3] = traj.ee_position
            ee[:, 3, 3] = 1.0
            values.append(ee.reshape(N, 16))
        elif task is setup.spherical_task:  # the rows' targets, then planar and eps
            fixed = task_target(task)[task.dim :]
            values.append(np.column_stack([_capped_spherical(setup), np.tile(fixed, (N, 1))]))
        elif task is setup.platform_task:
            fixed = task_target(task)[3:]  # heading radius, lookahead
            values.append(np.column_stack([traj.platform_pose, np.tile(fixed, (N, 1))]))
        elif task is setup.progress_task:
            values.append(np.asarray(traj.track_s, dtype=float).reshape(N, 1))
        else:  # a task the setup does not aim at its waypoints
            raise InvalidValueError(f"task {task.name!r} has no waypoints in this scenario")
    return fast.pack_targets(values)


def _capped_spherical(setup: Setup) -> np.ndarray:
    """The spherical task's rows at every waypoint, D capped as ``SphericalTask.set_target``
    caps it.
    """
    task = setup.spherical_task
    N = len(setup.trajectory)
    idx = [("D", "alpha", "beta").index(c) for c in task.components]
    rows = np.array(setup.spherical_targets[:, idx], dtype=float)
    if "D" in task.components and task.d_max is not None:
        i = task.components.index("D")
        a = task.components.index("alpha") if "alpha" in task.components else None
        if callable(task.d_max):
            caps = np.array([float(task.d_max(r[a] if a is not None else 0.0)) for r in rows])
        else:
            caps = np.full(N, float(task.d_max))
        rows[:, i] = np.minimum(rows[:, i], caps)
    return rows


#: Steps per call into the compiled run loop: between calls the run shows progress,
#: checkpoints its log and can be interrupted.
ROLLOUT_CHUNK = 100


def _run_fast(
    setup: Setup,
    fast: FastSolver,
    writer: LogWriter,
    label: str,
    progress: bool,
    start: float,
) -> RunResult:
    """The run loop on the fast path.

    :meth:`FastSolver.rollout` runs ``ROLLOUT_CHUNK`` steps at a time in the compiled
    kernel: targets precomputed for every waypoint, the platform moved by the exact arc
    (or along its track, as ``TrackConstraint.integrate``), one kinematics pass per step
    (row k's kinematics come from step k + 1's pass). The rows of each chunk are then
    logged in bulk by :func:`_rows`. An interrupted run keeps every complete row.
    """
    _robot, traj, sc = setup.robot, setup.trajectory, setup.scenario
    N = len(traj)
    targets = _precomputed_targets(setup, fast)
    arm, base = setup.state0.arm.copy(), fast.track_base(setup.state0)
    L = fast.rollout_layout()
    rows = np.zeros((N, L["manip_stack"].stop))
    log_rows = setup.ee_task._index
    done = 1  # rows logged (row 0 by run())

    def flush(upto: int) -> None:
        nonlocal done
        if upto <= done:
            return
        R = rows[done:upto]
        c = {name: R[:, cols] for name, cols in L.items()}
        manips = np.column_stack([c["manip_arm"], c["manip_ee"], c["manip_stack"]])
        values = (c["level_met"], c["level_residual"], c["level_damping"], c["singular"][:, 0],
                  c["scale"][:, 0])  # fmt: skip
        writer.extend(
            _rows(
                setup, done, c["arm"], c["base"], c["qdot"], c["ee_pos"],
                c["ee_rot"].reshape(-1, 3, 3), c["platform_z"][:, 0], manips, values,
            )
        )  # fmt: skip
        done = upto

    try:
        with tqdm(
            total=traj.steps, desc=label, unit="step", disable=not progress, leave=False
        ) as bar:
            for k0 in range(1, N + 1, ROLLOUT_CHUNK):
                k1 = min(k0 + ROLLOUT_CHUNK, N + 1)
                reached = fast.rollout(k0, k1, arm, base, targets, sc.dt, log_rows, rows)
                if reached < k1:  # step `reached` gave a non-finite velocity
                    flush(reached)
                    raise InvalidValueError(
                        f"non-finite velocity at step {reached} (waypoint {reached}): a "
                        "non-finite target or an unreachable state"
                    )
                flush(min(k1 - 1, N))  # row k1 - 1 waits for step k1's kinematics
                bar.update(min(k1, N) - k0)
    except BaseException as exc:
        wall = time.perf_counter() - start
        writer.close(False, error=f"{type(exc).__name__}: {exc}", wall_time_s=wall)
        logger.error("%s interrupted at row %d: %s", label, writer.rows, exc)
        raise
    if fast.track is not None and base[6] > 0:
        logger.warning(
            "%s: the platform reached an end of its track in %d steps; held at the end",
            label,
            int(base[6]),
        )
    setup.set_targets(N - 1)  # leave the tasks at the last waypoint, as run() does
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
    if fast is not None:
        # load the run's kernel now, or compile it on its first use ever, saying so on stderr
        # when progress is shown: the bar then counts only steps, and wall_time_s only them
        fast.warm_up(
            rollout=True,
            announce=(lambda m: tqdm.write(f"{label}: {m}", file=sys.stderr)) if progress else None,
        )
    start = time.perf_counter()
    if fast is not None:
        return _run_fast(setup, fast, writer, label, progress, start)
    try:
        with tqdm(
            total=traj.steps, desc=label, unit="step", disable=not progress, leave=False
        ) as bar:
            for k in range(1, len(traj)):
                setup.set_targets(k)
                qdot, report = solve(robot, kin, setup.stack, dt=sc.dt)
                state = setup.stack.integrate(robot, state, qdot, sc.dt)
                kin = robot.forward(state)
                writer.append(log_row(setup, k, state, kin, qdot, report))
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
