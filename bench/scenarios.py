"""Whole-scenario wall time: every scenario and variant, min and median over repeats.

Usage: ``python -m bench.scenarios [--repeat 3] [--only NAME] [--json FILE|-]``.
Times are of :func:`wmra.scenarios.run` without a log file (the loop, the solver and the
per-step logging in memory), the robot loaded once beforehand.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time

import pinocchio as pin

import wmra
from wmra.scenarios import get_scenario, run, scenario_names, scenario_robot

from ._io import write_json


def measure(name: str, variant: str, repeat: int, solver: str = "auto") -> dict:
    """Time one scenario variant ``repeat`` times; one result row.

    ``min_loop_s`` is the run loop alone (the log's ``wall_time_s``: no build, no metrics).
    """
    sc = get_scenario(name)
    robot = scenario_robot(sc)
    times, loops = [], []
    steps = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = run(sc, variant, robot=robot, solver=solver)
        times.append(time.perf_counter() - t0)
        loops.append(result.log.meta["wall_time_s"])
        steps = result.metrics["steps"]
    best, median = min(times), statistics.median(times)
    return {
        "library": "wmra" if result.log.meta["solver"] == "fast" else "wmra-reference",
        "scenario": name,
        "variant": variant,
        "robot": sc.robot,
        "nv": robot.nv,
        "steps": steps,
        "min_s": best,
        "median_s": median,
        "min_us_per_step": 1e6 * best / steps,
        "min_loop_s": min(loops),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a table on stderr, optionally JSON."""
    parser = argparse.ArgumentParser(
        prog="python -m bench.scenarios", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", choices=scenario_names())
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    rows = []
    names = [args.only] if args.only else scenario_names()
    for name in names:
        for variant in get_scenario(name).variant_names:
            rows.append(measure(name, variant, max(1, args.repeat)))
            r = rows[-1]
            sys.stderr.write(
                f"{name:<16} {variant:<19} {r['steps']:>5} steps  min {r['min_s']:.3f} s  "
                f"median {r['median_s']:.3f} s  {r['min_us_per_step']:.0f} us/step\n"
            )
    doc = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "wmra": wmra.__version__,
        "pinocchio": pin.__version__,
        "rows": rows,
    }
    write_json(args.json, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
