"""The real-time application of §7.5.4: map an obstacle, plan around it, drive to a goal.

From (0, 0, 0°) to (−2.5, 2.5) m with a box near the 135° line. The robot turns toward
the goal, a second depth camera (higher, pitched further down) takes one frame, and its
points between 5 cm and 1.2 m high, placed with the robot's *estimated* pose, fill a 2-D
occupancy grid; A* on the grid inflated by the robot's radius, then line-of-sight
smoothing, gives waypoints that the robot drives rotate-then-translate. Two runs share
the seed: control on the encoder odometry alone, and control on the ICP-updated odometry
(keyframe ICP of the odometry camera fused with the encoder by the EKF, every frame). A
heading error at the mapping frame misplaces the obstacle in the map; position and
heading errors while driving miss the goal.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from ..base import DiffDrive
from ..errors import InvalidValueError
from .ekf import IncrementFusion
from .encoder import SimulatedDrive
from .grid import OccupancyGrid
from .icp import FrameRegistration, se2
from .scene import BoxScene
from .sensor import DepthCamera, Intrinsics, build_room, camera_mount
from .square import SquareConfig, platform_lift, rotate_then_translate
from .streams import drive_rng, frame_rng
from .tracker import FusedPose, ReferenceRegistrar, calibrate_fusion, vectors

__all__ = ["ObstacleConfig", "calibrate_for", "obstacle_room", "run_obstacle"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ObstacleConfig:
    """The obstacle experiment.

    Args:
        goal: Goal position [m].
        obstacle: Obstacle box centre (x, y) [m] ...
        obstacle_size: ... its size (x, y, z) [m].
        robot_radius: Inflation radius of the map [m].
        grid_resolution: Map cell [m].
        motion: Speeds, rates, wheel errors, camera resolution and seed (a
            :class:`SquareConfig`; its square is not used).
    """

    goal: tuple[float, float] = (-2.5, 2.5)
    obstacle: tuple[float, float] = (-1.25, 1.25)
    obstacle_size: tuple[float, float, float] = (0.6, 0.6, 1.0)
    robot_radius: float = 0.4
    grid_resolution: float = 0.05
    motion: SquareConfig = field(default_factory=SquareConfig)


def obstacle_room(config: ObstacleConfig) -> BoxScene:
    """The room of the experiment: 6 m × 6 m around the path, furniture, the obstacle."""
    scene = build_room(size=(6.0, 6.0), center=(-1.0, 1.0))
    w, d, h = config.obstacle_size
    return scene.add_box((w, d, h), (config.obstacle[0] - w / 2, config.obstacle[1] - d / 2, 0.0))


class _IcpUpdated:
    """Encoder odometry corrected every frame: keyframe ICP fused by the EKF."""

    def __init__(self, reg: FrameRegistration, fusion, growth, motion: SquareConfig):
        self.registrar = ReferenceRegistrar(
            reg, "keyframe", motion.keyframe_distance, motion.keyframe_angle
        )
        self.fused = FusedPose(fusion, growth, np.zeros(3))
        self.k = 0

    @property
    def pose(self) -> np.ndarray:
        return self.fused.pose.copy()

    def update(self, depth: np.ndarray, enc_pose: np.ndarray) -> np.ndarray:
        step = self.registrar.step(self.registrar.reg.prepare(depth), self.k, enc_pose)
        self.k += 1
        if step is not None:
            rel_enc, rel_icp = vectors(step)
            ok = step.result.accepted
            self.fused.update(rel_enc, rel_icp if ok else None, step.since, step.new_ref,
                              step.result.information if ok else None)  # fmt: skip
        return self.pose


def run_obstacle(
    config: ObstacleConfig,
    fusion: tuple[IncrementFusion, dict[str, tuple[float, float]]] | None,
    *,
    progress: bool = False,
) -> dict[str, Any]:
    """One run; ICP-updated control if ``fusion`` (from :func:`calibrate_for`) is given,
    else encoder-only.

    Returns a JSON-friendly document: the map's obstacle-placement error (mean distance
    between the obstacle's points placed with the estimated and with the true pose) [m],
    the final
    position error [m] and heading, the closest approach to the obstacle, the planned
    waypoints, and the true and estimated paths.
    """
    m = config.motion
    drive = DiffDrive(m.wheel_radius, m.wheel_separation, m.counts_per_rev)
    mesh = obstacle_room(config)
    intr = Intrinsics().scaled(m.resolution)
    odo_cam = DepthCamera(mesh, intr)
    map_cam = DepthCamera(
        mesh, intr, camera_mount(forward=0.1, height=1.3, pitch_down=math.radians(25.0))
    )
    tracker = None
    if fusion is not None:
        tracker = _IcpUpdated(FrameRegistration(intr, odo_cam.T_PK), *fusion, m)
    robot = SimulatedDrive(drive, m.wheels, drive_rng(m.seed))
    lift = platform_lift(m)
    frames = [0]  # the odometry camera's next frame index

    def odo_frame() -> np.ndarray:
        k = frames[0]
        frames[0] += 1
        # only the pixels the registration reads: those equal the whole image's
        stride = tracker.registrar.reg.pixel_stride if tracker is not None else 1
        return odo_cam.render(se2(*robot.true_pose) @ lift, frame_rng(m.seed, k), stride)

    def control_pose() -> np.ndarray:
        return robot.pose if tracker is None else tracker.pose

    truths, estimates = [robot.true_pose.copy()], [np.zeros(3)]
    bar = tqdm(
        desc="obstacle " + ("icp" if tracker else "encoder"),
        unit="frame",
        disable=not progress,
        leave=False,
    )

    def tick(v: float, w: float) -> None:
        robot.step(v, w, m.dt)
        if tracker is not None:
            tracker.update(odo_frame(), robot.pose)
        truths.append(robot.true_pose.copy())
        estimates.append(control_pose())
        bar.update()

    def drive_to(goal: np.ndarray | None, heading: float | None) -> None:
        phase = "rotate"
        for _ in range(100_000):
            v, w, phase = rotate_then_translate(m, control_pose(), goal, heading, phase)
            if phase in ("arrived", "done"):
                return
            tick(v, w)
        raise InvalidValueError("the obstacle run did not finish (controller stuck)")

    if tracker is not None:  # the first keyframe at the start
        tracker.update(odo_frame(), robot.pose)
    goal = np.asarray(config.goal, dtype=float)
    drive_to(None, math.atan2(goal[1], goal[0]))  # face the goal
    # map from one frame of the second camera, placed with the estimated pose
    true_pose = robot.true_pose
    depth = map_cam.render(se2(*true_pose) @ lift, frame_rng(m.seed, 0, "map"))
    grid = OccupancyGrid((-4.0, -2.0), (6.0, 6.0), config.grid_resolution)
    est = _points(depth, intr, se2(*control_pose()) @ lift @ map_cam.T_PK)
    true = _points(depth, intr, se2(*true_pose) @ lift @ map_cam.T_PK)
    keep = (true[:, 2] > 0.05) & (true[:, 2] < 1.2)
    grid.add_points(est[keep, :2])
    # the obstacle's points placed with the estimated pose against the same points placed
    # with the true pose: how far the pose estimate misplaces the obstacle in the map
    on_obstacle = keep & (np.linalg.norm(true[:, :2] - np.asarray(config.obstacle), axis=1) < 0.6)
    placement = (
        float(np.mean(np.linalg.norm(est[on_obstacle, :2] - true[on_obstacle, :2], axis=1)))
        if on_obstacle.any()
        else math.inf
    )
    obstacle = np.asarray(config.obstacle)
    cells = np.argwhere(grid.occupied)
    centres = grid.origin + (cells[:, ::-1] + 0.5) * grid.resolution
    near = np.linalg.norm(centres - obstacle, axis=1) < 0.8
    blocked = grid.inflated(config.robot_radius)
    start = control_pose()[:2]
    for rc in (grid.cell(start), grid.cell(goal)):  # the robot's own cell is free
        blocked[max(rc[0] - 2, 0) : rc[0] + 3, max(rc[1] - 2, 0) : rc[1] + 3] = False
    waypoints = grid.smooth(grid.astar(start, goal, blocked), blocked)[1:]
    for wp in waypoints:
        drive_to(wp, None)
    bar.close()
    truths_arr, est_arr = np.array(truths), np.array(estimates)
    half = np.asarray(config.obstacle_size[:2]) / 2
    gap = np.maximum(np.abs(truths_arr[:, :2] - obstacle) - half, 0.0)
    clearance = float(np.min(np.linalg.norm(gap, axis=1)))
    return {
        "control": "icp_updated" if tracker is not None else "encoder",
        "obstacle_placement_err_m": placement,
        "obstacle_cells": int(near.sum()),
        "final_pos_err_m": float(np.linalg.norm(truths_arr[-1, :2] - goal)),
        "final_estimate_err_m": float(np.linalg.norm(truths_arr[-1, :2] - est_arr[-1, :2])),
        "final_heading_err_deg": float(
            math.degrees(abs(math.remainder(truths_arr[-1, 2] - est_arr[-1, 2], 2 * math.pi)))
        ),
        "obstacle_clearance_m": clearance,
        "waypoints": [w.tolist() for w in waypoints],
        "frames": len(truths_arr),
        "truth": truths_arr,
        "estimate": est_arr,
        "grid": grid,
    }


def _points(
    depth: np.ndarray, intr: Intrinsics, T_world_K: np.ndarray, stride: int = 2
) -> np.ndarray:
    v, u = np.mgrid[0 : intr.height : stride, 0 : intr.width : stride]
    z = depth[v, u].astype(float).ravel()
    ok = z > 0
    cam = (
        np.stack(
            [(u.ravel() - intr.cx) / intr.fx, (v.ravel() - intr.cy) / intr.fy, np.ones(u.size)],
            axis=1,
        )[ok]
        * z[ok, None]
    )
    return cam @ T_world_K[:3, :3].T + T_world_K[:3, 3]


def calibrate_for(
    config: ObstacleConfig, *, progress: bool = False
) -> tuple[IncrementFusion, dict[str, tuple[float, float]]]:
    """The EKF (and its error growth) from a square calibration run at these settings."""
    from .square import calibration_config, run_square

    cal_cfg = replace(calibration_config(config.motion), side=1.0, loops=1)
    run = run_square(cal_cfg, modes=("offline",), registrations=("keyframe",), progress=progress)
    steps = run.pipelines[("offline", "keyframe")].arrays()
    return calibrate_fusion(steps, 0.5 * config.motion.wheel_separation)
