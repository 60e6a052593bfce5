"""Compiled evaluation of a platform track (the fast path's track basis, see
:mod:`wmra.bases` and :mod:`wmra.solver.compiled_track`): pose, curvature κ and its rate
dκ/ds at arc length s [m], for a sine track (arc length tabulated, inverted by
interpolation) or a chain of line and arc segments.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = [
    "HEADING_TOL",
    "SEGMENT_FLOATS",
    "TRACK_SEGMENTS",
    "TRACK_SINE",
    "curvature_jumps",
    "heading_gap",
    "max_curvature",
    "mean_curvature",
    "next_travel",
    "piece_curvature",
    "piece_start",
    "track_eval",
]

#: The heading [rad] a step's platform may turn by other than its track does over the
#: step's own travel before the step is solved again (:func:`next_travel`): 10 µm at a
#: tool a metre away.
HEADING_TOL = 1e-5


# -- ---------------------------------------------------------------------
# track kinds
TRACK_SINE, TRACK_SEGMENTS = 0, 1
#: floats of a segment track's piece: s0, x0, y0, heading0, length, radius (0: line),
#: sign, centre x, centre y
SEGMENT_FLOATS = 9


@njit(cache=True)
def _sine_speed(tf, x):
    d1 = tf[4] * tf[5] * math.cos(tf[5] * x)
    return math.sqrt(1.0 + d1 * d1)


@njit(cache=True)
def _sine_s_of_x(tf, nk, x):
    """``GraphTrack.s_of_x`` of a sine track: the knot table plus an 8-point
    Gauss-Legendre integral over the last piece.
    """
    x = min(max(x, tf[1]), tf[2])
    o_k = 22
    o_s = o_k + nk
    # searchsorted(knots, x, "right") - 1, at most nk - 2
    lo, hi = 0, nk
    while lo < hi:
        mid = (lo + hi) // 2
        if tf[o_k + mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    i = min(lo - 1, nk - 2)
    a = tf[o_k + i]
    half, mid_x = 0.5 * (x - a), 0.5 * (x + a)
    t = 0.0
    for j in range(8):
        t += tf[14 + j] * _sine_speed(tf, mid_x + half * tf[6 + j])
    return tf[o_s + i] + half * t


@njit(cache=True)
def _interp(x, xp, fp):
    """Piecewise-linear interpolation of (xp, fp) at a scalar x, clamped at both ends.

    xp non-decreasing and finite (the track's arc-length table); at a repeated xp the
    last of its values counts, as in ``np.interp``. It evaluates the segment's
    line as ``slope (x − xp[j]) + fp[j]``, the formula ``np.interp`` uses, so the result
    is the same to the last bit, without the array machinery numba compiles for it.
    """
    n = xp.size
    if math.isnan(x):
        return x
    if x < xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1  # invariant: xp[lo] <= x < xp[hi]; lo ends at the last such index
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if xp[lo] == x:
        return fp[lo]
    slope = (fp[hi] - fp[lo]) / (xp[hi] - xp[lo])
    return slope * (x - xp[lo]) + fp[lo]


@njit(cache=True)
def _sine_x_of_s(tf, nk, s):
    """``GraphTrack.x_of_s``: Newton on s_of_x from the table's linear interpolation."""
    s = min(max(s, 0.0), tf[0])
    o_k = 22
    o_s = o_k + nk
    x = _interp(s, tf[o_s : o_s + nk], tf[o_k : o_k + nk])
    for _ in range(8):
        step = (_sine_s_of_x(tf, nk, x) - s) / _sine_speed(tf, x)
        x = min(max(x - step, tf[1]), tf[2])
        if abs(step) < 1e-14:
            break
    return x


@njit(cache=True)
def max_curvature(tk, tf):
    """An upper bound of |κ| over a compiled track [1/m], as the track's
    ``max_curvature``: a sine track's |a| ω², a segment track's tightest 1/radius.
    """
    if tk[0] == TRACK_SINE:
        return abs(tf[4]) * tf[5] * tf[5]
    out = 0.0
    for j in range(tk[1]):
        r = tf[1 + SEGMENT_FLOATS * j + 5]
        if r > 0.0:
            out = max(out, 1.0 / r)
    return out


@njit(cache=True, inline="always")
def piece_curvature(tf, j):
    """Piece j's curvature on a compiled segment track [1/m] (sign / radius, 0 on a line)."""
    o = 1 + SEGMENT_FLOATS * j
    return tf[o + 6] / tf[o + 5] if tf[o + 5] > 0.0 else 0.0


@njit(cache=True, inline="always")
def piece_start(tf, j):
    """Arc length [m] where piece j of a compiled segment track starts."""
    return tf[1 + SEGMENT_FLOATS * j]


@njit(cache=True)
def curvature_jumps(tk, tf):
    """Where a compiled track's curvature jumps, as the track's ``curvature_jumps``:
    (arc lengths [m], κ after − κ before [1/m]); none on a sine track.
    """
    if tk[0] == TRACK_SINE:
        return np.zeros(0), np.zeros(0)
    count = 0
    for j in range(1, tk[1]):
        if piece_curvature(tf, j) != piece_curvature(tf, j - 1):
            count += 1
    at, dk = np.empty(count), np.empty(count)
    c = 0
    for j in range(1, tk[1]):
        k0, k1 = piece_curvature(tf, j - 1), piece_curvature(tf, j)
        if k1 != k0:
            at[c], dk[c] = piece_start(tf, j), k1 - k0
            c += 1
    return at, dk


@njit(cache=True)
def track_eval(tk, tf, s):
    """(x, y, heading, κ, dκ/ds) of a compiled track at arc length s (clipped)
    [m, m, rad, 1/m, 1/m²], as the track's ``pose``, ``curvature`` and
    ``curvature_rate``.
    """
    if tk[0] == TRACK_SINE:
        x = _sine_x_of_s(tf, tk[1], s)
        d, a, w = tf[3], tf[4], tf[5]
        sn, cs = math.sin(w * x), math.cos(w * x)
        f0 = d + a * sn
        d1, d2, d3 = a * w * cs, -a * w * w * sn, -a * w * w * w * cs
        g = 1.0 + d1 * d1
        kappa = d2 / g**1.5
        dkappa = (d3 / g**1.5 - 3.0 * d1 * d2 * d2 / g**2.5) / math.sqrt(g)
        return x, f0, math.atan(d1), kappa, dkappa
    n_pieces = tk[1]
    s = min(max(s, 0.0), tf[0])
    k = 0
    for j in range(n_pieces):  # the last piece starting at or before s
        if tf[1 + SEGMENT_FLOATS * j] <= s:
            k = j
    o = 1 + SEGMENT_FLOATS * k
    s0, x0, y0, h0, r, sign, cx, cy = (tf[o], tf[o + 1], tf[o + 2], tf[o + 3], tf[o + 5],
                                       tf[o + 6], tf[o + 7], tf[o + 8])  # fmt: skip
    sigma = s - s0
    if r == 0.0:
        return x0 + sigma * math.cos(h0), y0 + sigma * math.sin(h0), h0, 0.0, 0.0
    h = h0 + sign * sigma / r
    return cx + sign * r * math.sin(h), cy - sign * r * math.cos(h), h, sign / r, 0.0


@njit(cache=True)
def mean_curvature(tk, tf, s, travel, heading, kappa):
    """κ̄ over [s, s + Δs] (clipped to the track) [1/m], as
    ``TrackConstraint.mean_curvature``: (φ(s + Δs) − φ(s)) / Δs, or κ(s) when the
    clipped travel is below 1e-12 m; ``heading`` [rad] and ``kappa`` [1/m] are the
    track's at s (:func:`track_eval`'s, which a run's base and a step already have).
    """
    end = min(max(s + travel, 0.0), tf[0])
    ds = end - s
    if abs(ds) < 1e-12:
        return kappa
    turn = track_eval(tk, tf, end)[2] - heading
    turn -= 2.0 * math.pi * round(turn / (2.0 * math.pi))  # math.remainder(turn, τ)
    return turn / ds


@njit(cache=True)
def heading_gap(tk, tf, s, made, kbar, heading, kappa):
    """|κ̄(made) − kbar| |made| [rad], as ``TrackConstraint.heading_gap``: how far a step
    whose basis held ``kbar`` [1/m] and which travelled ``made`` [m] from arc length s
    [m] turns the platform other than the track does (``heading``, ``kappa``: the
    track's at s).
    """
    return abs(mean_curvature(tk, tf, s, made, heading, kappa) - kbar) * abs(made)


@njit(cache=True)
def next_travel(memo, travel, out, gap, solves, budget):
    """The travel [m] the next solve of a step averages its track's curvature over, and
    whether to stop: the search for the step's own travel (``TrackConstraint``,
    ``curvature="period"``), written once for both paths.

    A solve whose basis holds κ̄ over ``travel`` moves the platform by ``out`` = Ṡ dt,
    and its heading then misses the track's by ``gap`` = |κ̄(out) − κ̄(travel)| |out|
    [rad]. The step is consistent at a root of g(t) = out(t) − t. The first repeat
    solves at ``out`` (a fixed-point step), the later ones on the secant through the
    last two solves. The search stops at a gap within :data:`HEADING_TOL` (keep this
    solve), or after ``budget`` solves: then at the travel of the smallest gap so far
    (the caller solves again there unless it is this solve's).

    Args:
        memo: (4,) state between the calls of one step, NaN-filled before the first: the
            last solve's travel and g [m], the smallest gap so far [rad] and its travel [m].
        travel: This solve's travel [m].
        out: The travel it made, Ṡ dt [m].
        gap: Its heading gap [rad].
        solves: Solves of this step so far, this one included.
        budget: The most solves of the search.

    Returns:
        (next travel [m], stop).
    """
    g = out - travel
    if not gap >= memo[2]:  # the first solve, or a smaller gap
        memo[2], memo[3] = gap, travel
    if gap <= HEADING_TOL:
        return travel, True
    if solves >= budget:
        return memo[3], True
    last, g_last = memo[0], memo[1]
    memo[0], memo[1] = travel, g
    if math.isnan(last) or g == g_last:
        return out, False
    return travel - g * (travel - last) / (g - g_last), False
