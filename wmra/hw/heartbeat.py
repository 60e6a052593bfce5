"""The heartbeat watchdog that runs on each Galil controller, and the host's side of it.

A jogging Galil axis keeps its last ``JG`` speed when the host dies or the link drops
(notes/galil.md); only a program on the controller can stop it. At connect the host
downloads :func:`heartbeat_program` (``DL``) and starts it in its own thread
(``XQ #WMRAHB,1``). The program watches the variable ``hbeat``, which the host writes
every period (folded into that period's ``JG`` line), and stops every axis (``ST``) when it
has not changed for the heartbeat timeout (0.2 s by default; at least three periods).

The host refuses to move unless the program runs: :meth:`Heartbeat.install` verifies
``_XQ1`` (the line thread 1 executes; -1 when it is halted) before the first motion
command, and every period's position read also reads ``_XQ1``, so a program that has fired
or been halted faults the run at once. A clean exit halts it (``HX1``); ``ST`` alone (the
supervisor's stop) halts every thread on a Galil anyway, after it has stopped the axes.

The program in full, for a 0.2 s timeout (``python -c "from wmra.hw.heartbeat import
heartbeat_program; print(heartbeat_program())"``), is listed in docs/hardware.md, with how
to check it on a real controller.

Galil syntax used, all of it in the DMC-40x0 / DMC-41x3 command set: labels, ``NO``
comments, variable assignments, ``TIME`` (servo samples: TM/1.024 µs each, 976.5625 µs
at the default TM 1000, DMC-40x0 command reference), ``WT`` [ms], ``IF``/``ENDIF``,
``JP #label,condition``, ``ST``, ``EN``; from the host ``DL``, ``XQ #label,thread``,
``HX thread``, ``MG _XQn``, ``MG _TM``. Expressions are evaluated left to right, hence
the parentheses.
"""

from __future__ import annotations

import logging
import math

from ..errors import InvalidValueError
from .errors import GalilCommandError, HardwareError, LinkBrokenError
from .galil import GalilClient

__all__ = [
    "HEARTBEAT_LABEL",
    "HEARTBEAT_THREAD",
    "HEARTBEAT_TIMEOUT",
    "HEARTBEAT_VARIABLE",
    "POLL_MS",
    "Heartbeat",
    "HeartbeatError",
    "heartbeat_program",
    "program_listing",
    "timeout_samples",
]

logger = logging.getLogger(__name__)

#: Default time without a change of the heartbeat after which every axis stops [s]
HEARTBEAT_TIMEOUT = 0.2
#: The program's label (``XQ #WMRAHB,1``)
HEARTBEAT_LABEL = "#WMRAHB"
#: Its thread: 0 is left to the controller's own programs (``#AUTO``)
HEARTBEAT_THREAD = 1
#: The variable the host writes every period
HEARTBEAT_VARIABLE = "hbeat"
#: How often the program looks at the heartbeat [ms]
POLL_MS = 10
#: The values the host writes cycle through 0..99: the line stays short, and a change is
#: a change (the program looks every POLL_MS, far more often than 100 periods)
_CYCLE = 100

# The program, one (line, what it does) pair per line. {ms}, {ticks} and {poll} are filled
# in by heartbeat_program(). Names: variables of up to 8 characters, labels of up to 7.
_PROGRAM = (
    ("#WMRAHB", "entry: XQ #WMRAHB,1 starts it in thread 1"),
    ("NO wmra.hw heartbeat: ST if hbeat is unchanged for {ms} ms", "what this is (LS shows it)"),
    ("hbstop=0", "TIME at which it stopped the axes; 0 while it watches"),
    ("hbseen=hbeat", "the last heartbeat value seen (the host sets hbeat before XQ)"),
    ("hbt0=TIME", "when it was seen [samples]"),
    ("#HBLOOP", "the watch loop"),
    ("WT {poll}", "look every {poll} ms"),
    ("IF (hbeat<>hbseen)", "the host wrote a new value:"),
    ("hbseen=hbeat", "  remember it"),
    ("hbt0=TIME", "  and when"),
    ("ENDIF", ""),
    ("IF (TIME<hbt0)", "TIME wrapped around (after about 24 days):"),
    ("hbt0=TIME", "  count from now (one timeout later, at worst, once)"),
    ("ENDIF", ""),
    ("JP #HBLOOP,(TIME-hbt0)<{ticks}", "fresh enough: keep watching ({ticks} samples)"),
    ("hbstop=TIME", "stale: note when,"),
    ("ST", "stop every axis at its DC (and, being ST alone, halt every thread),"),
    ("EN", "and end (not reached after ST alone; kept for a reader)"),
)


class HeartbeatError(HardwareError):
    """The heartbeat program cannot be installed, or is not running (no motion then)."""


def timeout_samples(timeout: float, sample_time: float = 1000) -> int:
    """The heartbeat timeout in ``TIME`` units: servo samples of TM/1.024 µs, rounded up.

    Args:
        timeout: The heartbeat timeout [s].
        sample_time: The controller's ``TM`` [µs nominal] (1000 by default).
    """
    if not 0.0 < sample_time < math.inf:
        raise InvalidValueError(f"the sample time TM must be > 0 µs, got {sample_time}")
    return math.ceil(timeout * 1.024e6 / sample_time - 1e-9)


