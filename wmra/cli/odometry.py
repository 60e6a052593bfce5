"""``wmra odometry square`` and ``wmra odometry obstacle``: the pose-estimation experiments.

They need the ``odometry`` extra (Open3D, filterpy), imported only when a command runs: a
missing package or system library is reported in one line.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any

from ..errors import WmraError
from ._common import _check_png, _setup_logging, _variant_path, _write_json
from ._options import _integer, _Parser, _print_help, _real

__all__ = ["add_odometry"]

# The ranges that the code downstream supports (SquareConfig and its run, the camera); each
# option's help and error message show its range.
#: the square's side: the 5 m room (wmra.odometry.sensor.build_room, x and y from -1.5 m to
#: 3.5 m) has its furniture from 2.9 m; the true path overshoots the corners by up to 12 %
#: of the side (wheel errors), and the platform is 0.56 m wide
_SIDE = _real(0.0, 2.2, lo_open=True, unit="m")
#: rotate-then-translate control (gains 2-3 1/s) does not settle below about 1.6 Hz (the
#: run then stops after 100000 frames); a Kinect v1 delivers at most 30 frames/s
_RATE = _real(2.0, 30.0, unit="Hz")
#: a fraction of the Kinect's 640x480 (it only scales down); below 0.25 (160x120) the
#: online registration gets fewer than the 50 points that ICP needs
_RESOLUTION = _real(0.25, 1.0)
#: run_square stops after 100000 frames; a loop of the largest square at the highest rate
#: takes about 2100
_LOOPS = _integer(1, 40)
_SEED = _integer(0)  # numpy's generators take seeds >= 0 (the calibration run: seed + 1000)


def _odometry_missing(exc: ImportError | OSError) -> str:
    """What to tell a user whose ``import wmra.odometry`` failed, in one line."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if "shared object" in text or "cannot open" in text or isinstance(exc, OSError):
        # the packages are there, a system library is not (Open3D needs libusb-1.0)
        lib = text.split(":", 1)[0].strip()
        return (
            f"the odometry commands cannot load the system library {lib} ({text}); "
            "on Debian or Ubuntu: apt-get install libusb-1.0-0"
        )
    return (
        f"the odometry commands need the 'odometry' extra ({exc.name or text} is missing): "
        "pip install 'wmra[odometry]'"
    )


def _odometry():
    try:
        from .. import odometry

        # wmra.odometry imports these only where it uses them: load them now, so that a
        # missing one is the one-line message here and not a traceback mid-run
        importlib.import_module("open3d")
        importlib.import_module("filterpy.kalman")
    except (ImportError, OSError) as exc:  # open3d / filterpy, or a system library missing
        raise WmraError(_odometry_missing(exc)) from None
    return odometry


def _cmd_odometry_square(args: argparse.Namespace) -> int:
    odo = _odometry()
    from ..viz.odometry_plots import plot_square

    _check_png(args.plot)
    _setup_logging(args.quiet)
    config = odo.SquareConfig(
        side=args.side,
        loops=args.loops,
        rate_hz=args.rate,
        resolution=args.resolution,
        seed=args.seed,
        clockwise=args.clockwise,
    )
    modes = tuple(odo.MODES) if args.mode == "both" else (args.mode,)
    regs = tuple(odo.REGISTRATIONS) if args.registration == "both" else (args.registration,)
    calibration = odo.run_square(
        odo.calibration_config(config), modes=modes, registrations=regs, progress=not args.quiet
    )
    run_ = odo.run_square(config, modes=modes, registrations=regs, progress=not args.quiet)
    pairs = [(m, r) for m in modes for r in regs]
    docs = [odo.evaluate(calibration, run_, m, r, bias=args.encoder_bias) for m, r in pairs]
    if args.plot is not None:
        for m, r in pairs:
            target = _variant_path(args.plot, f"{m}-{r}", len(pairs) > 1)
            est = odo.estimate(calibration, run_, m, r, bias=args.encoder_bias)
            plot_square(run_.truth, run_.t, est, target, f"square, {m} ICP, {r} registration")
    if args.json != "-" and not args.quiet:
        for d in docs:
            sys.stdout.write(_odometry_table(d))
    _write_json(args.json, docs[0] if len(docs) == 1 else docs)
    return 0


