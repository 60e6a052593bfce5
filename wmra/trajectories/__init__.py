"""Trajectories and tracks for the end-effector and the platform."""

from .track import GraphTrack, SineTrack, Track

__all__ = ["GraphTrack", "SineTrack", "Track"]
