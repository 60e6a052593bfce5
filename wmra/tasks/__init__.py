"""Tasks: each computes its error e(q) and Jacobian J(q); stacks compose them.

Objectives (:mod:`wmra.objectives`), weightings (:mod:`wmra.weightings`), velocity bases
(:mod:`wmra.bases`) and limits (:mod:`wmra.limits`) have their own packages.
"""

from __future__ import annotations

import importlib
import warnings

from .end_effector import EndEffectorTask, orientation_error
from .platform import PlatformTask, wrap_angle
from .pointing import PointingTask
from .spherical import SphericalTask, reach_limit, reach_sphere
from .task import Task
from .track_progress import TrackProgressTask

__all__ = [
    "EndEffectorTask",
    "PlatformTask",
    "PointingTask",
    "SphericalTask",
    "Task",
    "TrackProgressTask",
    "orientation_error",
    "reach_limit",
    "reach_sphere",
    "wrap_angle",
]

#: names that moved out of wmra.tasks, and their new package
_MOVED = {
    "ManipulabilityObjective": "wmra.objectives",
    "JointLimitAvoidance": "wmra.weightings",
    "TrackConstraint": "wmra.bases",
}


def __getattr__(name: str) -> object:
    if name in _MOVED:
        warnings.warn(
            f"wmra.tasks.{name} moved to {_MOVED[name]}.{name}; import it from there",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module 'wmra.tasks' has no attribute {name!r}")
