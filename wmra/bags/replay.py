"""The odometry pipeline on a bag: encoder odometry, ICP and the EKF from its messages.

What it reads (topic names are options; the defaults are what :mod:`.record` writes and
what a Kinect v1 driver and a differential-drive base publish):

- the depth images (sensor_msgs/Image, 16UC1 [mm] or 32FC1 [m]) and their
  sensor_msgs/CameraInfo (the pinhole intrinsics; the image must be rectified);
- the wheel joints' positions [rad] (sensor_msgs/JointState), interpolated at each image's
  stamp and turned into encoder counts with the wheel geometry (the bag's
  /robot_description, or a robot name or URDF file, and the counts per revolution);
- the camera mount, base_link → the image's frame, from /tf_static (and the first /tf
  of each frame not in it);
- optionally the ground truth (geometry_msgs/PoseStamped or nav_msgs/Odometry, the pose
  of base_footprint), interpolated at each image's stamp.

Frames outside the time span of the joint states (or of the truth) are skipped. Each
frame then goes through the same :class:`~wmra.odometry.square.SquarePipelines` as the
simulated experiment, so the replay of a recorded square is the direct run.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from ..base import DEFAULT_COUNTS_PER_REV, DiffDrive, EncoderOdometry
from ..errors import ModelError
from ..odometry.sensor import Intrinsics
from ..odometry.square import (
    SquareConfig,
    SquarePipelines,
    SquareRun,
    measure_online_stride,
)
from ..robot.description import _wheel_geometry_from_urdf
from .errors import BagError, BagTopicError
from .links import WHEEL_JOINTS
from .messages import (
    decode_depth,
    intrinsics_of,
    matrix_of_pose,
    matrix_of_transform,
    stamp_ns,
)
from .reader import BagReader
from .record import BASE_FRAME, DEPTH_TOPIC, JOINTS_TOPIC, TRUTH_TOPIC

__all__ = ["Replay", "ReplayOptions", "drive_from_urdf", "replay_square"]

logger = logging.getLogger(__name__)

_IMAGE = ("sensor_msgs/msg/Image",)
_INFO = ("sensor_msgs/msg/CameraInfo",)
_JOINTS = ("sensor_msgs/msg/JointState",)
_TRUTH = ("geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry")
_TF = ("tf2_msgs/msg/TFMessage",)


@dataclass(frozen=True)
class ReplayOptions:
    """Which topics and frames hold what.

    Args:
        depth: Depth image topic.
        info: CameraInfo topic (default: ``camera_info`` beside the depth topic).
        joints: JointState topic of the wheels.
        truth: Ground-truth topic; None: :data:`~wmra.bags.record.TRUTH_TOPIC` if the bag
            has it, else no truth.
        truth_required: The truth topic was named by the user (missing: an error).
        camera_frame: The depth camera's frame (default: the images' frame_id).
        base_frame: The platform frame P (the camera mount is taken from it).
        wheel_joints: (left, right) wheel joint names.
        drive: The wheel geometry; None: from the bag's /robot_description.
        counts_per_rev: Encoder counts per wheel revolution (with the bag's description).
        no_truth: Ignore any ground truth in the bag.
    """

    depth: str = DEPTH_TOPIC
    info: str | None = None
    joints: str = JOINTS_TOPIC
    truth: str | None = None
    truth_required: bool = False
    camera_frame: str | None = None
    base_frame: str = BASE_FRAME
    wheel_joints: tuple[str, str] = WHEEL_JOINTS
    drive: DiffDrive | None = None
    counts_per_rev: int = DEFAULT_COUNTS_PER_REV
    no_truth: bool = False

    @property
    def info_topic(self) -> str:
        """The CameraInfo topic."""
        if self.info is not None:
            return self.info
        return self.depth.rsplit("/", 1)[0] + "/camera_info"


@dataclass
class Replay:
    """A replayed data set.

    Attributes:
        run: The data set (its ``truth`` is the encoder's when ``has_truth`` is False).
        has_truth: Whether the bag had ground truth.
        T_PK: The camera mount used [4 × 4].
        intrinsics: The camera used.
        skipped: Frames skipped (outside the joint states' or the truth's time span).
    """

    run: SquareRun
    has_truth: bool
    T_PK: np.ndarray
    intrinsics: Intrinsics
    skipped: int


def drive_from_urdf(xml: str, wheel_joints: Sequence[str], counts_per_rev: int) -> DiffDrive:
    """The wheel geometry of a URDF's wheel joints (radius from the wheel's cylinder).

    Raises:
        ModelError: Pinocchio cannot read the URDF, or a wheel joint is missing.
    """
    try:
        model = pin.buildModelFromXML(xml, pin.JointModelPlanar())
    except Exception as exc:  # Pinocchio raises RuntimeError / ValueError
        raise ModelError(f"the robot description is not a URDF Pinocchio reads: {exc}") from None
    radius, separation, speed = _wheel_geometry_from_urdf(model, xml, list(wheel_joints))
    return DiffDrive(radius, separation, counts_per_rev, max_wheel_speed=speed)


def _frames(static: dict[str, tuple[str, np.ndarray]], a: str, b: str) -> np.ndarray:
    """T of frame b in frame a through the tree child → (parent, T)."""

    def to_root(f: str) -> tuple[str, np.ndarray]:
        T = np.eye(4)
        seen = set()
        while f in static and f not in seen:
            seen.add(f)
            parent, T_pf = static[f]
            T = T_pf @ T
            f = parent
        return f, T

    ra, Ta = to_root(a)
    rb, Tb = to_root(b)
    if ra != rb:
        known = sorted(set(static) | {p for p, _ in static.values()})
        raise BagError(
            f"no transform from {a!r} to {b!r} in /tf_static or /tf (choose the frames with "
            f"--base-frame and --camera-frame); frames: {', '.join(known) or 'none'}"
        )
    out: np.ndarray = np.linalg.inv(Ta) @ Tb
    return out


def _yaw(T: np.ndarray) -> float:
    return math.atan2(T[1, 0], T[0, 0])


def replay_square(
    path: str | Path,
    options: ReplayOptions | None = None,
    *,
    modes: tuple[str, ...] = ("offline",),
    registrations: tuple[str, ...] = ("keyframe",),
    progress: bool = False,
) -> Replay:
    """Run the odometry pipelines on a bag's depth images, wheel joints and mount.

    Args:
        path: The bag (``.mcap``, ``.db3`` or a rosbag2 directory).
        options: Topics, frames and the wheel geometry.
        modes: "offline" and/or "online".
        registrations: "keyframe" and/or "consecutive".
        progress: Show a tqdm bar.

    Raises:
        BagTopicError: A topic is missing or of another type, a wheel joint is missing.
        DepthEncodingError: The images are not depth.
        BagError: Unreadable bag, no camera mount, no frames to replay.
    """
    opt = options or ReplayOptions()
    with BagReader(path) as bag:
        bag.require(opt.depth, _IMAGE, "--depth")
        bag.require(opt.info_topic, _INFO, "--camera-info")
        bag.require(opt.joints, _JOINTS, "--joints")
        truth_topic = opt.truth or TRUTH_TOPIC
        has_truth = not opt.no_truth and (opt.truth_required or truth_topic in bag.topics)
        if has_truth:
            bag.require(truth_topic, _TRUTH, "--truth")
        tf_topics = [t for t in ("/tf_static", "/tf") if t in bag.topics]
        for tf_topic in tf_topics:
            bag.require(tf_topic, _TF, "the tf topics")
        extra = [t for t in ("/robot_description", "/wmra/meta") if t in bag.topics]
        # first pass: everything but the images
        j_t: list[int] = []
        j_pos: list[list[float]] = []
        g_t: list[int] = []
        g_pose: list[np.ndarray] = []
        tree: dict[str, tuple[str, np.ndarray]] = {}
        dynamic: dict[str, tuple[str, np.ndarray]] = {}
        description: str | None = None
        meta: dict[str, Any] = {}
        info: Any = None
        topics = [opt.info_topic, opt.joints, *tf_topics, *extra]
        topics += [truth_topic] if has_truth else []
        for topic, log_ns, msg in bag.messages(topics):
            if topic == opt.joints:
                names = list(msg.name)
                missing = [w for w in opt.wheel_joints if w not in names]
                if missing:
                    raise BagTopicError(
                        f"the joint states on {opt.joints!r} have no wheel joint {missing[0]!r} "
                        f"(choose them with --wheel-joints LEFT,RIGHT); joints: {names}"
                    )
                pos = np.asarray(msg.position, dtype=float)
                j_t.append(stamp_ns(msg.header) or log_ns)
                j_pos.append([float(pos[names.index(w)]) for w in opt.wheel_joints])
            elif topic == truth_topic and has_truth:
                p = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
                g_t.append(stamp_ns(msg.header) or log_ns)
                g_pose.append(matrix_of_pose(p))
            elif topic in ("/tf_static", "/tf"):
                for tf in msg.transforms:
                    entry = (str(tf.header.frame_id), matrix_of_transform(tf.transform))
                    if topic == "/tf_static":
                        tree[str(tf.child_frame_id)] = entry
                    else:
                        dynamic.setdefault(str(tf.child_frame_id), entry)
            elif topic == opt.info_topic and info is None:
                info = msg
            elif topic == "/robot_description" and description is None:
                description = str(msg.data)
            elif topic == "/wmra/meta" and not meta:
                try:
                    meta = json.loads(msg.data)
                except ValueError:
                    meta = {}
        if not j_t:
            raise BagTopicError(f"the joint-state topic {opt.joints!r} has no messages")
        if info is None:
            raise BagTopicError(f"the camera-info topic {opt.info_topic!r} has no messages")
        if has_truth and not g_t:
            raise BagTopicError(f"the ground-truth topic {truth_topic!r} has no messages")
        for child, entry in dynamic.items():
            tree.setdefault(child, entry)
        width, height, fx, fy, cx, cy = intrinsics_of(info)
        intr = Intrinsics(width, height, fx, fy, cx, cy)
        if opt.drive is not None:
            drive = opt.drive
        elif description is not None:
            drive = drive_from_urdf(description, opt.wheel_joints, opt.counts_per_rev)
        else:
            raise BagError(
                f"bag {Path(path).name!r} has no /robot_description for the wheel geometry; "
                "give --robot NAME or --urdf FILE"
            )
        jt = np.array(j_t, dtype=np.int64)
        order = np.argsort(jt, kind="stable")
        jt, jp = jt[order], np.array(j_pos)[order]
        if has_truth:
            gt = np.array(g_t, dtype=np.int64)
            gorder = np.argsort(gt, kind="stable")
            gt = gt[gorder]
            G = [g_pose[i] for i in gorder]
            g_xy = np.array([T[:2, 3] for T in G])
            g_yaw = np.unwrap([_yaw(T) for T in G])
        cfg_doc = meta.get("config", {}) if meta.get("experiment") == "odometry-square" else {}
        keep = {f.name for f in fields(SquareConfig)} & {
            "keyframe_distance", "keyframe_angle", "online_rate_hz", "rate_hz",
        }  # fmt: skip
        base_cfg = replace(SquareConfig(), **{k: v for k, v in cfg_doc.items() if k in keep})
        # second pass: the images
        pipes: SquarePipelines | None = None
        T_PK = np.eye(4)
        config = base_cfg
        start = None
        odometry: EncoderOdometry | None = None
        skipped = 0
        bar = tqdm(desc="replay", unit="frame", disable=not progress, leave=False)
        for _, log_ns, msg in bag.messages([opt.depth]):
            ns = stamp_ns(msg.header) or log_ns
            depth = decode_depth(msg, opt.depth)
            if depth.shape != (intr.height, intr.width):
                raise BagError(
                    f"the images on {opt.depth!r} are {depth.shape[1]}x{depth.shape[0]}, the "
                    f"camera info says {intr.width}x{intr.height}"
                )
            lo, hi = jt[0], jt[-1]
            if has_truth:
                lo, hi = max(lo, gt[0]), min(hi, gt[-1])
            if not lo <= ns <= hi:
                skipped += 1
                continue
            t = ns * 1e-9
            wheels = np.array([np.interp(ns, jt, jp[:, i]) for i in range(2)])
            counts = np.asarray(drive.counts(wheels))
            if has_truth:
                truth = np.array(
                    [np.interp(ns, gt, g_xy[:, 0]), np.interp(ns, gt, g_xy[:, 1]),
                     np.interp(ns, gt, g_yaw)]
                )  # fmt: skip
            if pipes is None:
                frame = opt.camera_frame or str(msg.header.frame_id)
                T_PK = _frames(tree, opt.base_frame, frame)
                start = truth if has_truth else np.zeros(3)
                odometry = EncoderOdometry(drive, list(start), (int(counts[0]), int(counts[1])))
                if "rate_hz" in cfg_doc:
                    rate = float(cfg_doc["rate_hz"])
                else:
                    rate = _rate(bag, opt.depth)
                config = replace(
                    base_cfg,
                    rate_hz=rate,
                    resolution=intr.width / 640.0,
                    wheel_radius=drive.wheel_radius,
                    wheel_separation=drive.wheel_separation,
                    counts_per_rev=drive.counts_per_rev,
                )
                stride = 1
                if "online" in modes:
                    stride = measure_online_stride(config, (depth, depth), intr, T_PK)
                pipes = SquarePipelines(config, intr, T_PK, modes, registrations, stride)
                enc = odometry.pose
            else:
                assert odometry is not None
                enc = odometry.update(int(counts[0]), int(counts[1]))
            pipes.add(t, depth, truth if has_truth else enc, enc)
            bar.update()
        bar.close()
    if pipes is None or len(pipes.times) < 2:
        raise BagError(
            f"bag {Path(path).name!r}: fewer than 2 depth frames on {opt.depth!r} within the "
            f"time span of the joint states{' and the ground truth' if has_truth else ''}"
        )
    if skipped:
        logger.warning("%d depth frames outside the joint states' or truth's time span", skipped)
    return Replay(pipes.result(config), has_truth, T_PK, intr, skipped)


def _rate(bag: BagReader, topic: str) -> float:
    """The image rate [Hz] from the median spacing of the images' log times."""
    d = np.diff(np.sort(np.array(bag.log_times(topic), dtype=np.int64)))
    d = d[d > 0]
    if d.size == 0:
        raise BagError(f"the images on {topic!r} all have the same time")
    return 1e9 / float(np.median(d.astype(np.float64)))
