"""Tasks: each computes its error e(q) and Jacobian J(q); stacks compose them."""

from .end_effector import EndEffectorTask, orientation_error
from .joint_limits import JointLimitAvoidance
from .manipulability import ManipulabilityObjective
from .platform import PlatformTask, wrap_angle
from .spherical import SphericalTask, reach_limit
from .task import Task
from .track import TrackConstraint
from .track_progress import TrackProgressTask

__all__ = [
    "EndEffectorTask",
    "JointLimitAvoidance",
    "ManipulabilityObjective",
    "PlatformTask",
    "SphericalTask",
    "Task",
    "TrackConstraint",
    "TrackProgressTask",
    "orientation_error",
    "reach_limit",
    "wrap_angle",
]
