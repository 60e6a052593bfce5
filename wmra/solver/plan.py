"""The plan: a stack as the compiled kernel reads it, by name.

:class:`wmra.solver.fast.FastSolver` builds a :class:`Plan` once per stack (its
``plan`` attribute, for inspection). It crosses into the kernel as two flat arrays, ints
and floats — two arguments unbox in a fraction of the time a named tuple of twenty
fields would take per call — packed by :func:`pack` and turned back into the same
:class:`Plan` inside the kernel by :func:`unpack` (compiled; free there). These two
functions are the only places that know the layout; ``tests/test_fast.py`` checks that
``unpack(*pack(plan))`` gives the plan back, field by field.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import njit

__all__ = ["Plan", "pack", "unpack"]


class Plan(NamedTuple):
    """A compiled stack.

    Attributes:
        nv: Velocity dimension n + 2.
        n: Arm joints.
        levels: Priority levels K.
        rows: Task rows M, all levels stacked.
        tasks: Tasks T.
        objective_size: Rows of the objective's measure (0 without an objective).
        use_weighting: Joint-limit weights on (Eq. 4.21-4.24).
        use_objective: Gradient projection on.
        use_positions: The joint position limits bound the rates over the period.
        use_basis: A track basis (the solve runs in [θ̇.., Ṡ]).
        use_sns: The bounds met by saturation in the null space (``Stack.bounds``
            ``"sns"``), else by the dissertation's policy (``"seed"``).
        measure: The objective's measure (``_kernels.ARM``, ``EE_MEASURE``, ``STACK``).
        kinds: Each task's kind (its branch in the kernel's task loop), (T,).
        task_rows: Task row bounds, (T + 1,).
        level_rows: Level row bounds, (K + 1,).
        row_param: Each row's integer parameter for its row function, (M,).
        damping_kind: Each level's damping kind (``core.NONE``, ``CONST``, ``SR``), (K,).
        objective_rows: The measure's end-effector rows (or, for "stack", each stack row's
            gradient source), (objective_size,).
        target_start: Each task's segment in the target array, (T + 1,).
        v_cols: Pinocchio velocity columns of [θ̇.., Ṡ, φ̇], (nv,).
        rot_cols: 1 for a column whose joint rotates, (nv,).
        weight_max: The joint-limit weight cap.
        objective_gain: The gradient gain.
        wheel_cap: Wheel speed cap [rad/s] (inf: none).
        wheel_matrix: Wheel rates (left, right) from (Ṡ, φ̇), (2, 2).
        damping_a: Per level k0 (SR) or the constant factor, (K,).
        damping_b: Per level w0 (SR), (K,).
        caps: Arm speed caps [rad/s], (n,).
        q_lo: Position limits' lower bounds [rad], (n,).
        q_hi: Position limits' upper bounds [rad], (n,).
        weight_lo: The weighting's lower limits [rad], (n,).
        weight_hi: The weighting's upper limits [rad], (n,).
        accel: Arm acceleration bounds [rad/s²] (inf: none), (n,).
        platform_accel: Platform (linear [m/s²], yaw [rad/s²]) bounds (inf: none), (2,).
        platform_caps: Platform (forward [m/s], yaw [rad/s]) speed caps (inf: none), (2,).
        manip_floor: The arm manipulability floor
            (:class:`~wmra.limits.ManipulabilityLimit`; 0: none).
        manip_recovery: Its recovery time τ [s].
        manip_rows: Its measure's end-effector rows, (its size,).
        extent_length: The track's length [m] for its extent
            (:class:`~wmra.limits.TrackExtentLimit`; 0: none).
        extent_decel: The extent's braking deceleration [m/s²] (inf: within a period).
        track_solves: The most solves of a step's travel search when the track basis
            reads the mean curvature over the step's travel
            (``TrackConstraint(curvature="period", travel_solves=...)``); 0: κ(s).
        manip_from: The first level the manipulability floor binds
            (:meth:`wmra.solver.Stack.first_level`; 0: every level).
        second_order: The tool's second-order error fed forward
            (``Stack(second_order=True)``).
        give_way_inertia: The weight of the platform's change of speed in level 1's
            give-way (:attr:`wmra.solver.Stack.give_way_inertia`; 0: none).
    """

    nv: int
    n: int
    levels: int
    rows: int
    tasks: int
    objective_size: int
    use_weighting: bool
    use_objective: bool
    use_positions: bool
    use_basis: bool
    use_sns: bool
    measure: int
    kinds: np.ndarray
    task_rows: np.ndarray
    level_rows: np.ndarray
    row_param: np.ndarray
    damping_kind: np.ndarray
    objective_rows: np.ndarray
    target_start: np.ndarray
    v_cols: np.ndarray
    rot_cols: np.ndarray
    weight_max: float
    objective_gain: float
    wheel_cap: float
    wheel_matrix: np.ndarray
    damping_a: np.ndarray
    damping_b: np.ndarray
    caps: np.ndarray
    q_lo: np.ndarray
    q_hi: np.ndarray
    weight_lo: np.ndarray
    weight_hi: np.ndarray
    accel: np.ndarray
    platform_accel: np.ndarray
    platform_caps: np.ndarray
    manip_floor: float
    manip_recovery: float
    manip_rows: np.ndarray
    extent_length: float
    extent_decel: float
    track_solves: int
    manip_from: int
    second_order: bool
    give_way_inertia: float


#: the integer header: the six sizes, then the five flags and the measure, then the
#: manipulability floor's row count, the track's travel solves, the floor's first level and
#: the second-order flag
_IP_HEADER = 16
#: the float header: weight_max, objective_gain, wheel_cap, wheel_matrix (4)
_FP_HEADER = 7

_INT_SEGMENTS = ("kinds", "task_rows", "level_rows", "row_param", "damping_kind",
                 "objective_rows", "target_start", "v_cols", "rot_cols", "manip_rows")  # fmt: skip
_FLOAT_SEGMENTS = ("damping_a", "damping_b", "caps", "q_lo", "q_hi", "weight_lo", "weight_hi",
                   "accel", "platform_accel", "platform_caps")  # fmt: skip


def pack(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """The plan as the kernel's two flat arrays (int64, float64)."""
    head = [plan.nv, plan.n, plan.levels, plan.rows, plan.tasks, plan.objective_size,
            int(plan.use_weighting), int(plan.use_objective), int(plan.use_positions),
            int(plan.use_basis), int(plan.use_sns), plan.measure,
            int(np.asarray(plan.manip_rows).size), int(plan.track_solves),
            int(plan.manip_from), int(plan.second_order)]  # fmt: skip
    ints = [np.asarray(head, dtype=np.int64)]
    ints += [np.asarray(getattr(plan, f), dtype=np.int64).reshape(-1) for f in _INT_SEGMENTS]
    floats = [np.array([plan.weight_max, plan.objective_gain, plan.wheel_cap], dtype=float)]
    floats.append(np.asarray(plan.wheel_matrix, dtype=float).reshape(4))
    floats += [np.asarray(getattr(plan, f), dtype=float).reshape(-1) for f in _FLOAT_SEGMENTS]
    floats.append(np.array([plan.manip_floor, plan.manip_recovery, plan.extent_length,
                            plan.extent_decel, plan.give_way_inertia], dtype=float))  # fmt: skip
    ip, fp = np.concatenate(ints), np.concatenate(floats)
    nv, n, K, M, T, m, mr = *head[:6], head[12]
    if ip.size != _IP_HEADER + 3 * T + 2 * K + M + m + 3 + 2 * nv + mr or fp.size != (
        _FP_HEADER + 2 * K + 6 * n + 9
    ):
        raise ValueError("plan arrays do not match the plan's sizes")  # a bug, not input
    return ip, fp


