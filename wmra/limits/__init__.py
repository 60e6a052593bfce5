"""Limits: bounds lo ≤ A q̇ ≤ hi on the velocity for the current state and period.

A :class:`~wmra.solver.Stack` takes a list of them (default: the URDF's joint speeds,
joint positions over the period and the drive's wheel speed; under saturation in the null
space also joint and platform accelerations). The joint kinds (speed, position,
acceleration) are combined into one interval per joint, the position limits braking at
the acceleration bound (:mod:`wmra.limits.rate_bounds`).
"""

from .combine import (
    JOINT_KINDS,
    joint_accelerations,
    joint_caps,
    platform_accelerations,
    position_range,
    wheel_cap,
)
from .joint_acceleration import DEFAULT_RAMP, JointAccelerationLimit
from .joint_position import JointPositionLimit
from .joint_speed import JointSpeedLimit
from .limit import Limit, LimitRows
from .manipulability import ManipulabilityLimit
from .platform_acceleration import DEFAULT_LINEAR, DEFAULT_YAW, PlatformAccelerationLimit
from .rate_bounds import (
    BOUND_KINDS,
    braking_rate,
    joint_rate_bounds,
    joint_rate_sources,
    position_rate_bounds,
)
from .track_extent import TrackExtentLimit
from .wheel_speed import WheelSpeedLimit

__all__ = [
    "BOUND_KINDS",
    "DEFAULT_LINEAR",
    "DEFAULT_RAMP",
    "DEFAULT_YAW",
    "JOINT_KINDS",
    "JointAccelerationLimit",
    "JointPositionLimit",
    "JointSpeedLimit",
    "Limit",
    "LimitRows",
    "ManipulabilityLimit",
    "PlatformAccelerationLimit",
    "TrackExtentLimit",
    "WheelSpeedLimit",
    "braking_rate",
    "joint_accelerations",
    "joint_caps",
    "joint_rate_bounds",
    "joint_rate_sources",
    "platform_accelerations",
    "position_range",
    "position_rate_bounds",
    "wheel_cap",
]
