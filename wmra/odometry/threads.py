"""Open3D's import and its thread count around the calls whose result depends on it.

Open3D sums ICP's normal equations (and the pose graph's) in parallel and adds the
threads' partial sums in whatever order they finish: two runs differ in the last bits,
and a different core count gives a different order. Gating, loop-closure acceptance and
the correspondence sets are thresholds, so those last bits can flip a decision and move a
whole run by millimetres (measured on a small square: 1.6e-6 m between two runs on one
machine, 8e-4 m between 1 and 2 threads). The registrations therefore run on one thread
by default; per-point work with no reduction (normals, ray casting) keeps every core.

Open3D ≥ 0.20 runs on oneTBB (``open3d.utility.set_max_threads``), 0.19 on OpenMP (the
calling thread's ``omp_set_num_threads``, through threadpoolctl).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache
from typing import Any

from ..errors import InvalidValueError

__all__ = ["check_threads", "open3d", "open3d_threads"]


def open3d() -> Any:
    """The ``open3d`` module (imported on first use: the core installs without it)."""
    import open3d as o3d

    return o3d


@cache
def _openmp_controller() -> Any:
    # one scan of the process's loaded libraries (after Open3D has loaded libgomp)
    import threadpoolctl

    open3d()
    return threadpoolctl.ThreadpoolController()


def check_threads(threads: int | None) -> int | None:
    """``threads`` if it is a positive integer or None (Open3D's default).

    Raises:
        InvalidValueError: Anything else.
    """
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, int) or threads < 1
    ):
        raise InvalidValueError(
            f"threads must be a positive integer or None (Open3D's default), got {threads!r}"
        )
    return threads


@contextmanager
def open3d_threads(threads: int | None) -> Iterator[None]:
    """Run the enclosed Open3D calls on at most ``threads`` threads.

    Args:
        threads: Thread count (1: the same result on any machine and core count); None
            leaves Open3D's own choice (all cores: faster, last bits vary).

    Raises:
        InvalidValueError: ``threads`` is not a positive integer or None.
    """
    if check_threads(threads) is None:
        yield
        return
    utility = open3d().utility
    if hasattr(utility, "set_max_threads"):  # oneTBB, process-wide
        before = utility.get_max_threads()
        utility.set_max_threads(threads)
        try:
            yield
        finally:
            utility.set_max_threads(before)
        return
    with _openmp_controller().limit(limits=threads, user_api="openmp"):
        yield
