"""Several limits of one kind as one: the tightest speed caps, the innermost position range.

The fast path's kernel and the hardware supervisor bound each joint once, so they take
the intersection of a stack's limits; it bounds the velocity exactly as all their rows
together do in :func:`wmra.solver.solve`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from ..robot import MobileManipulator
from .joint_acceleration import JointAccelerationLimit
from .joint_position import JointPositionLimit
from .joint_speed import JointSpeedLimit
from .limit import Limit
from .platform_acceleration import PlatformAccelerationLimit
from .platform_speed import PlatformSpeedLimit
from .wheel_speed import WheelSpeedLimit

__all__ = [
    "JOINT_KINDS",
    "PLATFORM_KINDS",
    "joint_accelerations",
    "joint_caps",
    "platform_accelerations",
    "platform_speeds",
    "position_range",
    "wheel_cap",
]

#: The limits that bound each arm joint on its own; a stack combines them into one
#: interval per joint (:func:`wmra.limits.rate_bounds.joint_rate_bounds`).
JOINT_KINDS = (JointSpeedLimit, JointPositionLimit, JointAccelerationLimit)
#: The limits that bound the platform's forward speed and yaw rate on their own; a
#: stack combines them into one interval per rate
#: (:func:`wmra.limits.rate_bounds.platform_rate_interval`).
PLATFORM_KINDS = (PlatformAccelerationLimit, PlatformSpeedLimit)


def joint_caps(limits: Iterable[Limit], robot: MobileManipulator) -> np.ndarray:
    """The tightest arm speed cap per joint [rad/s] of the :class:`JointSpeedLimit`
    limits (inf where none).
    """
    caps = np.full(robot.n, np.inf)
    for lim in limits:
        if isinstance(lim, JointSpeedLimit):
            caps = np.minimum(caps, lim.caps(robot))
    return caps


def wheel_cap(limits: Iterable[Limit], robot: MobileManipulator) -> float:
    """The tightest wheel speed cap [rad/s] of the :class:`WheelSpeedLimit` limits (inf
    if none).
    """
    caps = [lim.cap(robot) for lim in limits if isinstance(lim, WheelSpeedLimit)]
    return min(caps, default=math.inf)


def position_range(
    limits: Iterable[Limit], robot: MobileManipulator
) -> tuple[np.ndarray, np.ndarray] | None:
    """The innermost (lower, upper) arm position range [rad or m] of the
    :class:`JointPositionLimit` limits, or None if there is none.
    """
    out: tuple[np.ndarray, np.ndarray] | None = None
    for lim in limits:
        if isinstance(lim, JointPositionLimit):
            lower, upper = lim.range(robot)
            out = (lower, upper) if out is None else (
                np.maximum(out[0], lower), np.minimum(out[1], upper)
            )  # fmt: skip
    return out


def joint_accelerations(limits: Iterable[Limit], robot: MobileManipulator) -> np.ndarray:
    """The tightest acceleration bound per arm joint [rad/s²] of the
    :class:`JointAccelerationLimit` limits (inf where none).
    """
    acc = np.full(robot.n, np.inf)
    for lim in limits:
        if isinstance(lim, JointAccelerationLimit):
            acc = np.minimum(acc, lim.accelerations(robot))
    return acc


def platform_accelerations(limits: Iterable[Limit]) -> tuple[float, float]:
    """The tightest (linear [m/s²], yaw [rad/s²]) bounds of the
    :class:`PlatformAccelerationLimit` limits (inf if none).
    """
    lin, yaw = math.inf, math.inf
    for lim in limits:
        if isinstance(lim, PlatformAccelerationLimit):
            lin, yaw = min(lin, lim.linear), min(yaw, lim.yaw)
    return lin, yaw


def platform_speeds(limits: Iterable[Limit]) -> tuple[float, float]:
    """The tightest (forward [m/s], yaw [rad/s]) caps of the :class:`PlatformSpeedLimit`
    limits (inf if none).
    """
    lin, yaw = math.inf, math.inf
    for lim in limits:
        if isinstance(lim, PlatformSpeedLimit):
            lin, yaw = min(lin, lim.linear), min(yaw, lim.yaw)
    return lin, yaw
