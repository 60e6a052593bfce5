"""The ``wmra`` command.

Degrees and the dissertation's conventions only at this edge: arm angles and the platform
heading are given in degrees on the command line; everything printed as JSON is in metres
and radians.

Bad input prints one line ``wmra: error: ...`` on stderr and exits with code 2. Every
numeric option is range-checked by its argparse ``type=`` before any work, and negative
numbers are accepted in the natural form (``--base -1.2,2,-30``, ``--seed -1``).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from . import __version__
from .errors import WmraError, choices
from .models import load_robot, robot_names
from .scenarios import get_scenario, metrics_table, run, scenario_names
from .scenarios.log import LOG_FORMATS
from .viz.plots import plot_run, plot_variants

__all__ = ["main"]

EXIT_USAGE = 2


#: a value that argparse would take for an option: a negative number or a list starting with one
_NEGATIVE_VALUE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit code 2.

    It also remembers, from the actions that the public ``add_argument`` and
    ``add_subparsers`` calls return, its options, which of them take one value, and its
    commands (for :func:`_attach_negative_values`).

    Attributes:
        option_names: Every option string (``--rate``, ``-h``, ...).
        value_options: The options that take one value, with their actions.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.option_names: set[str] = set()
        self.value_options: dict[str, argparse.Action] = {}
        self._commands: argparse.Action | None = None
        super().__init__(*args, **kwargs)  # adds --help through add_argument

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        action = super().add_argument(*args, **kwargs)
        self._remember(action)
        return action

    def add_argument_group(self, *args: Any, **kwargs: Any) -> Any:
        return self._recording(super().add_argument_group(*args, **kwargs))

    def add_mutually_exclusive_group(self, **kwargs: Any) -> Any:
        return self._recording(super().add_mutually_exclusive_group(**kwargs))

    def add_subparsers(self, **kwargs: Any) -> Any:
        self._commands = super().add_subparsers(**kwargs)
        return self._commands

    @property
    def commands(self) -> dict[str, _Parser]:
        """The parsers of this parser's commands, by name."""
        found = {} if self._commands is None else dict(self._commands.choices or {})
        return {name: p for name, p in found.items() if isinstance(p, _Parser)}

    def value_option(self, token: str) -> bool:
        """Whether ``token`` names an option that takes one value (or abbreviates one)."""
        if token in self.option_names:
            return token in self.value_options
        if not (self.allow_abbrev and token.startswith("--")):
            return False
        matches = [o for o in self.option_names if o.startswith(token)]
        return len(matches) == 1 and matches[0] in self.value_options

    def _remember(self, action: argparse.Action) -> None:
        self.option_names.update(action.option_strings)
        if action.nargs in (None, 1, "?"):
            self.value_options.update(dict.fromkeys(action.option_strings, action))

    def _recording(self, group: Any) -> Any:
        add = group.add_argument

        def add_argument(*args: Any, **kwargs: Any) -> argparse.Action:
            action = add(*args, **kwargs)
            self._remember(action)
            return action

        group.add_argument = add_argument
        return group


def _attach_negative_values(parser: _Parser, argv: Sequence[str]) -> list[str]:
    """Rewrite ``--opt -1.2,2`` as ``--opt=-1.2,2`` where ``--opt`` takes one value.

    argparse reads a value that starts with '-' as an option (``--base -1.2,2,-30``:
    "expected one argument") unless it is a plain negative number, and what counts as
    one differs between Python versions. The (sub)parser is followed through the command
    names, so each word is looked up among the options of the command it belongs to.
    """
    out: list[str] = []
    current = parser
    words = list(argv)
    i = 0
    while i < len(words):
        word = words[i]
        if word == "--":  # the rest is positional
            out.extend(words[i:])
            break
        if current.value_option(word) and i + 1 < len(words):
            value = words[i + 1]
            if _NEGATIVE_VALUE.match(value):
                out.append(f"{word}={value}" if word.startswith("--") else word + value)
            else:
                out.extend((word, value))  # a value, even if it is a command's name
            i += 2
            continue
        if not word.startswith("-"):
            current = current.commands.get(word, current)
        out.append(word)
        i += 1
    return out