@njit(cache=True, inline="always")
def unpack(ip, fp):
    """The :class:`Plan` back from :func:`pack`'s arrays (views into them), compiled."""
    nv, n, K, M, T, m = ip[0], ip[1], ip[2], ip[3], ip[4], ip[5]
    o = _IP_HEADER
    kinds = ip[o : o + T]
    o += T
    task_rows = ip[o : o + T + 1]
    o += T + 1
    level_rows = ip[o : o + K + 1]
    o += K + 1
    row_param = ip[o : o + M]
    o += M
    damping_kind = ip[o : o + K]
    o += K
    objective_rows = ip[o : o + m]
    o += m
    target_start = ip[o : o + T + 1]
    o += T + 1
    v_cols = ip[o : o + nv]
    rot_cols = ip[o + nv : o + 2 * nv]
    manip_rows = ip[o + 2 * nv : o + 2 * nv + ip[12]]
    f = _FP_HEADER
    g = f + 2 * K + 6 * n + 4  # the floor's two floats, the extent's two, the give-way's
    return Plan(
        nv, n, K, M, T, m, ip[6] != 0, ip[7] != 0, ip[8] != 0, ip[9] != 0, ip[10] != 0,
        ip[11],
        kinds, task_rows, level_rows, row_param, damping_kind, objective_rows, target_start,
        v_cols, rot_cols, fp[0], fp[1], fp[2], fp[3:7].reshape((2, 2)),
        fp[f : f + K], fp[f + K : f + 2 * K], fp[f + 2 * K : f + 2 * K + n],
        fp[f + 2 * K + n : f + 2 * K + 2 * n], fp[f + 2 * K + 2 * n : f + 2 * K + 3 * n],
        fp[f + 2 * K + 3 * n : f + 2 * K + 4 * n], fp[f + 2 * K + 4 * n : f + 2 * K + 5 * n],
        fp[f + 2 * K + 5 * n : f + 2 * K + 6 * n], fp[f + 2 * K + 6 * n : f + 2 * K + 6 * n + 2],
        fp[f + 2 * K + 6 * n + 2 : g], fp[g], fp[g + 1], manip_rows, fp[g + 2], fp[g + 3],
        ip[13], ip[14], ip[15] != 0, fp[g + 4],
    )  # fmt: skip
