"""Limits as objects: each gives lo ≤ A q̇ ≤ hi; the stack takes a list; both paths meet them."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from wmra.errors import InvalidValueError
from wmra.limits import JointPositionLimit, JointSpeedLimit, Limit, LimitRows, WheelSpeedLimit
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver, UnsupportedStackError
from wmra.tasks import EndEffectorTask, PlatformTask

DT = 0.05


class PlatformSpeedLimit(Limit):
    """A user's own limit: |Ṡ| ≤ v_max [m/s] (no kernel code)."""

    name = "platform speed"

    def __init__(self, v_max: float) -> None:
        self.v_max = v_max

    def rows(self, robot, state, dt):
        A = np.zeros((1, robot.nv))
        A[0, robot.n] = 1.0
        return LimitRows(A, np.array([-self.v_max]), np.array([self.v_max]))


def _stack(pmm, **kw):
    state = pmm.state(np.deg2rad([10, 60, 100]), [0, 0, np.deg2rad(-35)])
    T = pmm.forward(state).T_world_ee.copy()
    T.translation = T.translation + np.array([0.3, -0.2, 0.0])
    ee = EndEffectorTask(T, rows=("x", "y"), gain=1 / DT)
    plat = PlatformTask(target=[0.2, 0.1], gain=1 / DT)
    levels = [Level(ee, SRDamping()), Level(plat, SRDamping())]
    return state, Stack(levels, **kw)


def _solve(robot, state, stack):
    return solve(robot, robot.forward(state), stack, dt=DT)


def test_rows_of_each_limit(pmm):
    state = pmm.state(pmm.lower + 0.01, [0, 0, 0])
    rows = JointSpeedLimit(2.0).rows(pmm, state, DT)
    np.testing.assert_array_equal(rows.A, np.eye(3, 5))
    np.testing.assert_array_equal(rows.hi, [2.0] * 3)
    lo, hi = JointPositionLimit().bounds(pmm, state.arm, DT)
    np.testing.assert_allclose(lo, -0.01 / DT)  # 10 mrad to the lower limit in 50 ms
    np.testing.assert_allclose(hi, (pmm.upper - state.arm) / DT)
    assert JointPositionLimit().rows(pmm, state, None).A.shape == (0, 5)  # no period
    w = WheelSpeedLimit(4.0).rows(pmm, state, DT)
    # Ṡ = 1 m/s: both wheels at 1/r; φ̇ = 1 rad/s: the wheels at ∓ (b/2)/r
    r, b = pmm.drive.wheel_radius, pmm.drive.wheel_separation
    np.testing.assert_allclose(w.A[:, 3], [1 / r, 1 / r])
    np.testing.assert_allclose(np.abs(w.A[:, 4]), [b / 2 / r] * 2)
    assert w.A[0, 4] == -w.A[1, 4] and w.A[:, :3].any() == 0
    assert WheelSpeedLimit(math.inf).rows(pmm, state, DT).A.shape == (0, 5)


def test_bad_limits_are_named(pmm):
    with pytest.raises(InvalidValueError, match="joint speed caps must be > 0"):
        JointSpeedLimit(0.0)
    with pytest.raises(InvalidValueError, match="'urdf'"):
        JointSpeedLimit("fast")
    with pytest.raises(InvalidValueError, match="1 or 3 values"):
        JointSpeedLimit([1.0, 2.0]).caps(pmm)
    with pytest.raises(InvalidValueError, match="wheel speed cap must be > 0"):
        WheelSpeedLimit(-1)
    with pytest.raises(InvalidValueError, match="lower > upper"):
        JointPositionLimit([1, 1, 1], [0, 0, 0])
    with pytest.raises(InvalidValueError, match="not both"):
        _stack(pmm, limits=[JointSpeedLimit()], max_joint_speed=1.0)
    with pytest.raises(InvalidValueError, match="Limit objects"):
        _stack(pmm, limits=["urdf"])


def test_keywords_and_the_same_limits_solve_alike(pmm):
    state, by_keywords = _stack(pmm, max_joint_speed=0.3, max_wheel_speed=2.0)
    _, by_objects = _stack(
        pmm, limits=[WheelSpeedLimit(2.0), JointPositionLimit(), JointSpeedLimit(0.3)]
    )
    q1, r1 = _solve(pmm, state, by_keywords)
    q2, r2 = _solve(pmm, state, by_objects)
    assert r1.scale < 1.0 or min(lv.scale for lv in r1.levels) < 1.0  # the caps bind
    np.testing.assert_array_equal(q1, q2)  # the order of the rows does not matter
    fast = FastSolver(pmm, by_objects).step(state, DT)
    np.testing.assert_allclose(fast, q1, rtol=0, atol=1e-12)


