"""Pose-estimation correction (ch. 7): encoder odometry, simulated depth camera, ICP, EKF.

Needs the ``odometry`` extra (``pip install "wmra[odometry]"``: open3d-cpu, filterpy).
"""

from .ekf import IncrementFusion, increment_matrix, increment_vector
from .encoder import EncoderOdometry, WheelErrorModel
from .icp import (
    Frame,
    FrameRegistration,
    RegistrationResult,
    camera_increment,
    planar,
    platform_increment,
    se2,
)
from .scene import BoxScene
from .sensor import DepthCamera, Intrinsics, build_room, camera_mount
from .square import (
    METHODS,
    MODES,
    PipelineSteps,
    SquareConfig,
    SquareRun,
    calibration_config,
    dataset_checksum,
    dataset_manifest,
    estimate,
    evaluate,
    run_square,
)
from .streams import drive_rng, frame_rng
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
    "BoxScene",
    "DepthCamera",
    "EncoderOdometry",
    "Frame",
    "FrameRegistration",
    "FusedPose",
    "IncrementFusion",
    "Intrinsics",
    "PipelineSteps",
    "ReferenceRegistrar",
    "RegistrationResult",
    "RegistrationStep",
    "SquareConfig",
    "SquareRun",
    "WheelErrorModel",
    "build_room",
    "calibrate_fusion",
    "calibration_config",
    "camera_increment",
    "camera_mount",
    "dataset_checksum",
    "dataset_manifest",
    "drive_rng",
    "estimate",
    "evaluate",
    "frame_rng",
    "increment_matrix",
    "increment_vector",
    "planar",
    "platform_increment",
    "relative",
    "run_square",
    "se2",
]
