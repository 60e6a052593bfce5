"""Errors of the hardware layer (all are :class:`wmra.errors.WmraError`)."""

from __future__ import annotations

from ..errors import WmraError

__all__ = ["GalilCommandError", "HardwareError", "LinkBrokenError"]


class HardwareError(WmraError):
    """A hardware controller or its link failed."""


class LinkBrokenError(HardwareError):
    """The link to a controller is broken (timeout, lost connection or garbled reply).

    It stays broken until it is reopened explicitly; motion never resumes by itself.
    """


class GalilCommandError(HardwareError):
    """The controller rejected a command ('?'); carries its TC1 code and text.

    Attributes:
        command: The rejected command.
        code: TC error code (None if TC1 could not be read).
        text: TC error text.
    """

    def __init__(self, command: str, code: int | None, text: str) -> None:
        self.command, self.code, self.text = command, code, text
        where = f"TC {code}: {text}" if code is not None else text
        super().__init__(f"controller rejected {command!r} ({where})")
