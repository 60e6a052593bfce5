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

import hashlib
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from ..base import DiffDrive
from ..errors import InvalidValueError, choices
from .calibration import Calibration
from .ekf import PLANAR, IncrementFusion, increment_vector
from .encoder import SimulatedDrive, WheelErrorModel
from .graph import GraphEdge, LoopCloser, LoopEdge, optimise, planar_information
from .icp import FrameRegistration, planar, se2
from .sensor import DepthCamera, Intrinsics, build_room
from .streams import drive_rng, frame_rng
from .tracker import (
    REGISTRATIONS,
    FusedPose,
    ReferenceRegistrar,
    RegistrationStep,
    calibrate_fusion,
    consistency,
    fusion_inputs,
    q_scale,
    relative,
)

__all__ = [
    "CHECKSUM_CONFIG",
    "CHECKSUM_SEEDS",
    "METHODS",
    "MODES",
    "REGISTRATIONS",
    "FrameHook",
    "PipelineSteps",
    "SquareConfig",
    "SquareFrame",
    "SquarePipelines",
    "SquareRun",
    "calibration_config",
    "dataset_checksum",
    "dataset_manifest",
    "estimate",
    "evaluate",
    "measure_online_stride",
    "platform_lift",
    "relaxed_registration",
    "rotate_then_translate",
    "run_square",
    "square_frames",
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
        information: (M, 6, 6) the registration's information matrix (against the
            reference; zeros where rejected), :attr:`RegistrationResult.information`.
        keyframes: The frames that became keyframes, the first frame first ("graph").
        loops: The loop closures found ("graph"), :class:`~wmra.odometry.graph.LoopEdge`.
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
    information: list[np.ndarray] = field(default_factory=list)
    keyframes: list[int] = field(default_factory=list)
    loops: list[LoopEdge] = field(default_factory=list)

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
        self.information.append(
            step.result.information if step.result.accepted else np.zeros((6, 6))
        )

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
            "information": np.array(self.information).reshape(-1, 6, 6),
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
    camera = DepthCamera(
        mesh if mesh is not None else build_room(), Intrinsics().scaled(config.resolution)
    )
    online_stride = 1
    if "online" in modes:  # timed on two noise-free frames: the data set draws nothing
        probe = tuple(camera.render(se2(0.0, 0.0, a) @ platform_lift(config)) for a in (0.0, 0.02))
        online_stride = measure_online_stride(config, probe, camera.intrinsics, camera.T_PK)
    pipes = SquarePipelines(config, camera.intrinsics, camera.T_PK, modes, registrations,
                            online_stride)  # fmt: skip
    # the hook (a recorder) gets whole images; the pipelines only the pixels they read
    wants = (lambda k: True) if frame_hook is not None else pipes.wants
    stride = 1 if frame_hook is not None else pipes.pixel_stride
    bar = tqdm(desc="square", unit="frame", disable=not progress, leave=False)
    for f in square_frames(config, camera, wants, stride):
        depth = f.depth
        if frame_hook is not None:
            assert depth is not None
            depth = frame_hook(f.k, f.t, depth, f.truth.copy(), f.wheel_angles)
        pipes.add(f.t, depth, f.truth, f.encoder)
        bar.update()
    bar.close()
    return pipes.result(config)


@dataclass(frozen=True)
class SquareFrame:
    """One control tick of a square data set.

    Attributes:
        k: Frame index; t: its time [s].
        depth: The depth image [m] (None where not rendered).
        truth: The true platform pose (x, y, φ) [m, m, rad].
        encoder: The encoder odometry's pose.
        counts: The encoder counts (left, right).
        wheel_angles: The wheel angles as the encoders read them (left, right) [rad].
    """

    k: int
    t: float
    depth: np.ndarray | None
    truth: np.ndarray
    encoder: np.ndarray
    counts: tuple[int, int]
    wheel_angles: np.ndarray