def heartbeat_program(
    timeout: float = HEARTBEAT_TIMEOUT, *, sample_time: float = 1000, poll: int = POLL_MS
) -> str:
    """The watchdog program (LF-separated lines) for a heartbeat timeout.

    Args:
        timeout: Time without a new heartbeat after which every axis stops [s] (> 0,
            at most 60 s, and at least three polls).
        sample_time: The controller's ``TM`` [µs nominal] (``MG _TM``).
        poll: How often the program looks at the heartbeat [ms].
    """
    timeout = float(timeout)
    if isinstance(poll, bool) or not isinstance(poll, int) or not 1 <= poll <= 1000:
        raise InvalidValueError(f"poll must be an integer in [1, 1000] ms, got {poll!r}")
    if not 3 * poll / 1000.0 <= timeout <= 60.0:
        raise InvalidValueError(
            f"the heartbeat timeout must be in [{3 * poll / 1000.0:g}, 60] s "
            f"(at least three polls of {poll} ms), got {timeout}"
        )
    fill = {"ms": round(timeout * 1000), "ticks": timeout_samples(timeout, sample_time)}
    fill["poll"] = poll
    return "".join(line.format(**fill) + "\n" for line, _ in _PROGRAM)


def program_listing(timeout: float = HEARTBEAT_TIMEOUT) -> str:
    """The program with what each line does, for the documentation."""
    lines = heartbeat_program(timeout).splitlines()
    width = max(len(line) for line in lines)
    fill = {"ms": round(timeout * 1000), "ticks": timeout_samples(timeout), "poll": POLL_MS}
    out = []
    for line, (_, what) in zip(lines, _PROGRAM, strict=True):
        what = what.format(**fill)
        out.append(f"{line:<{width}}  | {what}".rstrip(" |") if what else line)
    return "\n".join(out) + "\n"


class Heartbeat:
    """The host's side of one controller's heartbeat program.

    Args:
        client: The controller.
        name: What the controller is, for messages ("arm", "wheels").
        timeout: The heartbeat timeout [s].
        thread: The program's thread (1).
    """

    def __init__(
        self,
        client: GalilClient,
        name: str,
        timeout: float = HEARTBEAT_TIMEOUT,
        thread: int = HEARTBEAT_THREAD,
    ) -> None:
        heartbeat_program(timeout)  # validates the timeout
        if isinstance(thread, bool) or not isinstance(thread, int) or not 0 <= thread <= 7:
            raise InvalidValueError(f"thread must be an integer in [0, 7], got {thread!r}")
        self.client, self.name = client, name
        self.timeout, self.thread = float(timeout), thread
        self.program: str | None = None
        self.sample_time: float | None = None
        self.installed = False
        self._count = 0

    @property
    def status_query(self) -> str:
        """The command whose reply says whether the program runs (``MG _XQ1``)."""
        return f"MG _XQ{self.thread}"

    def _fail(self, what: str, exc: Exception | None = None) -> HeartbeatError:
        where = f"the {self.name} controller at {self.client.address}"
        why = f": {exc}" if exc is not None else ""
        return HeartbeatError(f"{where} {what}{why}; nothing moves without its heartbeat")

    def install(self) -> None:
        """Download the program, start it and verify it runs.

        Refuses when a program already runs in its thread: that is another host's watchdog,
        or the one of a host that stopped less than its heartbeat timeout ago.

        Raises:
            HeartbeatError: The controller refused a step or the program does not run; the
                message names the step and the controller's TC code.
        """
        client = self.client
        try:
            running = client.value(f"_XQ{self.thread}")
        except (GalilCommandError, LinkBrokenError) as exc:
            raise self._fail("cannot tell whether a program runs", exc) from exc
        if running >= 0:  # halting it would take the watchdog from under another host
            raise self._fail(
                f"already runs a program in thread {self.thread} (another host driving it? "
                f"a host that stopped less than its heartbeat timeout ago?): stop that first, "
                f"or HX{self.thread} by hand"
            )
        try:
            self.sample_time = client.value("_TM")
            self.program = heartbeat_program(self.timeout, sample_time=self.sample_time)
            client.command(f"{HEARTBEAT_VARIABLE}=0")  # defined before the program reads it
            client.download(self.program)
        except (GalilCommandError, LinkBrokenError) as exc:
            raise self._fail("refused the heartbeat program", exc) from exc
        try:
            client.command(f"XQ {HEARTBEAT_LABEL},{self.thread}")
        except (GalilCommandError, LinkBrokenError) as exc:
            raise self._fail("did not start the heartbeat program", exc) from exc
        self.installed = True
        self.verify()
        logger.info(
            "heartbeat program running on %s (%s), thread %d, %.3g s",
            client.address, self.name, self.thread, self.timeout,
        )  # fmt: skip

    def verify(self) -> float:
        """Check that the program runs; the line it is on.

        Raises:
            HeartbeatError: It does not run.
        """
        try:
            line = self.client.value(f"_XQ{self.thread}")
        except (GalilCommandError, LinkBrokenError) as exc:
            raise self._fail("cannot tell whether the heartbeat program runs", exc) from exc
        self.check(line)
        return line

    def check(self, line: float | str) -> None:
        """Raise :class:`HeartbeatError` unless ``_XQn`` (a reply or its value) is >= 0."""
        value = self.client.parse_value(self.status_query, line) if isinstance(line, str) else line
        if value >= 0:
            return
        fired = None
        try:  # why: did it fire, or was it halted?
            fired = self.client.value("hbstop")
        except Exception:
            logger.debug("hbstop unreadable on %s", self.client.address, exc_info=True)
        if fired:
            raise self._fail(
                f"stopped every axis: its heartbeat program saw no heartbeat for "
                f"{self.timeout:.3g} s (at TIME {fired:.0f})"
            )
        raise self._fail("is not running the heartbeat program (halted)")

    def beat(self) -> str:
        """The next heartbeat: the assignment to send (a new value each call)."""
        self._count = (self._count + 1) % _CYCLE
        return f"{HEARTBEAT_VARIABLE}={self._count}"

    def halt(self) -> None:
        """``HX``: end the program (a clean exit; the axes have been stopped)."""
        self.client.command(f"HX{self.thread}")
        self.installed = False
