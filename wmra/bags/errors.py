"""The errors of reading and writing bags (all :class:`~wmra.errors.WmraError`)."""

from __future__ import annotations

from ..errors import WmraError

__all__ = ["BagError", "BagTopicError", "DepthEncodingError"]


class BagError(WmraError):
    """A bag cannot be written, opened or read (missing, truncated, not a bag)."""


class BagTopicError(BagError):
    """A topic the command needs is not in the bag, or carries another message type."""


class DepthEncodingError(BagError):
    """A depth image whose encoding is not a depth encoding (16UC1 [mm] or 32FC1 [m])."""