def test_own_position_limits_bind_on_both_paths(pmm):
    state, free = _stack(pmm, max_joint_speed=None, max_wheel_speed=None)
    q_free, _ = _solve(pmm, state, free)
    j = int(np.argmax(np.abs(q_free[:3])))  # the joint that moves most
    lower, upper = pmm.lower.copy(), pmm.upper.copy()
    room = 0.2 * abs(q_free[j]) * DT  # a fifth of its step
    if q_free[j] > 0:
        upper[j] = state.arm[j] + room
    else:
        lower[j] = state.arm[j] - room
    _, tight = _stack(pmm, limits=[JointPositionLimit(lower, upper)])
    qdot, report = _solve(pmm, state, tight)
    assert abs(qdot[j]) * DT == pytest.approx(room, rel=1e-9)  # up to the limit, no further
    assert report.scale < 1.0 or min(lv.scale for lv in report.levels) < 1.0
    np.testing.assert_allclose(FastSolver(pmm, tight).step(state, DT), qdot, atol=1e-12)


def test_a_users_limit_works_on_the_general_path_only(pmm):
    state, stack = _stack(pmm, limits=[PlatformSpeedLimit(0.05)])
    free, _ = _solve(pmm, state, _stack(pmm, limits=[])[1])
    assert abs(free[3]) > 0.05  # the limit matters here
    qdot, _ = _solve(pmm, state, stack)
    assert abs(qdot[3]) <= 0.05 + 1e-12
    with pytest.raises(UnsupportedStackError, match="PlatformSpeedLimit"):
        FastSolver(pmm, stack)


def test_supervisor_takes_the_stacks_limits_and_only_tightens(wmra_robot):
    from wmra.hw import Supervisor

    tight = Supervisor(
        wmra_robot, lambda r: None, limits=[JointSpeedLimit(0.1), WheelSpeedLimit(1e3)]
    )
    np.testing.assert_array_equal(tight.joint_caps, np.minimum(0.1, wmra_robot.velocity_limit))
    assert tight.wheel_cap == wmra_robot.drive.max_wheel_speed  # 1e3 is looser: ignored
    lower = wmra_robot.lower + 0.2
    inner = Supervisor(wmra_robot, lambda r: None, limits=[JointPositionLimit(lower=lower)])
    np.testing.assert_array_equal(inner.lower, lower)
    np.testing.assert_array_equal(inner.upper, wmra_robot.upper)


def test_moved_names_still_import_with_a_warning(pmm):
    import wmra.tasks
    from wmra.bases import TrackConstraint
    from wmra.weightings import JointLimitAvoidance

    with pytest.warns(DeprecationWarning, match=r"moved to wmra\.bases\.TrackConstraint"):
        assert wmra.tasks.TrackConstraint is TrackConstraint
    with pytest.warns(DeprecationWarning, match=r"Stack\(weighting=\.\.\.\)"):
        _, stack = _stack(pmm, joint_limits=JointLimitAvoidance())
    assert isinstance(stack.weighting, JointLimitAvoidance)
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        wmra.tasks.Nope  # noqa: B018
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from wmra.tasks import EndEffectorTask  # noqa: F401 - the tasks import silently


def _track_and_start(robot, s):
    from wmra.bases import TrackConstraint
    from wmra.trajectories import SineTrack

    track = TrackConstraint(SineTrack(0.0, 0.1, 1.0, 0.0, 3.0))
    return track, track.state_at(robot, robot.state().arm, s)


