r"""A client for Galil motion controllers' Ethernet ASCII protocol (no vendor library).

Protocol (notes/galil.md): TCP port 23; commands end in CR, several per line separated
by ';'; each part is answered by ':' (success, possibly after data and CR LF) or '?'
(rejected), so a line of k parts waits for k terminators, whatever TCP does to the
bytes. After '?' the client asks ``TC1`` for the error code and text. Unsolicited bytes
with the high bit set (``CW1``) are dropped. Lines are limited to ``line_limit``
characters.

Safety: one command in flight (a lock: a second thread waits, and
:meth:`GalilClient.stop_if_idle` does not); every exchange has a timeout; a timeout, a lost
link or a garbled reply marks the client *broken* — every later call raises
:class:`LinkBrokenError` until :meth:`reopen` — and nothing resumes motion by itself.
:meth:`emergency_stop` sends ``ST`` on a fresh connection, for when the link is broken or
busy.

Programs: :meth:`GalilClient.download` sends ``DL``, the program lines and the ``\``
terminator. A controller that accepts ``DL`` stays silent until the terminator and then
answers ``::``; one that refuses it answers ``?`` at once, so the client waits
``dl_probe`` [s] for that answer before it sends the lines (otherwise they would be
executed as commands).

The bytes travel over a :class:`~wmra.hw.link.Link`: TCP to a controller, or in-process
into an emulator (:meth:`GalilClient.in_process`), where timeouts are measured on the
emulator's clock — with a :class:`~wmra.hw.clock.VirtualClock`, in lock-step.
"""

from __future__ import annotations

import logging
import re
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, TextIO

from ..errors import InvalidValueError, choices
from .clock import Clock, WallClock
from .errors import GalilCommandError, LinkBrokenError
from .link import Link, SocketLink

if TYPE_CHECKING:
    from .emulator import GalilEmulator

__all__ = ["AXES", "DL_PROBE", "LIMITS", "GalilClient"]

logger = logging.getLogger(__name__)

AXES = "ABCDEFGH"
#: integer ranges of the typed calls (DMC-40x0 / 21x3 manuals) [counts/s, counts/s²]
LIMITS = {
    "JG": (-22_000_000, 22_000_000),
    "SP": (0, 22_000_000),
    "AC": (1024, 67_107_840),
    "DC": (1024, 67_107_840),
    "DP": (-2_147_483_648, 2_147_483_647),
}
_TC = re.compile(r"^\s*(\d+)\s*(.*)$")
#: How long a refusal of ``DL`` may take to come back [s] (a LAN answers in about 1 ms)
DL_PROBE = 0.05
#: Time allowed for the controller to take a downloaded program [s] (at least)
_DL_TIMEOUT = 2.0


def _check_axes(axes: Iterable[str]) -> str:
    axes = "".join(axes)
    bad = [a for a in axes if a not in AXES]
    if bad or not axes or len(set(axes)) != len(axes):
        raise InvalidValueError(f"axes {axes!r}: each once, from {choices(AXES)}")
    return axes


