"""Braking for a track's curvature jumps (:func:`wmra.limits.rate_bounds.junction_speed_cap`):
where a line meets an arc the yaw rate φ̇ = κ Ṡ changes by Δκ Ṡ within one period, so
the platform reaches each jump at no more than α dt / |Δκ|. The jumps a track lists, the
cap by hand, both paths alike, and whole runs that keep the acceleration bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmra.limits import braking_speed, junction_speed_cap, turn_reach
from wmra.scenarios import build, get_scenario, run
from wmra.trajectories import Arc, Line, SegmentTrack, SineTrack

DT = 0.05

# random starts of bench.robustness (seed 16) on wmra-pick-place whose platform crossed
# the track's S-bend at 0.27-0.39 m/s before the jumps were braked for, the bounds then
# widened to 2.24 m/s² and 3.36 rad/s² (#2) and 1.53 and 2.29 (#48)
LURCHING_STARTS = {
    "random-2": [51.290320111745466, 79.29872826436767, -51.47771385404409,
                 13.191541588002584, -28.678083597729376, 31.25790077748852,
                 -60.51326375500893],
    "random-48": [73.50341528237763, 67.34210932820002, 41.61175146541478, -63.40484129108,
                  32.06126585542685, 22.62573674465832, 32.92601613060244],
}  # fmt: skip


def test_a_segment_track_lists_its_jumps_and_the_compiled_track_the_same():
    from wmra.solver._track_eval import curvature_jumps
    from wmra.solver.compiled_track import compile_track

    track = SegmentTrack((0.0, 0.0), 0.3, [Line(1.0), Arc(0.5, 0.4), Arc(0.5, 0.2),
                                           Arc(2.0, -0.3), Line(0.4), Line(0.6)])  # fmt: skip
    at, dk = track.curvature_jumps()
    # line → arc (+2), arc → arc of the same curvature (none), +2 → −0.5, arc → line;
    # line → line (none)
    np.testing.assert_allclose(at, [1.0, 1.0 + 0.5 * 0.6, 1.0 + 0.5 * 0.6 + 2.0 * 0.3])
    np.testing.assert_allclose(dk, [2.0, -2.5, 0.5])
    for s, d in zip(at, dk, strict=True):  # the track's own curvature either side
        assert track.curvature(s + 1e-9) - track.curvature(s - 1e-9) == pytest.approx(d)
    compiled = compile_track(track)
    assert compiled is not None
    c_at, c_dk = curvature_jumps(compiled.tk, compiled.tf)
    np.testing.assert_array_equal(c_at, at)
    np.testing.assert_array_equal(c_dk, dk)
    sine = SineTrack(0.0, 0.3, 1.2, 0.0, 4.0)
    assert sine.curvature_jumps()[0].size == 0
    compiled = compile_track(sine)
    assert compiled is not None
    assert curvature_jumps(compiled.tk, compiled.tf)[0].size == 0


def test_the_cap_by_hand():
    at, dk = np.array([1.0, 2.0]), np.array([0.8, -1.6])
    alpha, a = 1.5, 1.0
    v = 0.6
    reach = turn_reach(v, a, DT)  # (0.65² / 2 + 0.65 · 0.05) m
    assert reach == pytest.approx(0.65**2 / 2 + 0.65 * DT) and 0.2 < reach < 1.0
    # the first jump 0.2 m ahead (within reach), the second beyond it
    cap = junction_speed_cap(at, dk, 0.8, v, alpha, a, DT)
    target = alpha * DT / 0.8
    assert cap == pytest.approx(-a * DT + math.sqrt((a * DT) ** 2 + target**2 + 2 * a * 0.2))
    assert cap == pytest.approx(braking_speed(target, 0.2, a, DT), rel=1e-12)
    # only the second within reach: its larger jump, its own distance
    assert junction_speed_cap(at, dk, 1.9, v, alpha, a, DT) == pytest.approx(
        braking_speed(alpha * DT / 1.6, 0.1, a, DT), rel=1e-12
    )
    # none within reach; a jump the last period's travel crossed still counts (the
    # period may have averaged only part of it), one further behind does not
    assert junction_speed_cap(at, dk, 0.5, v, alpha, a, DT) == math.inf
    assert junction_speed_cap(at, dk, 1.0 + 0.9 * v * DT, v, alpha, a, DT) == target
    assert junction_speed_cap(at, dk, 1.0 + 1.1 * v * DT, v, alpha, a, DT) == math.inf
    # moving backwards, the jumps behind are the ones ahead
    assert junction_speed_cap(at, dk, 1.2, -v, alpha, a, DT) == pytest.approx(
        braking_speed(target, 0.2, a, DT), rel=1e-12
    )
    # at rest, without a period or without either acceleration bound: none
    assert junction_speed_cap(at, dk, 0.8, 0.0, alpha, a, DT) == math.inf
    assert junction_speed_cap(at, dk, 0.8, v, alpha, a, -1.0) == math.inf
    assert junction_speed_cap(at, dk, 0.8, v, math.inf, a, DT) == math.inf
    assert junction_speed_cap(at, dk, 0.8, v, alpha, math.inf, DT) == math.inf


def test_both_paths_cap_the_speed_before_the_jumps(wmra_robot):
    """The general path (the track's jumps) and the fast path (the compiled track's) give
    the same cap along the pick-and-place track, below α dt / |Δκ| at each jump and the
    braking speed before it; the yaw rate cap's turns ahead are the other part of it."""
    from wmra.solver import _kernels
    from wmra.solver.compiled_track import compile_track
    from wmra.solver.solve import turn_cap

    robot = wmra_robot
    setup = build(get_scenario("wmra-pick-place").with_variant("mm", platform_yaw_rate=None),
                  robot)  # fmt: skip
    stack, track = setup.stack, setup.stack.basis.track
    compiled = compile_track(track)
    assert compiled is not None
    at, dk = track.curvature_jumps()
    assert at.size == 3 and np.max(np.abs(dk)) == pytest.approx(2 / 1.5)
    n, v0, alpha, a = robot.n, 0.3, 1.5, 1.0
    capped = 0
    for s in np.linspace(0.5, track.length - 0.1, 80):
        state = stack.basis.state_at(robot, setup.state0.arm, float(s))
        prev = np.zeros(robot.nv)
        prev[n] = v0
        general = turn_cap(stack, robot, state, DT, prev)
        fast = _kernels.turn_cap_on_track(compiled.tk, compiled.tf, float(s), v0, math.inf,
                                          alpha, a, DT)  # fmt: skip
        assert general == pytest.approx(fast, rel=1e-12)
        ahead = (at >= s - v0 * DT) & (at - s <= turn_reach(v0, a, DT))
        if not ahead.any():
            assert general == math.inf
            continue
        capped += 1
        expect = min(braking_speed(alpha * DT / abs(k), x - s, a, DT)
                     for x, k in zip(at[ahead], dk[ahead], strict=True))  # fmt: skip
        assert general == pytest.approx(expect, rel=1e-12)
        assert general <= v0 + a * DT
    assert capped >= 5