def test_the_track_extent_brakes_before_either_end(wmra_robot):
    """TrackExtentLimit's row: Ṡ within [−b(s), b(L − s)], b the braking rate at the
    deceleration (0 at an end); none without a period; bad input named; the default
    limits of an sns stack on a track have it, the seed policy's do not."""
    from wmra.limits import TrackExtentLimit, braking_rate
    from wmra.solver.stack import default_limits

    robot = wmra_robot
    track, _ = _track_and_start(robot, 0.0)
    lim = TrackExtentLimit(track, 0.8)
    L = lim.length
    assert L == pytest.approx(track.track.length) and L > 2.0
    for s, lo, hi in ((0.0, 0.0, braking_rate(L, 0.8, DT)),
                      (1.2, -braking_rate(1.2, 0.8, DT), braking_rate(L - 1.2, 0.8, DT)),
                      (L, -braking_rate(L, 0.8, DT), 0.0)):  # fmt: skip
        _, state = _track_and_start(robot, s)
        rows = lim.rows(robot, state, DT)
        expected = np.zeros((1, robot.nv))
        expected[0, robot.n] = 1.0
        np.testing.assert_array_equal(rows.A, expected)
        assert rows.lo[0] == pytest.approx(lo, abs=1e-6)
        assert rows.hi[0] == pytest.approx(hi, abs=1e-6)
        assert rows.labels == ("track extent",)
    assert lim.rows(robot, state, None).A.shape[0] == 0
    with pytest.raises(InvalidValueError, match="TrackConstraint"):
        TrackExtentLimit("track")  # type: ignore[arg-type]
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(InvalidValueError, match="deceleration must be > 0"):
            TrackExtentLimit(track, bad)
    ee = EndEffectorTask(np.eye(4), rows=("x", "y", "z"))
    kinds = lambda stack: [type(lim).__name__ for lim in stack.limits]  # noqa: E731
    assert kinds(Stack([Level(ee)], basis=track, bounds="sns")).count("TrackExtentLimit") == 1
    assert "TrackExtentLimit" not in kinds(Stack([Level(ee)], basis=track, bounds="seed"))
    assert "TrackExtentLimit" not in kinds(
        Stack([Level(ee)], basis=track, bounds="sns", position_limits=False)
    )
    assert "TrackExtentLimit" not in [type(x).__name__ for x in default_limits()]


@pytest.mark.parametrize("path", ["general", "fast"])
def test_the_platform_does_not_back_off_its_tracks_start(wmra_robot, path):
    """At the track's start with the tool asked to move back along the track, the
    least-norm step would drive the platform backwards past its start (which the
    integrator would then hold, leaving the tool off its path). With the extent the
    platform stays (Ṡ ≥ 0) and the arm does the task; without it Ṡ < 0."""
    from wmra.solver.stack import default_limits

    robot = wmra_robot
    track, state = _track_and_start(robot, 0.0)
    kin = robot.forward(state)
    heading = track.track.pose(0.0)[2]
    T = kin.T_world_ee.copy()
    T.translation = T.translation - 0.004 * np.array([math.cos(heading), math.sin(heading), 0])
    ee = EndEffectorTask(T, rows=("x", "y", "z"), gain=1 / DT)
    keywords = dict(max_joint_acceleration=None, max_platform_acceleration=None)

    def step(stack):
        if path == "general":
            return solve(robot, kin, stack, dt=DT)
        fast = FastSolver(robot, stack)
        return fast.step(state, DT), fast.report(DT)

    with_extent = Stack([Level(ee)], basis=track, bounds="sns", **keywords)
    qdot, report = step(with_extent)
    assert qdot[robot.n] >= -1e-12
    assert report.levels[0].scale == 1.0 and report.levels[0].met
    assert "track extent (lower)" in report.levels[0].saturated
    without = Stack([Level(ee)], basis=track, bounds="sns", limits=default_limits(**keywords))
    qdot_free, _ = step(without)
    assert qdot_free[robot.n] < -1e-3  # the setting does push the platform back


@pytest.mark.parametrize("path", ["general", "fast"])
def test_the_track_extent_is_hard_when_the_bounds_conflict(wmra_robot, path):
    """Backing into the track's start at 0.5 m/s, the platform's acceleration bound
    (soft) cannot stop it within the extent (hard): the acceleration rows are widened,
    the extent holds (Ṡ ≥ 0), and the report says the bounds were relaxed."""
    robot = wmra_robot
    track, state = _track_and_start(robot, 0.0)
    kin = robot.forward(state)
    ee = EndEffectorTask(kin.T_world_ee.copy(), rows=("x", "y", "z"), gain=1 / DT)
    stack = Stack([Level(ee)], basis=track, bounds="sns")
    previous = np.zeros(robot.nv)
    previous[robot.n] = -0.5
    if path == "general":
        qdot, report = solve(robot, kin, stack, dt=DT, previous=previous)
    else:
        fast = FastSolver(robot, stack)
        qdot, report = fast.step(state, DT, previous=previous), fast.report(DT)
    assert qdot[robot.n] >= -1e-12
    assert report.relaxation > 1.0
