"""``wmra odometry square``, ``replay``, ``obstacle`` and ``checksum``: the pose-estimation
experiments and the checksums of their data sets.

They need the ``odometry`` extra (Open3D, filterpy), imported only when a command runs: a
missing package or system library is reported in one line. Recording (``square --bag``)
and ``replay`` also need the ``bags`` extra (docs/bags.md).
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from ..errors import WmraError
from ._common import _bags, _check_bag, _check_png, _setup_logging, _variant_path, _write_json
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
#: encoder counts per wheel revolution: DiffDrive takes any positive integer
_COUNTS = _integer(1)
#: obstacle runs over seeds: each is a calibration square and two runs (about a minute)
_SEEDS = _integer(1, 100)
#: the online registration rate: at most the camera's (one registration per frame)
_ONLINE_RATE = _real(0.0, 30.0, lo_open=True, unit="Hz")
_REGISTRATION_CHOICES = ("keyframe", "consecutive", "graph", "both", "all")
_REGISTRATION_HELP = (
    "against keyframes, each previous frame, or keyframes in a pose graph with loop "
    "closure ('both': keyframe and consecutive, 'all': the three; a list of documents)"
)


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


def _registrations(odo: Any, name: str) -> tuple[str, ...]:
    """--registration: one, "both" (keyframe and consecutive) or "all"."""
    if name == "all":
        return tuple(odo.REGISTRATIONS)
    return ("keyframe", "consecutive") if name == "both" else (name,)


def _check_outputs(args: argparse.Namespace, bags: tuple[str, ...] = ()) -> None:
    """The output names, before any work (``bags``: the options that write a bag)."""
    _check_png(args.plot)
    for option in bags:
        _check_bag(getattr(args, option), "--" + option.replace("_", "-"))
    if args.tum is not None and Path(args.tum).exists() and not Path(args.tum).is_dir():
        raise WmraError(f"--tum {args.tum!r}: a directory is needed, it is a file")


def _report(
    odo: Any, args: argparse.Namespace, calibration: Any, run_: Any, truth: bool, title: str
) -> int:
    """The JSON documents, tables, plots and TUM files of the square or a replay."""
    from ..odometry.tum import write_tum_set
    from ..viz.odometry_plots import plot_square

    modes = tuple(odo.MODES) if args.mode == "both" else (args.mode,)
    regs = _registrations(odo, args.registration)
    pairs = [(m, r) for m in modes for r in regs]
    if truth:
        docs = [odo.evaluate(calibration, run_, m, r, bias=args.encoder_bias) for m, r in pairs]
    else:
        docs = [_trajectories(odo, calibration, run_, m, r, args.encoder_bias) for m, r in pairs]
    for m, r in pairs:
        est = odo.estimate(calibration, run_, m, r, bias=args.encoder_bias)
        if args.plot is not None:
            target = _variant_path(args.plot, f"{m}-{r}", len(pairs) > 1)
            plot_square(run_.truth if truth else None, run_.t, est, target,
                        f"{title}, {m} ICP, {r} registration")  # fmt: skip
        if args.tum is not None:
            write_tum_set(args.tum, run_.t, est, run_.truth if truth else None, f"{m}-{r}-")
    if args.json != "-" and not args.quiet:
        for d in docs:
            sys.stdout.write(_odometry_table(d) if truth else _trajectory_table(d))
    _write_json(args.json, docs[0] if len(docs) == 1 else docs)
    return 0


def _trajectories(
    odo: Any, calibration: Any, run_: Any, mode: str, reg: str, bias: bool
) -> dict[str, Any]:
    """Without ground truth: each method's final pose and path length."""
    import numpy as np

    est = odo.estimate(calibration, run_, mode, reg, bias=bias)
    steps = run_.pipelines[(mode, reg)].arrays()
    methods = {}
    for name, p in est.items():
        methods[name] = {
            "final_pose": [float(v) for v in p[-1]],
            "path_length_m": float(np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))),
        }
    acc = steps["accepted"]
    return {
        "mode": mode,
        "registration": reg,
        "encoder_bias_model": bias,
        "ground_truth": False,
        "frames": len(run_.t),
        "duration_s": float(run_.t[-1] - run_.t[0]),
        "icp_accepted_fraction": float(acc.mean()) if acc.size else 0.0,
        "methods": methods,
    }


