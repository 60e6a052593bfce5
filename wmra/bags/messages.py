"""ROS 2 messages built from and read into numpy values (SI units, the run's clock).

Every message type is the standard ROS 2 (Humble) definition held by ``rosbags``'
type store. Stamps are the run's time t [s] as integer nanoseconds, ``round(t · 1e9)``,
so the same log always gives the same messages. Rotations go through unit quaternions
(x, y, z, w), the order of geometry_msgs/Quaternion.

Depth images follow the ROS depth-image conventions (REP-118): ``16UC1`` holds depth in
millimetres as unsigned 16-bit integers (what a Kinect v1 driver publishes), ``32FC1`` in
metres as 32-bit floats; 0 (or NaN for 32FC1) means no return.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from rosbags.typesys import Stores, get_typestore

from .errors import BagError, DepthEncodingError

__all__ = [
    "DEPTH_ENCODINGS",
    "TYPESTORE",
    "camera_info",
    "decode_depth",
    "depth_image",
    "float64_array",
    "header",
    "intrinsics_of",
    "joint_state",
    "matrix_of_pose",
    "matrix_of_transform",
    "nanoseconds",
    "pose",
    "pose_stamped",
    "quaternion",
    "rotation_of",
    "seconds",
    "stamp_ns",
    "string",
    "transform",
]

#: The message definitions: ROS 2 Humble's standard interfaces.
TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
_T = TYPESTORE.types

#: Depth encodings that :func:`decode_depth` reads, with their unit.
DEPTH_ENCODINGS = {"16UC1": "mm", "32FC1": "m"}


def nanoseconds(t: float) -> int:
    """A time [s] as integer nanoseconds (rounded)."""
    return round(float(t) * 1e9)


def seconds(ns: int) -> float:
    """Integer nanoseconds as a time [s]."""
    return ns * 1e-9


def _stamp(t: float) -> Any:
    ns = nanoseconds(t)
    return _T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(t: float, frame_id: str) -> Any:
    """std_msgs/Header at time t [s] in ``frame_id``."""
    return _T["std_msgs/msg/Header"](stamp=_stamp(t), frame_id=frame_id)


def stamp_ns(msg_header: Any) -> int:
    """The stamp of a std_msgs/Header in integer nanoseconds."""
    return int(msg_header.stamp.sec) * 1_000_000_000 + int(msg_header.stamp.nanosec)


def quaternion(R: np.ndarray) -> Any:
    """geometry_msgs/Quaternion of a 3 × 3 rotation (w ≥ 0)."""
    q = pin.Quaternion(np.asarray(R, dtype=float)).coeffs()  # x, y, z, w
    if q[3] < 0:
        q = -q
    return _T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])


def rotation_of(q: Any) -> np.ndarray:
    """3 × 3 rotation of a geometry_msgs/Quaternion (normalised)."""
    v = np.array([q.w, q.x, q.y, q.z], dtype=float)
    norm = float(np.linalg.norm(v))
    if not math.isfinite(norm) or norm < 1e-9:
        raise BagError(f"a quaternion in the bag is not a rotation: {v.tolist()} (w, x, y, z)")
    w, x, y, z = v / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose(T: np.ndarray) -> Any:
    """geometry_msgs/Pose of a 4 × 4 transform."""
    p = T[:3, 3]
    return _T["geometry_msgs/msg/Pose"](
        position=_T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
        orientation=quaternion(T[:3, :3]),
    )


def pose_stamped(t: float, frame_id: str, T: np.ndarray) -> Any:
    """geometry_msgs/PoseStamped of a 4 × 4 transform at time t [s]."""
    return _T["geometry_msgs/msg/PoseStamped"](header=header(t, frame_id), pose=pose(T))


def matrix_of_pose(p: Any) -> np.ndarray:
    """4 × 4 transform of a geometry_msgs/Pose."""
    T = np.eye(4)
    T[:3, :3] = rotation_of(p.orientation)
    T[:3, 3] = [p.position.x, p.position.y, p.position.z]
    return T


def transform(t: float, parent: str, child: str, T: np.ndarray) -> Any:
    """geometry_msgs/TransformStamped: the child frame in the parent frame at t [s]."""
    p = T[:3, 3]
    return _T["geometry_msgs/msg/TransformStamped"](
        header=header(t, parent),
        child_frame_id=child,
        transform=_T["geometry_msgs/msg/Transform"](
            translation=_T["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
            rotation=quaternion(T[:3, :3]),
        ),
    )


def matrix_of_transform(tf: Any) -> np.ndarray:
    """4 × 4 transform of a geometry_msgs/Transform."""
    T = np.eye(4)
    T[:3, :3] = rotation_of(tf.rotation)
    T[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
    return T


def joint_state(
    t: float, names: Sequence[str], position: np.ndarray, velocity: np.ndarray | None = None
) -> Any:
    """sensor_msgs/JointState (positions [rad or m], velocities [rad/s or m/s], no efforts)."""
    return _T["sensor_msgs/msg/JointState"](
        header=header(t, ""),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.zeros(0) if velocity is None else np.asarray(velocity, dtype=np.float64),
        effort=np.zeros(0),
    )


def string(text: str) -> Any:
    """std_msgs/String."""
    return _T["std_msgs/msg/String"](data=text)


def float64_array(data: np.ndarray, dims: Sequence[tuple[str, int]]) -> Any:
    """std_msgs/Float64MultiArray of a row-major array with labelled dimensions.

    Args:
        data: The values (flattened row-major).
        dims: (label, size) of each dimension, outermost first; strides as the ROS
            definition has them (the product of this and the inner sizes).
    """
    sizes = [s for _, s in dims]
    dim = [
        _T["std_msgs/msg/MultiArrayDimension"](
            label=label, size=size, stride=int(np.prod(sizes[i:]))
        )
        for i, (label, size) in enumerate(dims)
    ]
    return _T["std_msgs/msg/Float64MultiArray"](
        layout=_T["std_msgs/msg/MultiArrayLayout"](dim=dim, data_offset=0),
        data=np.ascontiguousarray(data, dtype=np.float64).ravel(),
    )


def depth_image(t: float, frame_id: str, depth: np.ndarray, encoding: str = "16UC1") -> Any:
    """sensor_msgs/Image of a depth image [m] (0: no return) in ``encoding``.

    ``16UC1`` rounds to whole millimetres (depths beyond 65.535 m are dropped to 0);
    ``32FC1`` keeps the float32 metres as they are, with 0 for no return.
    """
    depth = np.asarray(depth)
    h, w = depth.shape
    if encoding == "16UC1":
        mm = np.rint(np.asarray(depth, dtype=np.float64) * 1000.0)
        mm[~np.isfinite(mm) | (mm < 0) | (mm > 65535)] = 0
        raw = mm.astype("<u2")
        step = 2 * w
    elif encoding == "32FC1":
        raw = np.asarray(depth, dtype="<f4")
        step = 4 * w
    else:
        raise DepthEncodingError(
            f"unknown depth encoding {encoding!r}; valid choices: "
            + ", ".join(repr(e) for e in DEPTH_ENCODINGS)
        )
    return _T["sensor_msgs/msg/Image"](
        header=header(t, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=np.frombuffer(np.ascontiguousarray(raw).tobytes(), dtype=np.uint8),
    )


def decode_depth(msg: Any, topic: str = "") -> np.ndarray:
    """Depth [m] (float32, 0: no return) of a sensor_msgs/Image in 16UC1 or 32FC1.

    Raises:
        DepthEncodingError: Another encoding (e.g. rgb8), or a size that does not match.
    """
    enc = str(msg.encoding)
    where = f" on {topic}" if topic else ""
    if enc not in DEPTH_ENCODINGS:
        raise DepthEncodingError(
            f"the image{where} has encoding {enc!r}, which is not depth; valid choices: "
            + ", ".join(f"{e!r} ({u})" for e, u in DEPTH_ENCODINGS.items())
        )
    h, w = int(msg.height), int(msg.width)
    size = 2 if enc == "16UC1" else 4
    order = ">" if msg.is_bigendian else "<"
    raw = msg.data
    data = raw if isinstance(raw, np.ndarray) else np.frombuffer(bytes(raw), dtype=np.uint8)
    data = np.asarray(data, dtype=np.uint8)
    step = int(msg.step)
    if step < w * size or data.size < step * h:
        raise DepthEncodingError(
            f"the {enc} image{where} holds {data.size} bytes, not {h} rows of {step} "
            f"(width {w} x {size} bytes)"
        )
    rows = data[: step * h].reshape(h, step)[:, : w * size]
    if enc == "16UC1":
        mm = np.ascontiguousarray(rows).view(order + "u2").reshape(h, w)
        return (mm.astype(np.float32) / np.float32(1000.0)).astype(np.float32)
    z = np.ascontiguousarray(rows).view(order + "f4").reshape(h, w).astype(np.float32)
    z[~np.isfinite(z)] = 0.0
    return z


def camera_info(t: float, frame_id: str, K: np.ndarray, width: int, height: int) -> Any:
    """sensor_msgs/CameraInfo of an undistorted pinhole camera (plumb_bob, D = 0)."""
    K = np.asarray(K, dtype=np.float64)
    P = np.zeros((3, 4))
    P[:, :3] = K
    return _T["sensor_msgs/msg/CameraInfo"](
        header=header(t, frame_id),
        height=int(height),
        width=int(width),
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=K.ravel(),
        r=np.eye(3).ravel(),
        p=P.ravel(),
        binning_x=0,
        binning_y=0,
        roi=_T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )


def intrinsics_of(msg: Any) -> tuple[int, int, float, float, float, float]:
    """(width, height, fx, fy, cx, cy) [px] of a sensor_msgs/CameraInfo."""
    k = np.asarray(msg.k, dtype=float)
    if k.size != 9 or k[0] <= 0 or k[4] <= 0:
        raise BagError(f"the camera info has no camera matrix (k = {k.tolist()})")
    return int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5])
