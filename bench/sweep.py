"""What a Dask sweep costs beside the same points run one after the other (issue 18).

Usage::

    python -m bench.sweep [--n 200] [--scenario tiago-track] [--workers 2] [--seed 0]
                          [--repeats 1] [--json FILE|-]

It runs ``--n`` random starts (plus the nominal run) of one scenario three ways, in one
process, side by side:

1. **sequential**: ``run_sweep(..., workers=0)``, the points one after the other in this
   process (the kernels loaded once first, as a worker does);
2. **embedded**: ``run_sweep(..., workers=K)``, the default: a ``LocalCluster`` of K
   worker processes started for the sweep and closed after it (its start, the workers'
   imports and kernel loading all counted);
3. **warm cluster**: the same sweep on a ``LocalCluster`` started beforehand (``client=``)
   whose workers have run a small sweep already (wmra imported, kernels loaded): the
   per-point cost of the machinery alone, without the cluster's start.

Reported: each wall time, the ratio embedded ÷ sequential (the issue's target is ≤ 0.6
on 2 cores), and the machinery's overhead per point,
(K × wall − Σ point run time) / points, against a point's mean run time (target ≤ 10 %).
Each way writes its own results file in a temporary directory; the rows of the three are
checked equal (the metrics to 1e-12).
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import wmra
from wmra.sweep import Sweep, cpu_count, run_sweep

from ._io import write_json


def _same_rows(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> bool:
    if [r["key"] for r in a] != [r["key"] for r in b]:
        return False
    for ra, rb in zip(a, b, strict=True):
        for k, va in ra.get("metrics", {}).items():
            vb = rb["metrics"][k]
            if isinstance(va, float) and not (
                (math.isnan(va) and math.isnan(vb)) or abs(va - vb) <= 1e-12 * max(1.0, abs(va))
            ):
                return False
    return True


def _way(name: str, wall: float, result: Any, workers: int, startup: float = 0.0) -> dict[str, Any]:
    runs = [r["wall_s"] for r in result.rows if r.get("wall_s") is not None]
    n = len(result.rows)
    busy = sum(runs)
    k = max(workers, 1)
    return {
        "way": name,
        "workers": workers,
        "points": n,
        "wall_s": wall,
        "startup_s": startup,
        "point_mean_s": busy / n,
        "point_median_s": statistics.median(runs),
        "overhead_per_point_s": (k * wall - busy) / n,
        "overhead_share": (k * wall - busy) / busy,
    }


def measure(scenario: str, n: int, workers: int, seed: int, tmp: Path) -> dict[str, Any]:
    """One round of the three ways."""
    import dask
    import distributed

    from wmra.sweep.runner import EMBEDDED_CONFIG

    sweep = Sweep.starts(scenario, n, seed=seed)
    t0 = time.perf_counter()
    seq = run_sweep(sweep, tmp / "seq.jsonl", workers=0)
    t_seq = time.perf_counter() - t0
    t0 = time.perf_counter()
    emb = run_sweep(sweep, tmp / "embedded.jsonl", workers=workers)
    t_emb = time.perf_counter() - t0
    t0 = time.perf_counter()
    with dask.config.set(EMBEDDED_CONFIG):  # the embedded cluster's settings
        cluster = distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=40,
        )
    try:
        with distributed.Client(cluster) as client:
            client.wait_for_workers(workers)
            # the workers import wmra and load the kernels for a first, small sweep
            run_sweep(Sweep.starts(scenario, 2 * workers, seed=seed + 1), tmp / "prime.jsonl",
                      client=client)  # fmt: skip
            startup = time.perf_counter() - t0
            t0 = time.perf_counter()
            warm = run_sweep(sweep, tmp / "warm.jsonl", client=client)
            t_warm = time.perf_counter() - t0
    finally:
        cluster.close()
    ways = [
        _way("sequential", t_seq, seq, 0),
        _way("embedded", t_emb, emb, workers),
        _way("warm cluster", t_warm, warm, workers, startup),
    ]
    return {
        "ways": ways,
        "embedded_over_sequential": t_emb / t_seq,
        "warm_over_sequential": t_warm / t_seq,
        "rows_equal": _same_rows(seq.rows, emb.rows) and _same_rows(seq.rows, warm.rows),
        "errors": sum(r["status"] != "ok" for r in emb.rows),
    }


def table(doc: dict[str, Any]) -> str:
    """The rounds as a Markdown table."""
    lines = [
        "| round | way | workers | wall [s] | point mean [ms] | overhead per point [ms] "
        "| overhead ÷ point | ÷ sequential |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, rnd in enumerate(doc["rounds"]):
        seq = rnd["ways"][0]["wall_s"]
        for w in rnd["ways"]:
            lines.append(
                f"| {i + 1} | {w['way']} | {w['workers']} | {w['wall_s']:.2f} | "
                f"{1e3 * w['point_mean_s']:.1f} | {1e3 * w['overhead_per_point_s']:.2f} | "
                f"{100 * w['overhead_share']:.1f} % | {w['wall_s'] / seq:.2f} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """The command; returns the exit code."""
    p = argparse.ArgumentParser(prog="python -m bench.sweep", description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=200, help="random starts (default 200)")
    p.add_argument("--scenario", default="tiago-track")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=1, help="rounds of the three ways")
    p.add_argument("--json", metavar="FILE|-")
    args = p.parse_args(argv)
    if args.n < 1 or args.workers < 1 or args.repeats < 1:
        p.error("--n, --workers and --repeats must be >= 1")
    rounds = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            rounds.append(measure(args.scenario, args.n, args.workers, args.seed, Path(tmp)))
    doc = {
        "meta": {
            "scenario": args.scenario,
            "n": args.n,
            "workers": args.workers,
            "seed": args.seed,
            "cores": cpu_count(),
            "machine": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "wmra": wmra.__version__,
            "distributed": __import__("distributed").__version__,
        },
        "rounds": rounds,
    }
    out = sys.stderr if args.json == "-" else sys.stdout
    out.write(table(doc))
    write_json(args.json, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
