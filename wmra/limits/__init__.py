"""Limits: bounds lo ≤ A q̇ ≤ hi on the velocity for the current state and period.

A :class:`~wmra.solver.Stack` takes a list of them (default: the URDF's joint speeds,
joint positions over the period and the drive's wheel speed; under saturation in the null
space also joint and platform accelerations and the platform's yaw rate). The joint kinds
(speed, position, acceleration) are combined into one interval per joint, the position
limits braking at the acceleration bound (:mod:`wmra.limits.rate_bounds`); the platform kinds
(acceleration, speed) into one interval per platform rate.
"""

from .combine import (
    JOINT_KINDS,
    PLATFORM_KINDS,
    joint_accelerations,
    joint_caps,
    platform_accelerations,
    platform_speeds,
    position_range,
    wheel_cap,
)
from .joint_acceleration import DEFAULT_RAMP, JointAccelerationLimit
from .joint_position import JointPositionLimit
from .joint_speed import JointSpeedLimit
from .limit import Limit, LimitRows
from .manipulability import ManipulabilityLimit
from .platform_acceleration import DEFAULT_LINEAR, DEFAULT_YAW, PlatformAccelerationLimit
from .platform_speed import DEFAULT_YAW_RATE, PlatformSpeedLimit
from .rate_bounds import (
    BOUND_KINDS,
    TURN_SAMPLES,
    braking_rate,
    braking_speed,
    joint_rate_bounds,
    joint_rate_sources,
    junction_speed_cap,
    platform_rate_interval,
    position_rate_bounds,
    turn_point,
    turn_reach,
    turn_speed_cap,
    turns_out_of_reach,
)
from .track_extent import TrackExtentLimit
from .wheel_speed import WheelSpeedLimit

__all__ = [
    "BOUND_KINDS",
    "DEFAULT_LINEAR",
    "DEFAULT_RAMP",
    "DEFAULT_YAW",
    "DEFAULT_YAW_RATE",
    "JOINT_KINDS",
    "PLATFORM_KINDS",
    "TURN_SAMPLES",
    "JointAccelerationLimit",
    "JointPositionLimit",
    "JointSpeedLimit",
    "Limit",
    "LimitRows",
    "ManipulabilityLimit",
    "PlatformAccelerationLimit",
    "PlatformSpeedLimit",
    "TrackExtentLimit",
    "WheelSpeedLimit",
    "braking_rate",
    "braking_speed",
    "joint_accelerations",
    "joint_caps",
    "joint_rate_bounds",
    "joint_rate_sources",
    "junction_speed_cap",
    "platform_accelerations",
    "platform_rate_interval",
    "platform_speeds",
    "position_range",
    "position_rate_bounds",
    "turn_point",
    "turn_reach",
    "turn_speed_cap",
    "turns_out_of_reach",
    "wheel_cap",
]