@pytest.mark.parametrize("start", sorted(LURCHING_STARTS))
@pytest.mark.parametrize("solver", ["fast", "reference"])
def test_the_pick_and_place_keeps_its_acceleration_bounds_at_the_jumps(wmra_robot, start, solver):
    """From starts whose platform crossed the S-bend at 0.27-0.39 m/s (the bounds then
    widened to up to 2.24 m/s² and 3.36 rad/s²), the platform now slows for the jumps
    and both bounds hold on every step, on both paths."""
    res = run("wmra-pick-place", robot=wmra_robot, arm_deg=LURCHING_STARTS[start],
              solver=solver)  # fmt: skip
    q = res.log["qdot"]
    n = wmra_robot.n
    acc = np.abs(np.diff(q[:, n:], axis=0)) / DT
    assert acc[:, 0].max() <= 1.0 + 1e-9
    assert acc[:, 1].max() <= 1.5 + 1e-9
    # the platform did cross the jumps, slower than before
    s = res.log["track_s"]
    at, _ = res.setup.stack.basis.track.curvature_jumps()
    crossed = [np.nonzero(np.diff(np.sign(s - x)))[0] for x in at]
    assert all(c.size for c in crossed)
    speeds = np.abs(q[np.concatenate(crossed), n])
    assert speeds.max() <= 1.5 * DT / (2 / 1.5) + 1.0 * DT
