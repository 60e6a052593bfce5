"""The track basis's curvature over the step's predicted travel
(``TrackConstraint(curvature="period")``) on both paths, and what it does to a run
across the pick-and-place's curvature jumps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import wmra
from wmra.bases import TrackConstraint
from wmra.objectives import ManipulabilityObjective
from wmra.scenarios import get_scenario
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver._track_eval import HEADING_TOL, next_travel
from wmra.solver.compiled_track import compile_track
from wmra.solver.fast import FastSolver
from wmra.tasks import EndEffectorTask
from wmra.trajectories import Arc, Line, SegmentTrack, SineTrack

DT = 0.05
#: a line, then arcs turning left (r = 0.8 m) and right (r = 1.2 m), then a line
SEGMENTS = [Line(1.0), Arc(0.8, math.pi / 3), Arc(1.2, -math.pi / 2), Line(2.0)]
#: where the first arc ends [m]
JUNCTION_2 = 1.0 + 0.8 * math.pi / 3


def _segments() -> SegmentTrack:
    return SegmentTrack([0.3, -0.2], 0.4, SEGMENTS)


def test_mean_curvature_across_the_jumps():
    """κ̄ is the share of each piece's curvature in the travel, in either direction."""
    basis = TrackConstraint(_segments())
    # 1 mm of line, 3 mm of the left arc
    assert basis.mean_curvature(0.999, 0.004) == pytest.approx(0.75 * 1.25, abs=1e-9)
    assert basis.mean_curvature(1.003, -0.004) == pytest.approx(0.75 * 1.25, abs=1e-9)
    # 1 mm of each arc: (1.25 − 1/1.2) / 2
    left, right = 1 / 0.8, -1 / 1.2
    k = basis.mean_curvature(JUNCTION_2 - 0.001, 0.002)
    assert k == pytest.approx((left + right) / 2, abs=1e-9)
    # inside one piece it is that piece's curvature; no travel: κ(s)
    assert basis.mean_curvature(1.2, 0.01) == pytest.approx(left, abs=1e-9)
    before = JUNCTION_2 - 0.001
    assert basis.mean_curvature(before, 0.0) == basis.track.curvature(before)
    # clipped at the track's end: the arc's curvature over what is left of it
    ends_turning = TrackConstraint(SegmentTrack([0.0, 0.0], 0.0, [Line(1.0), Arc(0.5, 1.0)]))
    assert ends_turning.mean_curvature(1.49, 0.05) == pytest.approx(2.0, abs=1e-9)
    # a smooth track: within |dκ/ds| Δs / 2 of κ(s) (and there, close to κ at the middle)
    sine = TrackConstraint(SineTrack(0.2, -0.5, 1.7, -3.0, 6.0))
    s, ds = 1.3, 0.01
    mid = sine.track.curvature(s + ds / 2)
    assert sine.mean_curvature(s, ds) == pytest.approx(mid, abs=1e-5)
    assert abs(sine.mean_curvature(s, ds) - sine.track.curvature(s)) > 1e-4


def test_travel_follows_the_mode(wmra_robot):
    """Δs = Ṡ⁻ dt under "period"; 0 under "point", without dt or without a previous."""
    prev = np.zeros(wmra_robot.nv)
    prev[wmra_robot.n] = 0.3
    period, point = TrackConstraint(_segments()), TrackConstraint(_segments(), "point")
    assert period.travel(wmra_robot, DT, prev) == pytest.approx(0.015)
    assert point.travel(wmra_robot, DT, prev) == 0.0
    assert period.travel(wmra_robot, None, prev) == 0.0
    assert period.travel(wmra_robot, DT, None) == 0.0
    with pytest.raises(wmra.InvalidValueError, match="valid choices: 'period', 'point'"):
        TrackConstraint(_segments(), curvature="mean")


@pytest.mark.parametrize("name", ["sine", "segments"])
def test_compiled_mean_curvature_matches(name):
    """The kernel's κ̄ is the track constraint's, on both compiled track kinds, with
    travels that cross the pieces' ends and the track's."""
    track = _segments() if name == "segments" else SineTrack(0.2, -0.5, 1.7, -3.0, 6.0)
    basis, compiled = TrackConstraint(track), compile_track(track)
    rng = np.random.default_rng(5)
    for s in [*rng.uniform(0.0, track.length, 40), 0.999, JUNCTION_2 - 1e-3, track.length]:
        for travel in (*rng.uniform(-0.05, 0.05, 3), 0.0, 1e-13):
            want = basis.mean_curvature(s, travel)
            assert compiled.mean_curvature(s, travel) == pytest.approx(want, rel=1e-9, abs=1e-9)


def _stack_at_junction(robot, curvature, travel_solves=8):
    """A tool task on the segment track, the platform 1 mm before the line meets the arc."""
    basis = TrackConstraint(_segments(), curvature, travel_solves)
    state = basis.state_at(robot, np.radians([10, 40, -20, 80, 10, 30, 0]), 0.999)
    kin = robot.forward(state)
    T = kin.T_world_ee.homogeneous.copy()
    T[:3, 3] += [0.004, 0.002, 0.0]
    ee = EndEffectorTask(T, gain=1 / DT)
    objective = ManipulabilityObjective("stack", gain=1.0)
    stack = Stack([Level(ee, SRDamping(0.1, 0.001))], objective=objective, basis=basis)
    return state, stack


def _track_turn(stack, state, travel):
    """The track's own heading change over ``travel`` [m] from the state [rad]."""
    basis = stack.basis
    s = basis.arclength(state)
    return basis.track.heading(s + travel) - basis.track.heading(s)


