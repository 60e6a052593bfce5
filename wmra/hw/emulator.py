"""A Galil controller emulator: a TCP server with simulated axes, for tests and demos.

Axes ramp their speed toward the commanded jog speed at AC (speeding up) or DC (slowing
down, and after ``ST``), follow that profile through a first-order lag, and report
integer encoder counts. Unknown or malformed commands answer '?' and set a TC code,
out-of-range values TC 6. Like the real hazard, a jogging axis keeps jogging when its
client disappears. Fault hooks: drop the connections after N commands, delay or freeze
the replies, garble them, split them into single bytes, inject unsolicited high-bit
bytes, force an error on a command. Every command received is logged.

Time comes from a :class:`~wmra.hw.clock.Clock`. On the wall clock (the default) the
emulator serves TCP like a controller. On a :class:`~wmra.hw.clock.VirtualClock`, with
clients connected in-process (:meth:`GalilEmulator.connect`,
:meth:`wmra.hw.GalilClient.in_process`), it runs in lock-step with the loop: the axes
move only as far as the clock has advanced, a delayed reply lets its delay pass on that
clock, and a withheld one lets the client's timeout pass; so tracking and fault results
do not depend on the machine's speed or load.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from ..errors import InvalidValueError
from .clock import Clock, WallClock
from .galil import AXES, LIMITS

__all__ = ["AxisState", "GalilEmulator", "LockstepLink"]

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
        clock: The emulator's time (default the wall clock; a
            :class:`~wmra.hw.clock.VirtualClock` for lock-step runs).
    """

    def __init__(
        self,
        axes: int = 8,
        host: str = "127.0.0.1",
        port: int = 0,
        lag: float = 0.01,
        clock: Clock | None = None,
    ):
        if isinstance(axes, bool) or not isinstance(axes, int) or not 1 <= axes <= 8:
            raise InvalidValueError(f"axes must be an integer in 1-8, got {axes!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise InvalidValueError(f"port must be an integer in 0-65535 (0: any), got {port!r}")
        if not 0.0 <= lag < math.inf:
            raise InvalidValueError(f"lag must be a finite number >= 0 s, got {lag}")
        self.names = AXES[:axes]
        self.axes = {a: AxisState() for a in self.names}
        self.lag = float(lag)
        self.clock: Clock = WallClock() if clock is None else clock
        self.faults = Faults()
        self.log: list[str] = []
        self.tc = 0
        self._lock = threading.RLock()
        self._t = self.clock.now()
        self._server = socket.create_server((host, port))
        self._server.settimeout(0.1)
        self.host, self.port = self._server.getsockname()[:2]
        self._clients: list[socket.socket] = []
        self._links: list[LockstepLink] = []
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
            for link in self._links:
                link.closed = True
            self._links.clear()

    def connect(self) -> LockstepLink:
        """A new in-process connection (what a TCP client would get, without a socket)."""
        link = LockstepLink(self)
        with self._lock:
            self._links.append(link)
        return link

    # -- simulation ---------------------------------------------------------------------
    def advance(self) -> None:
        """Integrate every axis up to now (1 ms sub-steps)."""
        with self._lock:
            now = self.clock.now()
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

    def _shape(self, reply: bytes) -> bytes | None:
        """The reply as the faults make it: None when withheld (frozen)."""
        f = self.faults
        if f.frozen:
            return None
        if f.garble > 0:
            f.garble -= 1
            reply = b"\x01\x02#@!\x03"
        if f.unsolicited:
            reply = bytes([0x80 | ord(c) for c in "MG 1\r\n"]) + reply
        return reply

    def _send(self, conn: socket.socket, reply: bytes) -> None:
        f = self.faults
        if f.frozen:
            return
        if f.delay:
            time.sleep(f.delay)
        shaped = self._shape(reply)
        if shaped is None:
            return
        reply = shaped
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


class LockstepLink:
    """An in-process connection to an emulator (a :class:`~wmra.hw.link.Link`).

    ``send`` hands each complete line to the emulator at once; its reply becomes
    readable ``faults.delay`` [s] later on the emulator's clock, or never if the
    emulator is frozen. ``recv`` lets the clock run until the reply is readable, or for
    the whole timeout if it will not be — on a virtual clock that is lock-step time.
    With ``faults.split`` each ``recv`` returns one byte.
    """

    def __init__(self, emulator: GalilEmulator) -> None:
        self.emulator = emulator
        self.closed = False
        self._inbox = b""
        self._replies: deque[tuple[float, bytes]] = deque()  # (readable at [s], bytes)

    def send(self, data: bytes) -> None:
        if self.closed:
            raise BrokenPipeError("connection closed by the controller")
        emu = self.emulator
        self._inbox += data
        while b"\r" in self._inbox:
            line, self._inbox = self._inbox.split(b"\r", 1)
            reply = emu._line(line.decode("ascii", "replace").strip("\n"))
            if reply is None or self.closed:
                return  # dropped with every other connection
            shaped = emu._shape(reply)
            if shaped is not None:
                self._replies.append((emu.clock.now() + emu.faults.delay, shaped))

    def recv(self, timeout: float) -> bytes:
        clock = self.emulator.clock
        if not self._replies:
            if self.closed:
                return b""
            clock.sleep(max(timeout, 0.0))
            raise TimeoutError("no reply")
        at, data = self._replies[0]
        wait = at - clock.now()
        if wait > timeout:
            clock.sleep(max(timeout, 0.0))
            raise TimeoutError("no reply yet")
        clock.sleep(max(wait, 0.0))
        if self.emulator.faults.split and len(data) > 1:
            self._replies[0] = (at, data[1:])
            return data[:1]
        self._replies.popleft()
        return data

    def close(self) -> None:
        self.closed = True
        with self.emulator._lock:
            if self in self.emulator._links:
                self.emulator._links.remove(self)


class _RejectError(Exception):
    def __init__(self, code: int) -> None:
        self.code = code