def _cmd_odometry_obstacle(args: argparse.Namespace) -> int:
    odo = _odometry()
    from ..odometry.obstacle import ObstacleConfig, calibrate_for, run_obstacle
    from ..viz.odometry_plots import plot_obstacle

    _check_png(args.plot)
    _setup_logging(args.quiet)
    config = ObstacleConfig(
        motion=odo.SquareConfig(rate_hz=args.rate, resolution=args.resolution, seed=args.seed)
    )
    fusion = calibrate_for(config, progress=not args.quiet)
    runs = [run_obstacle(config, f, progress=not args.quiet) for f in (None, fusion)]
    docs = [{k: v for k, v in r.items() if k not in ("truth", "estimate", "grid")} for r in runs]
    doc = {"goal": list(config.goal), "obstacle": list(config.obstacle), "runs": docs}
    if args.plot is not None:
        plot_obstacle(runs, config.obstacle, config.obstacle_size[:2], config.goal, args.plot)
    if args.json != "-" and not args.quiet:
        for d in docs:
            sys.stdout.write(
                f"{d['control']:<12} map error {d['obstacle_placement_err_m']:.3f} m, final "
                f"position error {d['final_pos_err_m']:.3f} m, heading "
                f"{d['final_heading_err_deg']:.2f} deg, "
                f"clearance {d['obstacle_clearance_m']:.3f} m\n"
            )
    _write_json(args.json, doc)
    return 0


def _odometry_table(doc: dict[str, Any]) -> str:
    lines = [
        f"square: {doc['distance_m']:.2f} m, {doc['rotation_deg']:.0f} deg, "
        f"{doc['frames']} frames, {doc['mode']} ICP at {doc['icp_rate_hz']:.1f} Hz, "
        f"{doc['registration']} registration"
    ]
    lines.append(
        f"  {'method':<15} {'final [m]':>10} {'[%]':>7} {'max [m]':>9} "
        f"{'heading [deg]':>14} {'[%]':>7} {'APE rmse [m]':>13}"
    )
    for name, m in doc["methods"].items():
        lines.append(
            f"  {name:<15} {m['final_pos_err_m']:>10.4f} {m['final_pos_err_pct']:>7.2f} "
            f"{m['max_pos_err_m']:>9.4f} {m['final_heading_err_deg']:>14.2f} "
            f"{m['heading_err_pct']:>7.2f} {m['ape_rmse_m']:>13.4f}"
        )
    return "\n".join(lines) + "\n"


def _add_camera_options(parser: argparse.ArgumentParser) -> None:
    """--rate, --resolution and --seed of the odometry experiments (a SquareConfig)."""
    parser.add_argument(
        "--rate",
        type=_RATE,
        default=30.0,
        help=f"camera and control rate, {_RATE.range} (default 30)",
    )
    parser.add_argument(
        "--resolution",
        type=_RESOLUTION,
        default=1.0,
        help=f"of the camera's 640x480, {_RESOLUTION.range} (0.5: 320x240)",
    )
    parser.add_argument("--seed", type=_SEED, default=0, help=f"random seed, {_SEED.range}")


def add_odometry(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``odometry`` command and its experiments to the top-level parser's commands."""
    odo = sub.add_parser("odometry", help="pose-estimation experiments (ch. 7)")
    odo_sub = odo.add_subparsers(dest="experiment", parser_class=_Parser, metavar="EXPERIMENT")
    odo.set_defaults(func=_print_help(odo))
    sq = odo_sub.add_parser("square", help="square path: encoder vs ICP vs EKF")
    sq.add_argument(
        "--loops", type=_LOOPS, default=5, help=f"loops of the square, {_LOOPS.range} (default 5)"
    )
    sq.add_argument("--side", type=_SIDE, default=2.0, help=f"side, {_SIDE.range} (default 2)")
    sq.add_argument("--mode", choices=("offline", "online", "both"), default="offline")
    sq.add_argument(
        "--registration",
        choices=("keyframe", "consecutive", "both"),
        default="keyframe",
        help="against keyframes or each previous frame ('both': a list of documents)",
    )
    _add_camera_options(sq)
    sq.add_argument("--clockwise", action="store_true")
    sq.add_argument(
        "--encoder-bias",
        action="store_true",
        help="also fit the encoder's systematic error on the calibration run",
    )
    sq.add_argument("--json", metavar="FILE|-")
    sq.add_argument("--plot", metavar="FILE")
    sq.add_argument("--quiet", action="store_true")
    sq.set_defaults(func=_cmd_odometry_square)
    ob = odo_sub.add_parser("obstacle", help="map, plan and drive around an obstacle")
    _add_camera_options(ob)
    ob.add_argument("--json", metavar="FILE|-")
    ob.add_argument("--plot", metavar="FILE")
    ob.add_argument("--quiet", action="store_true")
    ob.set_defaults(func=_cmd_odometry_obstacle)