def _trajectory_table(doc: dict[str, Any]) -> str:
    lines = [
        f"replay: {doc['frames']} frames over {doc['duration_s']:.1f} s, {doc['mode']} ICP, "
        f"{doc['registration']} registration, no ground truth"
    ]
    for name, m in doc["methods"].items():
        x, y, phi = m["final_pose"]
        lines.append(
            f"  {name:<15} final ({x:.4f} m, {y:.4f} m, {math.degrees(phi):.2f} deg), "
            f"path {m['path_length_m']:.3f} m"
        )
    return "\n".join(lines) + "\n"


def _bag_module(name: str) -> Any:
    """``wmra.bags.<name>`` (record, replay): they need both the bags and odometry extras."""
    _bags()
    return importlib.import_module(f"wmra.bags.{name}")


def _cmd_odometry_square(args: argparse.Namespace) -> int:
    odo = _odometry()
    _check_outputs(args, ("bag", "calibration_bag"))
    _setup_logging(args.quiet)
    config = odo.SquareConfig(
        side=args.side,
        loops=args.loops,
        rate_hz=args.rate,
        resolution=args.resolution,
        seed=args.seed,
        clockwise=args.clockwise,
        online_rate_hz=args.online_rate,
    )
    modes = tuple(odo.MODES) if args.mode == "both" else (args.mode,)
    regs = _registrations(odo, args.registration)
    runs = []
    with ExitStack() as stack:
        # the bags are complete (renamed into place) only when both runs have finished
        for cfg, target in ((odo.calibration_config(config), args.calibration_bag),
                            (config, args.bag)):  # fmt: skip
            hook = None
            if target is not None:
                rec = _bag_module("record").SquareRecorder(
                    target, cfg, encoding=args.depth_encoding
                )
                hook = stack.enter_context(rec)
            runs.append(odo.run_square(cfg, modes=modes, registrations=regs,
                                       progress=not args.quiet, frame_hook=hook))  # fmt: skip
    calibration, run_ = runs
    if args.fusion_out is not None:
        from ..odometry.calibration import Calibration

        Calibration.learn(calibration, run_.pipelines, (False, True)).save(args.fusion_out)
    return _report(odo, args, calibration, run_, True, "square")


def _cmd_odometry_replay(args: argparse.Namespace) -> int:
    odo = _odometry()
    replay = _bag_module("replay")
    from ..odometry.calibration import Calibration

    _check_outputs(args)
    if (args.calibration is None) == (args.fusion is None):
        raise WmraError(
            "the EKF needs covariances learned against ground truth: give either "
            "--calibration BAG (a recording with ground truth) or --fusion FILE (written by "
            "wmra odometry square --fusion-out)"
        )
    if args.no_truth and args.truth is not None:
        raise WmraError("--truth and --no-truth exclude each other")
    _setup_logging(args.quiet)
    wheels = tuple(w.strip() for w in args.wheel_joints.split(","))
    if len(wheels) != 2 or not all(wheels):
        raise WmraError(f"--wheel-joints needs LEFT,RIGHT, got {args.wheel_joints!r}")
    drive = None
    if args.robot is not None:
        from dataclasses import replace

        from ..models import load_robot

        drive = replace(load_robot(args.robot).drive, counts_per_rev=args.counts_per_rev)
    elif args.urdf is not None:
        from ..robot.description import load_description

        drive = replay.drive_from_urdf(load_description(args.urdf), wheels, args.counts_per_rev)
    modes = tuple(odo.MODES) if args.mode == "both" else (args.mode,)
    regs = _registrations(odo, args.registration)
    options = replay.ReplayOptions(
        depth=args.depth,
        info=args.camera_info,
        joints=args.joints,
        truth=args.truth,
        truth_required=args.truth is not None,
        camera_frame=args.camera_frame,
        base_frame=args.base_frame,
        wheel_joints=(wheels[0], wheels[1]),
        drive=drive,
        counts_per_rev=args.counts_per_rev,
        no_truth=args.no_truth,
    )
    calibration: Any = None if args.fusion is None else Calibration.load(args.fusion)
    rep = replay.replay_square(args.bag, options, modes=modes, registrations=regs,
                               progress=not args.quiet)  # fmt: skip
    if calibration is None:
        cal = replay.replay_square(args.calibration, options, modes=modes,
                                   registrations=regs, progress=not args.quiet)  # fmt: skip
        if not cal.has_truth:
            raise WmraError(
                f"--calibration {args.calibration!r} has no ground truth to learn from "
                f"(topic {args.truth or _bag_module('record').TRUTH_TOPIC!r})"
            )
        calibration = cal.run
    if args.fusion_out is not None:
        if not isinstance(calibration, Calibration):
            calibration = Calibration.learn(calibration, rep.run.pipelines, (False, True))
        calibration.save(args.fusion_out)
    return _report(
        odo, args, calibration, rep.run, rep.has_truth, f"replay of {Path(args.bag).name}"
    )


