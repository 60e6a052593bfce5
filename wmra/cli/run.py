"""``wmra scenarios``, ``wmra run`` and ``wmra demo``: the simulated experiments.

``run`` writes a scenario's metrics (a table, JSON), its run log and its figures, for one
variant or all of them; ``demo`` runs the WMRA dual trajectory and writes its figure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import WmraError, choices
from ..scenarios import get_scenario, metrics_table, run, scenario_names, why_not_met
from ..scenarios.log import LOG_FORMATS
from ..solver.stack import BOUNDS
from ..viz.plots import plot_policies, plot_run, plot_variants
from ._common import _bags, _check_bag, _check_png, _setup_logging, _variant_path, _write_json
from ._options import _Parser

__all__ = ["add_demo", "add_export", "add_run", "add_scenarios"]


def _cmd_scenarios(args: argparse.Namespace) -> int:
    out = sys.stdout.write
    for name in scenario_names():
        sc = get_scenario(name)
        variants = ", ".join(
            v + (" (default)" if v == sc.default_variant else "") for v in sc.variant_names
        )
        out(f"{name:<16} {sc.robot:<5} {sc.chapter:<15} {sc.title}\n")
        out(f"{'':<16} variants: {variants}\n")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    sc = get_scenario(args.scenario)
    if args.variant == "all":
        variants = list(sc.variant_names)
    else:
        sc.with_variant(args.variant)  # validates the name before any work
        variants = [args.variant]
    if args.log is not None and Path(args.log).suffix.lower() not in LOG_FORMATS:
        raise WmraError(
            f"--log {args.log!r}: unknown format; valid choices: {choices(LOG_FORMATS)}"
        )
    _check_png(args.plot)
    _check_bag(args.bag)
    _setup_logging(args.quiet)
    many = len(variants) > 1
    both = args.bounds == "both"
    policies: list[str | None] = ["seed", "sns"] if both else [args.bounds]
    results = []
    for v in variants:
        logs = []
        for bounds in policies:
            overrides: dict[str, Any] = {}
            if bounds is not None:
                overrides["bounds"] = bounds
            if args.no_accelerations:
                overrides["accelerations"] = False
            name = (v or "default") + (f"-{bounds}" if both else "")
            result = run(
                sc,
                v,
                log_path=_variant_path(args.log, name, many or both),
                progress=not args.quiet,
                **overrides,
            )
            results.append(result)
            logs.append(result.log)
            if args.bag is not None:
                target = _variant_path(args.bag, name, many or both)
                _bags().export_log(result.log, target, robot=result.setup.robot)
            if args.plot is not None and not both:
                label = result.metrics["variant"] or "run"
                plot_run(result.log, _variant_path(args.plot, label, many))
        if both and args.plot is not None:
            plot_policies(logs, _variant_path(args.plot, v or "default", many))
    docs = [r.metrics for r in results]
    if args.json != "-" and not args.quiet:
        labelled = [{**d, "variant": f"{d['variant'] or 'default'} {d['bounds']}"} for d in docs]
        sys.stdout.write(metrics_table(labelled if both else docs))
        for d, r in zip(labelled, results, strict=True):  # why a level was not met, if one
            for line in why_not_met(r.log):
                sys.stdout.write(f"{d['variant']}: {line}\n" if many or both else line + "\n")
    if many and args.plot is not None and not both:
        plot_variants([r.log for r in results], args.plot, measure=_measure(sc))
    _write_json(args.json, docs if (many or both) else docs[0])
    return 0


def _measure(sc: Any) -> str:
    return sc.gains.measure


def _cmd_demo(args: argparse.Namespace) -> int:
    # the WMRA dual trajectory of §8.3.1 / §9.6.1, end-effector first, all terms
    _setup_logging(True)
    result = run("wmra-spherical", "ee-first-all", progress=not args.quiet)
    sys.stdout.write(metrics_table(result.metrics))
    plot = plot_run(result.log, args.plot)
    sys.stdout.write(f"plot written to {plot}\n")
    return 0


def add_scenarios(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``scenarios`` command to the top-level parser's commands."""
    scen = sub.add_parser("scenarios", help="list the scenarios and their variants")
    scen.set_defaults(func=_cmd_scenarios)


def add_run(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``run`` command to the top-level parser's commands."""
    runp = sub.add_parser("run", help="run a scenario: metrics, log and plots")
    runp.add_argument("scenario", metavar="SCENARIO", help=f"one of {', '.join(scenario_names())}")
    runp.add_argument(
        "--variant", metavar="V", help="variant name, or 'all' (default: the scenario's)"
    )
    runp.add_argument("--json", metavar="FILE|-", help="write the metrics as JSON ('-': stdout)")
    runp.add_argument("--plot", metavar="FILE", help="write the figure (PNG)")
    runp.add_argument("--log", metavar="FILE", help="write the run log (.npz or .csv)")
    runp.add_argument(
        "--bag",
        metavar="FILE",
        help="write the run as a ROS 2 bag (.mcap; needs the 'bags' extra), docs/bags.md",
    )
    runp.add_argument(
        "--bounds",
        choices=(*BOUNDS, "both"),
        help="how the limits are met: 'sns' (saturation in the null space, the default) or "
        "'seed' (the dissertation's policy); 'both': each variant under both, the figure "
        "side by side",
    )
    runp.add_argument(
        "--no-accelerations",
        action="store_true",
        help="under --bounds sns: no joint or platform acceleration bounds",
    )
    runp.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    runp.set_defaults(func=_cmd_run)


def _cmd_export(args: argparse.Namespace) -> int:
    bags = _bags()
    from ..scenarios.log import RunLog

    _check_bag(args.bag, "BAG")
    _setup_logging(args.quiet)
    log = RunLog.load(args.log)
    path = bags.export_log(log, args.bag)
    if not args.quiet:
        sys.stdout.write(f"{log.rows} rows of {args.log} written to {path}\n")
    return 0


def add_export(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``export`` command to the top-level parser's commands."""
    exp = sub.add_parser(
        "export", help="write a run log (.npz or .csv) as a ROS 2 bag (.mcap), docs/bags.md"
    )
    exp.add_argument("log", metavar="LOG", help="a run log of wmra run or wmra hw run")
    exp.add_argument("bag", metavar="BAG", help="the bag to write (.mcap)")
    exp.add_argument("--quiet", action="store_true")
    exp.set_defaults(func=_cmd_export)


def add_demo(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``demo`` command to the top-level parser's commands."""
    demo = sub.add_parser("demo", help="wmra-spherical, end-effector first, all terms")
    demo.add_argument("--plot", metavar="FILE", default="wmra-demo.png", help="figure (PNG)")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cmd_demo)