@dataclass(frozen=True)
class _Number:
    """An argparse ``type=``: a finite number (or an integer) in a range.

    Out of range, not a number, NaN or infinite, it raises the one-line message
    ``must be a finite number in (0, 350], got '-3'`` (argparse prefixes the option).

    Args:
        lo: Lower bound (None: none).
        hi: Upper bound (None: none).
        lo_open: The lower bound itself is out of range.
        hi_open: The upper bound itself is out of range.
        unit: Unit, shown after the range.
        integer: Integers only.
        note: Shown after the range, e.g. ``0: any free port``.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    integer: bool = False
    note: str = ""

    @property
    def range(self) -> str:
        """The valid range as text: ``in [2, 30] [Hz]``, ``> 0 [s]``."""
        if self.lo is not None and self.hi is not None:
            text = (
                f"in {'(' if self.lo_open else '['}{self.lo:g}, "
                f"{self.hi:g}{')' if self.hi_open else ']'}"
            )
        elif self.lo is not None:
            text = f"{'>' if self.lo_open else '>='} {self.lo:g}"
        elif self.hi is not None:
            text = f"{'<' if self.hi_open else '<='} {self.hi:g}"
        else:
            text = ""
        unit = f" [{self.unit}]" if self.unit else ""
        note = f" ({self.note})" if self.note else ""
        return f"{text}{unit}{note}".strip()

    def contains(self, value: float) -> bool:
        """Whether a (finite) value is in the range."""
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        return self.hi is None or not (value >= self.hi if self.hi_open else value > self.hi)

    def __call__(self, text: str) -> float | int:
        what = "an integer" if self.integer else "a finite number"
        try:
            value: float | int = int(text) if self.integer else float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and self.contains(value)):
            raise argparse.ArgumentTypeError(f"must be {what} {self.range}, got {text!r}")
        return value


def _real(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> _Number:
    """A finite float in [lo, hi] (``lo_open`` / ``hi_open``: without that end)."""
    return _Number(lo, hi, lo_open, hi_open, unit)


def _positive(unit: str = "") -> _Number:
    """A finite float > 0."""
    return _Number(0.0, lo_open=True, unit=unit)


def _integer(lo: int | None = None, hi: int | None = None, *, note: str = "") -> _Number:
    """An integer in [lo, hi]."""
    return _Number(lo, hi, integer=True, note=note)


def _port(any_port: bool = False) -> _Number:
    """A TCP port: 1-65535, or 0-65535 where 0 asks the system for any free port."""
    return _integer(0 if any_port else 1, 65535, note="0: any free port" if any_port else "")


_CONNECT_PORT = _port()

# The ranges that the code downstream supports (SquareConfig and its run, the camera, the
# Galil limits); each option's help and error message show its range.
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
#: the supervisor's wheel cap (the drive's 10 rad/s) times the time scale, in counts/s
#: through the 19.7:1 gearbox and 2000 counts/rev, must stay within Galil's JG range
#: (22e6 counts/s): at most 350x (the arm's joints allow 460x)
_TIME_SCALE = _real(0.0, 350.0, lo_open=True)


def _write_json(target: str | None, doc: Any) -> None:
    """Write a JSON document to a file, or to stdout for '-'; nothing for None."""
    if target is None:
        return
    text = json.dumps(doc, indent=2) + "\n"
    if target == "-":
        sys.stdout.write(text)
    else:
        Path(target).write_text(text, encoding="utf-8")


def _check_png(path: str | None, option: str = "--plot") -> None:
    if path is not None and Path(path).suffix.lower() != ".png":
        raise WmraError(f"{option} {path!r}: the image is written as PNG; use a .png name")


def _pixels(text: str) -> tuple[int, int]:
    """An argparse ``type=``: ``WxH`` in pixels, each in [16, 8192] (headless Chromium)."""
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit() or not (16 <= int(w) <= 8192 >= int(h) >= 16):
        raise argparse.ArgumentTypeError(
            f"must be WxH with W and H in [16, 8192] [px], got {text!r}"
        )
    return int(w), int(h)


def _floats(text: str, what: str) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise WmraError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise WmraError(f"{what} must be finite numbers, got {text!r}")
    return values


def _fk_document(robot_name: str, arm_deg: list[float] | None, base: list[float]) -> dict:
    robot = load_robot(robot_name)
    if arm_deg is not None and len(arm_deg) != robot.n:
        raise WmraError(
            f"--arm needs {robot.n} angles for {robot_name} (joints "
            f"{', '.join(robot.arm_joints)}), got {len(arm_deg)}"
        )
    if len(base) != 3:
        raise WmraError(f"--base needs X,Y,PHI_DEG (3 values), got {len(base)}")
    arm = robot.home if arm_deg is None else np.deg2rad(arm_deg)
    state = robot.state(arm, [base[0], base[1], math.radians(base[2])])
    kin = robot.forward(state)
    T = kin.T_world_ee
    J = kin.J_world_ee
    return {
        "robot": robot_name,
        "dof": robot.nv,
        "arm_joints": list(robot.arm_joints),
        "arm": state.arm.tolist(),
        "ee": {"position": T.translation.tolist(), "rotation": T.rotation.tolist()},
        "platform": {"x": state.x, "y": state.y, "phi": state.phi},
        "jacobian": J.tolist(),
        "columns": [*robot.arm_joints, "S_dot", "phi_dot"],
        "manipulability": kin.manipulability(),
    }


def _print_table(doc: dict[str, Any]) -> None:
    out = sys.stdout.write
    out(f"robot {doc['robot']}: {doc['dof']} DoF ({len(doc['arm'])} arm joints + S, phi)\n")
    arm = ", ".join(f"{math.degrees(a):.2f}" for a in doc["arm"])
    out(f"arm joints [deg]: {arm}\n")
    p = doc["platform"]
    phi_deg = math.degrees(p["phi"])
    out(f"platform: x = {p['x']:.4f} m, y = {p['y']:.4f} m, phi = {phi_deg:.2f} deg\n")
    x, y, z = doc["ee"]["position"]
    out(f"end-effector position [m]: x = {x:.4f}, y = {y:.4f}, z = {z:.4f}\n")
    out("end-effector rotation (world):\n")
    for row in doc["ee"]["rotation"]:
        out("  " + "  ".join(f"{v:+.4f}" for v in row) + "\n")
    cols = doc["columns"]
    width = max(9, *(len(c) for c in cols))
    out("end-effector Jacobian J_GE (world-aligned; rows vx vy vz wx wy wz):\n")
    out("      " + " ".join(f"{c:>{width}}" for c in cols) + "\n")
    for label, row in zip(("vx", "vy", "vz", "wx", "wy", "wz"), doc["jacobian"], strict=True):
        out(f"  {label}  " + " ".join(f"{v:>{width}.4f}" for v in row) + "\n")
    out(f"manipulability sqrt(det(J J^T)) = {doc['manipulability']:.6g}\n")


def _cmd_fk(args: argparse.Namespace) -> int:
    arm = _floats(args.arm, "--arm") if args.arm is not None else None
    base = _floats(args.base, "--base")
    doc = _fk_document(args.robot, arm, base)
    if args.json:
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        _print_table(doc)
    return 0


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


def _variant_path(path: str | None, variant: str, many: bool) -> str | None:
    if path is None or not many:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{variant}{p.suffix}"))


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
    _setup_logging(args.quiet)
    many = len(variants) > 1
    results = []
    for v in variants:
        result = run(
            sc,
            v,
            log_path=_variant_path(args.log, v or "default", many),
            progress=not args.quiet,
        )
        results.append(result)
        if args.plot is not None:
            plot_run(result.log, _variant_path(args.plot, result.metrics["variant"] or "run", many))
    if args.json != "-" and not args.quiet:
        sys.stdout.write(metrics_table([r.metrics for r in results]))
    if many and args.plot is not None:
        plot_variants([r.log for r in results], args.plot, measure=_measure(sc))
    docs = [r.metrics for r in results]
    _write_json(args.json, docs if many else docs[0])
    return 0


def _measure(sc: Any) -> str:
    return sc.gains.measure


def _setup_logging(quiet: bool) -> None:
    logging.basicConfig(
        level=logging.WARNING if quiet else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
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
        from . import odometry
    except (ImportError, OSError) as exc:  # open3d / filterpy, or a system library missing
        raise WmraError(_odometry_missing(exc)) from None
    return odometry


def _cmd_odometry_square(args: argparse.Namespace) -> int:
    odo = _odometry()
    from .viz.odometry_plots import plot_square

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
    from .odometry.obstacle import ObstacleConfig, calibrate_for, run_obstacle
    from .viz.odometry_plots import plot_obstacle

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


def _address(text: str, what: str) -> tuple[str, int]:
    """HOST:PORT as (host, port); ``what`` names the option in the error."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not _CONNECT_PORT.contains(int(port)):
        raise WmraError(f"{what} must be HOST:PORT with a port {_CONNECT_PORT.range}, got {text!r}")
    return host, int(port)


