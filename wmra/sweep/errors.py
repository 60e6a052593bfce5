"""The sweep's own error."""

from __future__ import annotations

from ..errors import WmraError

__all__ = ["SweepError"]


class SweepError(WmraError):
    """A sweep cannot run: the ``sweep`` extra is missing, the scheduler cannot be reached,
    the results file holds another sweep, or no start meets the sampling's conditions.
    """