class GalilClient:
    """One connection to one controller.

    Args:
        host: Controller address.
        port: TCP port (23).
        timeout: Time allowed for each exchange [s].
        line_limit: Longest command line accepted by the controller [characters].
        connect: Open the connection now.
        transcript: File to which every exchange is appended and flushed at once
            (time [s], command, reply), so an interrupted run keeps its record.
        clock: Where timeouts and transcript times are measured (default: the wall clock).
        opener: Opens a new link given the timeout [s] (default: TCP to host:port).

    Attributes:
        timeout: The exchange timeout [s]; may be changed between exchanges (the loop
            derives it from its period).
        dl_probe: How long :meth:`download` waits for a refusal of ``DL`` [s].
    """

    def __init__(
        self,
        host: str,
        port: int = 23,
        *,
        timeout: float = 1.0,
        line_limit: int = 80,
        connect: bool = True,
        transcript: str | None = None,
        clock: Clock | None = None,
        opener: Callable[[float], Link] | None = None,
    ) -> None:
        self.host, self.port = host, int(port)
        self.timeout, self.line_limit = float(timeout), int(line_limit)
        if not self.timeout > 0.0 or self.timeout == float("inf"):
            raise InvalidValueError(f"timeout must be a finite number > 0 s, got {timeout}")
        self.clock: Clock = WallClock() if clock is None else clock
        self._open: Callable[[float], Link] = opener or (
            lambda t: SocketLink(self.host, self.port, t)
        )
        self._link: Link | None = None
        self._buf = b""
        self._lock = threading.Lock()  # one exchange in flight
        self.dl_probe = DL_PROBE
        self.broken: str | None = None
        self.commands_sent = 0
        self._t0 = self.clock.now()
        self.transcript = transcript
        self._fh: TextIO | None = None
        if connect:
            self.reopen()

    @classmethod
    def in_process(
        cls,
        emulator: GalilEmulator,
        *,
        timeout: float = 1.0,
        line_limit: int = 80,
        transcript: str | None = None,
    ) -> GalilClient:
        """A client wired straight into an emulator, on the emulator's clock.

        With a :class:`~wmra.hw.clock.VirtualClock` the exchange takes no time unless
        the emulator delays or withholds its reply; a timeout then lets exactly
        ``timeout`` [s] pass on that clock.
        """
        return cls(
            emulator.host,
            emulator.port,
            timeout=timeout,
            line_limit=line_limit,
            transcript=transcript,
            clock=emulator.clock,
            opener=lambda t: emulator.connect(),
        )

    # -- connection ---------------------------------------------------------------------
    def reopen(self) -> None:
        """(Re)connect; clears the broken state. Motion is not resumed."""
        self.close()
        try:
            self._link = self._open(self.timeout)
        except OSError as exc:
            self.broken = f"cannot connect to {self.host}:{self.port}: {exc}"
            raise LinkBrokenError(self.broken) from exc
        self._buf = b""
        self.broken = None

    def _record(self, line: str, reply: str) -> None:
        if self.transcript is None:
            return
        if self._fh is None:
            self._fh = open(self.transcript, "a", encoding="utf-8")
        self._fh.write(f"{self.clock.now() - self._t0:.6f}\t{line}\t{reply}\n")
        self._fh.flush()  # on disk at once: an interrupted run keeps its record

    def close_transcript(self) -> None:
        """Close the transcript file (reopened if more is recorded)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def close(self) -> None:
        """Close the link (motion on the controller is not touched)."""
        if self._link is not None:
            try:
                self._link.close()
            finally:
                self._link = None

    def __enter__(self) -> GalilClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
        self.close_transcript()

    def _break(self, why: str) -> LinkBrokenError:
        self.broken = why
        logger.error("galil %s:%d broken: %s", self.host, self.port, why)
        self.close()
        return LinkBrokenError(f"link to {self.host}:{self.port} broken: {why}")

    # -- exchanges ----------------------------------------------------------------------
    @property
    def address(self) -> str:
        """``host:port``."""
        return f"{self.host}:{self.port}"

    def _check_usable(self) -> None:
        if self.broken is not None:
            raise LinkBrokenError(
                f"link to {self.host}:{self.port} is broken ({self.broken}); reopen() first"
            )

    def command(self, line: str) -> list[str]:
        """Send one line (';'-separated parts); the data of each part.

        Raises:
            GalilCommandError: A part was rejected ('?'), with its TC1 code and text.
            LinkBrokenError: Timeout, lost link, garbled reply, or already broken.
            InvalidValueError: Line too long or containing CR/LF.
        """
        with self._lock:
            return self._command(line)

    def commands(self, parts: Sequence[str]) -> list[str]:
        """Send command parts packed into as few lines as the line limit allows.

        Returns the data of each part, in order (one line per ``line_limit`` characters:
        each part still gets its own reply).
        """
        out: list[str] = []
        for line in self.pack(parts):
            out.extend(self.command(line))
        return out

    def pack(self, parts: Sequence[str]) -> list[str]:
        """``parts`` joined by ';' into lines of at most ``line_limit`` characters."""
        lines: list[str] = []
        for part in parts:
            if len(part) > self.line_limit:
                raise InvalidValueError(
                    f"command {part!r} of {len(part)} characters exceeds the controller's "
                    f"{self.line_limit}"
                )
            if lines and len(lines[-1]) + 1 + len(part) <= self.line_limit:
                lines[-1] += ";" + part
            else:
                lines.append(part)
        return lines

    def stop_if_idle(self) -> bool:
        """``ST`` on this link if no exchange is in flight; False if busy (nothing sent)."""
        if not self._lock.acquire(blocking=False):
            return False
        try:
            self._command("ST")
        finally:
            self._lock.release()
        return True

    def _command(self, line: str) -> list[str]:
        self._check_usable()
        if "\r" in line or "\n" in line:
            raise InvalidValueError("a Galil command line must not contain CR or LF")
        if not line.isascii():
            raise InvalidValueError(f"a Galil command line is ASCII, got {line!r}")
        if len(line) > self.line_limit:
            raise InvalidValueError(
                f"command line of {len(line)} characters exceeds the controller's {self.line_limit}"
            )
        parts = line.split(";")
        try:
            replies = self._exchange(line, len(parts))
        except LinkBrokenError as exc:
            self._record(line, f"BROKEN {exc}")
            raise
        self._record(line, "|".join(d if ok else "?" for ok, d in replies))
        for part, (ok, _) in zip(parts, replies, strict=True):
            if not ok:
                code, text = self._tc1()
                raise GalilCommandError(part, code, text)
        return [data for _, data in replies]

    def _exchange(self, line: str, terminators: int) -> list[tuple[bool, str]]:
        self._send_raw(line.encode("ascii") + b"\r")
        self.commands_sent += 1
        return self._replies(terminators, self.clock.now() + self.timeout)

    def _send_raw(self, data: bytes) -> None:
        if self._link is None:
            raise self._break("not connected")
        try:
            self._link.send(data)
        except OSError as exc:
            raise self._break(f"send failed: {exc}") from exc

    def _replies(self, terminators: int, deadline: float) -> list[tuple[bool, str]]:
        out: list[tuple[bool, str]] = []
        while len(out) < terminators:
            out.append(self._next_reply(deadline))
        return out

    def _drain(self, seconds: float) -> bytes:
        """Whatever arrives within ``seconds`` [s] (high-bit bytes dropped)."""
        data, self._buf = self._buf, b""
        deadline = self.clock.now() + seconds
        while self._link is not None:
            remaining = deadline - self.clock.now()
            if remaining <= 0:
                break
            try:
                chunk = self._link.recv(remaining)
            except TimeoutError:
                break
            except OSError as exc:
                raise self._break(f"receive failed: {exc}") from exc
            if not chunk:
                raise self._break("connection closed by the controller")
            data += bytes(b for b in chunk if b < 0x80)
        return data

    def _next_reply(self, deadline: float) -> tuple[bool, str]:
        """One part's reply: (True, data) for ':' or (False, '') for '?'."""
        while True:
            buf = self._buf
            if buf[:1] == b"?":
                self._buf = buf[1:]
                return False, ""
            if buf[:1] == b":":
                self._buf = buf[1:]
                return True, ""
            end = buf.find(b"\r\n:")
            if end >= 0:
                data = buf[:end]
                self._buf = buf[end + 3 :]
                try:
                    return True, data.decode("ascii").strip()
                except UnicodeDecodeError:
                    raise self._break(f"garbled reply {data!r}") from None
            if len(buf) > 4096 or any(c < 0x20 and c not in (0x0A, 0x0D) for c in buf):
                raise self._break(f"garbled reply {buf[:40]!r}")
            remaining = deadline - self.clock.now()
            if remaining <= 0 or self._link is None:
                raise self._break(f"timeout after {self.timeout:.3g} s waiting for a reply")
            try:
                chunk = self._link.recv(remaining)
            except TimeoutError:
                raise self._break(
                    f"timeout after {self.timeout:.3g} s waiting for a reply"
                ) from None
            except OSError as exc:
                raise self._break(f"receive failed: {exc}") from exc
            if not chunk:
                raise self._break("connection closed by the controller")
            self._buf += bytes(b for b in chunk if b < 0x80)  # drop unsolicited (CW1) bytes

    def _tc1(self) -> tuple[int | None, str]:
        try:
            (data,) = [d for _, d in self._exchange("TC1", 1)]
        except LinkBrokenError:
            raise
        m = _TC.match(data)
        return (int(m.group(1)), m.group(2).strip()) if m else (None, data)

    # -- typed calls --------------------------------------------------------------------
    @staticmethod
    def _values(name: str, values: Mapping[str, int]) -> str:
        lo, hi = LIMITS[name]
        axes = _check_axes(values)
        out = []
        for a in AXES:
            if a in axes:
                v = values[a]
                if isinstance(v, bool) or not isinstance(v, int):
                    raise InvalidValueError(f"{name} {a}: an integer is needed, got {v!r}")
                if not lo <= v <= hi:
                    raise InvalidValueError(f"{name} {a}={v} out of range [{lo}, {hi}]")
                out.append(str(v))
            else:
                out.append("")
        return name + " " + ",".join(out).rstrip(",")

    @classmethod
    def jog_command(cls, speeds: Mapping[str, int]) -> str:
        """The ``JG`` command for signed jog speeds [counts/s] (range-checked)."""
        return cls._values("JG", speeds)

    def jog(self, speeds: Mapping[str, int]) -> None:
        """``JG``: signed jog speeds [counts/s] per axis (takes effect at once if jogging)."""
        self.command(self.jog_command(speeds))

    def speed(self, speeds: Mapping[str, int]) -> None:
        """``SP``: slew speeds [counts/s]."""
        self.command(self._values("SP", speeds))

    def acceleration(self, values: Mapping[str, int]) -> None:
        """``AC``: accelerations [counts/s²]."""
        self.command(self._values("AC", values))

    def deceleration(self, values: Mapping[str, int]) -> None:
        """``DC``: decelerations [counts/s²]."""
        self.command(self._values("DC", values))

    def define_position(self, positions: Mapping[str, int]) -> None:
        """``DP``: set the position registers [counts]."""
        self.command(self._values("DP", positions))

    def begin(self, axes: str) -> None:
        """``BG``: begin motion on the axes."""
        self.command("BG " + _check_axes(axes))

    def stop(self, axes: str | None = None) -> None:
        """``ST``: decelerate to a stop at DC (servo stays on); all axes by default."""
        self.command("ST" if axes is None else "ST " + _check_axes(axes))

    def abort(self) -> None:
        """``AB``: abort motion abruptly."""
        self.command("AB")

    def servo_here(self, axes: str) -> None:
        """``SH``: servo on, holding the current position."""
        self.command("SH " + _check_axes(axes))

    def motor_off(self, axes: str) -> None:
        """``MO``: servo off (never on an arm without brakes in a normal stop)."""
        self.command("MO " + _check_axes(axes))

    def tell_position(self, axes: Sequence[str] | str) -> dict[str, int]:
        """``TP``: encoder positions [counts] of the axes."""
        axes = _check_axes(axes)
        (data,) = self.command("TP " + axes)
        return self.parse_counts("TP", axes, data)

    def tell_velocity(self, axes: Sequence[str] | str) -> dict[str, int]:
        """``TV``: filtered speeds [counts/s] of the axes."""
        axes = _check_axes(axes)
        (data,) = self.command("TV " + axes)
        return self.parse_counts("TV", axes, data)

    def parse_counts(self, name: str, axes: str, data: str) -> dict[str, int]:
        """The integers of a ``TP``/``TV`` reply, by axis (a garbled one breaks the link)."""
        try:
            values = [int(v) for v in data.replace(" ", "").split(",")]
        except ValueError:
            raise self._break(f"garbled {name} reply {data!r}") from None
        if len(values) != len(axes):
            raise self._break(f"{name} {axes} returned {len(values)} values: {data!r}")
        return dict(zip(axes, values, strict=True))

    def parse_value(self, what: str, data: str) -> float:
        """The number of an ``MG`` reply (a garbled one breaks the link)."""
        try:
            return float(data)
        except ValueError:
            raise self._break(f"garbled reply {data!r} to MG {what}") from None

    def value(self, expression: str) -> float:
        """``MG expression``: a variable's or an operand's value (``_XQ1``, ``TIME``)."""
        (data,) = self.command("MG " + expression)
        return self.parse_value(expression, data)

    def download(self, program: str) -> None:
        r"""``DL``: replace the controller's program by ``program``.

        The lines (LF or CR separated) must fit the line limit and hold no ``\`` or
        Ctrl-Z (the download's terminators). ``DL`` goes alone first: a controller that
        refuses it (a program running: TC 17) answers at once, and the lines are then not
        sent, since it would execute them as commands.

        Raises:
            GalilCommandError: ``DL`` or the program refused, with the TC1 code and text.
            LinkBrokenError: Timeout, lost link, garbled reply, or already broken.
            InvalidValueError: A line too long or with a terminator in it.
        """
        lines = program.replace("\r\n", "\n").replace("\r", "\n").rstrip("\n").split("\n")
        for n, line in enumerate(lines):
            if len(line) > self.line_limit:
                raise InvalidValueError(
                    f"program line {n} of {len(line)} characters exceeds the controller's "
                    f"{self.line_limit}: {line!r}"
                )
            if "\\" in line or "\x1a" in line or not line.isascii():
                raise InvalidValueError(
                    f"program line {n} holds a terminator or non-ASCII: {line!r}"
                )
        with self._lock:
            self._check_usable()
            self._buf = b""
            self._send_raw(b"DL\r")
            self.commands_sent += 1
            early = self._drain(self.dl_probe)  # silence means: go on
            if early:
                if early.strip() != b"?":
                    raise self._break(f"unexpected reply {early[:40]!r} to DL")
                self._record("DL", "?")
                raise GalilCommandError("DL", *self._tc1())
            self._send_raw(("\r".join(lines) + "\r\\").encode("ascii"))
            replies = self._replies(2, self.clock.now() + max(self.timeout, _DL_TIMEOUT))
            ok = all(good for good, _ in replies)
            marks = "|".join(":" if good else "?" for good, _ in replies)
            self._record(f"DL <{len(lines)} lines>", marks)
            if not ok:
                self._drain(self.dl_probe)  # a refused line may bring more terminators
                raise GalilCommandError("DL", *self._tc1())

    def emergency_stop(self) -> bool:
        """Send ``ST`` on a fresh link (the link may be broken); True if acknowledged."""
        try:
            link = self._open(self.timeout)
            try:
                link.send(b"ST\r")
                data = b""
                deadline = self.clock.now() + self.timeout
                while b":" not in data and b"?" not in data:
                    remaining = deadline - self.clock.now()
                    if remaining <= 0:
                        break
                    try:
                        chunk = link.recv(remaining)
                    except TimeoutError:
                        break  # sent, not acknowledged
                    if not chunk:
                        break
                    data += bytes(b for b in chunk if b < 0x80)
                ok = b":" in data
            finally:
                link.close()
        except OSError as exc:
            logger.error("emergency stop on %s:%d failed: %s", self.host, self.port, exc)
            return False
        logger.warning(
            "emergency stop sent to %s:%d (%s)", self.host, self.port, "ok" if ok else "no reply"
        )
        return ok