def _host_port(text: str) -> str:
    """An argparse ``type=``: a HOST:PORT address (checked, returned as given)."""
    try:
        _address(text, "")
    except WmraError as exc:
        raise argparse.ArgumentTypeError(str(exc).strip()) from None
    return text


def _cmd_hw_emulator(args: argparse.Namespace) -> int:
    from .hw import GalilEmulator

    _setup_logging(False)
    with GalilEmulator(axes=args.axes, host=args.host, port=args.port) as emu:
        sys.stdout.write(f"Galil emulator with {args.axes} axes on {emu.host}:{emu.port}\n")
        sys.stdout.flush()
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            return 0


def _hw_rig(args: argparse.Namespace, transcripts: tuple[str | None, str | None]):
    """The rig of ``hw run``: lock-step emulators, real-time emulators, or the controllers.

    Returns (rig, emulators to close, time scale, clock name).
    """
    from .hw import GalilClient, GalilEmulator, Wmra2Mapping
    from .hw.loop import HardwareRig

    if args.emulate and not args.real_time:
        # lock-step virtual time: the loop advances the emulators' clock, nothing sleeps
        rig, arm, wheels = HardwareRig.lockstep(lag=0.01, transcripts=transcripts)
        return rig, [arm, wheels], 1.0, "lock-step"
    if args.emulate:
        time_scale = 1.0 if args.time_scale is None else args.time_scale
        lag = 0.01 / time_scale  # a 10 ms motor lag in the scenario's time
        emulators = [GalilEmulator(axes=8, lag=lag).start(), GalilEmulator(axes=2, lag=lag).start()]
        arm_at = (emulators[0].host, emulators[0].port)
        wheels_at = (emulators[1].host, emulators[1].port)
    else:
        emulators, time_scale = [], 1.0  # real hardware runs in real time
        arm_at, wheels_at = _address(args.arm, "--arm"), _address(args.wheels, "--wheels")
    try:
        rig = HardwareRig(
            GalilClient(*arm_at, transcript=transcripts[0]),
            GalilClient(*wheels_at, transcript=transcripts[1]),
            Wmra2Mapping(),
        )
    except BaseException:
        for emu in emulators:
            emu.close()
        raise
    return rig, emulators, time_scale, "wall"


