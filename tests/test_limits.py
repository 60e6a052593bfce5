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
