"""The byte link under :class:`wmra.hw.GalilClient`: a TCP socket, or an emulator in-process.

A link moves bytes and nothing else; framing, terminators, TC1 and the broken state
belong to the client. Two kinds:

- :class:`SocketLink`, TCP to a controller (or to an emulator serving TCP);
- :class:`wmra.hw.emulator.LockstepLink`, straight into a :class:`~wmra.hw.GalilEmulator`
  on a :class:`~wmra.hw.clock.VirtualClock`, for deterministic runs.
"""

from __future__ import annotations

import socket
from typing import Protocol

__all__ = ["Link", "SocketLink"]


class Link(Protocol):
    """One connection to one controller."""

    def send(self, data: bytes) -> None:
        """Send every byte (raises OSError if the link is down)."""

    def recv(self, timeout: float) -> bytes:
        """Bytes that arrived within ``timeout`` [s]; ``b""`` when the peer closed.

        Raises:
            TimeoutError: Nothing arrived in time.
            OSError: The link failed.
        """

    def close(self) -> None:
        """Close the connection (motion on the controller is not touched)."""


class SocketLink:
    """A TCP connection.

    Args:
        host: Controller address.
        port: TCP port.
        timeout: Connection timeout [s].
    """

    def __init__(self, host: str, port: int, timeout: float) -> None:
        self._sock = socket.create_connection((host, port), timeout=timeout)

    def send(self, data: bytes) -> None:
        self._sock.sendall(data)

    def recv(self, timeout: float) -> bytes:
        if timeout <= 0.0:
            raise TimeoutError("no time left")
        self._sock.settimeout(timeout)
        return self._sock.recv(4096)

    def close(self) -> None:
        self._sock.close()
