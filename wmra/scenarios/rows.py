"""The rows of a run log: what each step leaves, from its state and kinematics (SPEC
section 8's logged quantities), for the run loop, its steppers and the hardware loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from .. import __version__
from ..robot import Kinematics, MobileManipulator, State, manipulability
from ..solver.report import LevelReport, SolveReport, held_codes
from ..solver.solve import stack_jacobian
from ..trajectories.dual import spherical_targets
from .build import Setup
from .stepper import LogValues

__all__ = ["log_fields", "log_row", "rows_block", "run_meta"]


def _held(joints: tuple[str, ...], level: LevelReport) -> np.ndarray:
    """A level's ``held`` row: the solver's own (:attr:`LevelReport.held`), else made
    from its saturated rows' labels (a report made without it).
    """
    return held_codes(joints, level.saturated) if level.held is None else level.held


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
        "level_scale": (levels,),  # each level's task scale
        "level_manip": (levels,),  # the manipulability its SR damping read (weighted, projected)
        # per level what held it: one slot per arm joint, then the rows of ROW_ORDER; 0
        # inside, +k / -k at the upper / lower bound, on a joint k = 1 acceleration,
        # 2 speed, 3 position (wmra.solver.report.held_codes)
        "held": (levels, n + 6),
    }


def log_row(
    setup: Setup,
    k: int,
    state: State,
    kin: Kinematics,
    qdot: np.ndarray,
    report: SolveReport | None,
    *,
    values: LogValues | None = None,
) -> dict[str, Any]:
    """One log row: waypoint k, the state reached, the velocity and report that led there.

    ``values`` = (met, residual, damping, singular, scale, level scales, held) stands in
    for the report (the fast path's :meth:`~wmra.solver.fast.FastSolver.log_values`).
    """
    T = kin.T_world_ee
    B = None if setup.constraint is None else setup.constraint.basis(kin)
    J_ee = kin.J_world_ee[setup.ee_task.row_index]
    levels = len(setup.stack.active_levels)
    slots = setup.robot.n + 6
    if values is None and report is None:
        values = (np.ones(levels), np.zeros(levels), np.zeros(levels), 0.0, 1.0,
                  np.ones(levels), np.zeros(levels), np.zeros((levels, slots)))  # fmt: skip
    elif values is None:
        joints = setup.robot.arm_joints
        values = (
            np.array([lv.met for lv in report.levels], dtype=float),
            np.array([lv.residual for lv in report.levels]),
            np.array([lv.damping for lv in report.levels]),
            float(report.singular),
            report.scale,
            np.array([lv.scale for lv in report.levels]),
            np.array([lv.manipulability for lv in report.levels]),
            np.array([_held(joints, lv) for lv in report.levels]).reshape(levels, slots),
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
    values: LogValues,
) -> dict[str, Any]:
    """One log row from the kinematics of ``state``: :func:`rows_block` on a block of one.

    ``J_ee``: the end-effector task's rows of J_world_ee; ``J_ee_solver``: the same in the
    solver's space (× B on a track); ``J_stack``: the active levels stacked, likewise.
    """
    n = setup.robot.n
    met, residual, damping, singular, scale, level_scale, level_manip, held = values
    manips = [manipulability(J_ee[:, :n]), manipulability(J_ee_solver), manipulability(J_stack)]
    block = rows_block(
        setup, k, state.arm[None], state.base[None], np.asarray(qdot, float)[None],
        np.asarray(ee_pos, float)[None], np.asarray(ee_rot, float)[None],
        np.array([platform_z]), np.array([manips]),
        (np.asarray(met, float)[None], np.asarray(residual, float)[None],
         np.asarray(damping, float)[None], np.array([singular]), np.array([scale]),
         np.asarray(level_scale, float)[None], np.asarray(level_manip, float)[None],
         np.asarray(held, float)[None]),
    )  # fmt: skip
    return {key: value[0] for key, value in block.items()}


def rows_block(
    setup: Setup,
    k0: int,
    arm: np.ndarray,
    base: np.ndarray,
    qdot: np.ndarray,
    ee_pos: np.ndarray,
    ee_rot: np.ndarray,
    platform_z: np.ndarray,
    manips: np.ndarray,
    values: tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
    ],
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
        values: (m, K) met, residual, damping per level; (m,) singular, scale; (m, K)
            each level's task scale and the manipulability its damping read; (m, K, n + 6)
            what held each level
            (:func:`wmra.solver.report.held_codes`).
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
    met, residual, damping, singular, scale, level_scale, level_manip, held = values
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
        "level_scale": level_scale,
        "level_manip": level_manip,
        "held": held,
    }


def run_meta(setup: Setup) -> dict[str, Any]:
    """The metadata stored with a run's log."""
    sc, robot = setup.scenario, setup.robot
    return {
        "scenario": sc.name,
        "variant": sc.variant,
        "robot": sc.robot,
        "n": robot.n,
        "arm_joints": list(robot.arm_joints),
        "joint_kinds": list(robot.joint_kinds),
        "dt": sc.dt,
        "steps": setup.trajectory.steps,
        "levels": [lv.name for lv in setup.stack.active_levels],
        "lower": robot.lower.tolist(),
        "upper": robot.upper.tolist(),
        "velocity_limit": robot.velocity_limit.tolist(),
        "ee_rows": list(sc.ee_rows),
        "control": sc.control,
        "bounds": setup.stack.bounds,
        "limits": [repr(lim) for lim in setup.stack.limits],
        "config": sc.describe(),
        "wmra_version": __version__,
        "pinocchio_version": pin.__version__,
    }
