"""Pose-estimation correction: wheel errors, T_PK chain, simulated camera, ICP, EKF, square."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("open3d")
pytest.importorskip("filterpy")

import wmra
from wmra.base import DiffDrive, EncoderOdometry, arc_increment
from wmra.errors import InvalidValueError
from wmra.odometry import (
    DepthCamera,
    FrameRegistration,
    IncrementFusion,
    SquareConfig,
    WheelErrorModel,
    build_room,
    calibration_config,
    camera_increment,
    camera_mount,
    evaluate,
    frame_rng,
    increment_matrix,
    increment_vector,
    planar,
    platform_increment,
    run_square,
    se2,
)

DRIVE = DiffDrive(0.17, 0.56, 2000)


def _lifted(x, y, yaw):
    T = se2(x, y, yaw)
    T[2, 3] = 0.17
    return T


# -- encoder and wheel errors ----------------------------------------------------------
def test_ideal_wheels_move_as_the_odometry_says():
    rng = np.random.default_rng(1)
    model = WheelErrorModel.ideal()
    odo = EncoderOdometry(DRIVE)
    pose, wheel = np.zeros(3), np.zeros(2)
    for _ in range(200):
        d = rng.uniform(-0.05, 0.1, 2)
        wheel += d
        dS, dphi = model.true_motion(DRIVE, *d, rng)
        dx, dy, _ = arc_increment(dS, dphi, pose[2])
        pose = pose + np.array([dx, dy, dphi])
        odo.update(*DRIVE.counts(wheel))
    # only the encoder quantisation separates them
    np.testing.assert_allclose(odo.pose, pose, atol=2e-3)


def test_wheelbase_error_scales_turns_by_one_over_eb():
    model = WheelErrorModel(ed=1.0, es=1.0, eb=0.933, slip=0.0)
    left, right = DRIVE.wheel_rates(0.0, 2 * math.pi)  # one commanded turn in 1 s
    _, dphi = model.true_motion(DRIVE, left, right)
    assert dphi == pytest.approx(2 * math.pi / 0.933)
    assert abs(1 - 1 / 0.933) == pytest.approx(0.0718, abs=1e-3)  # the 7.2 % of SPEC §9
    with pytest.raises(InvalidValueError, match="eb must be in"):
        WheelErrorModel(eb=3.0)


# -- transform chain ------------------------------------------------------------------
def test_eq_7_3_then_7_5_is_the_identity_and_matches_camera_poses():
    rng = np.random.default_rng(2)
    T_PK = camera_mount()
    for _ in range(10):
        T = pin.SE3.Random().homogeneous
        np.testing.assert_allclose(
            platform_increment(T_PK, camera_increment(T_PK, T)), T, atol=1e-12
        )
        # the camera increment is the relative pose of the cameras on the two platforms
        A, dP = _lifted(*rng.normal(size=3)), se2(*rng.normal(0, 0.1, 3))
        rel = np.linalg.inv(A @ T_PK) @ (A @ dP @ T_PK)
        np.testing.assert_allclose(camera_increment(T_PK, dP), rel, atol=1e-12)
    v = np.array([0.1, -0.2, 0.03, 0.01, -0.02, 0.3])
    np.testing.assert_allclose(increment_vector(increment_matrix(v)), v, atol=1e-12)


# -- simulated camera -----------------------------------------------------------------
@pytest.fixture(scope="module")
def room():
    return build_room()


def test_depth_of_a_wall_and_its_noise(room):
    bare = build_room(furniture=False)
    T_PK = np.eye(4)
    T_PK[:3, :3] = camera_mount(pitch_down=0.0)[:3, :3]  # level, at the platform origin
    T_PK[2, 3] = 1.0
    clean = DepthCamera(bare, T_PK=T_PK, noise=False)
    # facing +x from x = 1.5: the east wall (x = 3.5) is 2.0 m ahead
    depth = clean.render(se2(1.5, 1.0, 0.0))
    assert depth[240, 320] == pytest.approx(2.0, abs=1e-5)
    # z-depth, not ray length: the same 2.0 m off-centre
    assert depth[240, 600] == pytest.approx(2.0, abs=1e-5)
    noisy = DepthCamera(bare, T_PK=T_PK, dropout=0.0)
    rng = np.random.default_rng(3)
    samples = np.array([noisy.render(se2(1.5, 1.0, 0.0), rng)[200:280, 280:360] for _ in range(3)])
    sigma = 0.0012 + 0.0019 * (2.0 - 0.4) ** 2  # 6.1 mm at 2 m
    assert np.std(samples) == pytest.approx(sigma, rel=0.25)
    # disparity quantisation: values on the 1/8-px grid
    disparity = 525.0 * 0.075 / samples[samples > 0]
    np.testing.assert_allclose(disparity * 8, np.round(disparity * 8), atol=1e-3)
    far = DepthCamera(bare, T_PK=T_PK, noise=False, z_range=(0.5, 1.5))
    assert np.all(far.render(se2(1.5, 1.0, 0.0))[200:280, 280:360] == 0.0)  # out of range


# -- registration ---------------------------------------------------------------------
def test_icp_recovers_a_known_motion(room):
    camera = DepthCamera(room)
    reg = FrameRegistration(camera.intrinsics, camera.T_PK)
    step = se2(0.02, 0.003, math.radians(1.5))
    guess = se2(0.016, 0.0, math.radians(1.2))  # the encoder, 20 % short
    errs = []
    for i, start in enumerate(((0.3, 0.2, 0.4), (1.5, 0.5, 2.0), (1.0, 1.6, -1.0))):
        A = _lifted(*start)
        a = reg.prepare(camera.render(A, frame_rng(4, 2 * i)))
        b = reg.prepare(camera.render(A @ step, frame_rng(4, 2 * i + 1)))
        result = reg.register(b, a, guess)
        assert result.accepted
        err = planar(result.T_P) - planar(step)
        errs.append(np.hypot(*err[:2]))
        assert abs(math.degrees(err[2])) < 0.25  # measured 0.01-0.16 deg
    # over 6 seeds x 3 starts: 0.6-8.4 mm, mean 2.9 (the encoder guess is 5 mm off)
    assert max(errs) < 0.010 and np.mean(errs) < 0.005


def _open3d_threads_now():
    """The thread count Open3D would use here (oneTBB's limit, or this thread's OpenMP)."""
    import open3d as o3d

    if hasattr(o3d.utility, "set_max_threads"):
        return o3d.utility.get_max_threads()
    import threadpoolctl

    return max(i["num_threads"] for i in threadpoolctl.threadpool_info()
               if i["user_api"] == "openmp")  # fmt: skip


@pytest.mark.parametrize("threads", [1, 2, None])
def test_icp_runs_on_the_threads_asked_for(room, monkeypatch, threads):
    import open3d as o3d

    reg_module = o3d.pipelines.registration
    default = _open3d_threads_now()
    seen = []
    icp = reg_module.registration_icp

    def spy(*args, **kwargs):
        seen.append(_open3d_threads_now())
        return icp(*args, **kwargs)

    monkeypatch.setattr(reg_module, "registration_icp", spy)
    camera = DepthCamera(room)
    reg = FrameRegistration(camera.intrinsics, camera.T_PK, threads=threads)
    A = _lifted(0.3, 0.2, 0.4)
    a = reg.prepare(camera.render(A, frame_rng(4, 0)))
    b = reg.prepare(camera.render(A @ se2(0.02, 0.0, 0.01), frame_rng(4, 1)))
    assert reg.register(b, a, se2(0.02, 0.0, 0.01)).accepted
    from wmra.odometry.threads import open3d_threads

    with open3d_threads(threads):  # what the library reports for that limit (≤ the cores)
        expected = _open3d_threads_now()
    assert expected == (default if threads is None else min(threads, expected))
    assert seen == [expected] and (threads != 1 or seen == [1])
    assert _open3d_threads_now() == default  # and restored after


def test_icp_is_bitwise_repeatable(room):
    camera = DepthCamera(room)
    reg = FrameRegistration(camera.intrinsics, camera.T_PK)  # one thread by default
    A = _lifted(1.5, 0.5, 2.0)
    a = reg.prepare(camera.render(A, frame_rng(5, 0)))
    b = reg.prepare(camera.render(A @ se2(0.03, 0.004, 0.02), frame_rng(5, 1)))
    runs = [reg.register(b, a, se2(0.025, 0.0, 0.015)) for _ in range(6)]
    for r in runs[1:]:
        assert np.array_equal(r.T_P, runs[0].T_P)
        assert np.array_equal(r.information, runs[0].information)


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_icp_threads_must_be_a_positive_integer(threads):
    with pytest.raises(InvalidValueError, match="positive integer or None"):
        FrameRegistration(DepthCamera(build_room()).intrinsics, np.eye(4), threads=threads)


def test_featureless_wall_falls_back_to_the_encoder():
    camera = DepthCamera(build_room(furniture=False))
    reg = FrameRegistration(camera.intrinsics, camera.T_PK)
    rng = np.random.default_rng(5)
    A = _lifted(2.2, 1.0, 0.0)  # facing the bare east wall, 1 m ahead
    step = se2(0.02, 0.01, math.radians(1.0))
    enc = se2(0.018, -0.02, math.radians(0.8))  # wrong sideways, as a slipping wheel
    a, b = reg.prepare(camera.render(A, rng)), reg.prepare(camera.render(A @ step, rng))
    result = reg.register(b, a, enc)
    # motion along the wall changes no depth: that direction is the encoder's
    assert result.constraint < reg.min_constraint
    if result.accepted:
        assert result.partial
        assert result.T_P[1, 3] == pytest.approx(enc[1, 3], abs=1e-6)
        assert result.T_P[0, 3] == pytest.approx(step[0, 3], abs=3e-3)  # toward the wall: ICP
    else:
        np.testing.assert_array_equal(result.T_P, enc)
    # nothing in view at all: rejected, the encoder increment used
    empty = reg.prepare(np.zeros((480, 640), np.float32))
    result = reg.register(empty, a, enc)
    assert not result.accepted and result.reason == "too few points"
    np.testing.assert_array_equal(result.T_P, enc)


# -- fusion ---------------------------------------------------------------------------
def _fusion(q, r, planar=True):
    eye = np.eye(6)
    classes = IncrementFusion.CLASSES
    return IncrementFusion(
        {c: q * eye for c in classes}, {c: r * eye for c in classes}, 0.28, planar=planar
    )


def test_ekf_averages_equal_covariances_and_follows_a_precise_icp():
    enc = np.array([0.02, 0.001, 0.0, 0.0, 0.0, 0.01])
    icp = np.array([0.018, -0.001, 0.001, 0.0, 0.001, 0.012])
    fused, P = _fusion(1e-4, 1e-4, planar=False).fuse(enc, icp)
    np.testing.assert_allclose(fused, (enc + icp) / 2, atol=1e-12)
    np.testing.assert_allclose(P, 0.5e-4 * np.eye(6), atol=1e-12)
    # planar (the default): x, y, yaw fused; z, roll, pitch stay the encoder's
    fused, P = _fusion(1e-4, 1e-4).fuse(enc, icp)
    planar_idx = [0, 1, 5]
    np.testing.assert_allclose(fused[planar_idx], ((enc + icp) / 2)[planar_idx], atol=1e-12)
    np.testing.assert_array_equal(fused[[2, 3, 4]], enc[[2, 3, 4]])
    fused, _ = _fusion(1e-4, 1e-12).fuse(enc, icp)
    np.testing.assert_allclose(fused[planar_idx], icp[planar_idx], atol=1e-9)
    fused, _ = _fusion(1e-4, 1e-4).fuse(enc, None)
    np.testing.assert_allclose(fused, enc)
    # q_scale: an encoder increment spanning 3 steps weighs a third as much
    fused, _ = _fusion(1e-4, 1e-4).fuse(enc, icp, q_scale=3.0)
    np.testing.assert_allclose(fused[0], 0.25 * enc[0] + 0.75 * icp[0], atol=1e-12)


def test_calibration_recovers_the_error_covariances():
    rng = np.random.default_rng(6)
    n = 4000
    truth = np.zeros((n, 6))
    truth[: n // 2, 0] = 0.01  # translating
    truth[n // 2 :, 5] = 0.03  # turning
    enc = truth + rng.normal(0, 1e-3, (n, 6))
    icp = truth + rng.normal(0, 2e-4, (n, 6))
    fusion = IncrementFusion.calibrate(enc, icp, truth, np.ones(n, bool), 0.28)
    for c in IncrementFusion.CLASSES:
        np.testing.assert_allclose(np.diag(fusion.Q[c]), 1e-6, rtol=0.15)
        np.testing.assert_allclose(np.diag(fusion.R[c]), 4e-8, rtol=0.15)
    assert fusion.motion_class(truth[0]) == "translation"
    assert fusion.motion_class(truth[-1]) == "rotation"


# -- the square experiment -------------------------------------------------------------
SMALL = SquareConfig(side=0.5, speed=0.3, turn_rate=0.8, rate_hz=10, resolution=0.5, seed=1)


@pytest.fixture(scope="module")
def small_runs():
    keep = {"modes": ("offline",), "registrations": ("keyframe",)}
    return run_square(calibration_config(SMALL), **keep), run_square(SMALL, **keep)


def test_square_icp_beats_the_encoder(small_runs):
    calibration, run = small_runs
    doc = evaluate(calibration, run)
    assert doc["distance_m"] == pytest.approx(2.0, abs=0.1)
    assert doc["rotation_deg"] == pytest.approx(360, abs=40)
    m = doc["methods"]
    # measured over seeds 0-3 (final position [mm] / heading [deg]): encoder 120-122 /
    # 20.7-21.0; ICP 14-118 / 1.4-3.3; ICP-optimised 33-43 / 5.4-7.9
    enc, icp, opt = (m[k] for k in ("encoder", "icp", "icp_optimised"))
    assert enc["final_pos_err_pct"] > 3.0 and enc["heading_err_pct"] > 3.0
    assert icp["final_heading_err_deg"] < enc["final_heading_err_deg"] / 4
    assert icp["final_pos_err_m"] < enc["final_pos_err_m"]
    assert opt["final_pos_err_m"] < enc["final_pos_err_m"] / 2
    assert opt["final_heading_err_deg"] < enc["final_heading_err_deg"] / 2
    assert m["icp_updated"] == m["icp_optimised"]  # offline: every fused estimate at once
    assert doc["icp_accepted_fraction"] > 0.8
    with pytest.raises(InvalidValueError, match="was not recorded"):
        evaluate(calibration, run, "online", "keyframe")


def test_open3d_data_downloads_are_never_used():
    # o3d.data.* downloads at run time; this machine (and CI) has no network for it
    root = Path(wmra.__file__).parent
    for path in root.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "o3d.data" not in text and "open3d.data" not in text, path


# -- map, planner, obstacle run -------------------------------------------------------
def test_grid_astar_goes_around_a_wall_and_smoothing_shortcuts():
    from wmra.odometry.grid import OccupancyGrid

    grid = OccupancyGrid((0.0, 0.0), (4.0, 4.0), 0.1)
    wall = np.array([[2.0, y] for y in np.arange(0.0, 3.0, 0.05)])  # x = 2, y < 3
    assert grid.add_points(wall) == len(wall)
    assert grid.add_points([[10.0, 10.0]]) == 0  # off the grid
    blocked = grid.inflated(0.25)
    assert blocked[grid.cell((2.25, 1.0))] and not blocked[grid.cell((2.45, 1.0))]
    path = grid.astar((0.5, 0.5), (3.5, 0.5), blocked)
    cells = [grid.center(rc) for rc in path]
    assert max(c[1] for c in cells) > 3.0  # over the top of the wall
    assert not any(blocked[rc] for rc in path)
    waypoints = grid.smooth(path, blocked)
    assert len(waypoints) < len(path) / 5
    for a, b in itertools.pairwise(waypoints):
        assert grid.line_free(grid.cell(a), grid.cell(b), blocked)
    with pytest.raises(InvalidValueError, match="occupied"):
        grid.astar((2.0, 1.0), (3.5, 0.5), blocked)
    grid.add_points(np.array([[x, 3.5] for x in np.arange(0.0, 4.0, 0.05)]))
    grid.add_points(np.array([[2.0, y] for y in np.arange(3.0, 4.0, 0.05)]))
    with pytest.raises(InvalidValueError, match="no path"):
        grid.astar((0.5, 0.5), (3.5, 0.5), grid.inflated(0.25))


def test_obstacle_run_maps_plans_and_avoids():
    from wmra.odometry.obstacle import ObstacleConfig, run_obstacle

    motion = SquareConfig(rate_hz=10, resolution=0.5, seed=2, speed=0.3, turn_rate=0.8)
    config = ObstacleConfig(motion=motion)
    run = run_obstacle(config, None)  # encoder-only control
    assert run["obstacle_cells"] > 20  # the obstacle is in the map
    assert run["obstacle_clearance_m"] > 0.1  # the true path never touches it
    # the straight line to the goal crosses the obstacle: the plan bends around it
    wp = np.array(run["waypoints"])
    assert len(wp) >= 2
    np.testing.assert_allclose(wp[-1], config.goal, atol=0.05)
    # encoder drift: the robot believes it reached the goal, it did not (7 % turn error)
    assert run["final_pos_err_m"] > 0.2
    assert run["final_estimate_err_m"] == pytest.approx(run["final_pos_err_m"], abs=0.06)
    assert run["obstacle_placement_err_m"] > 0.1  # ≈ 10° of heading error at 1.8 m


def test_rpe_ignores_a_global_offset_and_sees_drift():
    from wmra.odometry.square import _rpe

    t = np.linspace(0, 2, 41)
    truth = np.column_stack([t, np.zeros_like(t), np.zeros_like(t)])
    assert _rpe(truth, truth, 5) == 0.0
    shifted = truth + [0.5, -0.2, 0.0]  # the same motion from elsewhere
    assert _rpe(truth, shifted, 5) == pytest.approx(0.0, abs=1e-12)
    stretched = truth * [1.1, 1.0, 1.0]  # 10 % too far over 5 frames of 5 cm: 2.5 cm
    assert _rpe(truth, stretched, 5) == pytest.approx(0.025, rel=1e-6)
