"""The stack-of-tasks solve: strict priority with SR damping, weights and gradient projection.

For levels k = 1 … K with Jacobians J_k and desired velocities ṙ_k (in the solver's
velocity space, after the optional basis B and joint weights W_q^(−½)):

    u_0 = 0,  N_0 = I
    Ĵ_k = J_k N_{k−1}
    u_k = u_{k−1} + Ĵ_k* (ṙ_k − J_k u_{k−1}),     Ĵ_k* = Ĵ_kᵀ(Ĵ_k Ĵ_kᵀ + λ_k I)⁻¹
    N_k = N_{k−1} − V_k V_kᵀ                       (V_k: Ĵ_k's row space)
    u   = u_K + N_K k ∇w                            (gradient projection)

which for two levels is Nakamura's Eq. 4.25 / 5.10 (Ĵ_2 = J_2 (I − J_1#J_1)); λ_k is the
SR factor of Eq. 4.9 from Ĵ_k's own manipulability. The weighted least norm of Eq. 4.19
is the same solve in u = W_q^½ q̇.

The limits (:mod:`wmra.limits`, lo ≤ A q̇ ≤ hi) are met by the stack's bounds policy.
``bounds="sns"``: saturation in the null space (:mod:`wmra.solver.sns`): each level, in
the null space of those above, saturates the rows that would leave their bounds and
re-solves with the rest; its task is scaled only by the largest factor any velocity
inside the bounds allows (reported per level with the saturated rows).
``bounds="seed"``, the dissertation's: the lowest-priority terms give way
first: each increment u_k − u_{k−1} (and the gradient term) lies in the null space of
the levels above it, so it is shortened by the largest factor c ∈ [0, 1] that fits the
caps, or dropped, without disturbing the levels above. Only when level 1 alone exceeds
a cap is the whole solution scaled uniformly, keeping its direction.

The level solve, the recursion over levels, the joint weights and the bounds policy are
compiled once in :mod:`wmra.solver.core` and shared with the fast path; this module
stacks (J, ṙ) from any tasks (a user's own included), computes the objective's gradient
and the limits' rows, and writes the report.
"""

from __future__ import annotations

import functools
import inspect
import logging
import math
from dataclasses import replace

import numpy as np

from ..errors import DimensionError, InvalidValueError
from ..limits import (
    JOINT_KINDS,
    PLATFORM_KINDS,
    TURN_SAMPLES,
    Limit,
    LimitRows,
    joint_accelerations,
    joint_caps,
    joint_rate_bounds,
    joint_rate_sources,
    junction_speed_cap,
    platform_accelerations,
    platform_rate_interval,
    platform_speeds,
    position_range,
    turn_point,
    turn_reach,
    turn_speed_cap,
    turns_out_of_reach,
)
from ..limits.rate_bounds import BOUND_KINDS
from ..objectives.manipulability import arm_jacobian_derivative
from ..robot import Kinematics, MobileManipulator, State, manipulability
from ..tasks.end_effector import EndEffectorTask, predict_position, second_order_rows, tool_gap
from . import core, sns
from ._track_eval import next_travel
from .report import KIND_ROWS, ROW_ORDER, LevelReport, SolveReport
from .stack import Level, SRDamping, Stack

__all__ = [
    "held_row",
    "joint_bound_codes",
    "joint_bound_kinds",
    "joint_rows",
    "platform_bound_codes",
    "platform_rows",
    "saturated_labels",
    "solve",
    "stack_jacobian",
    "turn_cap",
]


logger = logging.getLogger(__name__)


def _level_terms(
    level: Level, kin: Kinematics, dt: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    errors, jacobians, rdots = [], [], []
    nv = kin.robot.nv
    for task in level.tasks:
        e, J = task.compute(kin)
        e, J = np.asarray(e, dtype=float), np.asarray(J, dtype=float)
        if e.shape != (task.dim,) or J.shape != (task.dim, nv):
            raise DimensionError(
                f"task {task.name!r} returned error {e.shape} and Jacobian {J.shape}; "
                f"expected ({task.dim},) and ({task.dim}, {nv})"
            )
        rdot = task.task_velocity(kin, e, dt)
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(J)) and np.all(np.isfinite(rdot))):
            raise InvalidValueError(f"task {task.name!r} produced a non-finite error or Jacobian")
        errors.append(e)
        jacobians.append(J)
        rdots.append(rdot)
    return np.concatenate(errors), np.vstack(jacobians), np.concatenate(rdots)


def stack_jacobian(stack: Stack, kin: Kinematics, basis: np.ndarray | None = None) -> np.ndarray:
    """All active levels' Jacobians stacked, in the solver's space (× B on a track)."""
    J = np.vstack([t.compute_jacobian(kin) for lv in stack.active_levels for t in lv.tasks])
    return J if basis is None else J @ basis


