"""Turn a :class:`Scenario` into a robot, a start state, sampled trajectories and a stack."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..bases.track import TrackConstraint
from ..errors import InvalidValueError
from ..limits import ManipulabilityLimit
from ..models import load_robot
from ..objectives.manipulability import ManipulabilityObjective
from ..robot import MobileManipulator, State
from ..solver.stack import KEYWORD_DEFAULTS, Level, SRDamping, Stack, default_limits
from ..tasks.end_effector import EndEffectorTask
from ..tasks.platform import PlatformTask
from ..tasks.spherical import SphericalTask, reach_limit, reach_sphere
from ..tasks.track_progress import TrackProgressTask
from ..trajectories.dual import DualTrajectory, sample_dual, wrap_angles
from ..trajectories.orientation import OrientationProfile
from ..trajectories.path import Path, SinePath
from ..trajectories.segment_track import SegmentTrack
from ..trajectories.segments import SegmentPath
from ..trajectories.track import SineTrack, Track
from ..weightings.joint_limits import JointLimitAvoidance
from .config import Scenario, SegmentSpec, SineSpec

__all__ = ["PICK_PLACE_LIMITS_DEG", "TRACK_MARGIN", "Setup", "build", "scenario_robot"]

#: §9.6.2's joint limits of the pick-and-place run (SPEC section 3) [deg]
PICK_PLACE_LIMITS_DEG = (
    (-170.0, -75.0, -170.0, -270.0, -170.0, -100.0, -200.0),
    (270.0, 170.0, 170.0, 170.0, 170.0, 100.0, 200.0),
)
#: Extra length of a sinusoidal track before its start and after its end [m], so a free
#: platform is not stopped by the track's end.
TRACK_MARGIN = (1.0, 2.0)
ROTATION_ROWS = ("wx", "wy", "wz")


def scenario_robot(scenario: Scenario) -> MobileManipulator:
    """Load the scenario's robot with its joint limits."""
    robot = load_robot(scenario.robot)
    if scenario.joint_limits == "pick-place":
        lo, hi = np.radians(PICK_PLACE_LIMITS_DEG)
        robot = robot.with_joint_limits(lo, hi)
    return robot


@dataclass
class Setup:
    """Everything a run needs, built once.

    Attributes:
        scenario: The (variant) configuration.
        robot: The robot.
        state0: Initial state.
        trajectory: Sampled waypoints of both trajectories.
        track: The platform's path / track.
        stack: The stack of tasks.
        spherical_targets: (N, 3) desired D, α, β (D capped).
        ee_task: End-effector task (pose rows of the scenario).
        spherical_task: D/α/β task (spherical control), else None.
        platform_task: Platform waypoint task (platform-first), else None.
        orientation_task: End-effector orientation rows in level 2 (platform-first on a
            6-D end-effector), else None.
        progress_task: Arc-length task (predefined translation), else None.
        constraint: Track constraint (track control), else None.
        catch_up_speeds: Per task name, the (N, rows) speeds of its catch-up cap at each
            waypoint [row units/s]: the step into waypoint k moves its targets that fast
            (``Gains.catch_up``; :meth:`set_targets` hands them over with the
            scenario's acceleration, :attr:`Scenario.catch_up`).
    """

    scenario: Scenario
    robot: MobileManipulator
    state0: State
    trajectory: DualTrajectory
    track: Track
    stack: Stack
    spherical_targets: np.ndarray
    ee_task: EndEffectorTask
    spherical_task: SphericalTask | None = None
    platform_task: PlatformTask | None = None
    orientation_task: EndEffectorTask | None = None
    progress_task: TrackProgressTask | None = None
    constraint: TrackConstraint | None = None
    catch_up_speeds: dict[str, np.ndarray] = field(default_factory=dict)

    def set_targets(self, k: int) -> None:
        """Point every task at waypoint k (and set the catch-up caps of the step into it)."""
        traj = self.trajectory
        T = traj.ee_placement(k)
        self.ee_task.set_target(T)
        if self.orientation_task is not None:
            self.orientation_task.set_target(T)
        if self.spherical_task is not None:
            idx = [("D", "alpha", "beta").index(c) for c in self.spherical_task.components]
            self.spherical_task.set_target(self.spherical_targets[k, idx])
        if self.platform_task is not None:
            self.platform_task.set_target(traj.platform_pose[k])
        if self.progress_task is not None:
            self.progress_task.set_target(float(traj.track_s[k]))
        a = self.scenario.catch_up
        for task in (self.spherical_task, self.platform_task):
            if task is not None and task.name in self.catch_up_speeds:
                task.catch_up = (self.catch_up_speeds[task.name][k], a)