def _cmd_hw_run(args: argparse.Namespace) -> int:
    from .hw.loop import compare, run_hardware
    from .scenarios import build
    from .viz.plots import plot_hardware

    sc = get_scenario(args.scenario).with_variant(args.variant)
    if sc.robot != "wmra":
        raise WmraError(f"hw run drives the WMRA-II; scenario {sc.name!r} is for {sc.robot!r}")
    if args.emulate and (args.arm is not None or args.wheels is not None):
        raise WmraError("hw run takes --arm and --wheels, or --emulate, not both")
    if not args.emulate and (args.arm is None or args.wheels is None):
        raise WmraError("hw run needs --arm HOST:PORT and --wheels HOST:PORT, or --emulate")
    if args.real_time and not args.emulate:
        raise WmraError("--real-time is for --emulate; real controllers always run in real time")
    if args.time_scale is not None and not args.real_time:
        raise WmraError(
            "--time-scale paces a wall-clock emulated run: add --emulate --real-time "
            "(a lock-step run takes no wall time; real controllers run at 1)"
        )
    _check_png(args.plot)
    _setup_logging(args.quiet)
    transcripts: tuple[str | None, str | None] = (None, None)
    if args.log is not None:  # every command and reply, next to the log
        stem = Path(args.log).with_suffix("")
        transcripts = (f"{stem}-arm.tsv", f"{stem}-wheels.tsv")
        for t in transcripts:
            Path(t).write_text("# time [s]\tcommand\treply\n", encoding="utf-8")
    sim = run(sc, progress=False)
    rig, emulators, time_scale, clock = _hw_rig(args, transcripts)
    try:
        hw = run_hardware(
            build(sc), rig, time_scale=time_scale, log_path=args.log, progress=not args.quiet
        )
    finally:
        for client in (rig.arm, rig.wheels):
            client.close()
            client.close_transcript()
        for emu in emulators:
            emu.close()
    doc = dict(hw.metrics) | compare(hw.log, sim.log)
    doc |= {
        "commands_sent": hw.commands_sent,
        "faults": hw.faults,
        "overruns": hw.overruns,
        "time_scale": time_scale,
        "clock": clock,
    }
    if args.plot is not None:
        plot_hardware(hw.log, sim.log, args.plot)
    if args.json != "-" and not args.quiet:
        sys.stdout.write(metrics_table(hw.metrics))
        sys.stdout.write(
            f"  {'sim_vs_hw_ee_max_m':<24} {doc['sim_vs_hw_ee_max_m']:.6g}\n"
            f"  {'sim_vs_hw_platform_max_m':<24} {doc['sim_vs_hw_platform_max_m']:.6g}\n"
            f"  {'commands_sent':<24} {hw.commands_sent}\n"
            f"  {'overruns':<24} {hw.overruns}\n"
        )
    _write_json(args.json, doc)
    return 0