def _measure_jacobian(
    stack: Stack, kin: Kinematics, basis: np.ndarray | None, J_stack: np.ndarray | None = None
) -> np.ndarray:
    obj = stack.objective
    if obj.measure == "stack":
        if J_stack is not None:
            return J_stack if basis is None else J_stack @ basis
        return stack_jacobian(stack, kin, basis)
    J = kin.J_world_ee[obj.row_index]
    if obj.measure == "arm":
        return J[:, : kin.robot.n]
    return J if basis is None else J @ basis


def _measure_derivative(
    stack: Stack, kin: Kinematics, basis: np.ndarray | None, J_stack: np.ndarray
) -> np.ndarray | None:
    """∂J_measure/∂q_k in the solver's space, or None if a task has no derivative."""
    obj = stack.objective
    n = kin.robot.n
    if obj.measure == "stack":
        parts = []
        for lv in stack.active_levels:
            for t in lv.tasks:
                d = t.compute_jacobian_derivative(kin)
                if d is None:
                    return None
                parts.append(d)
        dJ, J = np.concatenate(parts), J_stack
    else:
        if obj.measure == "arm":
            _, full = arm_jacobian_derivative(kin, obj.row_index)
            if basis is None:
                return full
            out = full[:, :, : n + 1].copy()  # on a track the last direction is Ṡ,
            out[:, :, n] = basis[-1, -1] * full[:, :, n + 1]  # which turns φ by κ
            return out
        dJ = kin.jacobian_derivative(kin.robot._ee_id)[obj.row_index]
        J = kin.J_world_ee[obj.row_index]
    if basis is None:
        return dJ
    dB = stack.basis.basis_derivative(kin)
    # d(J B)/dq_AS_k = Σ_i (∂J/∂q_i) B_ik B + J ∂B/∂q_AS_k
    dJ_dir = np.einsum("mji,ik->mjk", dJ, basis)
    return np.einsum("mjk,jl->mlk", dJ_dir, basis) + np.einsum("mj,jlk->mlk", J, dB)


def _objective_gradient(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    basis: np.ndarray | None,
    J_stack: np.ndarray,
) -> tuple[float, np.ndarray]:
    """Objective value and gradient; J_stack: the levels' Jacobians, full space.

    The step's basis differs from the point's by a part held fixed over the
    linearisation (``TrackConstraint.basis_derivative``): the finite differences keep it.
    """
    obj = stack.objective
    J = _measure_jacobian(stack, kin, basis, J_stack)
    w = obj.value(J)
    dim = robot.nv if basis is None else robot.nv - 1
    if obj.method == "analytic":
        dJ = _measure_derivative(stack, kin, basis, J_stack)
        if dJ is not None:
            g = obj.analytic_gradient(J, dJ)
            if g.size < dim:  # "arm" without a basis: no platform directions
                g = np.concatenate([g, np.zeros(dim - g.size)])
            return w, g
    scratch = robot.clone()
    held = None if basis is None else basis - stack.basis.basis(kin)

    def jacobian_at(k: int, h: float) -> np.ndarray:
        e = np.zeros(dim)
        e[k] = 1.0
        qdot = e if basis is None else basis @ e
        moved = stack.integrate(scratch, kin.state, qdot, h)
        kin_h = scratch.forward(moved)
        B_h = None if basis is None else stack.basis.basis(kin_h) + held
        return _measure_jacobian(stack, kin_h, B_h)

    return w, obj.fd_gradient(jacobian_at, dim, obj.step)


@functools.cache
def _takes_previous(kind: type) -> bool:
    """Whether a limit class's ``rows`` accepts ``previous`` (older user limits may not)."""
    params = inspect.signature(kind.rows).parameters
    return "previous" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


@functools.cache
def _takes_kinematics(kind: type) -> bool:
    """Whether a limit class's ``rows`` takes the state's kinematics (``kin=``)."""
    return "kin" in inspect.signature(kind.rows).parameters


