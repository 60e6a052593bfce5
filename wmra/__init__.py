"""wmra: kinematic control of redundant mobile manipulators with dual trajectories.

An n-joint arm on a differential-drive platform, modelled on Pinocchio, whose
end-effector and platform each follow a trajectory.
"""

from __future__ import annotations

import logging

from .base import DiffDrive, EncoderOdometry, integrate_odometry, odometry_increment
from .check import JacobianCheck, check_jacobians
from .controller import Binding, Controller
from .errors import (
    DimensionError,
    FrameError,
    InvalidValueError,
    JointError,
    ModelError,
    StaleKinematicsError,
    UnknownRobotError,
    WmraError,
)
from .models import load_robot, robot_names
from .robot import Kinematics, MobileManipulator, State, manipulability

__version__ = "0.1.0"

__all__ = [
    "Binding",
    "Controller",
    "DiffDrive",
    "DimensionError",
    "EncoderOdometry",
    "FrameError",
    "InvalidValueError",
    "JacobianCheck",
    "JointError",
    "Kinematics",
    "MobileManipulator",
    "ModelError",
    "StaleKinematicsError",
    "State",
    "UnknownRobotError",
    "WmraError",
    "__version__",
    "check_jacobians",
    "integrate_odometry",
    "load_robot",
    "manipulability",
    "odometry_increment",
    "robot_names",
]

logging.getLogger(__name__).addHandler(logging.NullHandler())
