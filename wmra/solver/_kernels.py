"""Compiled kernels of the fast path (:class:`wmra.solver.fast.FastSolver`).

Plain loops over small dense arrays, compiled by numba when it is installed (the ``fast``
extra) and run as ordinary Python otherwise (same results, only slow). Each function
mirrors a piece of :func:`wmra.solver.solve` and its tasks; ``tests/test_fast.py``
checks that they agree with it to round-off.

Conventions: a Jacobian is (rows, nv) over ``[θ̇_1..θ̇_n, Ṡ, φ̇]``, world-aligned;
``ROWS`` order x, y, z, wx, wy, wz.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import HAVE_NUMBA, drop_stale_cache, njit
from ..limits import rate_bounds
from ..limits.rate_bounds import TURN_SAMPLES as _TURN_SAMPLES
from ..limits.rate_bounds import joint_rate_bounds as _joint_rate_bounds
from ..limits.rate_bounds import joint_rate_interval as _joint_rate_interval
from ..limits.rate_bounds import jump_speed_bound as _jump_speed_bound
from ..limits.rate_bounds import platform_rate_interval as _platform_rate_interval
from ..limits.rate_bounds import position_rate_bounds as _position_rate_bounds
from ..limits.rate_bounds import turn_point as _turn_point
from ..limits.rate_bounds import turn_reach as _turn_reach
from ..limits.rate_bounds import turn_speed_cap as _turn_speed_cap
from ..limits.rate_bounds import turns_out_of_reach as _turns_out_of_reach
from ..tasks import end_effector, platform, pointing, spherical, task, track_progress
from ..tasks.end_effector import end_effector_rows, predict_position, second_order_rows, tool_gap
from ..tasks.platform import PLATFORM_TARGET, platform_rows
from ..tasks.pointing import pointing_rows
from ..tasks.spherical import spherical_rows
from ..tasks.task import catch_up_feedback as _catch_up_feedback
from ..tasks.track_progress import progress_rows
from . import _fk as _fk_mod
from . import _gradients, _track_eval, core, feasible, inside, plan, sns
from ._fk import CF_JOINT, CI_HEADER, fk_kernel, kin_size
from ._fk import fk as _fk
from ._gradients import arm_gradient as _arm_gradient
from ._gradients import manipulability as _manip
from ._gradients import measure_gradient as _measure_gradient
from ._track_eval import (
    TRACK_SINE,
    heading_gap,
    max_curvature,
    mean_curvature,
    next_travel,
    piece_curvature,
    piece_start,
    track_eval,
)
from .core import give_way as _give_way
from .core import joint_limit_weights as _joint_limit_weights
from .core import mv as _mv
from .core import prioritised as _prioritised
from .plan import unpack
from .sns import clamp_box_rows as _clamp_box_rows
from .sns import gradient_term as _gradient_term
from .sns import sns_levels as _sns_levels

# this file's kernels compile core's functions into themselves: a change there must
# recompile them (numba checks only this file's stamp)
drop_stale_cache(
    __file__,
    [core.__file__, sns.__file__, feasible.__file__, inside.__file__, rate_bounds.__file__,
     __file__, _fk_mod.__file__,
     _gradients.__file__, _track_eval.__file__, end_effector.__file__, platform.__file__,
     spherical.__file__, track_progress.__file__, pointing.__file__, plan.__file__,
     task.__file__],
)  # fmt: skip

__all__ = [
    "CF_JOINT",
    "CI_HEADER",
    "EE_TARGET",
    "HAVE_NUMBA",
    "KINDS",
    "PLATFORM_TARGET",
    "fk_kernel",
    "fk_step_kernel",
    "kin_size",
    "mean_curvature",
    "out_layout",
    "out_size",
    "row_size",
    "run_kernel",
    "step_kernel",
    "track_eval",
    "turn_cap_on_track",
]

# task kinds, and the number of target values each reads from ``tgt``
#: task kinds, each the branch of the task loop that calls that kind's row function (the
#: codes are the task modules' own ``KIND``)
EE, SPHERICAL, PLATFORM, PROGRESS = end_effector.KIND, spherical.KIND, platform.KIND, \
    track_progress.KIND  # fmt: skip
POINTING = pointing.KIND
KINDS = frozenset((EE, SPHERICAL, PLATFORM, PROGRESS, POINTING))
EE_TARGET = 16  # T_world_target, row-major [m]
# manipulability measures of the objective
ARM, EE_MEASURE, STACK = 0, 1, 2


def out_layout(nv: int, K: int, M: int) -> dict[str, slice]:
    """The fields of :func:`step_kernel`'s ``out`` array, in the order ``_solve`` writes
    them: q̇ (nv), per row e, ṙ and J q̇ (M each), per level (k, w, rank) (3 K), each
    term's scale (K + 1), level 1's uniform scale, the objective's value, the weights
    (the solver's dim, padded to nv), per level the side each bound row was saturated at
    (K × (n + 6): +1 upper, −1 lower, 0; rows: the arm joints, the left and right wheel,
    the platform speed and yaw rate, the track extent, the manipulability floor), the
    bounds' relaxation
    (1: met as given), and on a track the travel its basis averaged the curvature over
    [m], the heading gap [rad] and the solves of its travel search
    (:func:`wmra.solver._track_eval.next_travel`); before them the tool's gap δ fed
    forward [m] and where the step's first-order model puts the tool [m]
    (``Stack(second_order=True)``; NaN without a period). The one decoder of ``out``
    (:meth:`wmra.solver.fast.FastSolver.result`, ``log_values``).
    """
    # the last three stay last: the kernel reads them from the end of ``out`` (``_tail``)
    sizes = {"qdot": nv, "error": M, "desired": M, "achieved": M, "info": 3 * K,
             "term_scale": K + 1, "scale": 1, "objective": 1, "weights": nv,
             "saturated": K * (nv + 4), "relaxation": 1, "second_order": 3,
             "predicted": 3, "track": 3}  # fmt: skip
    layout, p = {}, 0
    for name, size in sizes.items():
        layout[name] = slice(p, p + size)
        p += size
    return layout


def out_size(nv: int, K: int, M: int) -> int:
    """Length of the ``out`` array of :func:`step_kernel`."""
    return out_layout(nv, K, M)["track"].stop


@njit(cache=True)
def step_kernel(J_ee_pin, J_p_pin, T_ee, T_p, arm, base, prev, tgt, gff, dt, ip, fp, anc, tk, tf,
                pred, J, out):  # fmt: skip
    """One solve from Pinocchio's kinematics: :func:`_solve` on the Jacobians' columns
    ``v_cols`` (``J_ee_pin``, ``J_p_pin``: world-aligned, over Pinocchio's velocity).
    """
    v_cols = unpack(ip, fp).v_cols
    nv = v_cols.size
    J_ee = np.empty((6, nv))
    J_p = np.empty((6, nv))
    for r in range(6):
        for j in range(nv):
            J_ee[r, j] = J_ee_pin[r, v_cols[j]]
            J_p[r, j] = J_p_pin[r, v_cols[j]]
    return _solve(J_ee, J_p, T_ee, T_p, arm, base, prev, tgt, gff, dt, ip, fp, anc, tk, tf, pred, J,
                  out)  # fmt: skip


@njit(cache=True, inline="always")
def _bound_rows(arm, prev, dt, p, isw, dim, kappa, s_now, s_cap, floor_w, floor_g):
    """The plan's limits as lo ≤ A u ≤ hi on the solver's u: one row per arm joint (its
    speed cap, acceleration and, with dt > 0, position limits braking at that
    acceleration: :func:`wmra.limits.joint_rate_bounds`), the left and right wheel, the
    platform's speed and yaw rate (their acceleration bounds around ``prev`` and their
    caps: :func:`wmra.limits.rate_bounds.platform_rate_interval`), with a
    track extent the rate along the track at arc length ``s_now`` [m]
    (:class:`wmra.limits.TrackExtentLimit`) and the speed ``s_cap`` [m/s] its turns ahead
    allow (:func:`_turn_cap`, with the forward cap), and with a manipulability floor its row
    ∇w · q̇ ≥ −(w − w_min)/τ (:class:`wmra.limits.ManipulabilityLimit`; w, ∇w:
    ``floor_w``, ``floor_g``, from :func:`_floor_gradient`); unbounded rows keep ±inf.
    """
    n = p.n
    floor = p.manip_floor > 0.0
    extent = p.extent_length > 0.0
    R = n + 4 + (1 if extent else 0) + (1 if floor else 0)
    A = np.zeros((R, dim))
    lo = np.empty(R)
    hi = np.empty(R)
    _joint_rate_bounds(arm, prev, p.caps, p.q_lo, p.q_hi, p.use_positions, p.accel, dt, lo,
                       hi)  # fmt: skip
    for i in range(n):
        A[i, i] = isw[i]
    W = p.wheel_matrix
    for w_i in range(2):
        r = n + w_i
        if p.use_basis:  # the wheels of Ṡ and φ̇ = κ Ṡ
            A[r, n] = (W[w_i, 0] + W[w_i, 1] * kappa) * isw[n]
        else:
            A[r, n] = W[w_i, 0] * isw[n]
            A[r, n + 1] = W[w_i, 1] * isw[n + 1]
        lo[r], hi[r] = -p.wheel_cap, p.wheel_cap
    A[n + 2, n] = isw[n]  # Ṡ
    if p.use_basis:  # φ̇ = κ Ṡ
        A[n + 3, n] = kappa * isw[n]
    else:
        A[n + 3, n + 1] = isw[n + 1]
    for c in range(2):  # the acceleration bound around the previous rate, then the cap
        cap = min(p.platform_caps[0], s_cap) if c == 0 else p.platform_caps[1]
        lo[n + 2 + c], hi[n + 2 + c], _, _ = _platform_rate_interval(
            prev[n + c], cap, p.platform_accel[c], dt
        )
    r = n + 4
    if extent:  # Ṡ, braking before either end (the same rows as TrackExtentLimit's)
        A[r, n] = isw[n]
        lo[r], hi[r] = -math.inf, math.inf
        if dt > 0.0:
            lo[r], hi[r] = _position_rate_bounds(s_now, 0.0, p.extent_length, p.extent_decel,
                                                 dt)  # fmt: skip
        r += 1
    if floor:
        for j in range(dim):
            A[r, j] = floor_g[j] * isw[j]
        lo[r], hi[r] = -(floor_w - p.manip_floor) / p.manip_recovery, math.inf
    return A, lo, hi


@njit(cache=True, inline="always")
def _turn_cap(tk, tf, s, prev, dt, p):
    """On a track, the platform's speed cap along it [m/s] from the turns ahead
    (:func:`turn_cap_on_track`); inf without a track.
    """
    if not p.use_basis:
        return math.inf
    return turn_cap_on_track(tk, tf, s, prev[p.n], p.platform_caps[1], p.platform_accel[1],
                             p.platform_accel[0], dt)  # fmt: skip


@njit(cache=True)
def turn_cap_on_track(tk, tf, s, speed, yaw_cap, yaw_accel, accel, dt):
    """The platform's speed cap along the compiled track ``tk``, ``tf`` [m/s] at arc
    length ``s`` [m] from the turns ahead: the least of what its yaw rate cap
    (``yaw_cap`` [rad/s]; :func:`wmra.limits.rate_bounds.turn_speed_cap` on the
    curvature at the samples ``turn_point``) and its yaw acceleration bound at the
    curvature jumps (``yaw_accel`` [rad/s²]; :func:`~wmra.limits.rate_bounds.
    junction_speed_cap`) call for braking at ``accel`` [m/s²], from the previous speed
    along it ``speed`` [m/s] over the period ``dt`` [s]; inf without a period, the
    bounds or motion (also for :class:`~wmra.solver.fast.FastSolver`'s report).
    """
    if dt <= 0.0 or speed == 0.0 or not math.isfinite(accel):
        return math.inf
    cap = _junction_cap(tk, tf, s, speed, yaw_accel, accel, dt)
    if not math.isfinite(yaw_cap):
        return cap
    if _turns_out_of_reach(max_curvature(tk, tf), speed, yaw_cap, accel, dt):
        return cap
    reach = _turn_reach(speed, accel, dt)
    kappas = np.empty(_TURN_SAMPLES)
    for j in range(_TURN_SAMPLES):
        kappas[j] = track_eval(tk, tf, _turn_point(s, reach, j))[3]
    return min(cap, _turn_speed_cap(kappas, reach, yaw_cap, accel, dt))


@njit(cache=True, inline="always")
def _junction_cap(tk, tf, s, speed, yaw_accel, accel, dt):
    """:func:`wmra.limits.rate_bounds.junction_speed_cap` on a compiled track: the least
    :func:`~wmra.limits.rate_bounds.jump_speed_bound` over the joints of its pieces
    whose curvatures differ, read in place (the track's ``curvature_jumps``, without
    building the list each step); inf on a sine track or without the yaw acceleration
    bound.
    """
    if tk[0] == TRACK_SINE or not math.isfinite(yaw_accel):
        return math.inf
    cap = math.inf
    for j in range(1, tk[1]):
        dk = piece_curvature(tf, j) - piece_curvature(tf, j - 1)
        if dk != 0.0:
            cap = min(cap, _jump_speed_bound(piece_start(tf, j), dk, s, speed, yaw_accel,
                                             accel, dt))  # fmt: skip
    return cap


@njit(cache=True, inline="always")
def _side_slot(i, n, extent):
    """Where bound row i's side goes in ``out``: the rows of :func:`_bound_rows` in fixed
    slots (n arm joints, two wheels, platform speed and yaw rate, the track extent, the
    manipulability floor), whichever of the last two the plan has.
    """
    if i < n + 4 or extent:
        return i
    return i + 1


@njit(cache=True, inline="always")
def _floor_gradient(J_ee, p, anc, dim, kappa):
    """The manipulability floor's w and ∇w (:func:`_bound_rows`); (0, empty) without one."""
    if p.manip_floor > 0.0:
        return _arm_gradient(J_ee, p.manip_rows, p.n, anc, dim, p.use_basis, kappa)
    return 0.0, np.zeros(0)


@njit(cache=True, inline="always")
def _same_rows(a, b):
    """Whether two row lists are the same."""
    if a.size != b.size:
        return False
    for i in range(a.size):
        if a[i] != b[i]:
            return False
    return True


@njit(cache=True, inline="always")
def _objective_gradient(J, J_ee, p, anc, dim, kappa, dkappa, floor_w, floor_g):
    """The objective's manipulability and its gradient over the solver's dim directions
    (the plan's measure: of the arm, of the end-effector rows or of the stack); the
    floor's (``floor_w``, ``floor_g``) when it is the same measure of the same rows.
    """
    n, nv, m_obj, obj_rows = p.n, p.nv, p.objective_size, p.objective_rows
    if p.measure == ARM:
        if p.manip_floor > 0.0 and _same_rows(obj_rows, p.manip_rows):
            return floor_w, floor_g
        return _arm_gradient(J_ee, obj_rows, n, anc, dim, p.use_basis, kappa)
    if p.measure == STACK:
        Jm = J
    else:
        Jm = np.empty((m_obj, nv))
        for i in range(m_obj):
            for j in range(nv):
                Jm[i, j] = J_ee[obj_rows[i], j]
    return _measure_gradient(Jm, obj_rows, J_ee, p.rot_cols, anc, p.use_basis, kappa, dkappa)


@njit(cache=True, inline="always")
def _tail(out):
    """Views of ``out``'s last fields (:func:`out_layout`): the tool's gap δ fed forward,
    where the step puts the tool, and the track's (travel, heading gap, solves).
    """
    R = out.size
    return out[R - 9 : R - 6], out[R - 6 : R - 3], out[R - 3 :]


@njit(cache=True)
def _solve(J_ee, J_p, T_ee, T_p, arm, base, prev, tgt, gff, dt, ip, fp, anc, tk, tf, pred, J,
           out):  # fmt: skip
    """One solve of an end-effector / spherical / platform stack (``solve`` with its
    tasks); True when the velocity is finite.

    Args:
        J_ee: World-aligned Jacobian of E over ``[θ̇.., Ṡ, φ̇]`` (6 × nv).
        J_p: The same for the platform frame P.
        T_ee: World placement of E (4 × 4) [m].
        T_p: World placement of P (4 × 4) [m].
        arm: Arm positions (n,) [rad].
        base: Platform pose (x, y, φ) [m, m, rad]; with a track basis also the arc length
            s [m], the curvature κ(s) [1/m] and dκ/ds [1/m²] at the platform.
        prev: The velocity commanded in the period before (nv) [rad/s, m/s, rad/s],
            for the acceleration bounds.
        tgt: Every task's target, in task order (``EE_TARGET`` values for an end-effector
            task, one per row for a spherical task, ``PLATFORM_TARGET`` for a platform
            task).
        gff: (4, M): per task row the gain [1/s], the feed-forward [row units / s] and
            the catch-up cap's speed [row units / s] and acceleration (0: no cap)
            [row units / s²] (:attr:`wmra.tasks.Task.catch_up`).
        dt: Control period [s] (≤ 0: none).
        ip: The plan's integers (:func:`wmra.solver.plan.pack`).
        fp: The plan's floats.
        anc: (nv, nv): velocity column k moves with (is, or is an ancestor of) column c.
        tk: The compiled track's integers (:func:`track_eval`; empty without a track).
        tf: Its floats.
        pred: Where the previous step's first-order model put the tool (3,) [m] (NaN:
            none), for ``Stack(second_order=True)``.
        J: (M, nv) output: the task rows' Jacobian (full velocity space).
        out: Output (``out_size``, fields by :func:`out_layout`).

    With a track basis the solve runs in ``[θ̇.., Ṡ]`` on J B, B = [[I, 0], [0, 1],
    [0, κ]] (``TrackConstraint``), and q̇ = B q̇_AS. Under ``curvature="period"`` κ is
    the mean over the step's own travel: the level solves run again at another travel
    where the first one's Ṡ dt turns the platform by other than the track
    (:func:`wmra.solver._track_eval.next_travel`, as :func:`wmra.solver.solve`).
    """
    p = unpack(ip, fp)  # the plan, by name
    n = p.n
    for i in range(p.nv):  # NaN bounds would compare False and pass every fit test
        if not math.isfinite(prev[i]):
            return False
    e, rdot = _task_rows(J_ee, J_p, T_ee, T_p, base, tgt, gff, dt, p, J)
    delta, x_next, track = _tail(out)
    track[0], track[1], track[2] = 0.0, 0.0, 1.0
    for a in range(3):
        delta[a] = 0.0
    if p.second_order and dt > 0.0 and tool_gap(T_ee, pred, delta):
        for t in range(p.tasks):
            if p.kinds[t] == EE:
                r0, r1 = p.task_rows[t], p.task_rows[t + 1]
                second_order_rows(p.row_param[r0:r1], delta, dt, rdot[r0:r1])
    if not p.use_basis:
        ok = _solve_in(J, e, rdot, J_ee, arm, prev, dt, p, anc, 0.0, 0.0, 0.0, math.inf, out)
    else:
        s, heading, kappa, dkappa = base[3], base[2], base[4], base[5]
        if p.track_solves == 0 or dt <= 0.0:  # κ(s), no search
            s_cap = _turn_cap(tk, tf, s, prev, dt, p)
            ok = _solve_in(J, e, rdot, J_ee, arm, prev, dt, p, anc, kappa, dkappa, s, s_cap, out)
            if ok and dt > 0.0:
                track[1] = heading_gap(tk, tf, s, out[n] * dt, kappa, heading, kappa)
        else:
            ok = _travel_search(J, e, rdot, J_ee, arm, prev, dt, p, anc, tk, tf, base, out)
    for a in range(3):
        x_next[a] = math.nan
    if ok and dt > 0.0:
        predict_position(T_ee, J_ee, out[: p.nv], dt, x_next)
    return ok


@njit(cache=True)
def _travel_search(J, e, rdot, J_ee, arm, prev, dt, p, anc, tk, tf, base, out):
    """:func:`_solve_in` at the step's own travel (``TrackConstraint``'s search,
    :func:`wmra.solver._track_eval.next_travel`): from the previous speed's, solved again
    while the step's Ṡ dt turns the platform by other than the track. Arguments as
    :func:`_solve`'s; True when q̇ is finite.
    """
    n = p.n
    s, heading, kappa, dkappa = base[3], base[2], base[4], base[5]
    travel = prev[n] * dt
    s_cap = _turn_cap(tk, tf, s, prev, dt, p)
    kbar = mean_curvature(tk, tf, s, travel, heading, kappa)
    if not _solve_in(J, e, rdot, J_ee, arm, prev, dt, p, anc, kbar, dkappa, s, s_cap, out):
        return False
    memo = np.full(4, np.nan)
    solves = 1
    while True:
        made = out[n] * dt
        gap = heading_gap(tk, tf, s, made, kbar, heading, kappa)
        nxt, stop = next_travel(memo, travel, made, gap, solves, p.track_solves)
        if stop and nxt == travel:
            break
        travel = nxt
        kbar = mean_curvature(tk, tf, s, travel, heading, kappa)
        if not _solve_in(J, e, rdot, J_ee, arm, prev, dt, p, anc, kbar, dkappa, s, s_cap, out):
            return False
        solves += 1
        if stop:  # the search's best travel, solved again
            gap = heading_gap(tk, tf, s, out[n] * dt, kbar, heading, kappa)
            break
    track = _tail(out)[2]
    track[0], track[1], track[2] = travel, gap, solves
    return True


@njit(cache=True, inline="always")
def _task_rows(J_ee, J_p, T_ee, T_p, base, tgt, gff, dt, p, J):
    """Every task's rows: (e, ṙ), J written (full velocity space); ṙ = feed-forward +
    gain e with the feedback capped (``Task.catch_up``). Arguments as :func:`_solve`'s.
    """
    M, T, n = p.rows, p.tasks, p.n
    kinds, tstart, rowp, tgt_start = p.kinds, p.task_rows, p.row_param, p.target_start
    phi = base[2]
    s_now = base[3] if p.use_basis else 0.0
    e = np.empty(M)  # every row function writes all of its rows of e and J
    # -- task rows: each task kind's compiled row function (its own file) -------------
    for t in range(T):
        r0, r1, g0 = tstart[t], tstart[t + 1], tgt_start[t]
        e_t, J_t, p_t = e[r0:r1], J[r0:r1], rowp[r0:r1]
        if kinds[t] == EE:
            end_effector_rows(T_ee, J_ee, tgt[g0 : g0 + 16].reshape((4, 4)), p_t, e_t, J_t)
        elif kinds[t] == PLATFORM:
            platform_rows(tgt[g0 : g0 + PLATFORM_TARGET], base, e_t, J_t)
        elif kinds[t] == PROGRESS:
            progress_rows(tgt[g0], s_now, n, e_t, J_t)
        elif kinds[t] == POINTING:
            pointing_rows(T_ee, J_ee, tgt[g0 : g0 + 4], p_t, e_t, J_t)
        elif kinds[t] == SPHERICAL:  # targets, then planar and eps
            m = r1 - r0
            spherical_rows(T_ee, T_p, J_ee, J_p, phi, p_t, tgt[g0 : g0 + m], tgt[g0 + m] != 0.0,
                           tgt[g0 + m + 1], e_t, J_t)  # fmt: skip
    rdot = np.empty(M)
    for i in range(M):  # ṙ = feed-forward + gain e, the feedback capped (Task.catch_up)
        rdot[i] = gff[1, i] + _catch_up_feedback(gff[0, i] * e[i], e[i], gff[2, i], gff[3, i], dt)
    return e, rdot


@njit(cache=True)
def _solve_in(J, e, rdot, J_ee, arm, prev, dt, p, anc, kappa, dkappa, s_now, s_cap, out):
    """The priority solve under the bounds from the task rows (:func:`_task_rows`), on
    a track in the basis holding ``kappa`` [1/m] (dκ/ds ``dkappa`` [1/m²] and the arc
    length ``s_now`` [m] at the platform; ``s_cap`` [m/s] the speed its turns ahead
    allow, :func:`_turn_cap`, inf elsewhere), into ``out``; True when q̇ is finite.
    """
    nv, n, K, M = p.nv, p.n, p.levels, p.rows
    use_jla, use_obj, use_basis, use_sns = p.use_weighting, p.use_objective, p.use_basis, \
        p.use_sns  # fmt: skip
    lstart = p.level_rows
    dkind, da, db = p.damping_kind, p.damping_a, p.damping_b
    jla_max, obj_gain, jla_lo, jla_hi = p.weight_max, p.objective_gain, p.weight_lo, p.weight_hi
    dim = nv - 1 if use_basis else nv
    # -- the solver's space: J B on a track (Eq. 6.4) ---------------------------------
    if use_basis:
        Js = np.empty((M, dim))
        for i in range(M):
            for j in range(n):
                Js[i, j] = J[i, j]
            Js[i, n] = J[i, n] + kappa * J[i, n + 1]
    else:
        Js = J
    # -- priority solve, with joint-limit weights (Eq. 4.24), under the bounds --------
    partial = np.zeros((K + 1, dim))
    info = np.zeros((K, 3))
    weights = np.ones(dim)
    isw = np.ones(dim)
    u = np.empty(dim)
    N = np.empty((dim, dim))
    if use_jla or not use_sns:
        _prioritised(Js, rdot, lstart, dkind, da, db, isw, partial, info, u, N)
    if use_jla:  # Eq. 4.24 decided on the unweighted candidate
        _joint_limit_weights(arm, u, jla_lo, jla_hi, jla_max, weights)
        for i in range(dim):
            isw[i] = 1.0 / math.sqrt(weights[i])
        if not use_sns:
            _prioritised(Js, rdot, lstart, dkind, da, db, isw, partial, info, u, N)
    floor_w, floor_g = _floor_gradient(J_ee, p, anc, dim, kappa)
    A, lo, hi = _bound_rows(arm, prev, dt, p, isw, dim, kappa, s_now, s_cap, floor_w, floor_g)
    has_extent = p.extent_length > 0.0
    R = lo.size
    term_scale = np.ones(K + 1)
    side = np.zeros((K if use_sns else 0, R), dtype=np.int64)  # sns only
    relaxation = 1.0
    if use_sns:  # every level saturated in the null space (wmra.solver.sns)
        scales = np.ones(K)
        soft = np.zeros(R, dtype=np.bool_)
        for i in range(n + 2, R):  # the platform's acceleration rows, the floor; the
            soft[i] = not (has_extent and i == n + 4)  # track's extent is hard
        # the floor may bind from a lower level on (empty: every row binds every level)
        staged = p.manip_floor > 0.0 and p.manip_from > 0
        row_from = np.zeros(R if staged else 0, dtype=np.int64)
        if staged:
            row_from[R - 1] = p.manip_from
        # level 1's give-way keeps the platform's speed on a track (the plan's
        # give_way_inertia, Stack.give_way_inertia: 0 elsewhere)
        inertia = np.zeros(dim)
        inertia[n] = p.give_way_inertia
        prev_u = np.empty(dim)  # q̇ = B (W^-½ u); B's first n + 1 rows are I
        for i in range(dim):
            prev_u[i] = prev[i] / isw[i]
        _, relaxation = _sns_levels(Js, rdot, lstart, dkind, da, db, isw, A, lo, hi, soft,
                                    partial, info, scales, side, u, N, row_from, prev_u,
                                    inertia)  # fmt: skip
        for lv in range(K):
            term_scale[lv] = scales[lv]
    n_terms = K
    objective = math.nan
    if use_obj:
        objective, g = _objective_gradient(J, J_ee, p, anc, dim, kappa, dkappa, floor_w, floor_g)
        h = np.zeros(dim)
        for i in range(g.size):
            h[i] = obj_gain * isw[i] * g[i]
        h = _mv(N, h)
        if use_sns:  # the gradient term in the freedom the bounds leave: it sets the
            Nu = _mv(N, u)  # free part of the velocity to h (solve.py says why)
            for i in range(dim):
                h[i] -= Nu[i]
            h, c = _gradient_term(A, lo, hi, u, N, h)
            term_scale[K] = c
            for i in range(dim):
                h[i] *= c
        u = u + h
        for j in range(dim):
            partial[K, j] = u[j]
        n_terms = K + 1
    if use_sns:
        scale = term_scale[0]
        _clamp_box_rows(A, lo, hi, u)  # the joints' rows exactly, not to round-off
    else:  # the lowest-priority terms give way first
        u, scale = _give_way(A, lo, hi, u, partial, n_terms, term_scale)
    # -- outputs ----------------------------------------------------------------------
    p = 0
    for i in range(dim):
        out[p + i] = isw[i] * u[i]
    if use_basis:
        out[p + n + 1] = kappa * out[p + n]
    qdot = out[p : p + nv]
    p += nv
    ach = _mv(J, qdot)
    for i in range(M):
        out[p + i] = e[i]
        out[p + M + i] = rdot[i]
        out[p + 2 * M + i] = ach[i]
    p += 3 * M
    for lv in range(K):
        for c in range(3):
            out[p + 3 * lv + c] = info[lv, c]
    p += 3 * K
    for i in range(K + 1):
        out[p + i] = term_scale[i]
    p += K + 1
    out[p], out[p + 1] = scale, objective
    p += 2
    for i in range(nv):
        out[p + i] = weights[i] if i < dim else 1.0
    p += nv
    for lv in range(side.shape[0]):
        for i in range(R):
            out[p + lv * (n + 6) + _side_slot(i, n, has_extent)] = side[lv, i]
    out[p + K * (n + 6)] = relaxation
    finite = True
    for i in range(nv):
        if not math.isfinite(qdot[i]):
            finite = False
    return finite


@njit(cache=True)
def fk_step_kernel(arm, base, prev, tgt, gff, dt, ip, fp, anc, tk, tf, pred, ci, cf, J, out, kin):
    """One step on a compiled chain: :func:`_fk` at (arm, base), then :func:`_solve`;
    True when the velocity is finite.
    """
    nv = ci[3]
    _fk(ci, cf, arm, base, kin)
    T_ee = kin[0:16].reshape((4, 4))
    T_p = kin[16:32].reshape((4, 4))
    J_ee = kin[32 : 32 + 6 * nv].reshape((6, nv))
    J_p = kin[32 + 6 * nv : 32 + 12 * nv].reshape((6, nv))
    return _solve(J_ee, J_p, T_ee, T_p, arm, base, prev, tgt, gff, dt, ip, fp, anc, tk, tf, pred, J,
                  out)  # fmt: skip


def row_size(n: int, nv: int, K: int) -> int:
    """Width of one row of :func:`run_kernel`'s ``rows``: arm (n), base (3), qdot (nv),
    met, residual, damping (K each), singular, scale, ee_pos (3), ee_rot (9, row-major),
    platform z, manip_arm, manip_ee, manip_stack, then per level its task scale and its
    manipulability (K each) and what held it (K × (n + 6), :func:`_held_row`).
    """
    return n + 3 + nv + 3 * K + 2 + 16 + 2 * K + K * (n + 6)


@njit(cache=True, inline="always")
def _held_row(out, arm, prev, dt, p, r, o, tk, tf, s):
    """Per level its task scale into ``r[o : o + K]``, its manipulability (of the
    level's weighted, projected Jacobian, as its SR damping reads it) into the next K,
    then the rows that held it into the next K × (n + 6) (the slots of ``out``'s
    "saturated"): 0 inside, ±1 at the upper
    / lower bound, on an arm joint or a platform rate ±k with k the bound that set it (1
    acceleration, 2 speed, 3 position: :func:`wmra.limits.rate_bounds.joint_rate_interval`
    and ``platform_rate_interval`` at the step's ``arm``, ``prev`` and on a track its arc
    length ``s`` [m] on the compiled track ``tk``, ``tf``, as :func:`_bound_rows` bounded
    it).
    """
    n, nv, K, M = p.n, p.nv, p.levels, p.rows
    o_scale = nv + 3 * M + 3 * K  # out_layout's term_scale, then scale
    o_side = o_scale + K + 3 + nv  # ... objective, weights, then saturated
    for lv in range(K):
        r[o + lv] = out[o_scale + K + 1] if lv == 0 else out[o_scale + lv]
        r[o + K + lv] = out[nv + 3 * M + 3 * lv + 1]  # out_layout's info: (k, w, rank)
    o += K
    slots = n + 6
    s_cap = -1.0  # the turns ahead's cap, read once when a level holds the forward rate
    for lv in range(K):
        for j in range(slots):
            side = out[o_side + lv * (nv + 4) + j]
            code = 1.0
            if side != 0.0 and j < n:
                _, _, below, above = _joint_rate_interval(arm[j], prev[j], p.caps[j], p.q_lo[j],
                                                          p.q_hi[j], p.use_positions, p.accel[j],
                                                          dt)  # fmt: skip
                code = float(above if side > 0.0 else below)
            elif side != 0.0 and n + 2 <= j < n + 4:  # the platform's rates: which bound
                c = j - n - 2
                cap = p.platform_caps[1]
                if c == 0:  # the forward cap, and on a track the turns ahead (_bound_rows)
                    if s_cap < 0.0:
                        s_cap = _turn_cap(tk, tf, s, prev, dt, p)
                    cap = min(p.platform_caps[0], s_cap)
                _, _, below, above = _platform_rate_interval(prev[n + c], cap,
                                                             p.platform_accel[c], dt)  # fmt: skip
                code = float(above if side > 0.0 else below)
            r[o + K + lv * slots + j] = side * code


@njit(cache=True)
def run_kernel(k0, k1, arm, base, targets, gff, speeds, dt, tol, log_rows, ip, fp, anc, ci, cf, J,
               out, kin, rows, tk, tf, pred):  # fmt: skip
    """Steps k0 … k1 − 1 of a run on a compiled chain, every row into ``rows``.

    Step k solves at the state of row k − 1 toward waypoint k, logs row k − 1's
    kinematics (they are those of that state), then integrates one period: arm by
    Euler, the platform along the exact arc (``wmra.base.arc_increment``), and logs
    row k's state, velocity and level values. Step k = N (``len(targets)``, the
    waypoints) only logs the last row's kinematics. ``arm`` and ``base`` carry the state
    in and out; ``targets`` (N, len(tgt)) is every waypoint's ``tgt``; ``speeds`` (N, M)
    every waypoint's catch-up speeds (``gff[2]``, Task.catch_up), or (0, M): ``gff``'s
    throughout (``gff`` itself is not written).

    On a track (``tk``, ``tf``: :func:`track_eval`'s track) ``base`` is (x, y, φ, s, κ,
    dκ/ds, clamps): the platform advances by s += Ṡ dt, clipped to the track (each clip
    counted in ``base[6]``), and its pose is the track's at s (``TrackConstraint``).
    ``pred`` (3,) carries where the step before k0 put the tool in and the last step's
    out (NaN: none; ``Stack(second_order=True)``).

    Returns:
        k1, or the first step whose velocity is not finite (its row is not written, the
        row before it is complete).
    """
    plan = unpack(ip, fp)
    n, nv, K, M = plan.n, plan.nv, plan.levels, plan.rows
    use_basis = plan.use_basis
    dim = nv - 1 if use_basis else nv
    lstart = plan.level_rows
    n_way = targets.shape[0]
    o_val = n + 3 + nv
    o_kin = o_val + 3 * K + 2
    all_rows = np.arange(M)
    # False typed as a run-time bool: the literal would compile a second _manip
    arm_only = use_basis and False
    T_ee = kin[0:16].reshape((4, 4))
    T_p = kin[16:32].reshape((4, 4))
    J_ee = kin[32 : 32 + 6 * nv].reshape((6, nv))
    J_p = kin[32 + 6 * nv : 32 + 12 * nv].reshape((6, nv))
    prev = np.zeros(nv)  # step 1 starts at rest
    g = gff.copy()
    for k in range(k0, k1):
        # fk_step_kernel's two calls, not fk_step_kernel itself: a run then compiles no
        # step kernel (every compiled function is optimised again inside each caller)
        _fk(ci, cf, arm, base, kin)
        if k >= 2:  # the velocity of step k − 1 (row k − 1)
            for i in range(nv):
                prev[i] = rows[k - 1, n + 3 + i]
        w = min(k, n_way - 1)
        if speeds.shape[0] > 0:
            for i in range(M):
                g[2, i] = speeds[w, i]
        finite = _solve(J_ee, J_p, T_ee, T_p, arm, base, prev, targets[w], g, dt, ip, fp, anc,
                        tk, tf, pred, J, out)  # fmt: skip
        x_next = _tail(out)[1]
        for a in range(3):
            pred[a] = x_next[a]
        # row k − 1's kinematics
        r = rows[k - 1]
        for a in range(3):
            r[o_kin + a] = kin[4 * a + 3]
            for b in range(3):
                r[o_kin + 3 + 3 * a + b] = kin[4 * a + b]
        r[o_kin + 12] = kin[16 + 11]
        kappa = base[4] if use_basis else 0.0
        r[o_kin + 13] = _manip(J_ee, log_rows, n, arm_only, 0.0)
        r[o_kin + 14] = _manip(J_ee, log_rows, dim, use_basis, kappa)
        r[o_kin + 15] = _manip(J, all_rows, dim, use_basis, kappa)
        if k == n_way:
            return k1
        if not finite:
            return k
        r = rows[k]
        s_step = base[3] if plan.use_basis else 0.0
        _held_row(
            out, arm, prev, dt, plan, r, o_kin + 16, tk, tf, s_step
        )  # before the arm moves on
        for i in range(n):
            arm[i] += out[i] * dt
        if use_basis:  # along the track (TrackConstraint.integrate)
            s_new = base[3] + out[n] * dt
            if s_new < 0.0 or s_new > tf[0]:
                base[6] += 1.0
                s_new = min(max(s_new, 0.0), tf[0])
            x, y, h, kap, dkap = track_eval(tk, tf, s_new)
            base[0], base[1], base[2], base[3], base[4], base[5] = x, y, h, s_new, kap, dkap
        else:
            half = 0.5 * (out[n + 1] * dt)  # as arc_increment(Ṡ dt, φ̇ dt, φ)
            chord = out[n] * dt * (math.sin(half) / half if half != 0.0 else 1.0)
            mid = base[2] + half
            base[0] += chord * math.cos(mid)
            base[1] += chord * math.sin(mid)
            base[2] += out[n + 1] * dt
        for i in range(n):
            r[i] = arm[i]
        for i in range(3):
            r[n + i] = base[i]
        for i in range(nv):
            r[n + 3 + i] = out[i]
        singular = 0.0
        p_info = nv + 3 * M
        for lv in range(K):
            res, nrm = 0.0, 0.0
            for i in range(lstart[lv], lstart[lv + 1]):
                d = out[nv + M + i] - out[nv + 2 * M + i]
                res += d * d
                nrm += out[nv + M + i] * out[nv + M + i]
            res, nrm = math.sqrt(res), math.sqrt(nrm)
            damping = out[p_info + 3 * lv]
            r[o_val + lv] = 1.0 if res <= tol * (1.0 + nrm) else 0.0
            r[o_val + K + lv] = res
            r[o_val + 2 * K + lv] = damping
            if damping > 0.0:
                singular = 1.0
        r[o_val + 3 * K] = singular
        r[o_val + 3 * K + 1] = out[p_info + 3 * K + K + 1]
    return k1
