"""The square-path experiment of ch. 7: encoder-only motion control, depth frames, ICP, EKF.

One run drives a square (rotate, then translate to each corner) with motion control on
the *encoder odometry* alone, so the true path drifts by the wheel errors. Every control
tick renders a depth frame at the true pose and registers it (offline: every frame;
online: only as often as this machine keeps up in real time, with relaxed settings),
against its predecessor or against a keyframe. :func:`evaluate` then learns the EKF
covariances on one run and scores four estimates on another (a different seed):

- ``encoder``: the encoder odometry;
- ``icp``: the ICP increments chained (the encoder's where ICP was rejected);
- ``icp_optimised``: the EKF-fused increments chained (Eq. 7.7-7.10);
- ``icp_updated``: the encoder odometry at the control rate, reset to the fused pose each
  time a fused estimate *arrives* (offline: at once; online: one ICP period after its
  frame, the time it took to compute).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from ..base import DiffDrive
from ..errors import InvalidValueError, choices
from .calibration import Calibration
from .ekf import increment_vector
from .encoder import SimulatedDrive, WheelErrorModel
from .icp import FrameRegistration, planar, se2
from .sensor import DepthCamera, Intrinsics, build_room
from .tracker import (
    REGISTRATIONS,
    FusedPose,
    ReferenceRegistrar,
    RegistrationStep,
    calibrate_fusion,
    relative,
)

__all__ = [
    "METHODS",
    "MODES",
    "REGISTRATIONS",
    "FrameHook",
    "PipelineSteps",
    "SquareConfig",
    "SquarePipelines",
    "SquareRun",
    "calibration_config",
    "estimate",
    "evaluate",
    "measure_online_stride",
    "platform_lift",
    "relaxed_registration",
    "rotate_then_translate",
    "run_square",
]

logger = logging.getLogger(__name__)

#: ``frame_hook(k, t, depth, true_pose, wheel_angles) -> depth`` of :func:`run_square`.
FrameHook = Callable[[int, float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]

MODES = ("offline", "online")
METHODS = ("encoder", "icp", "icp_optimised", "icp_updated")


@dataclass(frozen=True)
class SquareConfig:
    """One square-path data set.

    Args:
        side: Side of the square [m].
        loops: Number of loops (counter-clockwise unless ``clockwise``).
        speed: Straight-line speed [m/s].
        turn_rate: Turn rate in place [rad/s].
        rate_hz: Control and camera rate [Hz].
        clockwise: Drive clockwise.
        resolution: Camera resolution factor (1: 640 × 480, 0.5: 320 × 240).
        wheels: Wheel errors of the true robot.
        seed: Random seed (slip and sensor noise).
        wheel_radius: Nominal wheel radius [m].
        wheel_separation: Nominal wheel separation [m].
        counts_per_rev: Encoder counts per wheel revolution.
        keyframe_distance: New keyframe after this much motion [m] ...
        keyframe_angle: ... or this much turning [rad].
        online_rate_hz: ICP rate of the online mode; None: measured on this machine.
    """

    side: float = 2.0
    loops: int = 1
    speed: float = 0.2
    turn_rate: float = 0.5
    rate_hz: float = 30.0
    clockwise: bool = False
    resolution: float = 1.0
    wheels: WheelErrorModel = field(default_factory=WheelErrorModel)
    seed: int = 0
    wheel_radius: float = 0.17
    wheel_separation: float = 0.56
    counts_per_rev: int = 2000
    keyframe_distance: float = 0.3
    keyframe_angle: float = math.radians(10.0)
    online_rate_hz: float | None = None

    def __post_init__(self) -> None:
        for name in ("side", "speed", "turn_rate", "rate_hz", "resolution"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidValueError(f"SquareConfig.{name} must be > 0, got {v}")
        if not (isinstance(self.loops, int) and self.loops >= 1):
            raise InvalidValueError(f"SquareConfig.loops must be an integer >= 1, got {self.loops}")

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate_hz


@dataclass
class PipelineSteps:
    """The registrations of one pipeline (mode × registration), one row per processed pair.

    Attributes:
        frames: (M,) index of the newer frame of each step (the older is the previous
            row's, or 0).
        ref: (M,) the frame it was registered against (the previous one, or the keyframe);
            since: frames since then; new_ref: whether this frame became the reference.
        rel_encoder, rel_icp, rel_truth: (M, 6) the motion from the reference frame by the
            encoder, by ICP (the encoder's where rejected) and in truth.
        encoder: (M, 6) encoder increments; icp: (M, 6) ICP increments (the encoder's
            where rejected); truth: (M, 6) true increments.
        accepted: (M,) whether ICP was used; reasons: why not.
        seconds: (M,) registration wall time [s].
    """

    frames: list[int] = field(default_factory=list)
    ref: list[int] = field(default_factory=list)
    since: list[int] = field(default_factory=list)
    new_ref: list[bool] = field(default_factory=list)
    rel_encoder: list[np.ndarray] = field(default_factory=list)
    rel_icp: list[np.ndarray] = field(default_factory=list)
    rel_truth: list[np.ndarray] = field(default_factory=list)
    encoder: list[np.ndarray] = field(default_factory=list)
    icp: list[np.ndarray] = field(default_factory=list)
    truth: list[np.ndarray] = field(default_factory=list)
    accepted: list[bool] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)

    def record(self, step: RegistrationStep, k: int, truths: list[np.ndarray]) -> None:
        """Append a registration of frame k (with the true poses for the calibration)."""
        prev = self.frames[-1] if self.frames else 0
        self.frames.append(k)
        self.ref.append(step.ref_k)
        self.since.append(step.since)
        self.new_ref.append(step.new_ref)
        self.rel_encoder.append(increment_vector(step.rel_enc))
        self.rel_icp.append(increment_vector(step.rel_icp))
        self.rel_truth.append(increment_vector(relative(truths[step.ref_k], truths[k])))
        self.encoder.append(increment_vector(step.enc_step))
        self.icp.append(increment_vector(step.inc))
        self.truth.append(increment_vector(relative(truths[prev], truths[k])))
        self.accepted.append(bool(step.result.accepted))
        self.reasons.append(step.result.reason)

    def arrays(self) -> dict[str, np.ndarray]:
        """The steps as arrays."""
        return {
            "frames": np.array(self.frames, dtype=int),
            "ref": np.array(self.ref, dtype=int),
            "since": np.array(self.since, dtype=int),
            "new_ref": np.array(self.new_ref, dtype=bool),
            "rel_encoder": np.array(self.rel_encoder).reshape(-1, 6),
            "rel_icp": np.array(self.rel_icp).reshape(-1, 6),
            "rel_truth": np.array(self.rel_truth).reshape(-1, 6),
            "encoder": np.array(self.encoder).reshape(-1, 6),
            "icp": np.array(self.icp).reshape(-1, 6),
            "truth": np.array(self.truth).reshape(-1, 6),
            "accepted": np.array(self.accepted, dtype=bool),
        }


@dataclass
class SquareRun:
    """A recorded data set: poses per frame and the pipelines' registrations.

    Attributes:
        config: The configuration.
        t: (N,) frame times [s].
        truth: (N, 3) true platform poses (x, y, φ) [m, m, rad].
        encoder: (N, 3) encoder odometry poses.
        pipelines: (mode, registration) → :class:`PipelineSteps`.
        online_stride: Frames per online registration.
        icp_seconds: Mean offline registration time per frame [s].
    """

    config: SquareConfig
    t: np.ndarray
    truth: np.ndarray
    encoder: np.ndarray
    pipelines: dict[tuple[str, str], PipelineSteps]
    online_stride: int
    icp_seconds: float

    @property
    def distance(self) -> float:
        """True distance travelled [m]."""
        return float(np.sum(np.linalg.norm(np.diff(self.truth[:, :2], axis=0), axis=1)))

    @property
    def rotation(self) -> float:
        """True total rotation [rad]."""
        return float(np.sum(np.abs(np.diff(self.truth[:, 2]))))


def _corners(config: SquareConfig) -> list[np.ndarray]:
    s = config.side
    loop = [(s, 0.0), (s, s), (0.0, s), (0.0, 0.0)]
    if config.clockwise:
        loop = [(s, 0.0), (s, -s), (0.0, -s), (0.0, 0.0)]
    return [np.array(c) for _ in range(config.loops) for c in loop]


def rotate_then_translate(
    config: SquareConfig,
    pose: np.ndarray,
    goal: np.ndarray | None,
    heading: float | None,
    phase: str,
) -> tuple[float, float, str]:
    """One tick of rotate-then-translate control from the believed pose.

    Args:
        config: Speeds (``speed`` [m/s], ``turn_rate`` [rad/s]).
        pose: Believed pose (x, y, φ) [m, m, rad].
        goal: Point to reach [m], or None to turn to ``heading`` only.
        heading: Final heading [rad] when ``goal`` is None.
        phase: "rotate" (face the goal or heading), then "translate".

    Returns:
        (v [m/s], ω [rad/s], next phase): "arrived" at the goal, "done" after the turn.
    """
    if phase == "rotate":
        target = heading if goal is None else math.atan2(goal[1] - pose[1], goal[0] - pose[0])
        err = math.remainder(target - pose[2], 2 * math.pi)
        if abs(err) < math.radians(0.05):
            return 0.0, 0.0, "translate" if goal is not None else "done"
        return 0.0, math.copysign(min(config.turn_rate, 3.0 * abs(err)), err), "rotate"
    assert goal is not None
    d = goal - pose[:2]
    dist = float(np.hypot(*d))
    along = d @ np.array([math.cos(pose[2]), math.sin(pose[2])])
    if dist < 1e-3 or along <= 0.0:
        return 0.0, 0.0, "arrived"
    bearing = math.remainder(math.atan2(d[1], d[0]) - pose[2], 2 * math.pi)
    v = min(config.speed, 2.0 * along)
    return v, 2.0 * bearing * min(1.0, dist / 0.05), "translate"


def run_square(
    config: SquareConfig,
    *,
    modes: tuple[str, ...] = MODES,
    registrations: tuple[str, ...] = REGISTRATIONS,
    progress: bool = False,
    mesh=None,
    frame_hook: FrameHook | None = None,
) -> SquareRun:
    """Drive the square and register its frames.

    Args:
        config: The data set.
        modes: Pipelines to run: "offline" and/or "online".
        registrations: "keyframe" and/or "consecutive".
        progress: Show a tqdm bar.
        mesh: The room (default :func:`build_room`).
        frame_hook: Called with each frame before it is registered, as
            ``frame_hook(k, t [s], depth [m], true pose (x, y, φ), wheel angles (left,
            right) [rad] as the encoders read them)``; the pipelines register the depth
            image it returns (e.g. a recorder returns the image as the bag holds it).
    """
    for name, values, valid in (
        ("mode", modes, MODES),
        ("registration", registrations, REGISTRATIONS),
    ):
        bad = [v for v in values if v not in valid]
        if bad or not values:
            raise InvalidValueError(
                f"unknown {name} {bad or values!r}; valid choices: {choices(valid)}"
            )
    rng = np.random.default_rng(config.seed)
    drive = DiffDrive(config.wheel_radius, config.wheel_separation, config.counts_per_rev)
    camera = DepthCamera(
        mesh if mesh is not None else build_room(), Intrinsics().scaled(config.resolution)
    )
    # the online ICP rate: measured here unless given (time of one relaxed registration);
    # the two frames rendered for it take their noise from the run's generator
    depths = (np.zeros((1, 1)),) * 2
    if config.online_rate_hz is None:
        depths = tuple(
            camera.render(se2(0.0, 0.0, a) @ platform_lift(config), rng) for a in (0.0, 0.02)
        )
    online_stride = measure_online_stride(config, depths, camera.intrinsics, camera.T_PK)
    pipes = SquarePipelines(config, camera.intrinsics, camera.T_PK, modes, registrations,
                            online_stride)  # fmt: skip
    robot = SimulatedDrive(drive, config.wheels, rng)
    corners = _corners(config)
    goal_i, phase = 0, "translate"
    bar = tqdm(desc="square", unit="frame", disable=not progress, leave=False)
    k = 0
    while True:
        frame_depth = camera.render(se2(*robot.true_pose) @ platform_lift(config), rng)
        if frame_hook is not None:
            read = np.asarray(drive.wheel_angle(drive.counts(robot.wheel_angles)))
            frame_depth = frame_hook(k, k * config.dt, frame_depth, robot.true_pose.copy(), read)
        pipes.add(k * config.dt, frame_depth, robot.true_pose, robot.pose)
        bar.update()
        # control from the believed pose
        goal = corners[goal_i] if goal_i < len(corners) else None
        v, w, phase = rotate_then_translate(config, robot.pose, goal, 0.0, phase)
        if phase == "arrived":
            goal_i += 1
            phase = "rotate"
            goal = corners[goal_i] if goal_i < len(corners) else None
            v, w, phase = rotate_then_translate(config, robot.pose, goal, 0.0, phase)
        if phase == "done":
            break
        robot.step(v, w, config.dt)
        k += 1
        if k > 100_000:
            raise InvalidValueError("the square run did not finish (controller stuck)")
    bar.close()
    return pipes.result(config)


class SquarePipelines:
    """The registrations of one data set, fed frame by frame (simulated or replayed).

    Args:
        config: The data set's settings (keyframe distance and angle).
        intrinsics: The depth camera's intrinsics.
        T_PK: The camera frame in the platform frame P [4 × 4].
        modes: Pipelines to run: "offline" and/or "online".
        registrations: "keyframe" and/or "consecutive".
        online_stride: Frames per online registration.
    """

    def __init__(
        self,
        config: SquareConfig,
        intrinsics: Intrinsics,
        T_PK: np.ndarray,
        modes: tuple[str, ...],
        registrations: tuple[str, ...],
        online_stride: int,
    ) -> None:
        self.offline = FrameRegistration(intrinsics, T_PK)
        self.relaxed = relaxed_registration(intrinsics, T_PK)
        self.online_stride = online_stride
        self.pipelines = {(m, r): PipelineSteps() for m in modes for r in registrations}
        self.registrars = {
            (m, r): ReferenceRegistrar(
                self.offline if m == "offline" else self.relaxed,
                r,
                config.keyframe_distance,
                config.keyframe_angle,
            )
            for m, r in self.pipelines
        }
        self.times: list[float] = []
        self.truths: list[np.ndarray] = []
        self.odos: list[np.ndarray] = []
        self.icp_time: list[float] = []

    def add(self, t: float, depth: np.ndarray, truth: np.ndarray, encoder: np.ndarray) -> None:
        """Register the next frame.

        Args:
            t: Its time [s].
            depth: Its depth image [m] (0: no return).
            truth: The true platform pose (x, y, φ) [m, m, rad] (for the calibration; the
                encoder's where there is no ground truth).
            encoder: The encoder odometry's pose.
        """
        k = len(self.times)
        self.times.append(float(t))
        self.truths.append(np.array(truth, dtype=float))
        self.odos.append(np.array(encoder, dtype=float))
        prepared: dict[str, Any] = {}
        for (mode, reg_kind), steps in self.pipelines.items():
            if mode == "online" and k % self.online_stride != 0:
                continue
            reg = self.offline if mode == "offline" else self.relaxed
            if mode not in prepared:
                prepared[mode] = reg.prepare(depth)
            t0 = time.perf_counter()
            step = self.registrars[(mode, reg_kind)].step(prepared[mode], k, self.odos[k])
            if step is not None:
                dt_reg = time.perf_counter() - t0
                steps.record(step, k, self.truths)
                steps.seconds.append(dt_reg)
                if mode == "offline":
                    self.icp_time.append(dt_reg)

    def result(self, config: SquareConfig) -> SquareRun:
        """The data set so far."""
        return SquareRun(
            config=config,
            t=np.array(self.times),
            truth=np.array(self.truths).reshape(-1, 3),
            encoder=np.array(self.odos).reshape(-1, 3),
            pipelines=self.pipelines,
            online_stride=self.online_stride,
            icp_seconds=float(np.mean(self.icp_time)) if self.icp_time else 0.0,
        )


def relaxed_registration(intrinsics: Intrinsics, T_PK: np.ndarray) -> FrameRegistration:
    """The online mode's registration: sparser clouds, fewer iterations."""
    return FrameRegistration(intrinsics, T_PK, stride=16, target_stride=8, iterations=15)


def measure_online_stride(
    config: SquareConfig,
    depths: tuple[np.ndarray, ...],
    intrinsics: Intrinsics,
    T_PK: np.ndarray,
) -> int:
    """Frames per online registration: ``config.online_rate_hz`` if given, else what this
    machine keeps up with (three relaxed registrations of two frames timed).
    """
    if config.online_rate_hz is not None:
        return max(1, math.ceil(config.rate_hz / config.online_rate_hz))
    relaxed = relaxed_registration(intrinsics, T_PK)
    ref = relaxed.prepare(depths[0])
    t0 = time.perf_counter()
    for _ in range(3):
        relaxed.register(relaxed.prepare(depths[1]), ref, se2(0.0, 0.0, 0.02))
    per = (time.perf_counter() - t0) / 3
    stride = max(1, math.ceil(per * config.rate_hz))
    logger.info("online ICP: %.1f ms per registration -> every %d frames", 1e3 * per, stride)
    return stride


def platform_lift(config: SquareConfig) -> np.ndarray:
    """T from the ground-plane pose to the platform frame P, at axle height."""
    T = np.eye(4)
    T[2, 3] = config.wheel_radius  # P is at axle height
    return T


def _rpe(truth: np.ndarray, est: np.ndarray, delta: int) -> float:
    """RMSE of the translational relative pose error over ``delta`` frames [m].

    For frame pairs (i, i + delta): the error of the estimated relative motion against
    the true one, ‖t((T_i⁻¹ T_{i+δ})⁻¹_true (T_i⁻¹ T_{i+δ})_est)‖ (Sturm et al.).
    """
    if len(truth) <= delta:
        return 0.0
    errs = []
    for i in range(len(truth) - delta):
        rel_true = relative(truth[i], truth[i + delta])
        rel_est = relative(est[i], est[i + delta])
        errs.append(np.linalg.norm((np.linalg.inv(rel_true) @ rel_est)[:2, 3]))
    return float(np.sqrt(np.mean(np.square(errs))))


def _chain(start: np.ndarray, incs: np.ndarray) -> np.ndarray:
    T = se2(*start)
    out = [planar(T)]
    for v in incs:
        T = T @ se2(v[0], v[1], v[5])  # planar platform: Δz, roll, pitch dropped
        out.append(planar(T))
    return np.array(out)


def _unwrap_heading(poses: np.ndarray) -> np.ndarray:
    out = poses.copy()
    out[:, 2] = np.unwrap(out[:, 2])
    return out


def estimate(
    calibration: SquareRun | Calibration,
    run: SquareRun,
    mode: str = "offline",
    registration: str = "keyframe",
    bias: bool = False,
) -> dict[str, np.ndarray]:
    """Learn the covariances on ``calibration``; the four estimates of ``run``, per frame.

    Args:
        calibration: The calibration data set (another seed), or what was learned on
            one (:class:`~wmra.odometry.calibration.Calibration`).
        run: The evaluation data set.
        mode: "offline" or "online".
        registration: "keyframe" or "consecutive".
        bias: Fit the encoder bias model of :class:`IncrementFusion`.

    Returns:
        Method name → (N, 3) poses (x, y, φ) [m, m, rad].
    """
    key = (mode, registration)
    learned = isinstance(calibration, Calibration)
    if key not in run.pipelines or (not learned and key not in calibration.pipelines):
        raise InvalidValueError(
            f"pipeline {mode}/{registration} was not recorded; recorded: "
            f"{choices(['/'.join(k) for k in run.pipelines])}"
        )
    if isinstance(calibration, Calibration):
        fusion, growth = calibration.get(mode, registration, bias)
    else:
        fusion, growth = calibrate_fusion(
            calibration.pipelines[key].arrays(), 0.5 * run.config.wheel_separation, bias
        )
    steps = run.pipelines[key].arrays()
    frames = np.concatenate([[0], steps["frames"]])
    fused = FusedPose(fusion, growth, run.truth[0])
    opt = [run.truth[0].copy()]
    for enc, icp, ok, n, new in zip(
        steps["rel_encoder"], steps["rel_icp"], steps["accepted"], steps["since"],
        steps["new_ref"], strict=True,
    ):  # fmt: skip
        opt.append(fused.update(enc, icp if ok else None, n, new))
    start = run.truth[0]
    at_frames = {
        "icp": _chain(start, steps["icp"]),
        "icp_optimised": np.array(opt),
    }
    n = len(run.t)
    latency = 0 if mode == "offline" else run.online_stride

    def fill(est_at_frames: np.ndarray, delay: int) -> np.ndarray:
        """Per-frame poses: the latest estimate that has arrived, then encoder motion."""
        out = np.empty((n, 3))
        j = 0
        for k in range(n):
            while j + 1 < len(frames) and frames[j + 1] + delay <= k:
                j += 1
            base = est_at_frames[j]
            T = se2(*base) @ relative(run.encoder[frames[j]], run.encoder[k])
            out[k] = planar(T)
        return out

    estimates = {
        "encoder": run.encoder,
        "icp": fill(at_frames["icp"], 0),
        "icp_optimised": fill(at_frames["icp_optimised"], 0),
        "icp_updated": fill(at_frames["icp_optimised"], latency),
    }
    return estimates


def evaluate(
    calibration: SquareRun | Calibration,
    run: SquareRun,
    mode: str = "offline",
    registration: str = "keyframe",
    bias: bool = False,
) -> dict[str, Any]:
    """The JSON document of issue 5 for :func:`estimate`'s four estimates.

    Errors in [m], [%] and [deg]; APE RMSE over all frames, RPE RMSE over one-second
    frame pairs.
    """
    key = (mode, registration)
    estimates = estimate(calibration, run, mode, registration, bias)
    steps = run.pipelines[key].arrays()
    distance, rotation = run.distance, run.rotation
    truth = _unwrap_heading(run.truth)
    methods = {}
    for name, est in estimates.items():
        est = _unwrap_heading(est)
        pos = np.linalg.norm(est[:, :2] - truth[:, :2], axis=1)
        head = np.degrees(np.abs(np.remainder(est[:, 2] - truth[:, 2] + np.pi, 2 * np.pi) - np.pi))
        methods[name] = {
            "final_pos_err_m": float(pos[-1]),
            "final_pos_err_pct": float(100 * pos[-1] / distance),
            "max_pos_err_m": float(pos.max()),
            "final_heading_err_deg": float(head[-1]),
            "heading_err_pct": float(100 * math.radians(head[-1]) / rotation),
            "ape_rmse_m": float(np.sqrt(np.mean(pos**2))),
            "rpe_rmse_m": _rpe(truth, est, max(1, round(run.config.rate_hz))),
        }
    acc = steps["accepted"]
    return {
        "mode": mode,
        "registration": registration,
        "encoder_bias_model": bias,
        "distance_m": distance,
        "rotation_deg": math.degrees(rotation),
        "frames": len(run.t),
        "icp_rate_hz": run.config.rate_hz / (1 if mode == "offline" else run.online_stride),
        "icp_ms_per_frame": 1e3 * float(np.mean(run.pipelines[key].seconds))
        if run.pipelines[key].seconds
        else 0.0,
        "icp_accepted_fraction": float(acc.mean()) if acc.size else 0.0,
        "methods": methods,
    }


def calibration_config(config: SquareConfig) -> SquareConfig:
    """The calibration data set of an evaluation config: the same, another seed."""
    return replace(config, seed=config.seed + 1000)
