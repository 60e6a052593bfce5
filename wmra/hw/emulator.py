r"""A Galil controller emulator: a TCP server with simulated axes, for tests and demos.

Axes ramp their speed toward the commanded jog speed at AC (speeding up) or DC (slowing
down, and after ``ST``), follow that profile through a first-order lag, and report
integer encoder counts. Unknown or malformed commands answer '?' and set a TC code,
out-of-range values TC 6. Like the real hazard, a jogging axis keeps jogging when its
client disappears. Fault hooks: drop the connections after N commands, delay or freeze
the replies, cut the link both ways (partition), garble the replies, split them into
single bytes, inject unsolicited high-bit bytes, force an error on a command. Every
command received is logged, with the time it arrived.

Programs: ``DL`` (program lines after it, up to a ``\`` or Ctrl-Z; the controller stays
silent until then and answers both with ``::``), ``XQ #LABEL,n`` starts thread n (0-7),
``HX n`` halts it, ``_XQn`` is the line thread n executes (-1 when halted), variables
are assigned and read (``hbeat=3``, ``MG hbeat``), ``TIME`` counts servo samples. The
program's statements are those of :mod:`wmra.hw.dmc`; a download with anything else is
refused with the controller's error code. ``ST`` with no axes stops every axis and halts
every thread, as on the controller. Threads run in the emulator's time, event by event:
each statement happens at the instant it would on the controller (a ``WT`` resumes its
thread exactly when it ends), and the axes are integrated up to that instant first. So a
program's stop takes effect when it is due even if the machine running the emulator is
late to look, and a watchdog program stops the axes of a host that has gone silent.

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
from .clock import Clock, Timer, WallClock
from .dmc import (
    Assign,
    Command,
    DmcError,
    Else,
    End,
    If,
    Jump,
    Program,
    Wait,
    parse_expression,
    parse_program,
)
from .galil import AXES, LIMITS

__all__ = ["THREADS", "AxisState", "Faults", "GalilEmulator", "LockstepLink"]

logger = logging.getLogger(__name__)

#: Program threads of a DMC-40x0 / DMC-41x3 (0-7)
THREADS = 8
#: Default sample time (``TM``) [µs nominal]; one sample lasts TM / 1.024 µs
DEFAULT_TM = 1000
#: Statements a thread executes before it yields to the next sample
_SLICE = 64
#: The axes' integration step [s]
_STEP = 0.001
#: The axis commands a program may contain (executed without output)
PROGRAM_COMMANDS = ("ST", "JG", "SP", "AC", "DC", "DP", "BG", "AB", "SH", "MO")
#: Commands that exist only in programs: from a host they are rejected with TC 2
_PROGRAM_ONLY = ("IF", "EL", "EN", "JP", "WT", "#")

TC_TEXT = {
    0: "No error",
    1: "Unrecognized command",
    2: "Command only valid from program",
    6: "Number out of range",
    7: "Command not valid while running",
    10: "Empty program line or undefined label",
    17: "ED, BN and DL not valid while program running",
    19: "Application strand already executing",
    20: "Begin not valid with motor off",
    59: "Mismatched parentheses",
    60: "Download error - line too long or too many lines",
    61: "Duplicate or bad label",
    63: "IF statement without ENDIF",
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
    frozen: bool = False  # read and execute commands, never answer
    partitioned: bool = False  # the link is cut: nothing arrives, nothing is answered
    garble: int = 0  # replace this many next replies by control-character junk
    split: bool = False  # send replies one byte per TCP segment
    unsolicited: bool = False  # high-bit bytes before every reply
    force_error: dict[str, int] = field(default_factory=dict)  # command → TC code
    stalled: set[str] = field(default_factory=set)  # axes whose drive holds them still


@dataclass
class _Thread:
    """A running program thread: where it is and when it goes on [s of the clock]."""

    number: int
    line: int
    statement: int
    wake: float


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
        self.log_times: list[float] = []  # when each entry of ``log`` arrived [s of the clock]
        self.downloads: list[str] = []  # the text of every download received
        self.tc = 0
        self.tm = DEFAULT_TM
        self.variables: dict[str, float] = {}
        self.program: Program | None = None
        self.threads: dict[int, _Thread] = {}
        self._lock = threading.RLock()
        self._t = self._boot = self.clock.now()
        self._steps = 0  # integration steps done since _boot
        self._server = socket.create_server((host, port))
        self._server.settimeout(0.1)
        self.host, self.port = self._server.getsockname()[:2]
        self._clients: list[socket.socket] = []
        self._links: list[LockstepLink] = []
        self._running = False
        self._threads: list[threading.Thread] = []
        self._ticker: Timer | None = None

    # -- life cycle ---------------------------------------------------------------------
    def start(self) -> GalilEmulator:
        """Start serving in background threads (and keep the program threads going)."""
        self._running = True
        t = threading.Thread(target=self._accept, name="galil-emulator", daemon=True)
        t.start()
        self._threads.append(t)
        # the programs' statements happen at their own instants whenever the emulator is
        # asked; the ticker only makes them happen when nobody asks
        self._ticker = self.clock.every(0.01, self.advance, "galil-emulator-clock")
        return self

    def close(self) -> None:
        """Stop serving and close every socket."""
        self._running = False
        if self._ticker is not None:
            self._ticker.cancel()
            self._ticker = None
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
    @property
    def sample_time(self) -> float:
        """One servo sample [s]: TM / 1.024 µs (a TM of 1000 gives 976.5625 µs)."""
        return self.tm / 1.024e6

    def time(self) -> int:
        """The ``TIME`` operand: servo samples since the emulator started."""
        return math.floor((self._t - self._boot) / self.sample_time + 1e-9)

    def advance(self) -> None:
        """Bring the axes and the program threads up to now, in the order things happen."""
        with self._lock:
            now = self.clock.now()
            while self.threads:
                thread = min(self.threads.values(), key=lambda th: (th.wake, th.number))
                if thread.wake > now:
                    break
                self._integrate(thread.wake)
                self._run(thread)
            self._integrate(now)

    def _integrate(self, until: float) -> None:
        """Integrate every axis up to ``until`` [s], in whole steps of a fixed 1 ms grid.

        The grid starts when the emulator does, so a run gives the same counts however
        its time is cut up (commands, program statements, reads); like a controller's
        servo samples, a command takes effect at the next step and a reading reports the
        last one.
        """
        self._t = max(self._t, until)
        target = math.floor((until - self._boot) / _STEP + 1e-6)
        steps = target - self._steps
        if steps <= 0:
            return
        self._steps = target
        dt = _STEP
        k = 1.0 - math.exp(-dt / self.lag) if self.lag > 0 else 1.0
        for name, ax in self.axes.items():
            if name in self.faults.stalled:  # a jammed joint or a dead drive: it stays put
                ax.velocity = 0.0
                continue
            for _ in range(steps):
                target_speed = ax.jog if ax.moving else 0.0
                if ax.profile != target_speed:
                    up = abs(target_speed) > abs(ax.profile) and target_speed * ax.profile >= 0
                    rate = (ax.ac if up else ax.dc) * dt
                    diff = target_speed - ax.profile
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

    # -- programs -----------------------------------------------------------------------
    def value(self, name: str) -> float:
        """A variable or an operand, as an expression reads it (a :class:`~.dmc.Scope`)."""
        if name in self.variables:
            return self.variables[name]
        if name == "TIME":
            return float(self.time())
        if name == "_TM":
            return float(self.tm)
        if name == "_TC":
            return float(self.tc)
        if name.startswith("_XQ") and (name[3:].isdigit() or not name[3:]):
            thread = self.threads.get(int(name[3:] or 0))
            return -1.0 if thread is None else float(thread.line)
        if name[:3] in ("_TP", "_TV") and len(name) == 4 and name[3] in self.names:
            ax = self.axes[name[3]]
            return float(round(ax.position if name[2] == "P" else ax.velocity))
        raise DmcError(1, f"undefined variable or operand {name!r}")

    def _run(self, thread: _Thread) -> None:
        """Execute thread statements at its wake time until it waits, ends or yields."""
        program = self.program
        at = thread.wake
        for _ in range(_SLICE):
            if program is None or thread.line >= len(program.lines):
                self._halt(thread.number, "ran past the last line")
                return
            line = program.lines[thread.line]
            if thread.statement >= len(line):
                thread.line, thread.statement = thread.line + 1, 0
                continue
            s = line[thread.statement]
            thread.statement += 1
            try:
                if isinstance(s, Assign):
                    self.variables[s.name] = s.value(self)
                elif isinstance(s, Wait):
                    thread.wake = at + max(0.0, s.ms(self)) / 1000.0
                    if thread.wake > at:
                        return
                elif isinstance(s, If):
                    if not s.condition(self):
                        thread.line, thread.statement = s.skip_to
                elif isinstance(s, Else):
                    thread.line, thread.statement = s.skip_to
                elif isinstance(s, Jump):
                    if s.condition is None or s.condition(self):
                        if s.label not in program.labels:
                            raise DmcError(10, f"undefined label {s.label}")
                        thread.line, thread.statement = program.labels[s.label], 0
                elif isinstance(s, End):
                    self._halt(thread.number, None)
                    return
                elif isinstance(s, Command):
                    logger.info(
                        "thread %d, line %d: %s %s", thread.number, thread.line, s.name, s.argument
                    )
                    self._execute(s.name, s.argument)
                    if thread.number not in self.threads:
                        return  # ST halted every thread, this one too
            except (DmcError, _RejectError) as exc:
                self.tc = exc.code
                self._halt(thread.number, f"error TC {exc.code} on line {thread.line}: {exc}")
                return
        thread.wake = at + self.sample_time  # a busy thread goes on at the next sample

    def _halt(self, number: int, why: str | None, level: int = logging.WARNING) -> None:
        if self.threads.pop(number, None) is not None and why is not None:
            logger.log(level, "program thread %d halted: %s", number, why)

    def _begin_download(self) -> bytes | None:
        """``DL``: None when accepted (silence until the terminator), else ``?``."""
        if "DL" in self.faults.force_error:
            return self._error(self.faults.force_error["DL"])
        self.advance()
        with self._lock:
            if self.threads:
                return self._error(17)  # not while a program runs
        return None

    def _download(self, text: str) -> bytes:
        """The program text after ``DL``: stored if the emulator can run it."""
        with self._lock:
            self.downloads.append(text)
            try:
                program = parse_program(text, PROGRAM_COMMANDS)
            except DmcError as exc:
                logger.warning("download refused (TC %d): %s", exc.code, exc)
                self.tc = exc.code
                return b"?::"  # the rejected line, then the terminator's and DL's ':'
            self.program = program
            return b"::"

    def _execute_thread(self, arg: str) -> None:
        """``XQ #LABEL,n``: start thread n (0 by default) at the label (line 0 without)."""
        label, _, number = arg.replace(" ", "").partition(",")
        number = number or "0"
        if not number.isdigit():
            raise _RejectError(1)
        n = int(number)
        if not 0 <= n < THREADS:
            raise _RejectError(6)
        if self.program is None or (label and label not in self.program.labels):
            raise _RejectError(10)
        if n in self.threads:
            raise _RejectError(19)
        line = self.program.labels[label] if label else 0
        self.threads[n] = _Thread(n, line, 0, self._t)

    def _halt_thread(self, arg: str) -> None:
        """``HX n``: halt thread n (0 by default); halting a halted thread is no error."""
        arg = arg.strip() or "0"
        if not arg.isdigit():
            raise _RejectError(1)
        if not 0 <= int(arg) < THREADS:
            raise _RejectError(6)
        self._halt(int(arg), None)

    def _message(self, arg: str) -> str:
        """``MG``: a quoted string, or expressions (4 decimals, space-separated)."""
        arg = arg.strip()
        if len(arg) >= 2 and arg[0] == arg[-1] == '"':
            return arg[1:-1]
        try:
            return " ".join(f"{parse_expression(e)(self):.4f}" for e in arg.split(","))
        except DmcError as exc:
            raise _RejectError(exc.code) from None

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
        session = _Session(self)
        try:
            while self._running:
                try:
                    chunk = conn.recv(1024)
                except OSError:
                    return
                if not chunk:
                    return
                replies = session.feed(chunk)
                if replies is None:
                    return  # dropped
                for reply in replies:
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

    def _record(self, part: str) -> bool:
        """Log a command part; False when the drop fault fires on it."""
        with self._lock:
            self.log.append(part)
            self.log_times.append(self.clock.now())
            count = len(self.log)
        if self.faults.drop_after is not None and count > self.faults.drop_after:
            self.faults.drop_after = None  # one link failure; a new connection works
            self.drop_connections()
            return False
        return True

    def _line(self, text: str) -> bytes | None:
        out = b""
        for part in text.split(";"):
            if not self._record(part):
                return None
            out += self._part(part.strip())
        return out

    def _part(self, part: str) -> bytes:
        name = part[:2]
        if name in self.faults.force_error:
            return self._error(self.faults.force_error[name])
        self.advance()
        try:
            with self._lock:
                data = self._host(part)
        except _RejectError as r:
            return self._error(r.code)
        return b":" if data is None else (" " + data + "\r\n:").encode("ascii")

    def _error(self, code: int) -> bytes:
        self.tc = code
        return b"?"

    def _host(self, part: str) -> str | None:
        """One command part from a host: its data, or None for a bare ':'."""
        if part == "\x12\x16":  # ^R^V: the firmware revision
            return f"GalilEmulator {len(self.names)} axes (wmra, DMC-40x0 subset)"
        compact = part.replace(" ", "")
        if compact[:1].islower() and "=" in compact:  # a variable assignment
            try:
                statement = parse_program(compact, ()).lines[0][0]
            except DmcError as exc:
                raise _RejectError(exc.code) from None
            if not isinstance(statement, Assign):
                raise _RejectError(1)
            try:
                self.variables[statement.name] = statement.value(self)
            except DmcError as exc:
                raise _RejectError(exc.code) from None
            return None
        name, arg = part[:2], part[2:].strip()
        if part.startswith(_PROGRAM_ONLY):
            raise _RejectError(2)
        if name == "NO":
            return None
        if name == "MG":
            return self._message(arg)
        if name == "XQ":
            self._execute_thread(arg)
            return None
        if name == "HX":
            self._halt_thread(arg)
            return None
        if name in ("TP", "TV"):
            axes = self._axes_arg(arg)
            attr = "position" if name == "TP" else "velocity"
            return ", ".join(f"{round(getattr(self.axes[a], attr)):d}" for a in axes)
        if name == "TC" and arg == "1":
            return f"{self.tc} {TC_TEXT.get(self.tc, 'Error')}"
        if name == "WH" and not arg:
            return "IHA"
        return self._execute(name, arg)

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
        """An axis command (from a host or a program thread); the axes are up to date."""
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
                if not arg.strip():  # ST alone also halts every program thread
                    for n in list(self.threads):
                        self._halt(n, "ST", logging.INFO)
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
        raise _RejectError(1)


