"""A platform track as flat arrays, for the fast path's compiled run loop on a track.

:func:`wmra.solver._track_eval.track_eval` evaluates the pose, curvature and curvature rate
of a compiled track at an arc length, as the track's own ``pose``, ``curvature`` and
``curvature_rate`` do. Covered: :class:`~wmra.trajectories.SineTrack` (its arc-length
table and Newton inversion) and :class:`~wmra.trajectories.SegmentTrack` (lines and arcs).
``tests/test_fast.py`` checks them against the Python tracks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..trajectories.segment_track import SegmentTrack
from ..trajectories.track import _GL_W, _GL_X, SineTrack, Track
from . import _track_eval as K  # noqa: N812 - the kernels' namespace

__all__ = ["COMPILED_TRACKS", "CompiledTrack", "compile_track"]

#: Track types :func:`compile_track` covers.
COMPILED_TRACKS = ("SineTrack", "SegmentTrack")


@dataclass(frozen=True)
class CompiledTrack:
    """The arrays :func:`wmra.solver._track_eval.track_eval` reads.

    Attributes:
        tk: Integers: kind (``TRACK_SINE`` or ``TRACK_SEGMENTS``), then the number of
            knots or pieces.
        tf: Floats: the length [m] first. A sine track then has x_start, x_end, d, a and
            ω [m, 1/m], the Gauss-Legendre nodes and weights (8 each), its knots in x
            and their arc lengths [m]. A segment track has per piece s0, x0, y0, heading0,
            length, radius (0 for a line), sign, centre x and y [m, rad].
    """

    tk: np.ndarray
    tf: np.ndarray

    def eval(self, s: float) -> tuple[float, float, float, float, float]:
        """(x, y, heading, κ, dκ/ds) at arc length s [m, m, rad, 1/m, 1/m²]."""
        return K.track_eval(self.tk, self.tf, float(s))

    def mean_curvature(self, s: float, travel: float) -> float:
        """κ̄ over [s, s + travel] [1/m] (``TrackConstraint.mean_curvature``)."""
        _, _, heading, kappa, _ = self.eval(s)
        return K.mean_curvature(self.tk, self.tf, float(s), float(travel), heading, kappa)


def compile_track(track: Track) -> CompiledTrack | None:
    """``track`` as arrays, or None if its type is not covered (``COMPILED_TRACKS``)."""
    if type(track) is SineTrack:
        knots, s_knots = track._knots, track._s_knots
        head = [track.length, track.x_start, track.x_end, track.d, track.a, track.w]
        tf = np.concatenate([head, _GL_X, _GL_W, knots, s_knots])
        return CompiledTrack(np.array([K.TRACK_SINE, knots.size], dtype=np.int64), tf)
    if type(track) is SegmentTrack:
        pieces = np.array(track._planar, dtype=float).reshape(-1, K.SEGMENT_FLOATS)
        tf = np.concatenate([[track.length], pieces.reshape(-1)])
        return CompiledTrack(np.array([K.TRACK_SEGMENTS, len(pieces)], dtype=np.int64), tf)
    return None