def _cmd_odometry_obstacle(args: argparse.Namespace) -> int:
    odo = _odometry()
    from ..odometry.obstacle import ObstacleConfig, calibrate_for, run_obstacle
    from ..viz.odometry_plots import plot_obstacle

    _check_png(args.plot)
    _setup_logging(args.quiet)
    per_seed, first = [], None
    for seed in range(args.seed, args.seed + args.seeds):
        config = ObstacleConfig(
            motion=odo.SquareConfig(rate_hz=args.rate, resolution=args.resolution, seed=seed)
        )
        fusion = calibrate_for(config, progress=not args.quiet)
        runs = [run_obstacle(config, f, progress=not args.quiet) for f in (None, fusion)]
        first = first or (config, runs)
        docs = [{k: v for k, v in r.items() if k not in ("truth", "estimate", "grid")}
                for r in runs]  # fmt: skip
        per_seed.append({"seed": seed, "runs": docs})
        if args.json != "-" and not args.quiet:
            for d in docs:
                sys.stdout.write(
                    f"seed {seed} {d['control']:<12} map error "
                    f"{d['obstacle_placement_err_m']:.3f} m, final position error "
                    f"{d['final_pos_err_m']:.3f} m, heading {d['final_heading_err_deg']:.2f} deg, "
                    f"clearance {d['obstacle_clearance_m']:.3f} m\n"
                )
    assert first is not None
    config, runs = first
    doc: dict[str, Any] = {"goal": list(config.goal), "obstacle": list(config.obstacle)}
    if args.seeds == 1:
        doc["runs"] = per_seed[0]["runs"]
    else:
        doc["seeds"] = per_seed
        doc["summary"] = _obstacle_summary(per_seed)
    if args.plot is not None:
        plot_obstacle(runs, config.obstacle, config.obstacle_size[:2], config.goal, args.plot)
    _write_json(args.json, doc)
    return 0


#: the obstacle run's metrics summarised over seeds
_OBSTACLE_METRICS = (
    "obstacle_placement_err_m",
    "final_pos_err_m",
    "final_heading_err_deg",
    "obstacle_clearance_m",
)


