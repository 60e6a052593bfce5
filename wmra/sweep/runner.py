"""Run a sweep: on Dask distributed (an embedded ``LocalCluster`` by default, any
scheduler when given), or in this process.

- **Embedded** (``workers=None`` or a count): a ``LocalCluster`` of worker processes,
  one thread each (the runs are single-threaded numpy and numba), one per core by
  default, started for the sweep and closed after it.
- **A cluster** (``scheduler="tcp://host:port"``, or ``client=`` a connected
  ``distributed.Client``): the same code; the workers need wmra installed (the same
  version) and, for a URDF robot, nothing else: the robot travels with the sweep.
- **In process** (``workers=0``): no Dask at all, the points one after the other; the
  rows are the same.

What is sent to each worker, once: the :class:`~wmra.sweep.Sweep` (scenario, robot,
points), in a worker plugin that also loads the compiled kernels before the first point.
Each task then sends only a batch of points (:func:`auto_batch`) and returns their rows.
The client appends each row
to the results file as it arrives (:class:`~wmra.sweep.ResultsFile`), so the rows of an
interrupted sweep are kept and the same call later runs only the missing points.

A worker that dies mid-point (killed, out of memory) loses only that point's run: the
scheduler runs it again elsewhere. A point that kills workers
``distributed.scheduler.allowed-failures`` times (3 by default) becomes an error row.

The odometry sweeps run their shared calibration square as one more task, beside the
points' squares; each point's evaluation waits for both. The calibration is kept next to
the results (``FILE.calibration.pkl``) and reused when the sweep is resumed.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from ..errors import InvalidValueError
from .errors import SweepError
from .points import Point
from .results import ResultsFile
from .sweep import (
    PointRunner,
    Sweep,
    odometry_calibration,
    odometry_evaluate,
    odometry_square,
    worker_name,
)

if TYPE_CHECKING:
    from ..odometry import SquareRun

__all__ = ["SweepRun", "auto_batch", "cpu_count", "run_sweep"]

logger = logging.getLogger(__name__)

#: seconds to wait for a scheduler given by address
CONNECT_TIMEOUT = 10.0
#: the automatic batch leaves each worker at least this many tasks
TASKS_PER_WORKER = 8
#: and puts at most this many points in one task
MAX_BATCH = 16
#: The embedded cluster's Dask settings. Dask's worker profiler samples every thread's
#: stack every 10 ms, and its event-loop health check (20 ms), memory monitor and
#: system monitor wake the event loop, which then takes the GIL from the run. On runs of
#: 20 ms that cost a third of their time (measured: 30 ms per tiago-track point with
#: Dask's defaults, 22 ms without the profiler, 18 ms in this process); at 1 s these
#: checks cost nothing measurable and still catch a stuck worker or a memory blow-up.
EMBEDDED_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "1s",
}


@dataclass
class SweepRun:
    """What :func:`run_sweep` returns.

    Attributes:
        rows: Every row of the sweep's points in the results file, in point order.
        ran: Points run by this call.
        skipped: Points that had a row already (resumed).
        wall_s: This call's wall time [s], cluster start included.
        workers: Worker processes (0: in process).
        path: The results file.
    """

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    wall_s: float
    workers: int
    path: Path


def cpu_count() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise SweepError(
            f"sweeps on Dask need the 'sweep' extra ({exc.name} is missing): "
            "pip install 'wmra[sweep]'; or run in this process with workers=0 (--workers 0)"
        ) from None
    return distributed


def _error_row(point: Point, text: str) -> dict[str, Any]:
    return {
        "key": point.key,
        "params": point.params(),
        "status": "error",
        "error": text,
        "wall_s": None,
        "worker": None,
    }


# ------------------------------------------------------------------- worker-side code


def _plugin_name(sweep: Sweep) -> str:
    return f"wmra-sweep-{sweep.fingerprint()}"


def _worker_runner(name: str) -> PointRunner:
    from distributed import get_worker

    runner: PointRunner = getattr(get_worker().plugins[name], "runner")  # noqa: B009
    return runner


def _run_points(name: str, points: list[Point]) -> list[dict[str, Any]]:
    runner = _worker_runner(name)
    return [runner.run(p) for p in points]


def _square_stage(sweep: Sweep, point: Point) -> tuple[Any, float, str]:
    """(square or the error text, seconds, worker) of an odometry point's first half."""
    t0 = time.perf_counter()
    try:
        out: Any = odometry_square(sweep, point)
    except Exception as exc:
        out = f"{type(exc).__name__}: {exc}".splitlines()[0]
    return out, time.perf_counter() - t0, worker_name()


