"""Level 1's give-way on a track keeps the platform's speed
(``TrackConstraint(give_way_inertia=...)``): both paths, and the rocking it removes.

The weighting itself (the give-way's minimiser with μ (u_i − p_i)² added) is checked
against its optimality conditions in ``tests/test_sns.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from wmra.bases import TrackConstraint
from wmra.bases.track import GIVE_WAY_INERTIA
from wmra.errors import InvalidValueError
from wmra.limits import DEFAULT_LINEAR
from wmra.scenarios import get_scenario, run
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver
from wmra.solver.stack import default_limits
from wmra.tasks import EndEffectorTask
from wmra.trajectories import SineTrack

DT = 0.05
#: a random start of bench.robustness (seed 16, wmra-track mm, ``random`` #2) whose
#: platform rocked between its acceleration bounds (180 reversals) with its tool 0.24 m
#: behind: the stretched arm leaves the track's turn the one way to move it sideways
ROCKING_START = (-63.54081291059746, -64.71129553112078, 54.871671284086254,
                 52.84688687388232, 20.377971533359716, 29.607282785419756,
                 34.61583557108401)  # fmt: skip


def _flips(acc: np.ndarray, bound: float) -> int:
    """Reversals of a platform acceleration between periods, both at least half its
    bound (bench.robustness's ``platform_acc_flips``)."""
    big = np.abs(acc) >= 0.5 * bound
    return int(np.count_nonzero((np.sign(acc[1:]) != np.sign(acc[:-1])) & big[1:] & big[:-1]))


def test_the_give_way_keeps_the_platform_speed_on_both_paths(tiago):
    """A track stack whose level 1 is out of reach (the tool 0.3 m off) under sns with the
    platform's acceleration bounded: both paths give the same velocity; its Ṡ stays
    nearer the previous speed than without the inertia, and a level that fits does not
    change."""
    robot = tiago
    track = SineTrack(0.0, 0.3, 2.0, -1.0, 5.0)
    rng = np.random.default_rng(4)
    limits = default_limits(max_joint_acceleration="default", max_platform_acceleration=(1.0, 1.5))
    n, engaged = robot.n, 0
    for trial in range(12):
        basis = TrackConstraint(track, "point")
        off = TrackConstraint(track, "point", give_way_inertia=0.0)
        state = basis.state_at(robot, robot.random_state(rng).arm * 0.5, 1.5)
        kin = robot.forward(state)
        T = kin.T_world_ee.homogeneous.copy()
        far = trial % 3 != 0  # two in three out of reach
        T[:3, 3] += rng.normal(size=3) * (0.3 if far else 0.002)
        prev = np.zeros(robot.nv)
        prev[n] = rng.uniform(-0.3, 0.3)
        prev[n + 1] = prev[n] * track.curvature(1.5)
        results = {}
        for name, b in (("on", basis), ("off", off)):
            task = EndEffectorTask(T, gain=1 / DT)
            stack = Stack([Level(task, SRDamping())], basis=b, bounds="sns", limits=limits)
            qdot, report = solve(robot, kin, stack, dt=DT, previous=prev)
            fast = FastSolver(robot, stack)
            np.testing.assert_allclose(fast.step(state, DT, previous=prev), qdot, atol=1e-9)
            results[name] = (qdot, report.levels[0].scale)
            kin = robot.forward(state)
        (q_on, s_on), (q_off, s_off) = results["on"], results["off"]
        assert s_on == pytest.approx(s_off, abs=1e-12)  # the scale is the programme's
        if s_on >= 1.0 - 1e-9:
            np.testing.assert_allclose(q_on, q_off, atol=1e-12)
            continue
        engaged += 1
        assert abs(q_on[n] - prev[n]) <= abs(q_off[n] - prev[n]) + 1e-12
    assert engaged >= 6


def test_a_stretched_arm_on_a_track_no_longer_rocks_the_platform(wmra_robot):
    """The run that rocked (180 reversals at ≥ 0.5 m/s², about 1 Hz): with the default
    inertia the platform reverses a few times, its tool no further behind."""
    sc = get_scenario("wmra-track")
    out = {}
    for mu in (GIVE_WAY_INERTIA, 0.0):
        res = run(sc, "mm", robot=wmra_robot, arm_deg=ROCKING_START, track_give_way_inertia=mu)
        acc = np.diff(res.log["qdot"][1:, wmra_robot.n]) / sc.dt
        out[mu] = (_flips(acc, DEFAULT_LINEAR), res.metrics["ee_pos_err_max"])
    (flips, err), (flips0, err0) = out[GIVE_WAY_INERTIA], out[0.0]
    assert flips0 > 150 and flips < 15
    assert err <= err0 + 1e-3


@pytest.mark.parametrize("bad", [-1.0, float("inf"), float("nan"), True, "8"])
def test_a_bad_inertia_is_refused(bad):
    with pytest.raises(InvalidValueError, match="give_way_inertia must be a finite number >= 0"):
        TrackConstraint(SineTrack(0.0, 0.3, 2.0, -1.0, 5.0), give_way_inertia=bad)
    with pytest.raises(InvalidValueError, match="track_give_way_inertia must be"):
        get_scenario("wmra-track").with_variant(None, track_give_way_inertia=bad)
