"""``wmra sweep``: many runs of a scenario, or of the odometry square, on Dask.

Every argument is checked before anything starts (fields, values, the scheduler's
address, the output names); the rows go to ``--out`` as points finish, and the same
command run again resumes (:mod:`wmra.sweep`).
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
from typing import Any

from ..errors import WmraError, choices
from ..scenarios import get_scenario, scenario_names
from ..sweep import StartConditions, Sweep, parse_grid, run_sweep, summarize, summary_table
from ._common import _check_png, _setup_logging, _write_json
from ._options import _integer, _Parser, _positive, _real

__all__ = ["add_sweep"]

#: the odometry square's name as a sweep target
ODOMETRY = "odometry-square"
_COUNT = _integer(1)
_WORKERS = _integer(0, note="0: in this process, without Dask")
_MARGIN = _real(0.0, 0.5, hi_open=True)
_SCHEDULER = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://[^\s:/]+(:\d{1,5})?/?$")


def _sweep_of(args: argparse.Namespace) -> Sweep:
    target = args.target
    valid = [*scenario_names(), ODOMETRY]
    if target not in valid:
        raise WmraError(f"unknown sweep target {target!r}; valid choices: {choices(valid)}")
    kinds = [k for k in ("starts", "seeds") if getattr(args, k)] or (["grid"] if args.grid else [])
    if len(kinds) != 1:
        raise WmraError("give exactly one of --starts N, --set FIELD=V1,V2,... and --seeds N")
    kind = kinds[0]
    if target == ODOMETRY:
        if kind != "seeds":
            raise WmraError(f"{ODOMETRY} sweeps over --seeds N")
        return _odometry_sweep(args)
    if kind == "seeds":
        raise WmraError(f"--seeds sweeps the odometry square: wmra sweep {ODOMETRY} --seeds N")
    if kind == "grid":
        if args.margin is not None or args.around is not None:
            raise WmraError("--margin and --around shape --starts, not a --set grid")
        return Sweep.grid(target, args.grid, variant=args.variant)
    if args.margin is not None and args.around is not None:
        raise WmraError("give --margin (random starts) or --around (perturbed starts), not both")
    fixed = parse_grid(get_scenario(target).with_variant(args.variant), args.grid or [])
    many = [name for name, values in fixed.items() if len(values) != 1]
    if many:
        raise WmraError(
            f"with --starts, --set gives one value per field (set for every start): {many[0]} "
            "has several; sweep a grid without --starts"
        )
    conditions = StartConditions(
        margin=0.3 if args.margin is None else args.margin,
        min_manipulability=args.min_manipulability,
        min_height=args.min_height,
    )
    overrides = {name: values[0] for name, values in fixed.items()}
    return Sweep.starts(
        target,
        args.starts,
        variant=args.variant,
        seed=args.seed,
        around=args.around,
        conditions=conditions,
        overrides=overrides,
    )


def _odometry_sweep(args: argparse.Namespace) -> Sweep:
    from .odometry import _odometry

    odo: Any = _odometry()  # type: ignore[no-untyped-call]  # one line when the extra is missing
    from .odometry import _registrations

    config = odo.SquareConfig(
        side=args.side, loops=args.loops, rate_hz=args.rate, resolution=args.resolution,
        online_rate_hz=args.online_rate,
    )  # fmt: skip
    modes = tuple(odo.MODES) if args.mode == "both" else (args.mode,)
    if "online" in modes and args.online_rate is None:
        raise WmraError(
            "--mode online needs --online-rate HZ (a rate measured by each worker would differ)"
        )
    regs = _registrations(odo, args.registration)
    return Sweep.seeds(args.seeds, seed=args.seed, config=config, mode=modes, registration=regs)


def _cmd_sweep(args: argparse.Namespace) -> int:
    if args.scheduler is not None:
        if args.workers is not None:
            raise WmraError("give --workers (an embedded cluster) or --scheduler, not both")
        if not _SCHEDULER.match(args.scheduler):
            raise WmraError(
                f"--scheduler {args.scheduler!r}: expected an address like tcp://HOST:PORT"
            )
    _check_png(args.plot)
    if args.workers != 0:
        from ..sweep.runner import _distributed

        _distributed()  # the one-line message when the sweep extra is missing
    sweep = _sweep_of(args)
    _setup_logging(args.quiet)
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.ERROR)
    logging.getLogger("wmra.scenarios.runner").setLevel(logging.WARNING)  # a line per point
    result = run_sweep(
        sweep,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.quiet,
        retry_errors=args.retry_errors,
    )
    summary = summarize(sweep, result.rows, tol=args.tol * 1e-3)
    summary["ran"], summary["skipped"] = result.ran, result.skipped
    summary["wall_s"], summary["workers"] = result.wall_s, result.workers
    summary["out"] = str(result.path)
    if args.plot is not None:
        from ..viz.sweep_plots import plot_sweep

        plot_sweep(sweep, result.rows, summary, args.plot)
    if args.json != "-" and not args.quiet:
        sys.stdout.write(summary_table(summary))
        sys.stdout.write(
            f"{result.ran} points run, {result.skipped} already in {result.path}, "
            f"{result.wall_s:.1f} s on {result.workers or 'no'} workers\n"
        )
    _write_json(args.json, summary)
    return 0


def add_sweep(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``sweep`` command to the top-level parser's commands."""
    from .odometry import (
        _LOOPS,
        _ONLINE_RATE,
        _RATE,
        _REGISTRATION_CHOICES,
        _REGISTRATION_HELP,
        _RESOLUTION,
        _SEED,
        _SIDE,
    )

    sw = sub.add_parser(
        "sweep",
        help="many runs at once on Dask: starts, a grid over fields, or odometry seeds",
        description="many runs of a scenario, or of the odometry square, on Dask",
    )
    sw.add_argument(
        "target",
        metavar="SCENARIO",
        help=f"a scenario ({', '.join(scenario_names())}) or {ODOMETRY}",
    )
    sw.add_argument("--variant", help="the scenario's variant (default: its default)")
    pts = sw.add_argument_group("points (one of)")
    pts.add_argument(
        "--starts",
        type=_COUNT,
        metavar="N",
        help="N start configurations (uniform random unless --around)",
    )
    pts.add_argument(
        "--set",
        dest="grid",
        action="append",
        metavar="FIELD=V1,V2,...",
        help="a grid over a scenario field (dotted for nested: gains.gpm=1,5,10); "
        "repeat for a product; with --starts, one value, set for every start",
    )
    pts.add_argument(
        "--seeds", type=_COUNT, metavar="N", help=f"N seeds of the odometry square ({ODOMETRY})"
    )
    st = sw.add_argument_group("starts")
    st.add_argument(
        "--margin",
        type=_MARGIN,
        default=None,
        help=f"share of each joint range left out at each end, {_MARGIN.range} (default 0.3)",
    )
    st.add_argument(
        "--around",
        type=_positive("deg"),
        default=None,
        metavar="DEG",
        help="perturb the scenario's own start by up to +-DEG per joint (mm for a prismatic one)",
    )
    st.add_argument(
        "--min-manipulability",
        type=_real(0.0),
        default=0.03,
        help="arm manipulability of a random start, at least (default 0.03)",
    )
    st.add_argument(
        "--min-height",
        type=_real(0.0),
        default=0.1,
        help="tool height above the floor of a random start [m] (default 0.1)",
    )
    sw.add_argument(
        "--seed",
        type=_SEED,
        default=0,
        help=f"seed of the starts or the first odometry seed, {_SEED.range}",
    )
    odo = sw.add_argument_group(ODOMETRY)
    odo.add_argument("--loops", type=_LOOPS, default=1, help=f"{_LOOPS.range} (default 1)")
    odo.add_argument("--side", type=_SIDE, default=2.0, help=f"[m], {_SIDE.range} (default 2)")
    odo.add_argument("--rate", type=_RATE, default=30.0, help=f"{_RATE.range} (default 30)")
    odo.add_argument(
        "--resolution",
        type=_RESOLUTION,
        default=1.0,
        help=f"of the camera's 640x480, {_RESOLUTION.range} (default 1)",
    )
    odo.add_argument(
        "--mode", choices=("offline", "online", "both"), default="offline", help="ICP offline "
        "(every frame), online (needs --online-rate) or both, evaluated on the same squares"
    )  # fmt: skip
    odo.add_argument(
        "--registration", choices=_REGISTRATION_CHOICES, default="keyframe",
        help=_REGISTRATION_HELP,
    )  # fmt: skip
    odo.add_argument(
        "--online-rate", type=_ONLINE_RATE, metavar="HZ",
        help=f"the online ICP rate, {_ONLINE_RATE.range} (a sweep fixes it: a measured rate "
        "would differ between workers)",
    )  # fmt: skip
    where = sw.add_argument_group("where")
    where.add_argument(
        "--workers",
        type=_WORKERS,
        default=None,
        metavar="K",
        help="worker processes of the embedded Dask cluster (default: one per "
        "core; 0: in this process)",
    )
    where.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run on this Dask scheduler's workers instead",
    )
    sw.add_argument(
        "--out",
        required=True,
        metavar="FILE",
        help="results file (JSON lines), appended as points finish; run the same "
        "command again to resume",
    )
    sw.add_argument(
        "--retry-errors", action="store_true", help="run the points whose row is an error again"
    )
    sw.add_argument(
        "--tol", type=_positive("mm"), default=1.0, help="the tool-error bound [mm] (default 1)"
    )
    sw.add_argument("--plot", metavar="FILE.png", help="the figure")
    sw.add_argument("--json", metavar="FILE|-", help="write the summary as JSON ('-': stdout)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    sw.set_defaults(func=_cmd_sweep)