def _joint_inputs(
    robot: MobileManipulator, limits: tuple[Limit, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool, np.ndarray] | None:
    """The joint kinds combined (caps, q_lo, q_hi, whether positions bound, accelerations),
    as :func:`wmra.limits.joint_rate_bounds` takes them; None without a joint kind.
    """
    kinds = [lim for lim in limits if isinstance(lim, JOINT_KINDS)]
    if not kinds:
        return None
    inner = position_range(kinds, robot)
    q_lo, q_hi = (robot.lower, robot.upper) if inner is None else inner
    return (joint_caps(kinds, robot), np.asarray(q_lo, float), np.asarray(q_hi, float),
            inner is not None, joint_accelerations(kinds, robot))  # fmt: skip


def joint_rows(
    robot: MobileManipulator,
    limits: tuple[Limit, ...],
    state: State,
    dt: float | None,
    previous: np.ndarray,
) -> LimitRows:
    """The stack's joint speed, position and acceleration limits as one row per bounded
    arm joint (:func:`wmra.limits.joint_rate_bounds`: the intersection, positions braking
    at the acceleration bound).
    """
    return _joint_rows(robot, _joint_inputs(robot, limits), state, dt, previous)


def _joint_rows(
    robot: MobileManipulator,
    inputs: tuple[np.ndarray, np.ndarray, np.ndarray, bool, np.ndarray] | None,
    state: State,
    dt: float | None,
    previous: np.ndarray,
) -> LimitRows:
    """:func:`joint_rows` from the limits already combined (:func:`_joint_inputs`)."""
    if inputs is None:
        return LimitRows.empty(robot.nv)
    caps, q_lo, q_hi, use_positions, acc = inputs
    lo, hi = np.empty(robot.n), np.empty(robot.n)
    joint_rate_bounds(state.arm, np.ascontiguousarray(previous[: robot.n]), caps, q_lo, q_hi,
                      use_positions, acc, -1.0 if dt is None else float(dt), lo, hi)  # fmt: skip
    return LimitRows.arm(robot, lo, hi)


#: The names of the platform's two combined rows (forward speed, yaw rate), as
#: :data:`wmra.solver.report.ROW_ORDER` slots them
PLATFORM_ROWS = ("platform", "platform yaw")


def _platform_inputs(stack: Stack) -> tuple[np.ndarray, np.ndarray] | None:
    """The stack-wide platform kinds combined: (caps [m/s, rad/s], accelerations [m/s²,
    rad/s²]) of its :data:`wmra.limits.PLATFORM_KINDS` binding every level (the tightest
    of each); None without one. A level's own platform limits stay rows of their own.
    """
    kinds = [lim for lim in stack.limits
             if isinstance(lim, PLATFORM_KINDS) and stack.first_level(lim) == 0]  # fmt: skip
    if not kinds:
        return None
    return np.array(platform_speeds(kinds)), np.array(platform_accelerations(kinds))


def platform_rows(
    robot: MobileManipulator,
    inputs: tuple[np.ndarray, np.ndarray],
    dt: float | None,
    previous: np.ndarray,
    s_cap: float = math.inf,
) -> tuple[LimitRows, np.ndarray, np.ndarray]:
    """The platform's speed caps and acceleration bounds as one row per rate (Ṡ [m/s], φ̇
    [rad/s]; :func:`wmra.limits.rate_bounds.platform_rate_interval`: the acceleration
    bound around the previous rate, the cap where it is the tighter), the rows bounded on
    neither side left out, and what sets each rate's (lower, upper) end
    (:data:`BOUND_KINDS` codes, both rates).

    Args:
        robot: The robot.
        inputs: (caps, accelerations) of :func:`_platform_inputs`.
        dt: Control period [s] (None: none; then only the caps bound).
        previous: The previous velocity [rad/s, m/s, rad/s] (nv).
        s_cap: On a track, the forward speed its turns ahead allow [m/s]
            (:func:`turn_cap`; inf: none).
    """
    caps, acc = inputs
    n, period = robot.n, -1.0 if dt is None else float(dt)
    lo, hi = np.empty(2), np.empty(2)
    below, above = np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int64)
    for c in range(2):
        cap = min(float(caps[0]), s_cap) if c == 0 else float(caps[1])
        lo[c], hi[c], below[c], above[c] = platform_rate_interval(
            float(previous[n + c]), cap, float(acc[c]), period
        )
    keep = np.isfinite(lo) | np.isfinite(hi)
    A = np.eye(2, robot.nv, n)[keep]
    names = tuple(name for name, k in zip(PLATFORM_ROWS, keep.tolist(), strict=True) if k)
    return LimitRows(A, lo[keep], hi[keep], names), below, above


def platform_bound_codes(
    stack: Stack,
    robot: MobileManipulator,
    dt: float | None,
    previous: np.ndarray,
    s_cap: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """What sets the platform's (forward, yaw) rate rows' (lower, upper) ends, as
    :data:`BOUND_KINDS` codes (0 unbounded, 1 acceleration, 2 speed), both rates always
    (``s_cap`` as :func:`platform_rows` takes it).
    """
    inputs = _platform_inputs(stack)
    if inputs is None:
        return np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int64)
    _, below, above = platform_rows(robot, inputs, dt, previous, s_cap)
    return below, above


