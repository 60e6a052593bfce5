"""The bring-up check of a controller (``wmra hw check``): everything short of motion.

For each controller: connect, identify it (``^R^V``, the firmware revision; ``WH``, the
handle; ``MG _TM``, the sample time), download the heartbeat program and verify it runs
(as ``wmra hw run`` does before its first motion command), read the positions (``TP``)
and speeds (``TV``) of its axes, and halt the program again (``HX``). No ``SH``, ``JG``,
``BG`` or ``MO`` is sent, nothing moves. Note that the download replaces the program in
the controller's memory, as a run does.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .errors import GalilCommandError, LinkBrokenError
from .galil import GalilClient
from .heartbeat import HEARTBEAT_TIMEOUT, Heartbeat, HeartbeatError, timeout_samples

__all__ = ["ControllerCheck", "check_controller"]


@dataclass(frozen=True)
class ControllerCheck:
    """What :func:`check_controller` found on one controller.

    Attributes:
        name: What the controller is ("arm", "wheels").
        address: ``host:port``.
        firmware: The ``^R^V`` reply (the model and firmware revision).
        handle: The ``WH`` reply (the Ethernet handle of this connection).
        sample_time: ``TM`` [µs nominal].
        heartbeat_thread: The thread the heartbeat program ran in.
        heartbeat_timeout: Its timeout [s], and in ``TIME`` samples.
        heartbeat_samples: The timeout in servo samples.
        heartbeat_line: The line it was executing when checked (``_XQn``, >= 0).
        positions: Encoder positions by axis [counts].
        speeds: Speeds by axis [counts/s].
    """

    name: str
    address: str
    firmware: str
    handle: str
    sample_time: float
    heartbeat_thread: int
    heartbeat_timeout: float
    heartbeat_samples: int
    heartbeat_line: float
    positions: dict[str, int]
    speeds: dict[str, int]

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready dict."""
        return asdict(self)


def _fail(name: str, client: GalilClient, what: str, exc: Exception) -> HeartbeatError:
    return HeartbeatError(f"the {name} controller at {client.address} {what}: {exc}")


def check_controller(
    client: GalilClient, name: str, axes: str, heartbeat_timeout: float = HEARTBEAT_TIMEOUT
) -> ControllerCheck:
    """Identify a controller, verify the heartbeat program, read its axes; move nothing.

    Args:
        client: A connected client.
        name: What the controller is, for messages.
        axes: The axes to read (e.g. ``ABCDEFG``).
        heartbeat_timeout: The heartbeat timeout to install the program with [s].

    Raises:
        HeartbeatError: The controller does not answer like a Galil, or refuses the
            program (the message names the step and the TC code).
    """
    try:
        (firmware,) = client.command("\x12\x16")  # ^R^V
        (handle,) = client.command("WH")
    except (GalilCommandError, LinkBrokenError) as exc:
        raise _fail(name, client, "does not answer like a Galil controller", exc) from exc
    heartbeat = Heartbeat(client, name, heartbeat_timeout)
    heartbeat.install()
    try:
        line = heartbeat.verify()
        positions = client.tell_position(axes)
        speeds = client.tell_velocity(axes)
    except (GalilCommandError, LinkBrokenError) as exc:
        raise _fail(name, client, "failed a read", exc) from exc
    finally:
        if client.broken is None:
            heartbeat.halt()
    sample_time = heartbeat.sample_time if heartbeat.sample_time is not None else 1000.0
    return ControllerCheck(
        name=name,
        address=client.address,
        firmware=firmware,
        handle=handle,
        sample_time=sample_time,
        heartbeat_thread=heartbeat.thread,
        heartbeat_timeout=heartbeat.timeout,
        heartbeat_samples=timeout_samples(heartbeat.timeout, sample_time),
        heartbeat_line=line,
        positions=positions,
        speeds=speeds,
    )