def square_frames(
    config: SquareConfig,
    camera: DepthCamera,
    wants: Callable[[int], bool] = lambda k: True,
    stride: int = 1,
) -> Iterator[SquareFrame]:
    """The data set of a square: drive it on the encoder odometry, one frame per tick.

    The path and the counts depend only on the seed (the slip's stream); frame k's
    noise only on (seed, k): skipping frames (``wants``) or rendering at a pixel stride
    changes no other number (:mod:`wmra.odometry.streams`).

    Args:
        config: The data set.
        camera: The depth camera in its room.
        wants: Whether to render frame k.
        stride: Render at this pixel stride (:meth:`DepthCamera.render`).
    """
    drive = DiffDrive(config.wheel_radius, config.wheel_separation, config.counts_per_rev)
    robot = SimulatedDrive(drive, config.wheels, drive_rng(config.seed))
    corners = _corners(config)
    goal_i, phase = 0, "translate"
    for k in range(100_001):
        depth = None
        if wants(k):
            T_world_P = se2(*robot.true_pose) @ platform_lift(config)
            depth = camera.render(T_world_P, frame_rng(config.seed, k), stride)
        counts = drive.counts(robot.wheel_angles)
        read = np.asarray(drive.wheel_angle(counts))
        yield SquareFrame(k, k * config.dt, depth, robot.true_pose.copy(), robot.pose.copy(),
                          (int(counts[0]), int(counts[1])), read)  # fmt: skip
        # control from the believed pose
        goal = corners[goal_i] if goal_i < len(corners) else None
        v, w, phase = rotate_then_translate(config, robot.pose, goal, 0.0, phase)
        if phase == "arrived":
            goal_i += 1
            phase = "rotate"
            goal = corners[goal_i] if goal_i < len(corners) else None
            v, w, phase = rotate_then_translate(config, robot.pose, goal, 0.0, phase)
        if phase == "done":
            return
        robot.step(v, w, config.dt)
    raise InvalidValueError("the square run did not finish (controller stuck)")


def dataset_checksum(config: SquareConfig, mesh=None, depth: bool = True) -> dict[str, Any]:
    """Checksums of a square's data set: what a seed must reproduce on any machine.

    SHA-256 over the true poses (rounded to 1e-9 m and rad, below any libm difference),
    the encoder counts and every whole depth image (float32; the 1/8-px disparity
    quantisation makes them discrete). Separately, so a change says where it is.

    Args:
        config: The data set.
        mesh: The room (default :func:`build_room`).
        depth: Render and hash the depth images (the costly part).

    Returns:
        {"frames": N, "truth": hex, "counts": hex, "depth": hex (if depth)}.
    """
    camera = DepthCamera(
        mesh if mesh is not None else build_room(), Intrinsics().scaled(config.resolution)
    )
    h = {name: hashlib.sha256() for name in ("truth", "counts", "depth")[: 3 if depth else 2]}
    n = 0
    for f in square_frames(config, camera, lambda k: depth):
        h["truth"].update(np.round(f.truth, 9).tobytes())
        h["counts"].update(np.array(f.counts, dtype=np.int64).tobytes())
        if f.depth is not None:
            h["depth"].update(np.ascontiguousarray(f.depth, dtype=np.float32).tobytes())
        n += 1
    return {"frames": n, **{name: v.hexdigest() for name, v in h.items()}}


#: The small data set whose depth images the checksum manifest hashes (160 × 120, 10 Hz).
CHECKSUM_CONFIG = SquareConfig(
    side=0.5, speed=0.3, turn_rate=0.8, rate_hz=10, resolution=0.25, seed=1
)
#: The full-scale seeds of docs/results (evaluation 0-4, calibration 1000).
CHECKSUM_SEEDS = (0, 1, 2, 3, 4, 1000)


def dataset_manifest() -> dict[str, Any]:
    """The checksums docs/results/odometry-dataset.json holds (``wmra odometry checksum``).

    The whole data set of :data:`CHECKSUM_CONFIG`, and the path and encoder counts of the
    default full-scale square for each of :data:`CHECKSUM_SEEDS` (their depth images cost
    minutes; their noise streams are those of the small set's, per seed and frame).
    """
    full = SquareConfig()
    return {
        "small": {"config": _config_doc(CHECKSUM_CONFIG), **dataset_checksum(CHECKSUM_CONFIG)},
        "full": {
            "config": {k: v for k, v in _config_doc(full).items() if k != "seed"},
            "seeds": {
                str(seed): dataset_checksum(replace(full, seed=seed), depth=False)
                for seed in CHECKSUM_SEEDS
            },
        },
    }


