"""The platform's speed caps (:class:`wmra.limits.PlatformSpeedLimit`; under sns the yaw
rate at 1 rad/s by default): the interval they make with the acceleration bounds, the
defaults, whole runs on both paths, and what the report says when a cap holds a level.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmra.errors import InvalidValueError
from wmra.limits import (
    DEFAULT_YAW_RATE,
    PlatformAccelerationLimit,
    PlatformSpeedLimit,
    platform_rate_interval,
    platform_speeds,
)
from wmra.scenarios import get_scenario, run
from wmra.scenarios.why import CAUSES, level_cause, why_not_met
from wmra.solver import Stack
from wmra.solver.report import held_codes, held_labels
from wmra.tasks import EndEffectorTask

DT = 0.05


def test_the_cap_meets_the_acceleration_bound_as_a_joint_speed_does():
    """Inside the cap the acceleration bound alone; the cap where it is the tighter; a
    rate above the cap slows down at the acceleration bound (the bound takes precedence,
    so the interval is never empty); without a period the cap alone."""
    lo, hi, below, above = platform_rate_interval(0.2, 1.0, 1.5, DT)
    assert (lo, hi, below, above) == pytest.approx((0.125, 0.275, 1, 1), abs=1e-15)
    lo, hi, below, above = platform_rate_interval(0.99, 1.0, 1.5, DT)
    assert (lo, hi) == pytest.approx((0.915, 1.0), abs=1e-15) and (below, above) == (1, 2)
    lo, hi, below, above = platform_rate_interval(-0.99, 1.0, 1.5, DT)
    assert (lo, hi) == pytest.approx((-1.0, -0.915), abs=1e-15) and (below, above) == (2, 1)
    lo, hi, below, above = platform_rate_interval(1.3, 1.0, 1.5, DT)
    assert lo == hi == pytest.approx(1.225, abs=1e-15) and (below, above) == (1, 1)
    assert platform_rate_interval(0.4, 1.0, 1.5, -1.0) == (-1.0, 1.0, 2, 2)
    assert platform_rate_interval(0.4, math.inf, math.inf, DT) == (-math.inf, math.inf, 0, 0)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "1"])
def test_a_bad_cap_is_refused(bad):
    with pytest.raises(InvalidValueError, match="platform yaw speed cap must be > 0"):
        PlatformSpeedLimit(yaw=bad)
    with pytest.raises(InvalidValueError, match="platform linear speed cap must be > 0"):
        PlatformSpeedLimit(linear=bad)
    with pytest.raises(InvalidValueError, match="platform_yaw_rate must be None or > 0"):
        get_scenario("pmm-spherical").with_variant(None, platform_yaw_rate=bad)


def test_sns_caps_the_yaw_rate_by_default_and_seed_does_not(pmm):
    task = EndEffectorTask(np.eye(4), gain=1 / DT)
    sns = [lim for lim in Stack([task], bounds="sns").limits if isinstance(lim, PlatformSpeedLimit)]
    assert [lim.caps for lim in sns] == [(math.inf, DEFAULT_YAW_RATE)] and DEFAULT_YAW_RATE == 1.0
    assert platform_speeds(Stack([task], bounds="seed").limits) == (math.inf, math.inf)
    assert platform_speeds(Stack([task], bounds="sns", max_platform_speed=None).limits) == (
        math.inf, math.inf)  # fmt: skip
    rows = PlatformSpeedLimit(0.8, 0.5).rows(pmm, pmm.state(), DT)
    assert rows.labels == ("platform speed", "platform yaw speed")
    np.testing.assert_array_equal(rows.hi, [0.8, 0.5])
    np.testing.assert_array_equal(rows.A[:, pmm.n :], np.eye(2))
    assert PlatformSpeedLimit().rows(pmm, pmm.state(), DT).labels == ("platform yaw speed",)


@pytest.mark.parametrize(
    ("scenario", "variant", "cap"),
    [("pmm-spherical", "ee-first-all", 0.2), ("pmm-track", "mm", 0.4)],
)
def test_a_capped_run_keeps_the_cap_on_both_paths(pmm, scenario, variant, cap):
    """The nominal PMM runs turn at up to 0.37 and 0.68 rad/s. Capped below that, both
    paths keep |φ̇| within the cap on every step (on the track φ̇ = κ Ṡ: the platform
    slows in the turns), agree step by step, and name the cap where it held a level; the
    platform's acceleration bounds still hold."""
    n = pmm.n
    free = run(scenario, variant, robot=pmm)
    assert np.abs(free.log["qdot"][:, n + 1]).max() > cap + 0.1
    out = {}
    for solver in ("fast", "reference"):
        res = run(scenario, variant, robot=pmm, solver=solver, platform_yaw_rate=cap)
        q = res.log["qdot"]
        assert np.abs(q[:, n + 1]).max() <= cap * (1 + 1e-9)
        acc = np.abs(np.diff(q[:, n:], axis=0)) / DT
        assert acc[:, 0].max() <= 1.0 + 1e-9 and acc[:, 1].max() <= 1.5 + 1e-9
        out[solver] = res
    fast, ref = out["fast"], out["reference"]
    # step by step the same, but where the two paths' round-off (numpy's SIMD sin and cos
    # on an AVX-512 machine against numba's) tips a bound's tolerance in the freedom
    # both levels leave: measured on the spherical run, row 627 of 1811, 3.8e-4 rad/s in
    # the arm at the same task scales and residuals, then 1e-9 to 1e-6 for 224 rows
    gap = np.abs(fast.log["qdot"] - ref.log["qdot"]).max(axis=1)
    assert np.median(gap) <= 1e-9 and gap.max() <= 1e-3
    np.testing.assert_allclose(fast.log["level_scale"], ref.log["level_scale"], atol=1e-5)
    assert fast.metrics["ee_pos_err_max"] == pytest.approx(ref.metrics["ee_pos_err_max"],
                                                           rel=1e-3)  # fmt: skip
    np.testing.assert_array_equal(fast.log["held"], ref.log["held"])
    # the cap held a level (code 2, "speed"): off a track the yaw rate's row, on one the
    # forward speed's (the turns ahead), whose yaw row is κ̄ Ṡ
    slot = n + 3 if fast.setup.constraint is None else n + 2
    assert np.any(np.abs(fast.log["held"][:, :, slot]) == 2)
    text = " | ".join(why_not_met(fast.log, top=3))
    assert ("platform yaw speed" if slot == n + 3 else "platform speed") in text