class _Session:
    """One connection's framing: command lines up to CR, or a download after ``DL``."""

    def __init__(self, emulator: GalilEmulator) -> None:
        self.emulator = emulator
        self.buf = b""
        self.download: bytes | None = None  # the program text so far, while downloading

    def feed(self, data: bytes) -> list[bytes] | None:
        """The replies to the bytes received; None when the connection was dropped."""
        emu = self.emulator
        if emu.faults.partitioned:
            return []  # nothing arrives
        self.buf += data
        out: list[bytes] = []
        while True:
            if self.download is not None:
                ends = [i for i in (self.buf.find(b"\\"), self.buf.find(b"\x1a")) if i >= 0]
                if not ends:
                    self.download += self.buf
                    self.buf = b""
                    return out
                end = min(ends)
                text = (self.download + self.buf[:end]).decode("ascii", "replace")
                self.buf, self.download = self.buf[end + 1 :], None
                out.append(emu._download(text))
                continue
            if b"\r" not in self.buf:
                return out
            raw, self.buf = self.buf.split(b"\r", 1)
            line = raw.decode("ascii", "replace").strip("\n")
            if line.strip() == "DL":
                if not emu._record("DL"):
                    return None
                refused = emu._begin_download()
                if refused is None:
                    self.download = b""  # silent until the terminator
                else:
                    out.append(refused)
                continue
            reply = emu._line(line)
            if reply is None:
                return None
            out.append(reply)


class LockstepLink:
    """An in-process connection to an emulator (a :class:`~wmra.hw.link.Link`).

    ``send`` hands the bytes to the emulator at once; each reply becomes readable
    ``faults.delay`` [s] later on the emulator's clock, or never if the emulator is frozen
    or partitioned. ``recv`` lets the clock run until the reply is readable, or for the
    whole timeout if it will not be — on a virtual clock that is lock-step time. With
    ``faults.split`` each ``recv`` returns one byte.
    """

    def __init__(self, emulator: GalilEmulator) -> None:
        self.emulator = emulator
        self.closed = False
        self._session = _Session(emulator)
        self._replies: deque[tuple[float, bytes]] = deque()  # (readable at [s], bytes)

    def send(self, data: bytes) -> None:
        if self.closed:
            raise BrokenPipeError("connection closed by the controller")
        emu = self.emulator
        replies = self._session.feed(data)
        if replies is None or self.closed:
            return  # dropped with every other connection
        for reply in replies:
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
