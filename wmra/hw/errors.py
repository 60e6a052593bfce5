"""Errors of the hardware layer (all are :class:`wmra.errors.WmraError`)."""

from __future__ import annotations

from ..errors import WmraError

__all__ = ["GalilCommandError", "HardwareError", "LinkBrokenError", "TrackingError"]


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


class TrackingError(HardwareError):
    """The tool fell further from where it should be than the run allows (the hardware
    loop's ``max_tool_error``: from its waypoint, or from a reference such as the
    simulation's tool): the loop stopped the axes and ended the run, like a drive's
    following-error limit but on the task.

    Args:
        target: What the distance was measured to, for the message ("its waypoint").

    Attributes:
        error: The tool's distance from where it should be [m].
        limit: The limit it passed [m].
        t: When [s of the scenario's clock].
        why: Why the solver's levels were not met up to then (one line per level, from
            :func:`wmra.scenarios.why_not_met`; empty if every level was met, e.g. a
            drive that did not follow its command).
    """

    def __init__(
        self, error: float, limit: float, t: float, why: list[str], target: str = "its waypoint"
    ) -> None:
        self.error, self.limit, self.t, self.why = float(error), float(limit), float(t), why
        cause = "; ".join(why) if why else "every level met: the robot did not follow"
        super().__init__(
            f"tracking lost at t = {t:.4g} s: the tool {1e3 * error:.1f} mm from {target} "
            f"(limit {1e3 * limit:.1f} mm), the axes stopped; {cause}"
        )