def turn_cap(
    stack: Stack, robot: MobileManipulator, state: State, dt: float | None, previous: np.ndarray
) -> float:
    """On a track basis, the platform's speed cap along it [m/s] from the turns ahead: the
    least of what its yaw rate cap (:func:`wmra.limits.rate_bounds.turn_speed_cap` on the
    track's curvature at the samples ``turn_point``) and its yaw acceleration bound at the
    track's curvature jumps (:func:`~wmra.limits.rate_bounds.junction_speed_cap`) call
    for braking at its linear acceleration bound, as the fast path's kernel reads them;
    inf without a track, a period, the bounds or motion.

    Args:
        stack: The stack (its basis and platform limits).
        robot: The robot.
        state: The state (the platform's arc length on the track).
        dt: Control period [s].
        previous: The previous velocity [rad/s, m/s, rad/s] (nv).
    """
    inputs = _platform_inputs(stack)
    speed = float(previous[robot.n])
    if stack.basis is None or inputs is None or dt is None or dt <= 0.0 or speed == 0.0:
        return math.inf
    yaw, yaw_accel, accel = float(inputs[0][1]), float(inputs[1][1]), float(inputs[1][0])
    if not math.isfinite(accel):
        return math.inf
    track = stack.basis.track
    s = stack.basis.arclength(state)
    jump_s, jump_dk = track.curvature_jumps()
    cap = float(junction_speed_cap(np.asarray(jump_s, dtype=float),
                                   np.asarray(jump_dk, dtype=float), s, speed, yaw_accel,
                                   accel, float(dt)))  # fmt: skip
    if not math.isfinite(yaw) or turns_out_of_reach(track.max_curvature(), speed, yaw, accel,
                                                    float(dt)):  # fmt: skip
        return cap
    reach = turn_reach(speed, accel, float(dt))
    kappas = np.array([track.curvature(turn_point(s, reach, j)) for j in range(TURN_SAMPLES)])
    return min(cap, float(turn_speed_cap(kappas, reach, yaw, accel, float(dt))))


