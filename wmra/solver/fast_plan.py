"""A stack compiled for one robot: :func:`compile_stack` builds the :class:`Plan` the
fast path's kernel reads, and the index tables :class:`wmra.solver.fast.FastSolver` needs
to fill its per-step inputs (each task's rows and target values).

It asks each task for its kernel rows (:meth:`wmra.tasks.Task.kernel_rows`), the stack
for its levels, damping, weighting, objective and limits, and the robot for its joints
and wheels; anything the kernel does not cover raises :class:`UnsupportedStackError`
naming it.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from ..errors import UnsupportedStackError
from ..limits import (
    JointAccelerationLimit,
    JointPositionLimit,
    JointSpeedLimit,
    ManipulabilityLimit,
    PlatformAccelerationLimit,
    PlatformSpeedLimit,
    TrackExtentLimit,
    WheelSpeedLimit,
    joint_accelerations,
    platform_accelerations,
    platform_speeds,
    position_range,
)
from ..robot import MobileManipulator
from ..tasks.task import Task
from . import _kernels as K  # noqa: N812 - the kernels' namespace
from .plan import Plan
from .solve import damping_kinds
from .stack import Stack

__all__ = ["CompiledStack", "ancestors", "compile_stack", "compiled_limits", "task_target"]


class CompiledStack(NamedTuple):
    """A stack as the fast path runs it.

    Attributes:
        plan: What the kernel reads.
        tasks: The active levels' tasks, level by level (the order of targets and rows).
        task_rows: Each task's (first, end) row in the stacked rows.
        task_targets: Each task's (first, end) value in a packed target row.
        level_rows: Level row bounds (K + 1).
    """

    plan: Plan
    tasks: tuple[Task, ...]
    task_rows: tuple[tuple[int, int], ...]
    task_targets: tuple[tuple[int, int], ...]
    level_rows: np.ndarray


def compiled_limits(
    robot: MobileManipulator, stack: Stack
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, bool]:
    """The stack's limits as the kernel bounds them: per-joint caps [rad/s], the wheel cap
    [rad/s], joint position limits [rad] and whether they apply.

    Several limits of one kind combine into their intersection (the tightest caps, the
    innermost position limits), which bounds the velocity exactly as their rows together
    do in :func:`~wmra.solver.solve`.
    """
    covered = (JointSpeedLimit, JointPositionLimit, JointAccelerationLimit, WheelSpeedLimit,
               PlatformAccelerationLimit, PlatformSpeedLimit, ManipulabilityLimit,
               TrackExtentLimit)  # fmt: skip
    for lim in stack.limits:
        if not isinstance(lim, covered):
            raise UnsupportedStackError(
                f"limit {lim!r}: the fast path covers {', '.join(c.__name__ for c in covered)}"
            )
    extents = [lim for lim in stack.limits if isinstance(lim, TrackExtentLimit)]
    if len(extents) > 1 or any(lim.basis is not stack.basis for lim in extents):
        raise UnsupportedStackError(
            "the fast path covers one TrackExtentLimit per stack, on the stack's own basis"
        )
    staged = [
        lim
        for lim in stack.limits
        if stack.first_level(lim) > 0 and not isinstance(lim, ManipulabilityLimit)
    ]
    if staged:
        raise UnsupportedStackError(
            f"a level's own limits {staged!r}: the fast path covers a ManipulabilityLimit "
            "there (other limits bind every level: give them to the stack)"
        )
    floors = [lim for lim in stack.limits if isinstance(lim, ManipulabilityLimit)]
    if len(floors) > 1:
        raise UnsupportedStackError("the fast path covers one ManipulabilityLimit per stack")
    caps, wheel_cap = stack.joint_caps(robot), stack.wheel_cap(robot)
    inner = position_range(stack.limits, robot)
    positions = inner is not None
    q_lo, q_hi = (robot.lower, robot.upper) if inner is None else inner  # unused if none
    return (np.asarray(caps, dtype=float), float(wheel_cap), np.asarray(q_lo, dtype=float),
            np.asarray(q_hi, dtype=float), positions)  # fmt: skip


def task_target(task: Task) -> np.ndarray:
    """A task's current target as the kernel reads it: its ``compiled_target()``, flat.

    End-effector: T_world_target row-major (16) [m]; spherical: its rows' targets (capped)
    [m, rad], then planar (0/1) and eps [m]; platform: x, y [m], heading [rad] (nan: none),
    heading radius [m] and lookahead [m] (nan: none); progress: the arc length [m].
    """
    return task.compiled_target().reshape(-1)


def ancestors(robot: MobileManipulator) -> np.ndarray:
    """anc[k, c]: velocity column k moves with column c (arm joint k is joint c or one of
    its ancestors; the platform's Ṡ and φ̇ move with every column), (nv, nv) bool.
    """
    ids, model = robot.joint_ids, robot.model
    anc = np.zeros((robot.nv, robot.nv), dtype=np.bool_)
    for i, ji in enumerate(ids):
        support = set(model.supports[ji])
        for k, jk in enumerate(ids):
            anc[k, i] = jk in support
    anc[robot.n :, :] = True
    return anc


class _Rows(NamedTuple):
    kinds: list[int]
    row_param: list[int]
    gradient_rows: list[int]
    tasks: list[Task]
    task_rows: list[int]
    level_rows: list[int]
    target_start: list[int]


def _task_rows(robot: MobileManipulator, stack: Stack) -> _Rows:
    """Each active task's kernel rows, level by level."""
    rows = _Rows([], [], [], [], [0], [0], [0])
    for lv in stack.active_levels:
        for task in lv.tasks:
            kr = task.kernel_rows(robot, stack)  # UnsupportedStackError if none
            if kr.kind not in K.KINDS or len(kr.row_param) != task.dim:
                raise UnsupportedStackError(
                    f"task {task.name!r}: kernel kind {kr.kind} with "
                    f"{len(kr.row_param)} rows; the kernel has kinds {sorted(K.KINDS)}"
                )
            rows.kinds.append(kr.kind)
            rows.row_param.extend(kr.row_param)
            rows.gradient_rows.extend(kr.gradient_rows)
            rows.tasks.append(task)
            rows.task_rows.append(len(rows.row_param))
            rows.target_start.append(rows.target_start[-1] + kr.target_size)
        rows.level_rows.append(len(rows.row_param))
    return rows


def _measure(robot: MobileManipulator, stack: Stack, gradient_rows: list[int]) -> int:
    """The objective's manipulability measure as the kernel codes it."""
    obj = stack.objective if stack.uses_objective else None
    if obj is None:
        return K.ARM
    if obj.method != "analytic":
        raise UnsupportedStackError(f"objective {obj!r}: only the analytic gradient is covered")
    measure = {"arm": K.ARM, "ee": K.EE_MEASURE, "stack": K.STACK}[obj.measure]
    if measure == K.STACK and -2 in gradient_rows:
        raise UnsupportedStackError(
            "the 'stack' manipulability over rows without an end-effector Hessian "
            "(e.g. spherical rows) is not covered"
        )
    return measure


def compile_stack(robot: MobileManipulator, stack: Stack, use_basis: bool) -> CompiledStack:
    """The stack's active levels, damping, weighting, objective and limits as a plan.

    Args:
        robot: The robot.
        stack: The stack.
        use_basis: The stack has a (compiled) track basis.

    Raises:
        UnsupportedStackError: A task, objective or limit the kernel does not cover.
    """
    rows = _task_rows(robot, stack)
    levels = stack.active_levels
    dkind, da, db = damping_kinds(levels)  # the same rule as solve()
    obj = stack.objective if stack.uses_objective else None
    measure = _measure(robot, stack, rows.gradient_rows)
    jla = stack.weighting
    lo, hi = jla.limits(robot) if jla is not None else (robot.lower, robot.upper)
    caps, wheel_cap, q_lo, q_hi, pos_limits = compiled_limits(robot, stack)
    if obj is None:
        obj_rows: list[int] = []
    elif measure == K.STACK:  # per stack row its end-effector row, or -1 (constant)
        obj_rows = list(rows.gradient_rows)
    else:
        obj_rows = list(obj.row_index)
    floor = next((lim for lim in stack.limits if isinstance(lim, ManipulabilityLimit)), None)
    extent = next((lim for lim in stack.limits if isinstance(lim, TrackExtentLimit)), None)
    d = robot.drive
    W = np.array([d.wheel_rates(1.0, 0.0), d.wheel_rates(0.0, 1.0)]).T
    ints = lambda values: np.asarray(values, dtype=np.int64)  # noqa: E731
    plan = Plan(
        nv=robot.nv, n=robot.n, levels=len(levels), rows=len(rows.row_param),
        tasks=len(rows.tasks), objective_size=len(obj_rows),
        use_weighting=jla is not None, use_objective=obj is not None,
        use_positions=pos_limits, use_basis=use_basis, use_sns=stack.bounds == "sns",
        measure=measure,
        kinds=ints(rows.kinds), task_rows=ints(rows.task_rows),
        level_rows=ints(rows.level_rows), row_param=ints(rows.row_param),
        damping_kind=ints(dkind), objective_rows=ints(obj_rows),
        target_start=ints(rows.target_start), v_cols=ints(robot.velocity_columns),
        rot_cols=ints([int(k != "prismatic") for k in robot.joint_kinds] + [0, 1]),
        weight_max=float(jla.max_weight) if jla is not None else 1e8,
        objective_gain=float(obj.gain) if obj is not None else 0.0,
        wheel_cap=wheel_cap, wheel_matrix=W, damping_a=np.asarray(da, float),
        damping_b=np.asarray(db, float), caps=caps, q_lo=q_lo, q_hi=q_hi,
        weight_lo=np.asarray(lo, float), weight_hi=np.asarray(hi, float),
        accel=joint_accelerations(stack.limits, robot),
        platform_accel=np.array(platform_accelerations(stack.limits)),
        platform_caps=np.array(platform_speeds(stack.limits)),
        manip_floor=floor.minimum if floor is not None else 0.0,
        manip_recovery=floor.recovery if floor is not None else 1.0,
        manip_rows=ints(floor.row_index if floor is not None else []),
        extent_length=extent.length if extent is not None else 0.0,
        extent_decel=extent.deceleration if extent is not None else 1.0,
        track_solves=(stack.basis.travel_solves
                      if use_basis and stack.basis.curvature == "period" else 0),
        manip_from=stack.first_level(floor) if floor is not None else 0,
        second_order=stack.second_order, give_way_inertia=stack.give_way_inertia,
    )  # fmt: skip
    pairs = lambda b: tuple(itertools.pairwise(b))  # noqa: E731
    return CompiledStack(
        plan=plan,
        tasks=tuple(rows.tasks),
        task_rows=pairs(rows.task_rows),
        task_targets=pairs(rows.target_start),
        level_rows=np.array(rows.level_rows),
    )
