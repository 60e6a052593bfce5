"""Exception hierarchy of wmra.

Every error the library raises on bad input is a subclass of :class:`WmraError`, and its
message names what is wrong and, where there is a finite set of them, the valid choices.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "DimensionError",
    "FrameError",
    "InvalidValueError",
    "JointError",
    "ModelError",
    "StaleKinematicsError",
    "UnknownRobotError",
    "UnsupportedStackError",
    "ViewerError",
    "WmraError",
    "choices",
]


def choices(names: Iterable[str], limit: int = 40) -> str:
    """Format valid choices for an error message: ``'a', 'b', 'c'``.

    Args:
        names: The valid names.
        limit: At most this many names are listed; the rest are counted.
    """
    names = list(names)
    shown = ", ".join(repr(n) for n in names[:limit])
    if len(names) > limit:
        shown += f", ... ({len(names) - limit} more)"
    return shown


class WmraError(Exception):
    """Root of every exception raised by wmra."""


class ModelError(WmraError):
    """A robot description cannot be read: missing file, malformed URDF/xacro, bad model."""


class UnknownRobotError(WmraError):
    """A robot name that is not one of the embedded robots."""


class FrameError(WmraError):
    """A frame name that the model does not have."""


class JointError(WmraError):
    """A joint name the model does not have, or a joint of an unsupported type."""


class DimensionError(WmraError):
    """A vector or matrix of the wrong shape."""


class InvalidValueError(WmraError):
    """A value out of its valid range, or not finite."""


class StaleKinematicsError(WmraError):
    """Kinematic results read after the model was updated to another state."""


class ViewerError(WmraError):
    """The 3-D viewer cannot show something: no visuals, missing meshes, no meshcat."""


class UnsupportedStackError(WmraError):
    """A stack the fast path does not cover (the message says what); use ``solve``."""
