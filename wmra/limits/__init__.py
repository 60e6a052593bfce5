"""Limits: bounds lo ≤ A q̇ ≤ hi on the velocity for the current state and period.

A :class:`~wmra.solver.Stack` takes a list of them (default: the URDF's joint speeds,
joint positions over the period and the drive's wheel speed).
"""

from .combine import joint_caps, position_range, wheel_cap
from .joint_position import JointPositionLimit
from .joint_speed import JointSpeedLimit
from .limit import Limit, LimitRows
from .wheel_speed import WheelSpeedLimit

__all__ = [
    "JointPositionLimit",
    "JointSpeedLimit",
    "Limit",
    "LimitRows",
    "WheelSpeedLimit",
    "joint_caps",
    "position_range",
    "wheel_cap",
]