def _track(spec: SineSpec | SegmentSpec, xy: tuple[float, float], control: str) -> Track:
    if isinstance(spec, SegmentSpec):
        return SegmentTrack(xy, 0.0, spec.segments)
    a, f = spec.y if spec.y is not None else (0.0, 1.0)
    before, after = TRACK_MARGIN if control == "track" else (0.0, 0.0)
    # SineTrack's phase is absolute x: the track starts at x = 0 as in the dissertation
    if xy[0] != 0.0:
        raise InvalidValueError(f"a sinusoidal track starts at x = 0, got platform_xy {xy}")
    return SineTrack(xy[1], a, f, -before, spec.length + after)


def _floor(sc: Scenario) -> ManipulabilityLimit | None:
    """The arm manipulability floor under "sns" (``Scenario.manipulability_floor``)."""
    if sc.bounds == "sns" and sc.manipulability_floor is not None:
        return ManipulabilityLimit(sc.manipulability_floor, rows=sc.ee_rows)
    return None


def _bounds(
    sc: Scenario, basis: TrackConstraint | None = None, *, floor: bool = True
) -> dict[str, Any]:
    """The stack's bounds policy, whether it bounds accelerations, and with ``floor``
    under "sns" the manipulability floor on every level (with a track ``basis`` also the
    track's extent, as ``Stack`` adds it).
    """
    keywords = dict(KEYWORD_DEFAULTS)
    if not sc.accelerations:
        keywords.update(max_joint_acceleration=None, max_platform_acceleration=None)
    yaw = sc.platform_yaw_rate
    keywords["max_platform_speed"] = None if yaw is None else (math.inf, float(yaw))
    every_level = _floor(sc) if floor else None
    if every_level is not None:
        limits = (*default_limits(**keywords, basis=basis), every_level)
        return {"bounds": sc.bounds, "limits": limits, "second_order": sc.feeds_second_order}
    return {"bounds": sc.bounds, "second_order": sc.feeds_second_order, **keywords}


def _ee_path(spec: SineSpec | SegmentSpec, start: np.ndarray) -> Path:
    if isinstance(spec, SegmentSpec):
        return SegmentPath(start, (1.0, 0.0, 0.0), spec.segments)
    y = None if spec.y is None else (start[1], *spec.y)
    z = None if spec.z is None else (start[2], *spec.z)
    return SinePath(start[0], spec.length, y=y, z=z, y0=start[1], z0=start[2])


def _d_max(sc: Scenario) -> float | Callable[[float, float], float] | None:
    if sc.reach is None:
        return sc.d_max
    l_max, where = sc.reach
    bound = reach_sphere(l_max, where) if isinstance(where, tuple) else reach_limit(l_max, where)
    cap = math.inf if sc.d_max is None else float(sc.d_max)
    return lambda alpha, beta: min(cap, bound(alpha, beta))


