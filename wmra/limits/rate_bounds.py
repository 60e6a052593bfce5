"""Per-joint rate bounds from a joint's speed cap, position limits and acceleration, one
interval per joint and period (compiled; shared by :func:`wmra.solver.solve`, the fast
path's kernel and the hardware supervisor).

For joint i at q with the previous rate q̇⁻ over a period dt:

- acceleration a: q̇⁻ − a dt ≤ q̇ ≤ q̇⁻ + a dt;
- speed cap c: −c ≤ q̇ ≤ c;
- position [q_min, q_max], with braking: the joint must still be able to stop inside its
  limit at deceleration a after this period's motion, q̇ dt + q̇²/(2a) ≤ q_max − q, so

      q̇ ≤ −a dt + √((a dt)² + 2 a (q_max − q))    (and likewise toward q_min),

  which tends to (q_max − q)/dt as a → ∞ (no acceleration limit: the joint just must not
  cross its limit within the period). It never excludes 0 inside the limits; outside, 0
  (stop) is the bound.

The three intervals are met in that order of precedence: when two do not overlap, the
weaker one gives way to the point of the stronger nearest it (a joint moving faster than
its cap slows down as fast as it may), so the result is never empty. Once a period has
met its bounds, the next always can (braking at a from a feasible rate stays feasible).

:func:`joint_rate_sources` says which of the three set each end of the interval
(:data:`BOUND_KINDS`), for the solve report's saturated rows; both read the one
:func:`joint_rate_interval`.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = [
    "BOUND_KINDS",
    "TURN_SAMPLES",
    "braking_rate",
    "braking_speed",
    "joint_rate_bounds",
    "joint_rate_interval",
    "joint_rate_sources",
    "jump_speed_bound",
    "junction_speed_cap",
    "meet",
    "platform_rate_interval",
    "position_rate_bounds",
    "turn_point",
    "turn_reach",
    "turn_speed_cap",
    "turns_out_of_reach",
]

#: What sets an end of a joint's rate interval (:func:`joint_rate_sources`' codes index
#: it): nothing, the acceleration bound, the speed cap, the position limit (braking).
BOUND_KINDS = ("unbounded", "acceleration", "speed", "position")
_NONE, _ACCEL, _SPEED, _POSITION = 0, 1, 2, 3


@njit(cache=True, inline="always")
def braking_rate(distance, accel, dt):
    """The largest rate [rad/s] toward a limit ``distance`` [rad] away (≥ 0) that can
    still be stopped inside it at ``accel`` [rad/s²] after a period ``dt`` [s].
    """
    if distance <= 0.0:
        return 0.0
    if not math.isfinite(accel):
        return distance / dt
    ad = accel * dt
    return -ad + math.sqrt(ad * ad + 2.0 * accel * distance)


@njit(cache=True, inline="always")
def braking_speed(target, distance, accel, dt):
    """The largest speed v [m/s] now that reaches a point ``distance`` [m] ahead at no
    more than ``target`` [m/s], braking at ``accel`` [m/s²] after a period ``dt`` [s] at
    v: within the period (distance ≤ target dt) v = target; else v dt + (v² −
    target²) / (2 accel) ≤ distance, v = −a dt + √((a dt)² + target² + 2 a distance)
    (the two meet at distance = target dt; :func:`braking_rate` is target 0).
    """
    if distance <= target * dt:
        return target
    ad = accel * dt
    return -ad + math.sqrt(ad * ad + target * target + 2.0 * accel * distance)


#: Points of the track ahead whose curvature bounds the platform's speed along it
#: (:func:`turn_speed_cap`)
TURN_SAMPLES = 12


@njit(cache=True, inline="always")
def turn_reach(speed, accel, dt):
    """How far along its track [m] (signed as ``speed`` [m/s]) the platform's turns can
    still call for braking: the distance it needs to stop from the fastest it may go
    this period, (|v| + a dt)² / (2 a) + (|v| + a dt) dt.
    """
    v = abs(speed) + accel * dt
    return math.copysign(v * v / (2.0 * accel) + v * dt, speed)


@njit(cache=True, inline="always")
def turns_out_of_reach(max_curvature, speed, yaw_cap, accel, dt):
    """Whether no turn of a track whose |κ| never exceeds ``max_curvature`` [1/m] can bind
    this period: at the fastest the platform may go, |v| + a dt [m/s], it turns at most
    at ω (``yaw_cap`` [rad/s]), and :func:`turn_speed_cap` is never below ω / κ_max
    (a braking speed is never below its target), so the cap would leave the acceleration
    bound's interval as it is. Saves the samples on most steps, bitwise the same.
    """
    return (abs(speed) + accel * dt) * max_curvature <= yaw_cap


@njit(cache=True, inline="always")
def turn_point(s, reach, j):
    """Arc length [m] of sample ``j`` (0 … :data:`TURN_SAMPLES` − 1) of the track ahead:
    s + reach (j + 1) / TURN_SAMPLES.
    """
    return s + reach * (j + 1) / TURN_SAMPLES


@njit(cache=True, inline="always")
def turn_speed_cap(kappas, reach, yaw_cap, accel, dt):
    """The platform's speed cap along its track [m/s] from the turns ahead (inf: none).

    At the curvature κ_j of sample j (:func:`turn_point`, ``kappas``), |κ_j| v ≤ ω
    (``yaw_cap`` [rad/s]) allows v_j = ω / |κ_j|; the platform must reach it braking at
    ``accel`` [m/s²], so now v ≤ :func:`braking_speed` (v_j, d_j, accel, dt), with d_j
    the distance of the sample before (j |reach| / TURN_SAMPLES): a turn that starts
    between two samples is braked for as if it started at the first, so the cap is never
    looser than the exact one for turns longer than a sample's spacing. The cap is the
    least over the samples. The platform's yaw rate row holds |κ̄ Ṡ| ≤ ω where it is;
    this one slows it before a turn it could not take at ω (without it, the two rows
    cross where the curvature rises, and both are widened).
    """
    cap = math.inf
    for j in range(kappas.size):
        k = abs(kappas[j])
        if k > 0.0:
            d = abs(reach) * j / TURN_SAMPLES
            cap = min(cap, braking_speed(yaw_cap / k, d, accel, dt))
    return cap


@njit(cache=True, inline="always")
def jump_speed_bound(s_jump, dk, s, speed, yaw_accel, accel, dt):
    """The speed [m/s] one curvature jump (at arc length ``s_jump`` [m], by ``dk`` [1/m])
    allows the platform now, at arc length ``s`` [m] with the previous speed ``speed``
    [m/s]: :func:`braking_speed` (α dt / |Δκ|, d, accel, dt) for a jump at a distance d
    ahead in the direction of motion up to :func:`turn_reach`, or one that the last
    period's travel has crossed in part (d ≥ −|speed| dt); inf for any other
    (:func:`junction_speed_cap` has the why).
    """
    d = s_jump - s if speed > 0.0 else s - s_jump
    if dk == 0.0 or d < -abs(speed) * dt or d > abs(turn_reach(speed, accel, dt)):
        return math.inf
    return braking_speed(yaw_accel * dt / abs(dk), d, accel, dt)


@njit(cache=True)
def junction_speed_cap(jump_s, jump_dk, s, speed, yaw_accel, accel, dt):
    """The platform's speed cap along its track [m/s] from the curvature jumps ahead (inf:
    none within reach, at rest, or without a period or either acceleration bound).

    On a track the yaw rate is φ̇ = κ Ṡ, so where the curvature jumps by Δκ (a line
    meeting an arc: ``jump_s`` [m], ``jump_dk`` [1/m], :meth:`Track.curvature_jumps`)
    the yaw rate changes by Δκ Ṡ within the period that crosses it, whatever the
    platform does. Its yaw acceleration bound α (``yaw_accel`` [rad/s²]) then holds only
    at |Ṡ| ≤ α dt / |Δκ|, which the platform must reach braking at ``accel`` [m/s²]:
    the least of :func:`jump_speed_bound` over the jumps. A jump the last period's
    travel has crossed in part still counts: a period averaging the curvature over its
    travel, as ``TrackConstraint(curvature="period")`` does, may have taken only part
    of it. Without the cap the two rows cannot both hold at the jump and both are
    widened (measured on the pick-and-place: 2.24 m/s² and 3.36 rad/s² at 0.27 m/s).
    """
    if dt <= 0.0 or speed == 0.0 or not (math.isfinite(yaw_accel) and math.isfinite(accel)):
        return math.inf
    cap = math.inf
    for j in range(jump_s.size):
        cap = min(cap, jump_speed_bound(jump_s[j], jump_dk[j], s, speed, yaw_accel, accel, dt))
    return cap


@njit(cache=True, inline="always")
def position_rate_bounds(x, x_lo, x_hi, accel, dt):
    """The rates (down, up) that keep a coordinate x inside [x_lo, x_hi] over a period
    ``dt`` [s] and still let it stop there at ``accel`` (:func:`braking_rate`; an
    infinite limit bounds nothing on its side). A joint's position [rad] and the
    platform's arc length on its track [m] (:class:`~wmra.limits.TrackExtentLimit`).
    """
    up, down = math.inf, -math.inf
    if math.isfinite(x_hi):
        up = braking_rate(x_hi - x, accel, dt)
    if math.isfinite(x_lo):
        down = -braking_rate(x - x_lo, accel, dt)
    return down, up


@njit(cache=True, inline="always")
def meet(lo, hi, lo2, hi2):
    """[lo, hi] ∩ [lo2, hi2], or the point of [lo, hi] nearest [lo2, hi2] if they do not
    overlap (the first interval takes precedence).
    """
    a, b, _, _ = _meet_from(lo, hi, 0, 0, lo2, hi2, 0)
    return a, b


@njit(cache=True, inline="always")
def _meet_from(lo, hi, src_lo, src_hi, lo2, hi2, src2):
    """:func:`meet`, with the source code of each end: ``src_lo`` / ``src_hi`` for the
    first interval's ends, ``src2`` for the second's (a tie keeps the first's).
    """
    a, b = max(lo, lo2), min(hi, hi2)
    if a <= b:
        return a, b, (src2 if lo2 > lo else src_lo), (src2 if hi2 < hi else src_hi)
    if hi2 < lo:  # no overlap: the first interval's point nearest the second
        return lo, lo, src_lo, src_lo
    return hi, hi, src_hi, src_hi


@njit(cache=True, inline="always")
def joint_rate_interval(q, prev, cap, q_lo, q_hi, use_positions, accel, dt):
    """One joint's rate interval (lo, hi) [rad/s] and what sets each end (codes of
    :data:`BOUND_KINDS`); the arguments are :func:`joint_rate_bounds`' for one joint.
    """
    a, b, sa, sb = -math.inf, math.inf, _NONE, _NONE
    if dt > 0.0 and math.isfinite(accel):
        a, b, sa, sb = prev - accel * dt, prev + accel * dt, _ACCEL, _ACCEL
    a, b, sa, sb = _meet_from(a, b, sa, sb, -cap, cap, _SPEED)  # an infinite end never wins
    if use_positions and dt > 0.0:
        down, up = position_rate_bounds(q, q_lo, q_hi, accel, dt)
        a, b, sa, sb = _meet_from(a, b, sa, sb, down, up, _POSITION)
    return a, b, sa, sb


@njit(cache=True, inline="always")
def joint_rate_bounds(q, prev, caps, q_lo, q_hi, use_positions, accel, dt, lo, hi):
    """Each joint's rate interval into ``lo``, ``hi`` [rad/s] (see the module docstring).

    Args:
        q: Joint positions [rad] (n).
        prev: The previous rates [rad/s] (n); read where ``accel`` is finite.
        caps: Speed caps [rad/s] (n; inf: none).
        q_lo: Lower position limits [rad] (n; −inf: none).
        q_hi: Upper position limits [rad] (n; inf: none).
        use_positions: Whether the position limits apply.
        accel: Acceleration bounds [rad/s²] (n; inf: none).
        dt: Control period [s] (≤ 0: none; then only the caps apply).
        lo: Output lower bounds (n).
        hi: Output upper bounds (n).
    """
    for i in range(q.size):
        lo[i], hi[i], _, _ = joint_rate_interval(
            q[i], prev[i], caps[i], q_lo[i], q_hi[i], use_positions, accel[i], dt
        )


@njit(cache=True, inline="always")
def platform_rate_interval(prev, cap, accel, dt):
    """The platform's forward speed [m/s] or yaw rate [rad/s] interval (lo, hi) and what
    sets each end: its acceleration bound ``accel`` around ``prev`` over ``dt`` [s] and
    its speed cap ``cap`` (:class:`~wmra.limits.PlatformAccelerationLimit`,
    :class:`~wmra.limits.PlatformSpeedLimit`), met as a joint's acceleration and speed
    (:func:`joint_rate_interval` without position limits).
    """
    return joint_rate_interval(0.0, prev, cap, -math.inf, math.inf, False, accel, dt)


def joint_rate_sources(q, prev, caps, q_lo, q_hi, use_positions, accel, dt):
    """What sets each joint's lower and upper rate bound: two integer arrays of
    :data:`BOUND_KINDS` codes (the arguments as :func:`joint_rate_bounds`'), for the solve
    report's saturated rows.
    """
    lo, hi = np.zeros(len(q), dtype=np.int64), np.zeros(len(q), dtype=np.int64)
    _joint_rate_sources(np.asarray(q, float), np.asarray(prev, float), np.asarray(caps, float),
                        np.asarray(q_lo, float), np.asarray(q_hi, float), bool(use_positions),
                        np.asarray(accel, float), float(dt), lo, hi)  # fmt: skip
    return lo, hi


@njit(cache=True)
def _joint_rate_sources(q, prev, caps, q_lo, q_hi, use_positions, accel, dt, lo, hi):
    """:func:`joint_rate_sources` into ``lo``, ``hi`` (one compiled call for every joint)."""
    for i in range(q.size):
        _, _, lo[i], hi[i] = joint_rate_interval(
            q[i], prev[i], caps[i], q_lo[i], q_hi[i], use_positions, accel[i], dt
        )