@pytest.mark.parametrize(
    ("curvature", "travel_solves"), [("period", 8), ("period", 1), ("point", 8)]
)
def test_both_paths_turn_with_the_track(wmra_robot, curvature, travel_solves):
    """A step whose previous speed carries the platform over the junction. With the
    travel search ("period", 8 solves) the velocity turns the platform as the track turns
    over the step's own travel; with one solve by κ̄(Ṡ⁻ dt) Ṡ, which misses it (the
    step's Ṡ is not the previous one); under "point" by κ(s) Ṡ = 0. The fast step agrees,
    report and all."""
    robot, n = wmra_robot, wmra_robot.n
    state, stack = _stack_at_junction(robot, curvature, travel_solves)
    prev = np.zeros(robot.nv)
    prev[n] = 0.08  # 4 mm per period: 1 mm of line, 3 of arc
    qdot, report = solve(robot, robot.forward(state), stack, dt=DT, previous=prev)
    made = qdot[n] * DT
    assert made > 1e-3 + 1e-4  # over the junction
    miss = abs(qdot[n + 1] * DT - _track_turn(stack, state, made))
    assert report.heading_gap == pytest.approx(miss, abs=1e-12)
    if curvature == "period" and travel_solves > 1:
        assert miss <= HEADING_TOL
        assert report.travel_solves > 1
        assert report.travel == pytest.approx(made, abs=1e-5)
    elif curvature == "period":
        kappa = 0.75 * 1.25  # over the previous speed's 4 mm
        assert qdot[n + 1] == pytest.approx(kappa * qdot[n], abs=1e-12)
        assert miss > 20 * HEADING_TOL
        assert (report.travel, report.travel_solves) == (pytest.approx(0.004), 1)
    else:
        assert qdot[n + 1] == 0.0
        assert (report.travel, report.travel_solves) == (0.0, 1)
    fast = FastSolver(robot, stack)
    assert fast.plan.track_solves == (travel_solves if curvature == "period" else 0)
    np.testing.assert_allclose(fast.step(state, DT, previous=prev), qdot, rtol=0, atol=1e-10)
    fast_report = fast.report(DT)
    assert fast_report.travel == pytest.approx(report.travel, abs=1e-12)
    assert fast_report.heading_gap == pytest.approx(report.heading_gap, abs=1e-12)
    assert fast_report.travel_solves == report.travel_solves
    # at rest (no previous) the first solve reads κ(s); the search still follows the travel
    _, rest_report = solve(robot, robot.forward(state), stack, dt=DT)
    if curvature == "period" and travel_solves > 1:
        assert rest_report.heading_gap <= HEADING_TOL
    else:
        assert rest_report.travel == 0.0 and rest_report.travel_solves == 1


def test_next_travel_finds_the_root():
    """The search on a known travel map out(t) = 0.004 + 0.3 (t − 0.004) + 2 (t − 0.003)²:
    the fixed-point step, then secants, to g(t) = out(t) − t = 0 within a few solves; the
    budget stops it at the smallest gap."""

    def out(t):
        return 0.004 + 0.3 * (t - 0.004) + 2.0 * (t - 0.003) ** 2

    def gap(t):
        return 10.0 * abs(out(t) - t)  # a heading gap growing with the mismatch

    memo, t, solves = np.full(4, np.nan), 0.006, 1
    while True:
        nxt, stop = next_travel(memo, t, out(t), gap(t), solves, 8)
        if stop:
            break
        t, solves = nxt, solves + 1
    assert gap(t) <= HEADING_TOL
    assert nxt == t
    assert 2 < solves <= 5
    # a budget of 2: stops after the second solve, at whichever had the smaller gap
    memo, t0 = np.full(4, np.nan), 0.006
    t1, stop = next_travel(memo, t0, out(t0), gap(t0), 1, 2)
    assert not stop and t1 == out(t0)
    best, stop = next_travel(memo, t1, out(t1), gap(t1), 2, 2)
    assert stop and best == (t1 if gap(t1) < gap(t0) else t0)


def test_scenarios_choose_by_policy():
    """ "auto": the period's curvature under sns, the dissertation's κ(s) under seed."""
    sc = get_scenario("wmra-pick-place")
    assert sc.curvature == "period"
    assert sc.with_variant(None, bounds="seed").curvature == "point"
    assert sc.with_variant(None, bounds="seed", track_curvature="period").curvature == "period"
    with pytest.raises(wmra.InvalidValueError, match="track_curvature"):
        sc.with_variant(None, track_curvature="tangent")


def test_pick_and_place_junctions(scenario_run):
    """wmra-pick-place under sns: the tool's one-period spikes where the track's curvature
    jumps go with the step's own travel (0.008 mm worst on the nominal start, against
    0.39 mm with the previous speed's travel and 0.92 mm with κ(s), 1.02 mm before the
    platform braked for the jumps); both paths give the same run; seed keeps the
    dissertation's κ(s) (1.43 mm)."""
    period = scenario_run("wmra-pick-place")
    predicted = scenario_run("wmra-pick-place", track_travel_solves=1)
    point = scenario_run("wmra-pick-place", track_curvature="point")
    seed = scenario_run("wmra-pick-place", bounds="seed")
    assert period.metrics["ee_pos_err_max"] < 0.02e-3
    assert 0.3e-3 < predicted.metrics["ee_pos_err_max"] < 0.45e-3
    assert 0.85e-3 < point.metrics["ee_pos_err_max"] < 0.97e-3
    assert seed.metrics["ee_pos_err_max"] == pytest.approx(1.434e-3, abs=5e-6)
    reference = scenario_run("wmra-pick-place", solver="reference")
    assert reference.metrics["ee_pos_err_max"] == pytest.approx(
        period.metrics["ee_pos_err_max"], rel=1e-6
    )
