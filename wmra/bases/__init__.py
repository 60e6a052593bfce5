"""Velocity bases: q̇ = B q̇_reduced, a constraint on the platform that the solver works in
(and that integrates the state along it), e.g. the track of SPEC section 7.
"""

from .track import TrackConstraint

__all__ = ["TrackConstraint"]
