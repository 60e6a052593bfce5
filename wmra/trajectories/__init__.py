"""Trajectories and tracks for the end-effector and the platform."""

from .dual import PLATFORM_TIMING, DualTrajectory, sample_dual, spherical_targets
from .orientation import OrientationProfile
from .path import Path, SinePath
from .segment_track import SegmentTrack
from .segments import Arc, Line, SegmentPath
from .timing import ramp_parameters
from .track import GraphTrack, SineTrack, Track

__all__ = [
    "PLATFORM_TIMING",
    "Arc",
    "DualTrajectory",
    "GraphTrack",
    "Line",
    "OrientationProfile",
    "Path",
    "SegmentPath",
    "SegmentTrack",
    "SinePath",
    "SineTrack",
    "Track",
    "ramp_parameters",
    "sample_dual",
    "spherical_targets",
]