def build(scenario: Scenario, robot: MobileManipulator | None = None) -> Setup:
    """Build the run of a scenario (its variant already applied).

    Args:
        scenario: The configuration.
        robot: A robot to reuse (must be the scenario's, with its limits); default load.
    """
    sc = scenario
    robot = robot or scenario_robot(sc)
    track = _track(sc.track, sc.platform_xy, sc.control)
    s0 = track.arclength_of(*sc.platform_xy)
    state0 = robot.state(robot.arm_from_edge_units(sc.arm_deg), track.pose(s0))
    kin0 = robot.forward(state0)
    T0 = kin0.T_world_ee
    path = _ee_path(sc.ee, T0.translation.copy())
    timing = sc.platform_timing if isinstance(sc.track, SineSpec) else "uniform"
    if sc.ee_turn is None:
        orientation = OrientationProfile(T0.rotation)
    else:
        axis, angle = sc.ee_turn
        orientation = OrientationProfile(T0.rotation, axis=axis, angle=angle)
    traj = sample_dual(
        path, track, sc.step, orientation, platform_timing=timing, ramp_steps=sc.ramp_steps
    )
    height = float(kin0.T_world_platform.translation[2])
    d_max = _d_max(sc)
    sph = traj.spherical(height, d_max, sc.planar)

    g = sc.gains
    gain = g.task if g.task is not None else 1.0 / sc.dt
    upper = SRDamping(g.k0, g.w0)
    lower = SRDamping(g.k0, g.w0_lower)
    rows = tuple(sc.ee_rows)
    ee_task = EndEffectorTask(rows=rows, gain=gain, name="ee")
    ee_task.set_target(traj.ee_placement(0))
    objective = ManipulabilityObjective(g.measure, gain=g.gpm, rows=rows)
    jla = JointLimitAvoidance() if sc.avoid_limits else None
    setup_kw: dict = {}

    if sc.control == "spherical":
        sph_task = SphericalTask(
            sc.spherical,
            d_max=None,  # set_targets hands it the waypoints' D, capped already (d_max)
            planar=sc.planar,
            gain=gain,
            name="D_alpha" + ("_beta" if "beta" in sc.spherical else ""),
        )
        # by default the floor binds the second level and the gradient: they may not pin
        # the arm stretched, while the first may use the arm's whole range when its path
        # needs it (manipulability_floor_level 0: every level, as a stack limit)
        floor = _floor(sc)
        staged = () if floor is None or sc.manipulability_floor_level == 0 else (floor,)
        if sc.priority == "ee-first":
            levels = [Level(ee_task, upper, "ee"), Level(sph_task, lower, "spherical", staged)]
        else:
            platform_task = PlatformTask(gain=gain, lookahead=sc.gains.lookahead, name="platform")
            second = [sph_task]
            rot = tuple(r for r in rows if r in ROTATION_ROWS)
            if rot:
                orient = EndEffectorTask(rows=rot, gain=gain, name="ee_orientation")
                second.append(orient)
                setup_kw["orientation_task"] = orient
            levels = [
                Level(platform_task, upper, "platform"),
                Level(second, lower, "spherical", staged),
            ]
            setup_kw["platform_task"] = platform_task
        bounds = _bounds(sc, floor=sc.manipulability_floor_level == 0)
        stack = Stack(levels, objective=objective, weighting=jla, terms=sc.terms, **bounds)
        setup_kw["spherical_task"] = sph_task
    else:
        constraint = TrackConstraint(
            track, sc.curvature, sc.track_travel_solves, sc.track_give_way_inertia
        )
        setup_kw["constraint"] = constraint
        first: list = [ee_task]
        if sc.translation == "predefined":
            progress = TrackProgressTask(
                constraint, float(traj.track_s[0]), gain=gain, name="track_s"
            )
            first.append(progress)
            setup_kw["progress_task"] = progress
        stack = Stack(
            [Level(first, upper, "ee" if len(first) == 1 else "ee+track_s")],
            objective=objective if sc.translation == "mm" else None,
            weighting=jla,
            basis=constraint,
            **_bounds(sc, constraint),
        )
    setup = Setup(
        scenario=sc,
        robot=robot,
        state0=state0,
        trajectory=traj,
        track=track,
        stack=stack,
        spherical_targets=sph,
        ee_task=ee_task,
        **setup_kw,
    )
    _set_catch_up(setup)
    setup.set_targets(0)
    return setup


def _set_catch_up(setup: Setup) -> None:
    """The braking-aware cap (``Gains.catch_up``) on the tasks that drive the platform:
    per waypoint k, each row's speed is how fast the step into k moves its targets (5 %
    margin) [row units/s]; :meth:`Setup.set_targets` sets it.

    (It was each row's largest speed over the whole trajectory. Where the targets then
    slow down, a row a few millimetres behind still asked for that speed, more than the
    acceleration-bounded platform could brake from in the time left: pmm-spherical's D
    row, 80° off the platform's heading, drove the platform back and forth at ±1.3 m/s
    for 20 s, 16 reversals, where the seed policy moves it at ≤ 0.74 m/s.)
    """
    a = setup.scenario.catch_up
    if a is None:
        return
    dt = setup.scenario.dt
    speeds = {}
    sph = setup.spherical_task
    if sph is not None:
        idx = [("D", "alpha", "beta").index(c) for c in sph.components]
        d = np.diff(setup.spherical_targets[:, idx], axis=0)
        for j, c in enumerate(sph.components):
            if c != "D":  # angles: the wrapped change
                d[:, j] = wrap_angles(d[:, j])
        speeds[sph.name] = _step_speeds(np.abs(d), dt)
    plat = setup.platform_task
    if plat is not None:
        pose = setup.trajectory.platform_pose
        step = np.linalg.norm(np.diff(pose[:, :2], axis=0), axis=1)
        turn = np.abs(wrap_angles(np.diff(pose[:, 2])))
        speeds[plat.name] = _step_speeds(np.column_stack([step, turn]), dt)
    setup.catch_up_speeds = speeds


def _step_speeds(moves: np.ndarray, dt: float) -> np.ndarray:
    """(N, rows) speeds [row units/s] from the (N − 1, rows) moves between waypoints
    [row units]: waypoint k gets the move into it, 5 % over; waypoint 0 the first move.
    """
    v = 1.05 * moves / dt
    return np.ascontiguousarray(np.vstack([v[:1], v]) if len(v) else np.zeros((1, moves.shape[1])))