def test_the_cap_holds_the_spherical_level_not_the_tool(pmm):
    """ee-first: the cap holds level 2 (the platform's spherical coordinates), never the
    tool's level, whose error is the uncapped run's to the last bit."""
    free = run("pmm-spherical", "ee-first-all", robot=pmm)
    capped = run("pmm-spherical", "ee-first-all", robot=pmm, platform_yaw_rate=0.2)
    assert capped.metrics["ee_pos_err_max"] == free.metrics["ee_pos_err_max"]
    scaled = np.flatnonzero(capped.log["level_scale"][1:, 1] < 1.0) + 1
    assert scaled.size > 50
    assert level_cause(capped.log, scaled, level=1) == "platform yaw speed"
    assert level_cause(free.log, scaled, level=1) != "platform yaw speed"
    assert "platform yaw speed" in CAUSES and "platform speed" in CAUSES


def test_held_codes_name_the_bound_of_a_platform_rate():
    """A ``held`` row's platform slots carry which bound held them, as a joint's do."""
    joints = ("a", "b")
    labels = ("b speed (upper)", "platform acceleration (lower)", "platform yaw speed (upper)",
              "left wheel speed (upper)")  # fmt: skip
    row = held_codes(joints, labels)
    np.testing.assert_array_equal(row, [0, 2, 1, 0, -1, 2, 0, 0])
    assert set(held_labels(joints, row)) == set(labels)


def test_the_yaw_cap_and_acceleration_limits_combine_into_one_row(pmm):
    """Given together, the general path bounds φ̇ by one row (the acceleration bound's
    interval cut by the cap), as the fast path's kernel does."""
    from wmra.solver.solve import _platform_inputs, platform_rows

    limits = [PlatformAccelerationLimit(1.0, 1.5), PlatformSpeedLimit(yaw=0.5)]
    stack = Stack([EndEffectorTask(np.eye(4), gain=1 / DT)], bounds="sns", limits=limits)
    prev = np.zeros(pmm.nv)
    prev[pmm.n :] = (0.3, 0.48)
    inputs = _platform_inputs(stack)
    assert inputs is not None
    rows, below, above = platform_rows(pmm, inputs, DT, prev)
    assert rows.labels == ("platform", "platform yaw")
    np.testing.assert_allclose(rows.lo, [0.25, 0.405], atol=1e-15)
    np.testing.assert_allclose(rows.hi, [0.35, 0.5], atol=1e-15)
    np.testing.assert_array_equal(below, [1, 1])
    np.testing.assert_array_equal(above, [1, 2])