def _evaluate_stage(
    sweep: Sweep, point: Point, calibration: SquareRun, stage: tuple[Any, float, str]
) -> dict[str, Any]:
    square, seconds, worker = stage
    row = _error_row(point, square) if isinstance(square, str) else None
    if row is None:
        t0 = time.perf_counter()
        row = {"key": point.key, "params": point.params(), "status": "ok"}
        try:
            row["metrics"] = odometry_evaluate(sweep, calibration, square)
        except Exception as exc:
            row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}".splitlines()[0]
        seconds += time.perf_counter() - t0
    row["wall_s"], row["worker"] = seconds, worker
    return row


def _make_plugin(sweep: Sweep) -> Any:
    """The worker plugin: the sweep, and its kernels loaded, on every worker."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class SweepPlugin(WorkerPlugin):
        def __init__(self, sweep: Sweep) -> None:
            self.name = _plugin_name(sweep)
            self.sweep = sweep
            self.runner: PointRunner | None = None

        def setup(self, worker: Any) -> None:
            self.runner = PointRunner(self.sweep)
            seconds = self.runner.warm_up()
            logger.debug("worker %s ready for %s in %.2f s", worker.address, self.name, seconds)

    return SweepPlugin(sweep)


# ------------------------------------------------------------------------ the client


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None, client: Any) -> Iterator[tuple[Any, int]]:
    """A connected Client and its worker count: the caller's, a scheduler's, or a fresh
    LocalCluster's (closed on exit).
    """
    if client is not None:
        yield client, len(client.scheduler_info().get("workers", {}))
        return
    distributed = _distributed()
    if scheduler is not None:
        try:
            c = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            yield c, len(c.scheduler_info().get("workers", {}))
        finally:
            c.close()
        return
    n = workers if workers is not None else cpu_count()
    import dask

    with dask.config.set(EMBEDDED_CONFIG):  # the workers take the config they start with
        cluster = distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
    try:
        with distributed.Client(cluster) as c:
            yield c, n
    finally:
        cluster.close()


def _calibration_path(path: Path) -> Path:
    return path.with_name(path.name + ".calibration.pkl")


def _cached_calibration(path: Path, sweep: Sweep) -> SquareRun | None:
    cache = _calibration_path(path)
    if not cache.exists():
        return None
    try:
        with cache.open("rb") as f:
            doc = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
        logger.warning("ignoring %s: %s", cache, exc)
        return None
    if doc.get("fingerprint") != sweep.fingerprint():
        return None
    logger.info("reusing the calibration run in %s", cache)
    return doc["run"]  # type: ignore[no-any-return]


def _store_calibration(path: Path, sweep: Sweep, run: SquareRun) -> None:
    cache = _calibration_path(path)
    tmp = cache.with_name(cache.name + ".tmp")
    with tmp.open("wb") as f:
        pickle.dump({"fingerprint": sweep.fingerprint(), "run": run}, f)
    tmp.replace(cache)


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    progress: bool = False,
    retry_errors: bool = False,
    batch: int | None = None,
    on_row: Callable[[dict[str, Any], Any], object] | None = None,
) -> SweepRun:
    """Run the points of ``sweep`` that ``out`` has no row for, appending their rows.

    Args:
        sweep: The sweep.
        out: The results file (JSON lines, :mod:`wmra.sweep.results`).
        workers: Worker processes of the embedded cluster (default: one per core); 0 runs
            in this process without Dask.
        scheduler: Address of a running Dask scheduler (``tcp://host:port``) instead.
        client: A connected ``distributed.Client`` instead.
        progress: Show a tqdm bar over the points.
        retry_errors: Run again the points whose row is an error.
        batch: Points per Dask task (their rows arrive together); default
            :func:`auto_batch`. Odometry points are one per task.
        on_row: Called as ``on_row(row, client)`` after each row is written (``client``
            None in process).

    Raises:
        SweepError: No Dask (the ``sweep`` extra), an unreachable scheduler, or a results
            file of another sweep.
        KeyboardInterrupt: Interrupted; every finished row is in ``out``.
    """
    given = sum(x is not None for x in (scheduler, client)) + (workers is not None)
    if given > 1:
        raise InvalidValueError("give at most one of workers, scheduler and client")
    if workers is not None and workers < 0:
        raise InvalidValueError(f"workers must be >= 0, got {workers}")
    if batch is not None and batch < 1:
        raise InvalidValueError(f"batch must be >= 1, got {batch}")
    t0 = time.perf_counter()
    path = Path(out)
    with ResultsFile(path, sweep) as results:
        done = results.done(retry_errors)
        pending = [p for p in sweep.points if p.key not in done]
        skipped = len(sweep.points) - len(pending)
        if skipped:
            logger.info("%s: %d of %d points done already", path, skipped, len(sweep.points))
        bar = tqdm(
            total=len(sweep.points),
            initial=skipped,
            desc=sweep.label(),
            unit="pt",
            disable=not progress,
            dynamic_ncols=True,
        )

        def record(row: dict[str, Any], c: Any) -> None:
            results.append(row)
            bar.update(1)
            if row["status"] == "error":
                logger.warning("point %s: %s", row["key"], row.get("error"))
            if on_row is not None:
                on_row(row, c)

        n_workers = 0
        try:
            if pending and workers == 0:
                _in_process(sweep, pending, path, record)
            elif pending:
                with _client(workers, scheduler, client) as (c, n_workers):
                    _on_dask(c, sweep, pending, path, record, n_workers, batch)
        except KeyboardInterrupt:
            logger.warning(
                "interrupted: %d of %d points have a row in %s; run the same sweep again to resume",
                len(results.rows),
                len(sweep.points),
                path,
            )
            raise
        finally:
            bar.close()
        rows = results.ordered()
    return SweepRun(rows, len(pending), skipped, time.perf_counter() - t0, n_workers, path)


def _in_process(
    sweep: Sweep, pending: list[Point], path: Path, record: Callable[[dict[str, Any], Any], None]
) -> None:
    runner = PointRunner(sweep)
    runner.warm_up()
    calibration = None
    if sweep.kind == "odometry":
        calibration = _cached_calibration(path, sweep)
        if calibration is None:
            calibration = odometry_calibration(sweep)
            _store_calibration(path, sweep, calibration)
    for point in pending:
        record(runner.run(point, calibration), None)


def auto_batch(points: int, workers: int) -> int:
    """Points per task: enough that the scheduler's per-task cost is small beside short
    runs, few enough that each worker still gets :data:`TASKS_PER_WORKER` tasks (the
    load stays balanced and a lost worker loses little), at most :data:`MAX_BATCH`.
    """
    return max(1, min(MAX_BATCH, points // (TASKS_PER_WORKER * workers)))


def _on_dask(
    c: Any,
    sweep: Sweep,
    pending: list[Point],
    path: Path,
    record: Callable[[dict[str, Any], Any], None],
    n_workers: int,
    batch: int | None,
) -> None:
    distributed = _distributed()
    token = sweep.fingerprint()
    futures: dict[Any, list[Point]] = {}
    stored, calibration = True, None
    if sweep.kind == "scenario":
        plugin = _make_plugin(sweep)
        c.register_plugin(plugin)
        k = batch if batch is not None else auto_batch(len(pending), max(n_workers, 1))
        for i in range(0, len(pending), k):
            part = pending[i : i + k]
            key = f"wmra-{token}-{part[0].key}" + (f"-{len(part)}" if len(part) > 1 else "")
            futures[c.submit(_run_points, plugin.name, part, key=key, pure=False)] = part
    else:
        cached = _cached_calibration(path, sweep)
        stored = cached is not None
        if cached is None:
            calibration = c.submit(
                odometry_calibration, sweep, key=f"wmra-{token}-calibration", pure=False
            )
        else:
            calibration = c.scatter(cached, broadcast=True)
        for p in pending:
            sq = c.submit(_square_stage, sweep, p, key=f"wmra-{token}-{p.key}-square", pure=False)
            f = c.submit(
                _evaluate_stage, sweep, p, calibration, sq, key=f"wmra-{token}-{p.key}", pure=False
            )
            futures[f] = [p]
    try:
        for f in distributed.as_completed(list(futures)):
            part = futures.pop(f)
            if f.status == "finished":
                got = f.result()
                rows = got if isinstance(got, list) else [got]
            else:
                exc = f.exception()
                rows = [_error_row(p, f"{type(exc).__name__}: {exc}".splitlines()[0]) for p in part]
            if (
                not stored and calibration is not None and calibration.status == "finished"
            ):  # odometry: keep it for a resume
                _store_calibration(path, sweep, calibration.result())
                stored = True
            for row in rows:
                record(row, c)
    finally:
        if futures:
            c.cancel(list(futures))