def joint_bound_codes(
    robot: MobileManipulator,
    limits: tuple[Limit, ...],
    arm: np.ndarray,
    dt: float | None,
    previous: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """What sets each arm joint's (lower, upper) rate bound of :func:`joint_rows`, as
    codes of :data:`wmra.limits.rate_bounds.BOUND_KINDS` (0 unbounded, 1 acceleration,
    2 speed, 3 position).

    Args:
        robot: The robot.
        limits: The stack's limits.
        arm: Joint positions [rad].
        dt: Control period [s] (None: none).
        previous: The previous velocity [rad/s, m/s, rad/s] (nv, or at least n).
    """
    return _bound_codes(robot, _joint_inputs(robot, limits), arm, dt, previous)


def _bound_codes(
    robot: MobileManipulator,
    inputs: tuple[np.ndarray, np.ndarray, np.ndarray, bool, np.ndarray] | None,
    arm: np.ndarray,
    dt: float | None,
    previous: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`joint_bound_codes` from the limits already combined (:func:`_joint_inputs`)."""
    if inputs is None:
        return np.zeros(robot.n, dtype=np.int64), np.zeros(robot.n, dtype=np.int64)
    caps, q_lo, q_hi, use_positions, acc = inputs
    return joint_rate_sources(arm, np.asarray(previous, float)[: robot.n], caps, q_lo, q_hi,
                              use_positions, acc, -1.0 if dt is None else float(dt))  # fmt: skip


def joint_bound_kinds(
    robot: MobileManipulator,
    limits: tuple[Limit, ...],
    arm: np.ndarray,
    dt: float | None,
    previous: np.ndarray,
) -> list[tuple[str, str]]:
    """:func:`joint_bound_codes` by name: ``"acceleration"``, ``"speed"``, ``"position"``
    or ``"unbounded"`` per joint (lower, upper); the arguments are its.
    """
    lo, hi = joint_bound_codes(robot, limits, arm, dt, previous)
    return [(BOUND_KINDS[a], BOUND_KINDS[b]) for a, b in zip(lo.tolist(), hi.tolist(), strict=True)]


def _bound_rows(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    B: np.ndarray | None,
    inv_sqrt_w: np.ndarray,
    dt: float | None,
    previous: np.ndarray,
    s_cap: float = math.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[str, str, str]], np.ndarray,
           np.ndarray]:  # fmt: skip
    """The stack's limits as lo <= A u <= hi on u (q̇ = B W^-1/2 u), with row labels
    (:func:`saturated_labels`' (name, what bounds it below, above)),
    which rows are soft (:attr:`wmra.limits.Limit.soft`) and from which level each row
    binds (:meth:`Stack.first_level`).

    Each limit gives lo ≤ A_q q̇ ≤ hi for the state, period and previous velocity
    (:mod:`wmra.limits`); the joint kinds as one row per joint (:func:`joint_rows`), the
    others as they are. On u the rows are A_q B W^(−½).
    """
    M = (np.eye(robot.nv) if B is None else B) * inv_sqrt_w[None, :]
    state = kin.state
    # the joint kinds combined: never crossed (rate_bounds' precedence), so hard
    joint_inputs = _joint_inputs(robot, stack.limits)  # combined once for rows and labels
    rows: list[tuple[Limit | str | None, LimitRows]] = [
        (None, _joint_rows(robot, joint_inputs, state, dt, previous))
    ]
    # the stack-wide platform kinds combined, where the first of them stands
    platform_inputs = _platform_inputs(stack)
    platform_codes = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    for lim in stack.limits:
        if isinstance(lim, JOINT_KINDS):
            continue
        if isinstance(lim, PLATFORM_KINDS) and stack.first_level(lim) == 0:
            if platform_inputs is not None:
                plat, *codes = platform_rows(robot, platform_inputs, dt, previous, s_cap)
                rows.append(("platform", plat))
                platform_codes = (codes[0], codes[1])
                platform_inputs = None  # once
            continue
        if _takes_kinematics(type(lim)):  # a limit of the kinematics (manipulability)
            rows.append((lim, lim.rows(robot, state, dt, previous, kin=kin)))
        elif _takes_previous(type(lim)):
            rows.append((lim, lim.rows(robot, state, dt, previous)))
        else:
            rows.append((lim, lim.rows(robot, state, dt)))
    rows = [(lim, r) for lim, r in rows if r.A.shape[0]]
    if not rows:
        empty = np.zeros(0, dtype=np.int64)
        return np.zeros((0, M.shape[1])), np.zeros(0), np.zeros(0), [], np.zeros(0, bool), empty
    A = np.vstack([r.A for _, r in rows]) if len(rows) > 1 else rows[0][1].A
    lo = np.concatenate([r.lo for _, r in rows]) if len(rows) > 1 else rows[0][1].lo
    hi = np.concatenate([r.hi for _, r in rows]) if len(rows) > 1 else rows[0][1].hi
    row_from = np.concatenate([np.full(r.A.shape[0], 0 if lim is None or isinstance(lim, str)
                                       else stack.first_level(lim), dtype=np.int64)
                               for lim, r in rows])  # fmt: skip
    if stack.bounds != "sns":  # labels and soft rows matter to saturation only
        return A @ M, lo, hi, [], np.zeros(0, bool), row_from
    below, above = _bound_codes(robot, joint_inputs, state.arm, dt, previous)
    kinds = {name: (BOUND_KINDS[a], BOUND_KINDS[b])
             for name, a, b in zip(robot.arm_joints, below, above, strict=True)}  # fmt: skip
    labels = []
    for lim, r in rows:
        for i in range(r.A.shape[0]):
            if lim is None:
                labels.append((r.labels[i], *kinds[r.labels[i]]))
            elif isinstance(lim, str):  # the platform's rows: acceleration or speed
                c = PLATFORM_ROWS.index(r.labels[i])
                below_c, above_c = platform_codes[0][c], platform_codes[1][c]
                labels.append((r.labels[i], BOUND_KINDS[below_c], BOUND_KINDS[above_c]))
            else:
                labels.append((r.label(i, lim.name), "", ""))
    # the platform's rows are soft, as its acceleration bounds and speed caps are
    soft = np.concatenate([np.full(r.A.shape[0], isinstance(lim, str) or bool(
        lim is not None and lim.soft)) for lim, r in rows])  # fmt: skip
    return A @ M, lo, hi, labels, soft, row_from


def saturated_labels(
    robot: MobileManipulator, side: np.ndarray, labels: list[tuple[str, str, str]]
) -> tuple[str, ...]:
    """Labels of the rows at a bound after one level, each once, e.g. ``"elbow
    acceleration (upper)"``, ``"left wheel speed (lower)"``: the arm joints in their order,
    then :data:`ROW_ORDER`, then any other limit's rows in row order.

    Args:
        robot: The robot.
        side: Per bound row +1 / −1 at its upper / lower bound, 0 inside.
        labels: Per bound row (name, what sets its lower bound, its upper bound); a joint
            row's are :func:`joint_bound_kinds`' (the name then says which bound binds),
            another row's are empty.
    """
    order = {name: k for k, name in enumerate((*robot.arm_joints, *ROW_ORDER))}
    found: dict[str, tuple[int, int]] = {}
    for i in np.flatnonzero(side).tolist():
        rank = order.get(labels[i][0], len(order))
        found.setdefault(row_label(labels[i], int(side[i])), (rank, i))
    return tuple(sorted(found, key=found.__getitem__))


def held_row(
    robot: MobileManipulator, side: np.ndarray, labels: list[tuple[str, str, str]]
) -> np.ndarray:
    """The rows at a bound after one level as a run log's ``held`` row
    (:func:`wmra.solver.report.held_codes`' layout, from the rows' own (name, below,
    above) rather than their labels): one slot per arm joint, then per :data:`ROW_ORDER`
    name; 0 inside, ±k at the upper / lower bound, on a joint k the code of the bound
    that set that side (:data:`wmra.limits.rate_bounds.BOUND_KINDS`: 1 acceleration, 2
    speed, 3 position), else 1. Rows of other limits are left out.

    Args:
        robot: The robot.
        side: Per bound row +1 / −1 at its upper / lower bound, 0 inside.
        labels: Per bound row (name, what sets its lower bound, its upper bound), as
            :func:`saturated_labels` takes them.
    """
    slots = {name: k for k, name in enumerate((*robot.arm_joints, *ROW_ORDER))}
    out = np.zeros(len(slots))
    for i in np.flatnonzero(side).tolist():
        name, below, above = labels[i]
        kind = above if side[i] > 0 else below
        if name not in slots:  # a row of its own named with its kind ("platform speed")
            head, _, tail = name.rpartition(" ")
            if head in KIND_ROWS and tail in BOUND_KINDS[1:]:
                name, kind = head, tail
        if name in slots:
            out[slots[name]] = np.sign(side[i]) * (BOUND_KINDS.index(kind) if kind else 1)
    return out


def row_label(label: tuple[str, str, str], side: int) -> str:
    """A bound row's label at a side (+1 upper, −1 lower): its name, what sets that bound
    if known, and the side, e.g. ``"elbow acceleration (upper)"``, ``"left wheel speed
    (lower)"``.
    """
    name, below, above = label
    kind = above if side > 0 else below
    return (f"{name} {kind}" if kind else name) + (" (upper)" if side > 0 else " (lower)")


def _sns(
    J: np.ndarray,
    rdot: np.ndarray,
    starts: np.ndarray,
    damping: tuple[np.ndarray, np.ndarray, np.ndarray],
    inv_sqrt_w: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    give_way: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """:func:`wmra.solver.sns.sns_levels` on the stacked levels: (u, N, info, partial,
    scales, side, relaxation); ``bounds`` is (A, lo, hi, soft, row_from) of
    :func:`_bound_rows`; lo and hi widened (or eased, for a level's rows) in place where
    they had to be; ``give_way`` is (prev_u, inertia), the previous velocity in the
    solver's variables and each variable's weight of its change in level 1's give-way.
    """
    A, lo, hi, soft, row_from = bounds
    if not row_from.any():  # every row binds every level: sns_levels' short form
        row_from = np.zeros(0, dtype=np.int64)
    K, dim, R = starts.size - 1, inv_sqrt_w.size, lo.size
    u, N = np.empty(dim), np.empty((dim, dim))
    info, partial = np.zeros((K, 3)), np.zeros((K + 1, dim))
    scales, side = np.ones(K), np.zeros((K, R), dtype=np.int64)
    kinds, a, b = damping
    _, relaxation = sns.sns_levels(J, rdot, starts, kinds, a, b, inv_sqrt_w,
                                   np.ascontiguousarray(A), lo, hi, soft, partial, info,
                                   scales, side, u, N, row_from,
                                   *give_way)  # fmt: skip
    return u, N, info, partial, scales, side, float(relaxation)


def damping_kinds(levels: tuple[Level, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each level's damping as the core reads it: (kind, a, b) per level.

    None → (NONE, 0, 0); a constant k → (CONST, k, 0); :class:`SRDamping` →
    (SR, k0, w0).
    """
    kinds, a, b = [], [], []
    for lv in levels:
        if lv.damping is None:
            kinds.append(core.NONE), a.append(0.0), b.append(0.0)
        elif isinstance(lv.damping, SRDamping):
            kinds.append(core.SR), a.append(lv.damping.k0), b.append(lv.damping.w0)
        else:
            kinds.append(core.CONST), a.append(float(lv.damping)), b.append(0.0)
    return np.array(kinds, dtype=np.int64), np.array(a), np.array(b)


def _prioritised(
    J: np.ndarray,
    rdot: np.ndarray,
    starts: np.ndarray,
    damping: tuple[np.ndarray, np.ndarray, np.ndarray],
    inv_sqrt_w: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`wmra.solver.core.prioritised` on the stacked levels: (u, N, info, partial),
    info[k] = (damping, manipulability, rank) of level k, partial[k] the solution after it
    (one spare row for the gradient term).
    """
    K, dim = starts.size - 1, inv_sqrt_w.size
    u, N = np.empty(dim), np.empty((dim, dim))
    info, partial = np.zeros((K, 3)), np.zeros((K + 1, dim))
    kinds, a, b = damping
    core.prioritised(J, rdot, starts, kinds, a, b, inv_sqrt_w, partial, info, u, N)
    return u, N, info, partial


def solve(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    *,
    dt: float | None = None,
    previous: np.ndarray | None = None,
    predicted: np.ndarray | None = None,
) -> tuple[np.ndarray, SolveReport]:
    """Velocity that executes a stack of tasks at one state.

    On a track under ``curvature="period"`` the basis averages the curvature over the
    step's own travel: solved again where the first solve's Ṡ dt makes the platform turn
    by other than the track (:class:`wmra.bases.TrackConstraint`,
    :func:`wmra.solver._track_eval.next_travel`); the report says which travel
    (:attr:`SolveReport.travel`).

    Args:
        robot: The robot.
        kin: ``robot.forward(state)`` of the current state (forward kinematics once).
        stack: Tasks in priority order and solver options.
        dt: Control period [s]; if given, the position and acceleration limits bound the
            step and reports predict each level's error after it.
        previous: The velocity commanded in the period before ``[θ̇.., Ṡ, φ̇]``
            [rad/s, m/s, rad/s], for the acceleration limits (None: at rest).
        predicted: Where the previous step's first-order model put the tool [m] (its
            report's ``predicted_ee``), for ``Stack(second_order=True)``; None: no
            second-order feed-forward this step.

    Returns:
        ``(qdot, report)``: ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` [rad/s, m/s, rad/s] and a
        :class:`SolveReport`.
    """
    if kin.robot is not robot:
        raise InvalidValueError("kin was computed for another robot")
    kin._fresh()
    prev = np.zeros(robot.nv) if previous is None else np.asarray(previous, dtype=float)
    if prev.shape != (robot.nv,) or not np.all(np.isfinite(prev)):
        raise InvalidValueError(
            f"previous must be {robot.nv} finite velocities [θ̇.., Ṡ, φ̇], got {previous!r}"
        )
    terms = [_level_terms(level, kin, dt) for level in stack.active_levels]
    delta = _second_order(robot, kin, stack, terms, dt, predicted)
    qdot, report, track = _solve_on(robot, kin, stack, terms, dt, prev)
    extra: dict[str, object] = dict(track, second_order=delta)
    if dt is not None:
        x_next = np.empty(3)
        predict_position(np.ascontiguousarray(kin.T_world_ee.homogeneous),
                         np.ascontiguousarray(kin.J_world_ee), qdot, float(dt), x_next)  # fmt: skip
        extra["predicted_ee"] = x_next
    return qdot, replace(report, **extra)  # type: ignore[arg-type]


def _second_order(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    terms: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    dt: float | None,
    predicted: np.ndarray | None,
) -> np.ndarray:
    """``Stack(second_order=True)``: the tool's gap δ to the previous step's prediction
    (:func:`wmra.tasks.end_effector.tool_gap`), taken off the position rows' ṙ of the
    end-effector tasks on the robot's end-effector, in ``terms``; returns δ [m] (0: none).
    """
    delta = np.zeros(3)
    if predicted is None:
        return delta
    x_hat = np.asarray(predicted, dtype=float)
    if x_hat.shape != (3,) or not np.all(np.isfinite(x_hat)):
        raise InvalidValueError(f"predicted must be 3 finite positions [m], got {predicted!r}")
    if not stack.second_order or dt is None or dt <= 0:
        return delta
    if not tool_gap(np.ascontiguousarray(kin.T_world_ee.homogeneous), x_hat, delta):
        return delta
    for level, (_, _, rdot) in zip(stack.active_levels, terms, strict=True):
        _apply_second_order(robot, level, rdot, delta, float(dt))
    return delta


def _apply_second_order(
    robot: MobileManipulator, level: Level, rdot: np.ndarray, delta: np.ndarray, dt: float
) -> None:
    """ṙ −= δ/dt on the position rows of the level's end-effector tasks on the robot's
    end-effector (:func:`wmra.tasks.end_effector.second_order_rows`), in place.
    """
    r0 = 0
    for task in level.tasks:
        if isinstance(task, EndEffectorTask) and task.frame in (None, robot.ee_frame):
            second_order_rows(task.row_index, delta, dt, rdot[r0 : r0 + task.dim])
        r0 += task.dim


def _solve_on(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    terms: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    dt: float | None,
    prev: np.ndarray,
) -> tuple[np.ndarray, SolveReport, dict[str, float]]:
    """:func:`_solve_in` with the stack's basis, on a track at the step's own travel
    (the search of :func:`solve`); the track's report fields.
    """
    track = stack.basis
    if track is None:
        return (*_solve_in(robot, kin, stack, terms, None, dt, prev), {})
    travel = track.travel(robot, dt, prev)
    B = track.basis(kin, travel)
    s_cap = turn_cap(stack, robot, kin.state, dt, prev)  # once per step: the state's
    qdot, report = _solve_in(robot, kin, stack, terms, B, dt, prev, s_cap)
    if dt is None:
        return qdot, report, {"travel": travel}
    s, n = track.arclength(kin.state), robot.n
    if track.curvature != "period":
        gap = track.heading_gap(s, B[n + 1, n], float(qdot[n]) * dt)
        return qdot, report, {"travel": travel, "heading_gap": gap}
    memo, solves = np.full(4, np.nan), 1
    while True:
        gap = track.heading_gap(s, B[n + 1, n], float(qdot[n]) * dt)
        nxt, stop = next_travel(memo, travel, float(qdot[n]) * dt, gap, solves, track.travel_solves)
        if stop and nxt == travel:
            break
        travel, B = nxt, track.basis(kin, nxt)
        qdot, report = _solve_in(robot, kin, stack, terms, B, dt, prev, s_cap)
        solves += 1
        if stop:  # the search's best travel, solved again
            gap = track.heading_gap(s, B[n + 1, n], float(qdot[n]) * dt)
            break
    return qdot, report, {"travel": travel, "heading_gap": gap, "travel_solves": solves}


def _solve_in(
    robot: MobileManipulator,
    kin: Kinematics,
    stack: Stack,
    terms: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    B: np.ndarray | None,
    dt: float | None,
    prev: np.ndarray,
    s_cap: float = math.inf,
) -> tuple[np.ndarray, SolveReport]:
    """:func:`solve` in the basis B (None: none), the levels' (e, J, ṙ) given; on a
    track ``s_cap`` [m/s] the speed its turns ahead allow (:func:`turn_cap`).
    """
    levels = stack.active_levels
    dim = robot.nv if B is None else B.shape[1]
    errors = [e for e, _, _ in terms]
    Js_full = [J for _, J, _ in terms]
    rdots = [rdot for _, _, rdot in terms]
    Js = [J if B is None else J @ B for J in Js_full]
    J_all = np.ascontiguousarray(np.vstack(Js))
    rdot_all = np.concatenate(rdots)
    starts = np.concatenate([[0], np.cumsum([J.shape[0] for J in Js])]).astype(np.int64)
    damping = damping_kinds(levels)

    weights = np.ones(dim)
    use_sns = stack.bounds == "sns"
    if not use_sns or stack.weighting is not None:
        u, N, info, partial = _prioritised(J_all, rdot_all, starts, damping, weights)
    if stack.weighting is not None:
        # Eq. 4.24 decided on the unweighted candidate: weight joints moving outward
        candidate = u if B is None else B @ u
        w_full = stack.weighting.weights(robot, kin.state, candidate)
        weights = w_full if B is None else np.concatenate([w_full[: robot.n], [1.0]])
        if not use_sns:
            u, N, info, partial = _prioritised(
                J_all, rdot_all, starts, damping, 1.0 / np.sqrt(weights)
            )
    inv_sqrt_w = 1.0 / np.sqrt(weights)
    K = len(levels)
    n_terms = K
    A, lo, hi, labels, soft, row_from = _bound_rows(robot, kin, stack, B, inv_sqrt_w, dt, prev,
                                                    s_cap)  # fmt: skip
    A = np.ascontiguousarray(A)
    term_scale = np.ones(K + 1)
    relaxation, side = 1.0, np.zeros((K, lo.size), dtype=np.int64)
    if use_sns:  # every level saturated in the null space (wmra.solver.sns)
        # level 1's give-way keeps the platform's speed on a track (Stack.give_way_inertia:
        # 0 elsewhere); it weighs the change from the previous period, so needs a period
        inertia = np.zeros(dim)
        inertia[robot.n] = stack.give_way_inertia if dt is not None else 0.0
        prev_u = prev[:dim] / inv_sqrt_w  # q̇ = B (W^-½ u); B's first n + 1 rows are I
        u, N, info, partial, scales, side, relaxation = _sns(
            J_all,
            rdot_all,
            starts,
            damping,
            inv_sqrt_w,
            (A, lo, hi, soft, row_from),
            (prev_u, inertia),
        )
        term_scale[:K] = scales
        if relaxation > 1.0:
            logger.debug("bounds widened by %.3g to be met at %r", relaxation, kin.state)

    objective_value = gradient = None
    if stack.uses_objective:
        objective_value, gradient = _objective_gradient(robot, kin, stack, B, np.vstack(Js_full))
        h = N @ (stack.objective.gain * inv_sqrt_w * gradient)
        if use_sns:  # the gradient term in the freedom the bounds leave
            # it sets the free part of the velocity to h (replacing N u, left there by
            # saturated and acceleration-bounded rows) rather than adding to it: added,
            # it would build up over the periods under the acceleration bounds
            h = h - N @ u
            h, c = sns.gradient_term(A, lo, hi, u, N, h)
            term_scale[K] = c
            h = c * h
        u = u + h
        partial[K] = u
        n_terms = K + 1

    if use_sns and lo.size:  # the joints' rows exactly, not to round-off
        sns.clamp_box_rows(A, lo, hi, u)

    if use_sns:
        scale = float(term_scale[0])
    else:  # the limits: the lowest-priority terms give way first (core.give_way)
        u, scale = core.give_way(A, lo, hi, u, partial, n_terms, term_scale)
    qdot_s = inv_sqrt_w * u
    qdot = qdot_s if B is None else B @ qdot_s
    if not np.all(np.isfinite(qdot)):
        raise InvalidValueError("the solve produced a non-finite velocity")

    reports = []
    tol = stack.tolerance
    for i, (level, e, J, rdot, (k, w, rank)) in enumerate(
        zip(levels, errors, Js, rdots, info.tolist(), strict=True)
    ):
        reports.append(
            LevelReport.of(
                level,
                e,
                rdot,
                J @ qdot_s,
                dt=dt,
                tolerance=tol,
                damping=k,
                manipulability=w,
                rank=int(rank),
                scale=scale if i == 0 else float(term_scale[i]),
                saturated=saturated_labels(robot, side[i], labels) if use_sns else (),
                held=held_row(robot, side[i], labels) if use_sns else None,
                unweighted_manipulability=(
                    manipulability(J) if i == 0 and np.any(weights != 1.0) else None
                ),
            )
        )
    report = SolveReport(
        levels=reports,
        scale=scale,
        weights=weights,
        objective=objective_value,
        gradient=gradient,
        qdot_reduced=qdot_s,
        objective_scale=float(term_scale[K]) if stack.uses_objective else 1.0,
        bounds=stack.bounds,
        relaxation=relaxation,
    )
    return qdot, report
