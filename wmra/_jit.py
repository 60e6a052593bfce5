"""numba's ``njit`` when the ``fast`` extra is installed, else a decorator that leaves the
function as plain Python (same results, only slow).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

logger = logging.getLogger(__name__)

try:  # the `fast` extra
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without the extra
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        """Without numba: leave the function as it is."""
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f


__all__ = ["HAVE_NUMBA", "cache_dirs", "drop_stale_cache", "njit"]


def cache_dirs(source: str | os.PathLike[str]) -> list[Path]:
    """Where numba caches the compiled functions of ``source``: ``__pycache__`` beside it,
    and under ``NUMBA_CACHE_DIR`` (its directory's absolute path re-rooted there) if set.
    """
    src = Path(source).resolve()
    dirs = [src.parent / "__pycache__"]
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        dirs.append(Path(root) / src.parent.relative_to(src.parent.anchor))
    return dirs


def drop_stale_cache(
    dependent: str | os.PathLike[str], sources: list[str | os.PathLike[str]]
) -> int:
    """Delete ``dependent``'s numba cache when one of ``sources`` changed after it.

    numba stamps a cached function with its own file only: a kernel that calls compiled
    functions of another file keeps their old machine code when only that file changes.
    So a kernel file's cache older than any file it compiles in is removed here, before
    numba looks at it. Returns the number of files removed.
    """
    newest = max(Path(s).stat().st_mtime for s in sources)
    stem = Path(dependent).stem
    removed = 0
    for folder in cache_dirs(dependent):
        index = list(folder.glob(f"{stem}.*.nbi"))
        if not any(f.stat().st_mtime < newest for f in index):
            continue
        for f in [*index, *folder.glob(f"{stem}.*.nbc")]:
            try:
                f.unlink()
                removed += 1
            except OSError:  # read-only install: numba then recompiles in memory
                logger.debug("cannot remove the stale numba cache file %s", f)
    if removed:
        logger.info("removed %d stale numba cache files of %s", removed, Path(dependent).name)
    return removed