@pytest.mark.parametrize("scenario", ["pmm-track", "wmra-pick-place"])
def test_both_paths_brake_for_the_same_turns(scenario, pmm, wmra_robot):
    """The speed along a track that its turns ahead allow: the general path reads the
    track's curvature, the fast path its compiled track; they agree, it is below the
    turn's own ω / |κ| ahead of a turn, and it is inf at rest or without the cap."""
    from wmra.limits import junction_speed_cap
    from wmra.scenarios import build
    from wmra.solver import _kernels
    from wmra.solver.compiled_track import compile_track
    from wmra.solver.solve import turn_cap

    robot = pmm if scenario == "pmm-track" else wmra_robot
    omega = 0.4 if scenario == "pmm-track" else 0.1  # [rad/s] tight enough to brake for
    setup = build(get_scenario(scenario).with_variant("mm", platform_yaw_rate=omega), robot)
    stack, track = setup.stack, setup.stack.basis.track
    compiled = compile_track(track)
    n, a, alpha, v0 = robot.n, 1.0, 1.5, 0.6
    braked = 0
    for s in np.linspace(0.1, track.length - 0.1, 40):
        state = setup.stack.basis.state_at(robot, setup.state0.arm, float(s))
        prev = np.zeros(robot.nv)
        prev[n] = v0
        general = turn_cap(stack, robot, state, DT, prev)
        fast = _kernels.turn_cap_on_track(compiled.tk, compiled.tf, float(s), v0, omega, alpha,
                                          a, DT)  # fmt: skip
        assert general == pytest.approx(fast, rel=1e-9, abs=1e-12)
        # by hand, on a fine grid of the samples' reach: the fastest speed now that
        # reaches each point at no more than ω / |κ| there (within this period, or
        # braking at a after it), exactly and with each point's turn a sample's spacing
        # earlier (as the samples brake for it: never looser than exact)
        v = v0 + a * DT
        reach = v * v / (2 * a) + v * DT
        gap = reach / 12
        d = np.linspace(gap, reach, 2000)
        k = np.abs([track.curvature(float(s + x)) for x in d])
        target = np.where(k > 0, omega / np.maximum(k, 1e-300), np.inf)

        def fastest(dist, target=target):
            after = -a * DT + np.sqrt((a * DT) ** 2 + target**2 + 2 * a * dist)
            return np.min(np.where(dist <= target * DT, target, after))

        # and the track's curvature jumps (tests/test_curvature_jumps.py)
        jumps = junction_speed_cap(*track.curvature_jumps(), float(s), v0, alpha, a, DT)
        assert min(fastest(d - gap), jumps) - 1e-9 <= general <= min(fastest(d), jumps) + 1e-9
        braked += general < v0 + a * DT
        prev[n] = 0.0
        assert turn_cap(stack, robot, state, DT, prev) == math.inf
    assert braked >= 5
    off = build(get_scenario(scenario).with_variant("mm", platform_yaw_rate=None), robot)
    prev = np.zeros(robot.nv)
    prev[n] = 0.6
    assert turn_cap(off.stack, robot, off.state0, DT, prev) == math.inf


@pytest.mark.parametrize("scenario", ["pmm-track", "tiago-track", "wmra-pick-place"])
def test_turns_out_of_reach_are_skipped_without_changing_a_row(scenario, pmm, tiago, wmra_robot):
    """A track's |κ| bound (both evaluators alike) holds at every sampled point, and where
    it says no turn can bind this period the sampled cap leaves the row as it is: the
    skip changes nothing but the cost."""
    from wmra.limits import TURN_SAMPLES, turn_point, turn_reach, turn_speed_cap
    from wmra.scenarios import build
    from wmra.solver import _track_eval
    from wmra.solver.compiled_track import compile_track
    from wmra.solver.solve import _platform_inputs, platform_rows

    robot = {"pmm-track": pmm, "tiago-track": tiago}.get(scenario, wmra_robot)
    setup = build(get_scenario(scenario).with_variant("mm"), robot)
    track, compiled = setup.stack.basis.track, compile_track(setup.stack.basis.track)
    kmax = track.max_curvature()
    assert kmax == _track_eval.max_curvature(compiled.tk, compiled.tf) > 0
    grid = np.linspace(0.0, track.length, 3001)
    assert max(abs(track.curvature(float(s))) for s in grid) <= kmax * (1 + 1e-12)
    inputs = _platform_inputs(setup.stack)
    assert inputs is not None
    n, a, omega = robot.n, 1.0, 1.0
    rng = np.random.default_rng(3)
    skipped = 0
    for _ in range(200):
        s, v = rng.uniform(0.0, track.length), rng.uniform(-1.2, 1.2)
        if (abs(v) + a * DT) * kmax > omega:
            continue
        skipped += 1
        reach = turn_reach(v, a, DT)
        kappas = np.array([track.curvature(turn_point(s, reach, j)) for j in range(TURN_SAMPLES)])
        cap = turn_speed_cap(kappas, reach, omega, a, DT)
        prev = np.zeros(robot.nv)
        prev[n] = v
        full, b1, a1 = platform_rows(robot, inputs, DT, prev, cap)
        skip, b2, a2 = platform_rows(robot, inputs, DT, prev)
        np.testing.assert_array_equal(full.lo, skip.lo)
        np.testing.assert_array_equal(full.hi, skip.hi)
        np.testing.assert_array_equal(np.r_[b1, a1], np.r_[b2, a2])
    assert skipped >= 20