def _obstacle_summary(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, sample sd, min and max of each metric per control over the seeds."""
    import statistics

    out: dict[str, Any] = {}
    for control in [d["control"] for d in per_seed[0]["runs"]]:
        entry = {}
        for name in _OBSTACLE_METRICS:
            xs = [float(d[name]) for s in per_seed for d in s["runs"] if d["control"] == control]
            entry[name] = {"mean": statistics.fmean(xs), "sd": statistics.stdev(xs),
                           "min": min(xs), "max": max(xs)}  # fmt: skip
        out[control] = entry
    return out


def _cmd_odometry_checksum(args: argparse.Namespace) -> int:
    odo = _odometry()
    _setup_logging(args.quiet)
    doc = odo.dataset_manifest()
    if args.json != "-" and not args.quiet:
        small = doc["small"]
        sys.stdout.write(
            f"small square ({small['frames']} frames): truth {small['truth'][:16]}, counts "
            f"{small['counts'][:16]}, depth {small['depth'][:16]}\n"
        )
        for seed, c in doc["full"]["seeds"].items():
            sys.stdout.write(
                f"full square, seed {seed} ({c['frames']} frames): truth {c['truth'][:16]}, "
                f"counts {c['counts'][:16]}\n"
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


def _add_outputs(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", metavar="FILE|-")
    parser.add_argument("--plot", metavar="FILE")
    parser.add_argument(
        "--tum", metavar="DIR", help="write the trajectories in TUM format (for evo) there"
    )
    parser.add_argument("--quiet", action="store_true")


def _add_replay(odo_sub: argparse._SubParsersAction[_Parser]) -> None:
    rp = odo_sub.add_parser(
        "replay", help="encoder odometry, ICP and the EKF on a ROS 2 bag (docs/bags.md)"
    )
    rp.add_argument("bag", metavar="BAG", help="a .mcap or .db3 file, or a rosbag2 directory")
    rp.add_argument(
        "--depth",
        metavar="TOPIC",
        default="/camera/depth/image_raw",
        help="depth images, 16UC1 [mm] or 32FC1 [m] (default %(default)s)",
    )
    rp.add_argument(
        "--camera-info",
        metavar="TOPIC",
        help="their CameraInfo (default: camera_info beside --depth)",
    )
    rp.add_argument(
        "--joints",
        metavar="TOPIC",
        default="/joint_states",
        help="JointState with the wheel positions (default %(default)s)",
    )
    rp.add_argument(
        "--truth",
        metavar="TOPIC",
        help="ground truth, PoseStamped or Odometry of base_footprint (default: "
        "/ground_truth/pose when the bag has it)",
    )
    rp.add_argument("--no-truth", action="store_true", help="ignore any ground truth")
    rp.add_argument(
        "--camera-frame",
        metavar="FRAME",
        help="the depth camera's frame (default: the images' frame_id)",
    )
    rp.add_argument(
        "--base-frame",
        metavar="FRAME",
        default="base_link",
        help="the platform frame, at axle height (default %(default)s)",
    )
    rp.add_argument(
        "--wheel-joints", metavar="LEFT,RIGHT", default="wheel_left_joint,wheel_right_joint"
    )
    geometry = rp.add_mutually_exclusive_group()
    geometry.add_argument(
        "--robot",
        metavar="NAME",
        help="wheel geometry of an embedded robot (default: the bag's /robot_description)",
    )
    geometry.add_argument("--urdf", metavar="FILE", help="wheel geometry of a URDF file")
    rp.add_argument(
        "--counts-per-rev",
        type=_COUNTS,
        default=2000,
        help=f"encoder counts per wheel revolution, {_COUNTS.range} (default 2000)",
    )
    rp.add_argument(
        "--calibration",
        metavar="BAG",
        help="a recording with ground truth to learn the EKF covariances on",
    )
    rp.add_argument(
        "--fusion",
        metavar="FILE",
        help="the covariances from wmra odometry square --fusion-out instead",
    )
    rp.add_argument("--fusion-out", metavar="FILE", help="write the covariances used (JSON)")
    rp.add_argument("--mode", choices=("offline", "online", "both"), default="offline")
    rp.add_argument(
        "--registration", choices=_REGISTRATION_CHOICES, default="keyframe", help=_REGISTRATION_HELP
    )
    rp.add_argument(
        "--encoder-bias",
        action="store_true",
        help="also fit the encoder's systematic error on the calibration",
    )
    _add_outputs(rp)
    rp.set_defaults(func=_cmd_odometry_replay)  # fmt: skip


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
        choices=_REGISTRATION_CHOICES,
        default="keyframe",
        help=_REGISTRATION_HELP,
    )
    _add_camera_options(sq)
    sq.add_argument("--clockwise", action="store_true")
    sq.add_argument(
        "--online-rate",
        type=_ONLINE_RATE,
        metavar="HZ",
        help=f"online ICP rate, {_ONLINE_RATE.range} (default: what this machine keeps up "
        "with, measured at start-up; give it to reproduce a run)",
    )
    sq.add_argument(
        "--encoder-bias",
        action="store_true",
        help="also fit the encoder's systematic error on the calibration run",
    )
    sq.add_argument(
        "--bag", metavar="FILE", help="record the run as a ROS 2 bag (.mcap), docs/bags.md"
    )
    sq.add_argument(
        "--calibration-bag", metavar="FILE", help="record the calibration run too (.mcap)"
    )
    sq.add_argument(
        "--depth-encoding",
        choices=("16UC1", "32FC1"),
        default="16UC1",
        help="of the recorded depth images: 16UC1 [mm] as a Kinect v1 driver (the default; "
        "the runs then register the millimetre frames) or 32FC1 [m]",
    )
    sq.add_argument(
        "--fusion-out",
        metavar="FILE",
        help="write the EKF covariances learned on the calibration run (JSON, for replay)",
    )
    _add_outputs(sq)
    sq.set_defaults(func=_cmd_odometry_square)
    _add_replay(odo_sub)
    ob = odo_sub.add_parser("obstacle", help="map, plan and drive around an obstacle")
    _add_camera_options(ob)
    ob.add_argument(
        "--seeds", type=_SEEDS, default=1, metavar="N",
        help=f"run seeds SEED ... SEED+N-1 and summarise them, {_SEEDS.range} (default 1)",
    )  # fmt: skip
    ob.add_argument("--json", metavar="FILE|-")
    ob.add_argument("--plot", metavar="FILE")
    ob.add_argument("--quiet", action="store_true")
    ob.set_defaults(func=_cmd_odometry_obstacle)
    ck = odo_sub.add_parser(
        "checksum",
        help="checksums of the simulated data sets (docs/results/odometry-dataset.json)",
    )
    ck.add_argument("--json", metavar="FILE|-")
    ck.add_argument("--quiet", action="store_true")
    ck.set_defaults(func=_cmd_odometry_checksum)
