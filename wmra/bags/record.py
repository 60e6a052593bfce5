"""The square-path odometry experiment recorded as a robot would publish it.

A :class:`SquareRecorder` is :func:`wmra.odometry.run_square`'s ``frame_hook``: for every
frame it writes

- ``/camera/depth/image_raw`` (sensor_msgs/Image, 16UC1 [mm] as a Kinect v1 driver
  publishes, or 32FC1 [m]) and ``/camera/depth/camera_info`` (sensor_msgs/CameraInfo), in
  ``camera_depth_optical_frame`` (z forward, x right, y down);
- ``/joint_states`` (sensor_msgs/JointState): the wheel encoders' positions [rad]
  (counts · 2π / counts per revolution);
- ``/odom`` (nav_msgs/Odometry) and ``/tf`` odom → base_footprint: the encoder odometry,
  as a base driver publishes it;
- ``/ground_truth/pose`` (geometry_msgs/PoseStamped in odom): the simulator's true pose of
  base_footprint (motion capture on a real robot);

and once, latched: ``/tf_static`` (base_footprint → base_link at axle height, base_link →
camera_link → camera_depth_optical_frame: the camera mount), ``/robot_description`` (a
URDF of the platform with its two wheels, primitive geometry) and ``/wmra/meta`` (the
SquareConfig as JSON). It returns the depth image as the bag holds it, so the experiment
registers exactly the frames a replay of the bag reads.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from types import TracebackType

import numpy as np
import pinocchio as pin

from ..base import DiffDrive, EncoderOdometry
from ..odometry.sensor import Intrinsics, camera_mount
from ..odometry.square import SquareConfig
from .links import WHEEL_JOINTS, planar_transform
from .messages import (
    TYPESTORE,
    camera_info,
    decode_depth,
    depth_image,
    header,
    joint_state,
    pose,
    pose_stamped,
    string,
    transform,
)
from .writer import BagWriter

__all__ = [
    "BASE_FRAME",
    "CAMERA_FRAME",
    "DEPTH_TOPIC",
    "INFO_TOPIC",
    "JOINTS_TOPIC",
    "SQUARE_TOPICS",
    "TRUTH_TOPIC",
    "SquareRecorder",
    "optical_rotation",
    "square_urdf",
]

_T = TYPESTORE.types

DEPTH_TOPIC = "/camera/depth/image_raw"
INFO_TOPIC = "/camera/depth/camera_info"
JOINTS_TOPIC = "/joint_states"
TRUTH_TOPIC = "/ground_truth/pose"
CAMERA_FRAME = "camera_depth_optical_frame"
BASE_FRAME = "base_link"

#: Topic → message type of a recorded square.
SQUARE_TOPICS = {
    "/robot_description": "std_msgs/msg/String",
    "/wmra/meta": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/odom": "nav_msgs/msg/Odometry",
    JOINTS_TOPIC: "sensor_msgs/msg/JointState",
    DEPTH_TOPIC: "sensor_msgs/msg/Image",
    INFO_TOPIC: "sensor_msgs/msg/CameraInfo",
    TRUTH_TOPIC: "geometry_msgs/msg/PoseStamped",
}
_LATCHED = {"/robot_description", "/wmra/meta", "/tf_static"}


def optical_rotation() -> np.ndarray:
    """The optical frame (z forward, x right, y down) in its body frame (x forward, z up)."""
    return np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _origin(T: np.ndarray) -> str:
    xyz = " ".join(repr(float(v)) for v in T[:3, 3])
    rpy = " ".join(repr(float(v)) for v in pin.rpy.matrixToRpy(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def square_urdf(config: SquareConfig, T_body: np.ndarray) -> str:
    """A URDF of the experiment's platform: base, two wheels, the camera (primitives).

    Args:
        config: Wheel radius and separation [m].
        T_body: camera_link in base_link [4 × 4].
    """
    r, b = config.wheel_radius, config.wheel_separation
    wheel = (
        f'<visual><origin rpy="{math.pi / 2!r} 0 0"/><geometry><cylinder radius="{r!r}" '
        f'length="0.05"/></geometry></visual><collision><origin rpy="{math.pi / 2!r} 0 0"/>'
        f'<geometry><cylinder radius="{r!r}" length="0.05"/></geometry></collision>'
    )
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="square_platform">',
        '<link name="base_footprint"/>',
        '<link name="base_link"><visual><origin xyz="-0.2 0 0.1"/><geometry>'
        f'<box size="0.7 {b - 0.08!r} 0.3"/></geometry></visual></link>',
        f'<link name="wheel_left_link">{wheel}</link>',
        f'<link name="wheel_right_link">{wheel}</link>',
        '<link name="camera_link"><visual><geometry><box size="0.06 0.28 0.06"/></geometry>'
        "</visual></link>",
        f'<link name="{CAMERA_FRAME}"/>',
        '<joint name="base_footprint_joint" type="fixed"><parent link="base_footprint"/>'
        f'<child link="base_link"/>{_origin(planar_transform(0, 0, 0, r))}</joint>',
    ]
    for side, y in (("left", b / 2), ("right", -b / 2)):
        parts.append(
            f'<joint name="wheel_{side}_joint" type="continuous"><parent link="base_link"/>'
            f'<child link="wheel_{side}_link"/><origin xyz="0 {y!r} 0"/><axis xyz="0 1 0"/>'
            "</joint>"
        )
    T_opt = np.eye(4)
    T_opt[:3, :3] = optical_rotation()
    parts += [
        '<joint name="camera_joint" type="fixed"><parent link="base_link"/>'
        f'<child link="camera_link"/>{_origin(T_body)}</joint>',
        '<joint name="camera_optical_joint" type="fixed"><parent link="camera_link"/>'
        f'<child link="{CAMERA_FRAME}"/>{_origin(T_opt)}</joint>',
        "</robot>",
    ]
    return "\n".join(parts) + "\n"


class SquareRecorder:
    """Writes a square run into a bag; pass it as ``run_square(..., frame_hook=rec)``.

    Args:
        path: The ``.mcap`` file.
        config: The run's configuration.
        intrinsics: The camera's intrinsics (default the config's resolution).
        T_PK: The camera mount (default :func:`~wmra.odometry.camera_mount`).
        encoding: Depth encoding, ``"16UC1"`` [mm] or ``"32FC1"`` [m].
    """

    def __init__(
        self,
        path: str | Path,
        config: SquareConfig,
        *,
        intrinsics: Intrinsics | None = None,
        T_PK: np.ndarray | None = None,
        encoding: str = "16UC1",
    ) -> None:
        self.config = config
        self.intrinsics = intrinsics or Intrinsics().scaled(config.resolution)
        self.T_PK = camera_mount() if T_PK is None else np.asarray(T_PK, dtype=float)
        depth_image(0.0, CAMERA_FRAME, np.zeros((1, 1)), encoding)  # checks the encoding
        self.encoding = encoding
        self.drive = DiffDrive(config.wheel_radius, config.wheel_separation, config.counts_per_rev)
        self._odometry = EncoderOdometry(self.drive)
        self._bag = BagWriter(path)
        self.path = self._bag.path

    def __enter__(self) -> SquareRecorder:
        self._bag.__enter__()
        bag = self._bag
        for topic, msgtype in SQUARE_TOPICS.items():
            bag.topic(topic, msgtype, latched=topic in _LATCHED)
        T_opt = np.eye(4)
        T_opt[:3, :3] = optical_rotation()
        T_body = self.T_PK @ np.linalg.inv(T_opt)
        r = self.config.wheel_radius
        static = [
            ("base_footprint", BASE_FRAME, planar_transform(0.0, 0.0, 0.0, r)),
            (BASE_FRAME, "camera_link", T_body),
            ("camera_link", CAMERA_FRAME, T_opt),
        ]
        meta = {
            "experiment": "odometry-square",
            "config": dataclasses.asdict(self.config),
            "depth_encoding": self.encoding,
        }
        bag.write("/robot_description", 0.0, string(square_urdf(self.config, T_body)))
        bag.write("/wmra/meta", 0.0, string(json.dumps(meta, sort_keys=True)))
        bag.write(
            "/tf_static",
            0.0,
            _T["tf2_msgs/msg/TFMessage"](
                transforms=[transform(0.0, p, c, T) for p, c, T in static]
            ),
        )
        return self

    def __call__(
        self, k: int, t: float, depth: np.ndarray, truth: np.ndarray, wheels: np.ndarray
    ) -> np.ndarray:
        """Write frame k at t [s]; the depth image [m] as the bag holds it."""
        bag = self._bag
        counts = np.asarray(self.drive.counts(np.asarray(wheels, dtype=float)))
        enc = self._odometry.update(int(counts[0]), int(counts[1]))
        T_enc = planar_transform(*enc)
        image = depth_image(t, CAMERA_FRAME, depth, self.encoding)
        intr = self.intrinsics
        bag.write(DEPTH_TOPIC, t, image)
        bag.write(INFO_TOPIC, t, camera_info(t, CAMERA_FRAME, intr.K, intr.width, intr.height))
        names = [*WHEEL_JOINTS]
        bag.write(JOINTS_TOPIC, t, joint_state(t, names, np.asarray(wheels, dtype=float)))
        bag.write(TRUTH_TOPIC, t, pose_stamped(t, "odom", planar_transform(*truth)))
        frames = [("odom", "base_footprint", T_enc)]
        frames += [
            (BASE_FRAME, f"wheel_{side}_link", _wheel(y, float(wheels[i])))
            for i, (side, y) in enumerate(
                (
                    ("left", self.config.wheel_separation / 2),
                    ("right", -self.config.wheel_separation / 2),
                )
            )
        ]
        bag.write(
            "/tf",
            t,
            _T["tf2_msgs/msg/TFMessage"](transforms=[transform(t, p, c, T) for p, c, T in frames]),
        )
        bag.write(
            "/odom",
            t,
            _T["nav_msgs/msg/Odometry"](
                header=header(t, "odom"),
                child_frame_id="base_footprint",
                pose=_T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=pose(T_enc), covariance=np.zeros(36)
                ),
                twist=_T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=_T["geometry_msgs/msg/Twist"](
                        linear=_T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                        angular=_T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    ),
                    covariance=np.zeros(36),
                ),
            ),
        )
        return decode_depth(image)

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._bag.__exit__(kind, exc, tb)


def _wheel(y: float, angle: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = pin.AngleAxis(angle, np.array([0.0, 1.0, 0.0])).matrix()
    T[1, 3] = y
    return T
