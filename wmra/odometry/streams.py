"""Random streams of the simulated data sets, one per source of randomness.

A data set's randomness comes from two independent sources: the wheels' slip (one draw
per control step) and each depth frame's sensor noise (one draw per pixel). Each has its
own stream derived from the seed with :class:`numpy.random.SeedSequence`, so

- the encoder counts and the true path depend only on the seed (not on what the camera
  saw, how many of its rays hit, or whether a frame was rendered at all);
- frame k's noise depends only on (seed, camera, k): a frame can be skipped, or
  rendered at a pixel stride, without changing any other frame.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["drive_rng", "frame_rng"]

_DRIVE = 1
_FRAME = 2


def _word(name: str) -> int:
    return zlib.crc32(name.encode())


def drive_rng(seed: int) -> np.random.Generator:
    """The wheel-slip stream of a data set."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), _DRIVE]))


def frame_rng(seed: int, k: int, camera: str = "odometry") -> np.random.Generator:
    """The noise stream of frame k of the named camera."""
    words = [int(seed), _FRAME, _word(camera), int(k)]
    return np.random.default_rng(np.random.SeedSequence(words))