def _config_doc(config: SquareConfig) -> dict[str, Any]:
    doc = {k: v for k, v in vars(config).items() if k != "wheels"}
    doc["wheels"] = dict(vars(config.wheels))
    return doc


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
        # "graph" registers as "keyframe": with both, they share one registrar and steps
        own = [r for r in registrations if r != "graph" or "keyframe" not in registrations]
        self.pipelines = {(m, r): PipelineSteps() for m in modes for r in own}
        self.registrars = {
            (m, r): ReferenceRegistrar(
                self.offline if m == "offline" else self.relaxed,
                r,
                config.keyframe_distance,
                config.keyframe_angle,
            )
            for m, r in self.pipelines
        }
        self.closers: dict[tuple[str, str], LoopCloser] = {}
        if "graph" in registrations:
            feeds = "keyframe" if "keyframe" in registrations else "graph"
            for m in modes:
                self.pipelines[(m, "graph")] = self.pipelines[(m, feeds)]
                # the full registration: loop closures are few, and far apart in pose
                self.closers[(m, feeds)] = LoopCloser(self.offline)
        self.times: list[float] = []
        self.truths: list[np.ndarray] = []
        self.odos: list[np.ndarray] = []
        self.icp_time: list[float] = []

    @property
    def pixel_stride(self) -> int:
        """The pixel stride of which every registration's subsampling is a multiple."""
        regs = [r.reg for r in self.registrars.values()] + [c.reg for c in self.closers.values()]
        return math.gcd(*(r.pixel_stride for r in regs))

    def wants(self, k: int) -> bool:
        """Whether some pipeline registers frame k (the next is ``len(self.times)``)."""
        return any(m == "offline" or k % self.online_stride == 0 for m, _ in self.pipelines)

    def add(
        self, t: float, depth: np.ndarray | None, truth: np.ndarray, encoder: np.ndarray
    ) -> None:
        """Register the next frame.

        Args:
            t: Its time [s].
            depth: Its depth image [m] (0: no return); None if no pipeline wants it
                (:meth:`wants`).
            truth: The true platform pose (x, y, φ) [m, m, rad] (for the calibration; the
                encoder's where there is no ground truth).
            encoder: The encoder odometry's pose.
        """
        k = len(self.times)
        self.times.append(float(t))
        self.truths.append(np.array(truth, dtype=float))
        self.odos.append(np.array(encoder, dtype=float))
        prepared: dict[str, Any] = {}
        for (mode, reg_kind), registrar in self.registrars.items():
            steps = self.pipelines[(mode, reg_kind)]
            if mode == "online" and k % self.online_stride != 0:
                continue
            if depth is None:
                raise InvalidValueError(f"frame {k} is registered by {mode} but has no depth")
            reg = self.offline if mode == "offline" else self.relaxed
            if mode not in prepared:
                prepared[mode] = reg.prepare(depth)
            t0 = time.perf_counter()
            step = registrar.step(prepared[mode], k, self.odos[k])
            if step is not None:
                dt_reg = time.perf_counter() - t0
                steps.record(step, k, self.truths)
                steps.seconds.append(dt_reg)
                if mode == "offline":
                    self.icp_time.append(dt_reg)
            closer = self.closers.get((mode, reg_kind))
            if closer is not None and (step is None or step.new_ref):
                steps.keyframes.append(k)
                rel = None if step is None else step.rel_icp
                if "offline" not in prepared:
                    prepared["offline"] = self.offline.prepare(depth)
                steps.loops.extend(closer.add(k, prepared["offline"], rel))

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
    machine keeps up with (three relaxed registrations of the two ``depths`` timed).

    Only which frames the online pipeline registers depends on it, never the data set.
    Reported as ``online_stride`` and ``icp_rate_hz``; give ``online_rate_hz``
    (``--online-rate``) to reproduce a run.
    """
    if config.online_rate_hz is not None:
        return max(1, math.ceil(config.rate_hz / config.online_rate_hz - 1e-9))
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
    fusion, growth = _fusion(calibration, run, mode, registration, bias)
    steps = run.pipelines[key].arrays()
    frames = np.concatenate([[0], steps["frames"]])
    fused = FusedPose(fusion, growth, run.truth[0])
    opt = [run.truth[0].copy()]
    rels, covs = [], []
    for enc, icp, n, new, info in fusion_inputs(steps):
        opt.append(fused.update(enc, icp, n, new, info))
        rels.append(fused.fused.copy())
        covs.append(fused.covariance[np.ix_(PLANAR, PLANAR)].copy())
    start = run.truth[0]
    at_frames = {
        "icp": _chain(start, steps["icp"]),
        "icp_optimised": np.array(opt),
    }
    if registration == "graph":
        pipe = run.pipelines[key]
        edges = _GraphInputs(fusion, growth, steps, pipe.keyframes, pipe.loops)
        offline = mode == "offline"
        icp_covs = [edges.icp_covariance(i) for i in range(len(rels))]
        at_frames = {
            "icp": edges.rows(start, steps["rel_icp"], icp_covs, offline),
            "icp_optimised": edges.rows(start, np.array(rels).reshape(-1, 6), covs, offline),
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


def _fusion(
    calibration: SquareRun | Calibration, run: SquareRun, mode: str, registration: str, bias: bool
) -> tuple[IncrementFusion, dict[str, tuple[float, float]]]:
    """The EKF of a pipeline: given, or learned on the calibration run."""
    if isinstance(calibration, Calibration):
        return calibration.get(mode, registration, bias)
    steps = calibration.pipelines[(mode, registration)].arrays()
    return calibrate_fusion(steps, 0.5 * run.config.wheel_separation, bias)


class _GraphInputs:
    """The keyframe graph of a "graph" pipeline's steps, and its per-step poses."""

    def __init__(
        self,
        fusion: IncrementFusion,
        growth: dict[str, tuple[float, float]],
        steps: dict[str, np.ndarray],
        keyframes: list[int],
        loops: list[LoopEdge],
    ) -> None:
        self.fusion, self.growth, self.steps = fusion, growth, steps
        self.node = {k: i for i, k in enumerate(keyframes)}
        self.loops = sorted(loops, key=lambda e: e.newer)

    def icp_covariance(self, i: int) -> np.ndarray:
        """(Δx, Δy, Δyaw) covariance of step i's motion from its reference by ICP (the
        encoder's Q(n) where ICP was rejected).
        """
        st = self.steps
        c = self.fusion.motion_class(st["rel_encoder"][i])
        if st["accepted"][i]:
            return self.fusion.measurement_covariance(c, st["information"][i])[
                np.ix_(PLANAR, PLANAR)
            ]
        q = q_scale(self.fusion, self.growth, st["rel_encoder"][i], st["since"][i])
        return self.fusion.prediction_covariance(c, q)[np.ix_(PLANAR, PLANAR)]

    def _loop_edge(self, e: LoopEdge) -> GraphEdge:
        rel = increment_vector(e.T)
        c = self.fusion.motion_class(rel)
        cov = self.fusion.measurement_covariance(c, e.information)[np.ix_(PLANAR, PLANAR)]
        T = se2(rel[0], rel[1], rel[5])
        return GraphEdge(self.node[e.older], self.node[e.newer], T, planar_information(cov), True)

    def rows(
        self, start: np.ndarray, rel: np.ndarray, covs: list[np.ndarray], offline: bool
    ) -> np.ndarray:
        """Per step (first frame first) the pose from the graph of the motions ``rel``
        (6-vectors from each step's reference) with covariances ``covs``: offline the
        whole graph optimised once; online each step sees the loops found up to it.
        """
        st = self.steps
        poses, edges = [se2(*start)], []
        for i in np.nonzero(st["new_ref"])[0]:
            a, b = self.node[int(st["ref"][i])], self.node[int(st["frames"][i])]
            T = se2(rel[i][0], rel[i][1], rel[i][5])
            assert b == len(poses)
            poses.append(poses[a] @ T)
            edges.append(GraphEdge(a, b, T, planar_information(covs[i])))
        loops = [self._loop_edge(e) for e in self.loops]
        solved: dict[int, list[np.ndarray]] = {}  # loops used -> node poses

        def nodes(n_loops: int) -> list[np.ndarray]:
            if n_loops not in solved:
                last = loops[n_loops - 1].j if n_loops else 0
                sub = [e for e in edges if e.j <= last] + loops[:n_loops]
                opt = optimise(poses[: last + 1], sub)
                fix = opt[last] @ np.linalg.inv(poses[last])  # chain on from the last node
                solved[n_loops] = opt + [fix @ T for T in poses[last + 1 :]]
            return solved[n_loops]

        out = [planar(poses[0])]
        for i, k in enumerate(st["frames"]):
            used = len(self.loops) if offline else sum(e.newer <= k for e in self.loops)
            T_ref = nodes(used)[self.node[int(st["ref"][i])]]
            out.append(planar(T_ref @ se2(rel[i][0], rel[i][1], rel[i][5])))
        return np.array(out)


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
    fusion, growth = _fusion(calibration, run, mode, registration, bias)
    nees_doc = {"evaluation": consistency(fusion, growth, steps)}
    if not isinstance(calibration, Calibration):
        nees_doc["calibration"] = consistency(fusion, growth, calibration.pipelines[key].arrays())
    return {
        "mode": mode,
        "registration": registration,
        "encoder_bias_model": bias,
        "distance_m": distance,
        "rotation_deg": math.degrees(rotation),
        "frames": len(run.t),
        "icp_rate_hz": run.config.rate_hz / (1 if mode == "offline" else run.online_stride),
        "icp_rate": "every frame"
        if mode == "offline"
        else ("given" if run.config.online_rate_hz is not None else "measured at start-up"),
        "icp_ms_per_frame": 1e3 * float(np.mean(run.pipelines[key].seconds))
        if run.pipelines[key].seconds
        else 0.0,
        "icp_accepted_fraction": float(acc.mean()) if acc.size else 0.0,
        "methods": methods,
        "loop_closures": len(run.pipelines[key].loops) if registration == "graph" else 0,
        "nees": nees_doc,
    }


def calibration_config(config: SquareConfig) -> SquareConfig:
    """The calibration data set of an evaluation config: the same, another seed."""
    return replace(config, seed=config.seed + 1000)
