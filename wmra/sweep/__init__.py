"""Sweeps: many runs of a scenario (or of the odometry square) at once, on Dask.

A :class:`Sweep` is a scenario and a set of points: start configurations
(:meth:`Sweep.starts`), a grid over scenario fields (:meth:`Sweep.grid`) or odometry
seeds (:meth:`Sweep.seeds`). :func:`run_sweep` runs them on Dask distributed, an
embedded ``LocalCluster`` by default or any scheduler given, appending one row per
point to a results file as points finish, so an interrupted sweep keeps its rows and
resumes where it stopped. :func:`summarize` says how many points meet their bounds.

Dask is the ``sweep`` extra (``pip install "wmra[sweep]"``), imported only when a sweep
runs on it: building sweeps, reading results and ``run_sweep(..., workers=0)`` (in this
process) work without it.

>>> from wmra.sweep import Sweep, run_sweep, summarize
>>> sweep = Sweep.starts("tiago-track", 8, seed=1)
>>> result = run_sweep(sweep, "starts.jsonl", workers=2)  # doctest: +SKIP
>>> summarize(sweep, result.rows)["within_bound"]  # doctest: +SKIP
"""

from .errors import SweepError
from .points import Point, StartConditions, apply_overrides, parse_grid, perturb_start, random_start
from .results import ResultsFile, read_results
from .runner import SweepRun, cpu_count, run_sweep
from .summary import DEFAULT_TOL, summarize, summary_table
from .sweep import NOMINAL, OdometrySpec, PointRunner, Sweep

__all__ = [
    "DEFAULT_TOL",
    "NOMINAL",
    "OdometrySpec",
    "Point",
    "PointRunner",
    "ResultsFile",
    "StartConditions",
    "Sweep",
    "SweepError",
    "SweepRun",
    "apply_overrides",
    "cpu_count",
    "parse_grid",
    "perturb_start",
    "random_start",
    "read_results",
    "run_sweep",
    "summarize",
    "summary_table",
]
