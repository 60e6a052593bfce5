"""A Galil controller emulator: a TCP server with simulated axes, for tests and demos.

Axes ramp their speed toward the commanded jog speed at AC (speeding up) or DC (slowing
down, and after ``ST``), follow that profile through a first-order lag, and report
integer encoder counts. Unknown or malformed commands answer '?' and set a TC code,
out-of-range values TC 6. Like the real hazard, a jogging axis keeps jogging when its
client disappears. Fault hooks: drop the connections after N commands, delay or freeze
the replies, garble them, split them into single bytes, inject unsolicited high-bit
bytes, force an error on a command. Every command received is logged.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from dataclasses import dataclass, field

from .galil import AXES, LIMITS

__all__ = ["AxisState", "GalilEmulator"]

logger = logging.getLogger(__name__)

TC_TEXT = {
    0: "No error",
    1: "Unrecognized command",
    6: "Number out of range",
    7: "Command not valid while running",
    20: "Begin not valid with motor off",
}


@dataclass
class AxisState:
    """One simulated axis [counts, counts/s, counts/s²]."""

    position: float = 0.0
    profile: float = 0.0  # speed of the trapezoidal profile
    velocity: float = 0.0  # actual speed (profile through the lag)
    jog: int = 0
    speed: int = 25_000
    ac: int = 256_000
    dc: int = 256_000
    moving: bool = False
    servo: bool = True


@dataclass
class Faults:
    """Fault injection (set the attributes on a running emulator)."""

    drop_after: int | None = None  # once, close every connection after this many commands
    delay: float = 0.0  # seconds before each reply
    frozen: bool = False  # read commands, never answer
    garble: int = 0  # replace this many next replies by control-character junk
    split: bool = False  # send replies one byte per TCP segment
    unsolicited: bool = False  # high-bit bytes before every reply
    force_error: dict[str, int] = field(default_factory=dict)  # command → TC code


class GalilEmulator:
    """A running emulator (``with GalilEmulator() as emu: ... emu.port``).

    Args:
        axes: Number of axes (1-8).
        host: Address to listen on.
        port: TCP port (0: any free port).
        lag: Time constant of the axes' first-order lag [s].
    """

    def __init__(self, axes: int = 8, host: str = "127.0.0.1", port: int = 0, lag: float = 0.01):
        if not 1 <= axes <= 8:
            raise ValueError(f"axes must be 1-8, got {axes}")
        self.names = AXES[:axes]
        self.axes = {a: AxisState() for a in self.names}
        self.lag = float(lag)
        self.faults = Faults()
        self.log: list[str] = []
        self.tc = 0
        self._lock = threading.RLock()
        self._t = time.monotonic()
        self._server = socket.create_server((host, port))
        self._server.settimeout(0.1)
        self.host, self.port = self._server.getsockname()[:2]
        self._clients: list[socket.socket] = []
        self._running = False
        self._threads: list[threading.Thread] = []

    # -- life cycle ---------------------------------------------------------------------
    def start(self) -> GalilEmulator:
        """Start serving in background threads."""
        self._running = True
        t = threading.Thread(target=self._accept, name="galil-emulator", daemon=True)
        t.start()
        self._threads.append(t)
        return self

    def close(self) -> None:
        """Stop serving and close every socket."""
        self._running = False
        self.drop_connections()
        self._server.close()
        for t in self._threads:
            t.join(timeout=1.0)

    def __enter__(self) -> GalilEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def drop_connections(self) -> None:
        """Close every client connection (the axes keep doing what they do)."""
        with self._lock:
            for c in self._clients:
                try:
                    c.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                c.close()
            self._clients.clear()

    # -- simulation ---------------------------------------------------------------------
    def advance(self) -> None:
        """Integrate every axis up to now."""
        with self._lock:
            now = time.monotonic()
            dt_total, self._t = now - self._t, now
            steps = max(1, math.ceil(dt_total / 0.001))
            dt = dt_total / steps
            k = 1.0 - math.exp(-dt / self.lag) if self.lag > 0 else 1.0
            for ax in self.axes.values():
                for _ in range(steps):
                    target = ax.jog if ax.moving else 0.0
                    if ax.profile != target:
                        up = abs(target) > abs(ax.profile) and target * ax.profile >= 0
                        rate = (ax.ac if up else ax.dc) * dt
                        diff = target - ax.profile
                        ax.profile += math.copysign(min(abs(diff), rate), diff)
                    ax.velocity += (ax.profile - ax.velocity) * k
                    ax.position += ax.velocity * dt
                    if not ax.moving and ax.profile == 0.0 and abs(ax.velocity) < 1e-3:
                        ax.velocity = 0.0

    def positions(self) -> dict[str, int]:
        """Integer encoder counts of every axis, now."""
        self.advance()
        return {a: round(ax.position) for a, ax in self.axes.items()}

    def speeds(self) -> dict[str, float]:
        """Actual speeds [counts/s], now."""
        self.advance()
        return {a: ax.velocity for a, ax in self.axes.items()}

    # -- server -------------------------------------------------------------------------
    def _accept(self) -> None:
        while self._running:
            try:
                conn, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with self._lock:
                self._clients.append(conn)
            t = threading.Thread(target=self._serve, args=(conn,), daemon=True)
            t.start()
            self._threads.append(t)

    def _serve(self, conn: socket.socket) -> None:
        buf = b""
        try:
            while self._running:
                try:
                    chunk = conn.recv(1024)
                except OSError:
                    return
                if not chunk:
                    return
                buf += chunk
                while b"\r" in buf:
                    line, buf = buf.split(b"\r", 1)
                    text = line.decode("ascii", "replace").strip("\n")
                    reply = self._line(text)
                    if reply is None:
                        return  # dropped
                    self._send(conn, reply)
        finally:
            with self._lock:
                if conn in self._clients:
                    self._clients.remove(conn)
            conn.close()

    def _send(self, conn: socket.socket, reply: bytes) -> None:
        f = self.faults
        if f.frozen:
            return
        if f.delay:
            time.sleep(f.delay)
        if f.garble > 0:
            f.garble -= 1
            reply = b"\x01\x02#@!\x03"
        if f.unsolicited:
            reply = bytes([0x80 | ord(c) for c in "MG 1\r\n"]) + reply
        try:
            if f.split:
                for b in reply:
                    conn.sendall(bytes([b]))
                    time.sleep(0.0005)
            else:
                conn.sendall(reply)
        except OSError:
            pass

    def _line(self, text: str) -> bytes | None:
        out = b""
        for part in text.split(";"):
            with self._lock:
                self.log.append(part)
                count = len(self.log)
            if self.faults.drop_after is not None and count > self.faults.drop_after:
                self.faults.drop_after = None  # one link failure; a new connection works
                self.drop_connections()
                return None
            out += self._part(part.strip())
        return out

    def _part(self, part: str) -> bytes:
        name = part[:2]
        if name in self.faults.force_error:
            return self._error(self.faults.force_error[name])
        try:
            data = self._execute(name, part[2:].strip())
        except _RejectError as r:
            return self._error(r.code)
        return b":" if data is None else (" " + data + "\r\n:").encode("ascii")

    def _error(self, code: int) -> bytes:
        self.tc = code
        return b"?"

    def _axes_arg(self, arg: str) -> str:
        arg = arg.replace(" ", "")
        if not arg:
            return self.names
        if any(a not in self.names for a in arg) or len(set(arg)) != len(arg):
            raise _RejectError(1)
        return arg

    def _values(self, name: str, arg: str) -> dict[str, int]:
        lo, hi = LIMITS[name]
        out = {}
        if "=" in arg:  # JGA=1000 form
            axis, value = arg.split("=", 1)
            pairs = [(axis.strip(), value)]
        else:
            pairs = list(zip(self.names, arg.split(","), strict=False))
        for axis, value in pairs:
            value = value.strip()
            if not value:
                continue
            if axis not in self.names:
                raise _RejectError(1)
            try:
                v = float(value)
            except ValueError:
                raise _RejectError(1) from None
            if not lo <= v <= hi:
                raise _RejectError(6)
            out[axis] = round(v)
        return out

    def _execute(self, name: str, arg: str) -> str | None:
        self.advance()
        with self._lock:
            if name in ("JG", "SP", "AC", "DC", "DP"):
                attr = {"JG": "jog", "SP": "speed", "AC": "ac", "DC": "dc", "DP": "position"}[name]
                for axis, v in self._values(name, arg).items():
                    setattr(self.axes[axis], attr, float(v) if name == "DP" else v)
                return None
            if name == "BG":
                axes = self._axes_arg(arg)
                if any(not self.axes[a].servo for a in axes):
                    raise _RejectError(20)
                for a in axes:
                    self.axes[a].moving = True
                return None
            if name == "ST":
                for a in self._axes_arg(arg):
                    self.axes[a].moving = False
                return None
            if name == "AB" and not arg:
                for ax in self.axes.values():
                    ax.moving, ax.profile, ax.velocity = False, 0.0, 0.0
                return None
            if name in ("SH", "MO"):
                for a in self._axes_arg(arg):
                    ax = self.axes[a]
                    ax.servo = name == "SH"
                    if name == "MO":
                        ax.moving, ax.profile, ax.velocity = False, 0.0, 0.0
                return None
            if name == "TP":
                axes = self._axes_arg(arg)
                return ", ".join(f"{round(self.axes[a].position):d}" for a in axes)
            if name == "TC" and arg == "1":
                return f"{self.tc} {TC_TEXT.get(self.tc, 'Error')}"
            if name == "WH" and not arg:
                return "IHA"
        raise _RejectError(1)


class _RejectError(Exception):
    def __init__(self, code: int) -> None:
        self.code = code
