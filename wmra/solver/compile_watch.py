"""Telling the user when numba compiles: :func:`compile_notice`.

Numba compiles a kernel on its first use ever and caches it on disk; a loop that starts
with an uncompiled kernel would pause for tens of seconds without a word. The fast path
(:meth:`wmra.solver.fast.FastSolver.warm_up`) loads its kernels inside
:func:`compile_notice`, which listens to numba's own compile event.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from .._jit import HAVE_NUMBA

__all__ = ["COMPILE_SECONDS", "LOADED", "compile_notice"]

logger = logging.getLogger(__name__)

#: About how long numba takes to compile a run's kernels on their first use ever [s]: 17-19 s
#: of the 22 s (wall and CPU) of the first ``wmra demo`` on a shared 2-core Xeon, with
#: some room for a loaded machine; ``step``'s kernel takes 2 s more. Later processes load
#: them from numba's cache in about 0.2 s.
COMPILE_SECONDS = 25

#: Kernels loaded (or compiled) in this process, by :meth:`FastSolver.warm_up`.
LOADED: set[str] = set()


if HAVE_NUMBA:
    from numba.core import event as _event

    class _CompileWatch(_event.Listener):
        """Listens to numba's ``numba:compile`` events, which numba sends only when it
        compiles (a cache miss), never when it loads a function from its cache.
        """

        def __init__(self, say: Callable[[str], None]) -> None:
            self.say = say
            self.seconds = 0.0
            self._depth = 0
            self._t0 = 0.0

        def on_start(self, event: _event.Event) -> None:
            if self._depth == 0:
                if self.seconds == 0.0:
                    self.say(
                        f"compiling the fast path's kernels (first run only, up to about "
                        f"{COMPILE_SECONDS} s)..."
                    )
                self._t0 = time.perf_counter()
            self._depth += 1

        def on_end(self, event: _event.Event) -> None:
            self._depth -= 1
            if self._depth == 0:
                self.seconds += max(time.perf_counter() - self._t0, 1e-9)


class _NoWatch:
    """Without numba there is nothing to compile."""

    seconds = 0.0


@contextmanager
def compile_notice(
    announce: Callable[[str], object] | None = None,
) -> Iterator[_CompileWatch | _NoWatch]:
    """Say so when numba compiles inside the block, and how long it took.

    Numba compiles a kernel on its first use ever and caches it on disk (next to the
    source in ``__pycache__``, or under ``NUMBA_CACHE_DIR``); a stale or missing cache
    means compiling again. This asks numba itself (its ``numba:compile`` event, sent
    only for a cache miss) instead of guessing from the cache's files. As a compilation
    starts: "compiling the fast path's kernels (first run only, up to about 20 s)..."; after
    the block: "compiled in 15.3 s (cached for the next runs)". Nothing when the kernels
    come from the cache.

    Args:
        announce: Where the two lines go (e.g. a progress display on stderr); they are
            then logged at DEBUG only. Default: this module's logger at INFO.

    Yields:
        An object whose ``seconds`` is the time numba spent compiling (0.0: none).
    """
    if not HAVE_NUMBA:
        yield _NoWatch()
        return

    def say(message: str) -> None:
        if announce is None:
            logger.info(message)
        else:
            logger.debug(message)
            announce(message)

    watch = _CompileWatch(say)
    with _event.install_listener("numba:compile", watch):
        yield watch
    if watch.seconds > 0.0:
        say(f"compiled in {watch.seconds:.1f} s (cached for the next runs)")
