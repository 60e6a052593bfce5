"""Clocks for the hardware layer: the wall clock, and a virtual clock for lock-step runs.

Everything in :mod:`wmra.hw` that needs time — the loop's periods, the client's exchange
timeouts, the emulator's axes, the supervisor's watchdog — asks a :class:`Clock`:

- :class:`WallClock` is real time (``time.monotonic``, ``time.sleep``, a thread per
  periodic callback). Real controllers run on it.
- :class:`VirtualClock` is lock-step time. It stands still until someone sleeps: the
  loop's ``sleep(period)`` *advances* it by the period at once, and every periodic
  callback that falls due on the way runs, in order, at its due time. With emulators on
  the same clock, reached through in-process links
  (:meth:`wmra.hw.GalilEmulator.connect`), a run does not depend on how fast the machine
  computes or how loaded it is: the same inputs give the same encoder counts, the same
  faults at the same instants, on any machine.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Callable
from typing import Protocol

from ..errors import InvalidValueError

__all__ = ["Clock", "Timer", "VirtualClock", "WallClock"]


class Timer(Protocol):
    """A periodic callback started by :meth:`Clock.every`."""

    def cancel(self) -> None:
        """Stop calling back (returns once no further call can start)."""


class Clock(Protocol):
    """Where the hardware layer reads and spends time [s]."""

    def now(self) -> float:
        """Monotonic time [s]."""

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` [s] pass."""

    def every(self, interval: float, callback: Callable[[], object], name: str) -> Timer:
        """Call ``callback`` every ``interval`` [s] until the timer is cancelled."""


def _check_interval(interval: float) -> float:
    interval = float(interval)
    if not interval > 0.0 or interval == float("inf"):
        raise InvalidValueError(f"a timer interval must be a finite number > 0 s, got {interval}")
    return interval


class _ThreadTimer:
    def __init__(self, interval: float, callback: Callable[[], object], name: str) -> None:
        self._stop = threading.Event()
        self._interval = interval
        self._callback = callback
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._interval):
            self._callback()

    def cancel(self) -> None:
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)


class WallClock:
    """Real time: ``time.monotonic``; periodic callbacks run in their own threads."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0.0:
            time.sleep(seconds)

    def every(self, interval: float, callback: Callable[[], object], name: str) -> Timer:
        return _ThreadTimer(_check_interval(interval), callback, name)

    def __repr__(self) -> str:
        return "WallClock()"


class _VirtualTimer:
    def __init__(self, clock: VirtualClock, interval: float, callback: Callable[[], object]):
        self.clock, self.interval, self.callback = clock, interval, callback
        self.active = True
        self.running = False

    def cancel(self) -> None:
        self.active = False


class VirtualClock:
    """Lock-step time: it moves only when :meth:`sleep` (or :meth:`advance`) is called.

    Periodic callbacks run inside :meth:`advance`, each at its due time (the clock reads
    that time while the callback runs), in the order they fall due. A callback may itself
    sleep (a client waiting out a timeout): the clock moves further, other timers fire on
    the way, and the ticks of its own timer that fall due meanwhile are skipped.

    Args:
        start: The clock's reading at creation [s].
    """

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self._lock = threading.RLock()
        self._timers: list[tuple[float, int, _VirtualTimer]] = []
        self._order = itertools.count()

    def now(self) -> float:
        return self._t

    def sleep(self, seconds: float) -> None:
        self.advance(seconds)

    def advance(self, seconds: float) -> None:
        """Move the clock ``seconds`` [s] forward, running the callbacks due on the way."""
        seconds = float(seconds)
        if not seconds >= 0.0 or seconds == float("inf"):
            raise InvalidValueError(f"the clock advances by a finite time >= 0 s, got {seconds}")
        with self._lock:
            target = self._t + seconds
            while self._timers and self._timers[0][0] <= target:
                due, _, timer = heapq.heappop(self._timers)
                if not timer.active:
                    continue
                heapq.heappush(self._timers, (due + timer.interval, next(self._order), timer))
                if timer.running:
                    continue  # still busy with an earlier tick
                self._t = max(self._t, due)
                timer.running = True
                try:
                    timer.callback()
                finally:
                    timer.running = False
            self._t = max(self._t, target)

    def every(self, interval: float, callback: Callable[[], object], name: str) -> Timer:
        timer = _VirtualTimer(self, _check_interval(interval), callback)
        with self._lock:
            heapq.heappush(self._timers, (self._t + timer.interval, next(self._order), timer))
        return timer

    def __repr__(self) -> str:
        return f"VirtualClock(t={self._t:.6f})"