def _viewer_module():
    try:
        from .viz import viewer
    except WmraError as exc:  # meshcat missing: ViewerError names the extra
        raise WmraError(str(exc)) from None
    return viewer


def _cmd_view(args: argparse.Namespace) -> int:
    from .scenarios import RunLog

    if (args.scenario is None) == (args.log is None):
        raise WmraError("give a SCENARIO or --log FILE (exactly one)")
    _check_png(args.screenshot, "--screenshot")
    if args.html is not None and Path(args.html).suffix.lower() != ".html":
        raise WmraError(f"--html {args.html!r}: the page is written as HTML; use a .html name")
    _setup_logging(args.quiet)
    viewer_mod = _viewer_module()
    if args.log is not None:
        log = RunLog.load(args.log)
    else:
        sc = get_scenario(args.scenario).with_variant(args.variant)
        log = run(sc, progress=not args.quiet).log
    viewer = viewer_mod.Viewer.for_log(
        log, animate=not args.no_animation, fps=args.fps, play=args.play
    )
    sys.stdout.write(f"meshcat viewer: {viewer.url()}\n")
    if args.html is not None:
        Path(args.html).write_text(viewer.scene.static_html(), encoding="utf-8")
        sys.stdout.write(f"static page written to {args.html}\n")
    if args.screenshot is not None:
        viewer.screenshot(args.screenshot, *args.size)
        sys.stdout.write(f"screenshot written to {args.screenshot}\n")
        if args.duration is None:
            return 0
    sys.stdout.write(
        "serving; Ctrl-C to stop\n"
        if args.duration is None
        else f"serving for {args.duration:g} s\n"
    )
    sys.stdout.flush()
    end = math.inf if args.duration is None else time.monotonic() + args.duration

    def _stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    # SIGTERM ends the command like Ctrl-C, so that the meshcat server it started (a
    # subprocess in its own session) is shut down by meshcat's exit handler
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        while time.monotonic() < end:
            time.sleep(min(0.2, max(end - time.monotonic(), 0.0)))
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    # the WMRA dual trajectory of §8.3.1 / §9.6.1, end-effector first, all terms
    _setup_logging(True)
    result = run("wmra-spherical", "ee-first-all", progress=not args.quiet)
    sys.stdout.write(metrics_table(result.metrics))
    plot = plot_run(result.log, args.plot)
    sys.stdout.write(f"plot written to {plot}\n")
    return 0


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


def _build_parser() -> _Parser:
    parser = _Parser(prog="wmra", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"wmra {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    fk = sub.add_parser("fk", help="forward kinematics, Jacobian and manipulability")
    fk.add_argument("robot", metavar="ROBOT", help=f"one of {', '.join(robot_names())}")
    fk.add_argument("--arm", metavar="DEG,DEG,...", help="arm joint angles [deg] (default: home)")
    fk.add_argument(
        "--base", metavar="X,Y,PHI_DEG", default="0,0,0", help="platform pose [m, m, deg]"
    )
    fk.add_argument("--json", action="store_true", help="print JSON (metres, radians)")
    fk.set_defaults(func=_cmd_fk)

    scen = sub.add_parser("scenarios", help="list the scenarios and their variants")
    scen.set_defaults(func=_cmd_scenarios)

    runp = sub.add_parser("run", help="run a scenario: metrics, log and plots")
    runp.add_argument("scenario", metavar="SCENARIO", help=f"one of {', '.join(scenario_names())}")
    runp.add_argument(
        "--variant", metavar="V", help="variant name, or 'all' (default: the scenario's)"
    )
    runp.add_argument("--json", metavar="FILE|-", help="write the metrics as JSON ('-': stdout)")
    runp.add_argument("--plot", metavar="FILE", help="write the figure (PNG)")
    runp.add_argument("--log", metavar="FILE", help="write the run log (.npz or .csv)")
    runp.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    runp.set_defaults(func=_cmd_run)

    odo = sub.add_parser("odometry", help="pose-estimation experiments (ch. 7)")
    odo_sub = odo.add_subparsers(dest="experiment", parser_class=_Parser, metavar="EXPERIMENT")
    odo.set_defaults(func=lambda a: (odo.print_help(), EXIT_USAGE)[1])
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

    hw = sub.add_parser("hw", help="Galil controllers: emulator and the loop")
    hw_sub = hw.add_subparsers(dest="hw_command", parser_class=_Parser, metavar="HW_COMMAND")
    hw.set_defaults(func=lambda a: (hw.print_help(), EXIT_USAGE)[1])
    emu = hw_sub.add_parser("emulator", help="serve an emulated Galil controller")
    axes, port = _integer(1, 8), _port(any_port=True)
    emu.add_argument("--axes", type=axes, default=8, metavar="N", help=f"axes, {axes.range}")
    emu.add_argument("--host", default="127.0.0.1")
    emu.add_argument("--port", type=port, default=0, help=f"TCP port, {port.range}")
    emu.set_defaults(func=_cmd_hw_emulator)
    hwrun = hw_sub.add_parser("run", help="run a WMRA scenario on the controllers")
    hwrun.add_argument("scenario", metavar="SCENARIO")
    hwrun.add_argument("--variant", metavar="V")
    hwrun.add_argument(
        "--arm", type=_host_port, metavar="HOST:PORT", help="the arm controller (axes A-G)"
    )
    hwrun.add_argument(
        "--wheels", type=_host_port, metavar="HOST:PORT", help="the wheel controller (axes A, B)"
    )
    hwrun.add_argument(
        "--emulate",
        action="store_true",
        help="two emulators instead, in lock-step virtual time (deterministic, no waiting)",
    )
    hwrun.add_argument(
        "--real-time",
        action="store_true",
        help="with --emulate: emulators over TCP on the wall clock, the loop sleeping out "
        "each period (overruns then depend on the machine)",
    )
    hwrun.add_argument(
        "--time-scale",
        type=_TIME_SCALE,
        default=None,
        help=f"with --emulate --real-time: run this many times faster, {_TIME_SCALE.range}",
    )
    hwrun.add_argument("--json", metavar="FILE|-")
    hwrun.add_argument("--plot", metavar="FILE")
    hwrun.add_argument(
        "--log",
        metavar="FILE",
        help="log of every period (.npz or .csv), plus FILE-arm.tsv / FILE-wheels.tsv of "
        "every command and reply",
    )
    hwrun.add_argument("--quiet", action="store_true")
    hwrun.set_defaults(func=_cmd_hw_run)

    view = sub.add_parser("view", help="serve a run in the meshcat viewer (localhost)")
    view.add_argument(
        "scenario", metavar="SCENARIO", nargs="?", help=f"one of {', '.join(scenario_names())}"
    )
    view.add_argument("--variant", metavar="V", help="variant name (default: the scenario's)")
    view.add_argument("--log", metavar="FILE", help="view a run log (.npz or .csv) instead")
    fps = _positive("1/s")
    view.add_argument("--fps", type=fps, default=25.0, help=f"animation frame rate, {fps.range}")
    view.add_argument("--play", action="store_true", help="start the animation at once")
    view.add_argument("--no-animation", action="store_true", help="paths and frames only")
    view.add_argument("--html", metavar="FILE", help="also write a self-contained page")
    view.add_argument(
        "--screenshot",
        metavar="FILE",
        help="render the page in headless Chromium to a PNG and exit (unless --duration)",
    )
    view.add_argument(
        "--size", type=_pixels, default=(800, 600), metavar="WxH", help="screenshot size [px]"
    )
    view.add_argument(
        "--duration",
        type=_positive("s"),
        metavar="S",
        help="serve for S > 0 seconds (default: until Ctrl-C)",
    )
    view.add_argument("--quiet", action="store_true", help="no progress bar")
    view.set_defaults(func=_cmd_view)

    demo = sub.add_parser("demo", help="wmra-spherical, end-effector first, all terms")
    demo.add_argument("--plot", metavar="FILE", default="wmra-demo.png", help="figure (PNG)")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``wmra`` command; returns the exit code."""
    parser = _build_parser()
    args = parser.parse_args(
        _attach_negative_values(parser, sys.argv[1:] if argv is None else argv)
    )
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    if getattr(args, "robot", None) is not None and args.robot not in robot_names():
        parser.error(f"unknown robot {args.robot!r}; valid robots: {choices(robot_names())}")
    if getattr(args, "scenario", None) is not None and args.scenario not in scenario_names():
        parser.error(
            f"unknown scenario {args.scenario!r}; valid choices: {choices(scenario_names())}"
        )
    try:
        return args.func(args)
    except WmraError as exc:
        parser.error(str(exc).splitlines()[0])
    except OSError as exc:
        parser.error(f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc))
    except KeyboardInterrupt:
        # the runner has already saved its partial log (complete: false)
        sys.stderr.write(f"{parser.prog}: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader (e.g. `| head`) went away: stop quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
