"""``wmra hw emulator``, ``wmra hw check`` and ``wmra hw run``: the WMRA-II's Galil controllers.

``hw check`` is the bring-up: it identifies the two controllers, verifies that they run
the heartbeat program, reads their axes and moves nothing. ``hw run`` drives a WMRA
scenario on two controllers (the arm's and the wheels'), real ones or emulated (lock-step
virtual time, or TCP on the wall clock), and compares the run with the simulation. The
hardware modules are imported only when a command runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import WmraError
from ..scenarios import get_scenario, metrics_table, run, why_not_met
from ..solver.stack import BOUNDS
from ._common import _bags, _check_bag, _check_png, _setup_logging, _write_json
from ._options import _integer, _Parser, _port, _print_help, _real

__all__ = ["add_hw"]

_CONNECT_PORT = _port()

#: the supervisor's wheel cap (the drive's 10 rad/s) times the time scale, in counts/s
#: through the 19.7:1 gearbox and 2000 counts/rev, must stay within Galil's JG range
#: (22e6 counts/s): at most 350x (the arm's joints allow 460x)
_TIME_SCALE = _real(0.0, 350.0, lo_open=True)
#: the heartbeat timeout (at least 3 periods: checked by the loop) and exchange timeouts
_HEARTBEAT = _real(0.0, 60.0, lo_open=True, unit="s")
_EXCHANGE = _real(0.0, 60.0, lo_open=True, unit="s")
#: the tool's distance from the simulation's at which hw run stops [mm, at this edge]; the
#: default is wmra.hw.loop.DEFAULT_MAX_TOOL_ERROR's (not imported here: hw loads lazily)
_TOOL_ERROR = _real(0.0, 10_000.0, lo_open=True, unit="mm")
_TOOL_ERROR_DEFAULT = 50.0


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
    from ..hw import GalilEmulator

    _setup_logging(False)
    with GalilEmulator(axes=args.axes, host=args.host, port=args.port) as emu:
        sys.stdout.write(f"Galil emulator with {args.axes} axes on {emu.host}:{emu.port}\n")
        sys.stdout.flush()
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            return 0


def _connect(address: tuple[str, int], name: str, **kwargs: Any) -> Any:
    """A client to a controller; a failure names the controller and its address."""
    from ..hw import GalilClient, HardwareError

    try:
        return GalilClient(*address, **kwargs)
    except HardwareError as exc:
        raise WmraError(f"the {name} controller: {exc}") from exc


def _cmd_hw_check(args: argparse.Namespace) -> int:
    from ..hw import Wmra2Mapping
    from ..hw.bringup import check_controller

    if args.arm is None and args.wheels is None:
        raise WmraError("hw check needs --arm HOST:PORT, --wheels HOST:PORT, or both")
    _setup_logging(True)
    mapping = Wmra2Mapping()
    reports = []
    for name, text, axes in (
        ("arm", args.arm, mapping.arm_axes),
        ("wheels", args.wheels, mapping.wheel_axes),
    ):
        if text is None:
            continue
        client = _connect(_address(text, f"--{name}"), name, timeout=args.timeout)
        try:
            reports.append(check_controller(client, name, axes, args.heartbeat_timeout))
        finally:
            client.close()
    if args.json is not None:
        _write_json(args.json, {r.name: r.as_dict() for r in reports})
    if args.json != "-":
        sys.stdout.write(_check_table(reports))
    return 0


def _check_table(reports: list[Any]) -> str:
    """The bring-up reports as text: one block per controller, a row per axis."""
    out = []
    for r in reports:
        out.append(f"{r.name:<7} {r.address}  {r.firmware}\n")
        out.append(f"        handle {r.handle}, sample time TM {r.sample_time:g} us\n")
        out.append(
            f"        heartbeat program: ran in thread {r.heartbeat_thread} (line "
            f"{r.heartbeat_line:g}), ST after {r.heartbeat_timeout:g} s without a heartbeat "
            f"({r.heartbeat_samples} samples); halted again\n"
        )
        out.append(f"        {'axis':<5} {'position [counts]':>18} {'speed [counts/s]':>17}\n")
        for axis, position in r.positions.items():
            out.append(f"        {axis:<5} {position:>18d} {r.speeds[axis]:>17d}\n")
    out.append("nothing was moved\n")
    return "".join(out)


def _add_controllers(parser: argparse.ArgumentParser) -> None:
    """--arm and --wheels: the two controllers' addresses."""
    parser.add_argument(
        "--arm", type=_host_port, metavar="HOST:PORT", help="the arm controller (axes A-G)"
    )
    parser.add_argument(
        "--wheels", type=_host_port, metavar="HOST:PORT", help="the wheel controller (axes A, B)"
    )


def _add_hw_check(hw_sub: argparse._SubParsersAction[_Parser]) -> None:
    check = hw_sub.add_parser(
        "check",
        help="bring-up: identify the controllers, verify the heartbeat program, read the "
        "axes; moves nothing",
    )
    _add_controllers(check)
    check.add_argument(
        "--heartbeat-timeout",
        type=_HEARTBEAT,
        default=0.2,
        metavar="S",
        help=f"the program's timeout to verify, {_HEARTBEAT.range} (default 0.2)",
    )
    check.add_argument(
        "--timeout",
        type=_EXCHANGE,
        default=1.0,
        metavar="S",
        help=f"time allowed to connect and for each exchange, {_EXCHANGE.range} (default 1)",
    )
    check.add_argument(
        "--json", nargs="?", const="-", metavar="FILE|-", help="JSON instead (- or none: stdout)"
    )
    check.set_defaults(func=_cmd_hw_check)


def _hw_rig(
    args: argparse.Namespace, transcripts: tuple[str | None, str | None]
) -> tuple[Any, list[Any], float, str]:
    """The rig of ``hw run``: lock-step emulators, real-time emulators, or the controllers.

    Returns (rig, emulators to close, time scale, clock name).
    """
    from ..hw import GalilEmulator, Wmra2Mapping
    from ..hw.loop import HardwareRig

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
        arm = _connect(arm_at, "arm", transcript=transcripts[0])
        try:
            wheels = _connect(wheels_at, "wheels", transcript=transcripts[1])
        except BaseException:
            arm.close()
            raise
        rig = HardwareRig(arm, wheels, Wmra2Mapping())
    except BaseException:
        for emu in emulators:
            emu.close()
        raise
    return rig, emulators, time_scale, "wall"


def _check_hw_run(args: argparse.Namespace, sc: Any) -> None:
    """Reject a ``hw run`` whose scenario or options do not go together."""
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


def _cmd_hw_run(args: argparse.Namespace) -> int:
    from ..hw.loop import compare, run_hardware
    from ..scenarios import build
    from ..viz.plots import plot_hardware

    # the hardware loop feeds no second-order error forward: its gap to the prediction
    # would hold the drives' own tracking error (the simulation it is compared with too)
    overrides: dict[str, object] = {"second_order": False}
    if args.bounds is not None:
        overrides["bounds"] = args.bounds
    sc = get_scenario(args.scenario).with_variant(args.variant, **overrides)
    _check_hw_run(args, sc)
    _check_png(args.plot)
    _check_bag(args.bag)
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
            build(sc),
            rig,
            time_scale=time_scale,
            log_path=args.log,
            progress=not args.quiet,
            heartbeat_timeout=args.heartbeat_timeout,
            exchange_timeout=args.exchange_timeout,
            max_tool_error=args.max_tool_error * 1e-3,
            reference=sim.log["ee_pos"],  # the hardware's tool against the model's
        )
    finally:
        for client in (rig.arm, rig.wheels):
            client.close()
            client.close_transcript()
        for emu in emulators:
            emu.close()
    if args.bag is not None:
        _bags().export_log(hw.log, args.bag)
    doc = dict(hw.metrics) | compare(hw.log, sim.log)
    doc |= {
        "commands_sent": hw.commands_sent,
        "faults": hw.faults,
        "overruns": hw.overruns,
        "time_scale": time_scale,
        "clock": clock,
        "heartbeat_timeout_s": hw.heartbeat_timeout,
        "exchange_timeout_s": hw.exchange_timeout,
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
        for line in why_not_met(hw.log):  # why a level was not met, if one was
            sys.stdout.write(line + "\n")
    _write_json(args.json, doc)
    return 0


def _add_hw_run(hw_sub: argparse._SubParsersAction[_Parser]) -> None:
    hwrun = hw_sub.add_parser("run", help="run a WMRA scenario on the controllers")
    hwrun.add_argument("scenario", metavar="SCENARIO")
    hwrun.add_argument("--variant", metavar="V")
    _add_controllers(hwrun)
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
    hwrun.add_argument(
        "--heartbeat-timeout",
        type=_HEARTBEAT,
        default=0.2,
        metavar="S",
        help="the controllers stop every axis this long after the last heartbeat (their own "
        f"program), {_HEARTBEAT.range}, at least 3 periods (default 0.2)",
    )
    hwrun.add_argument(
        "--exchange-timeout",
        type=_EXCHANGE,
        default=None,
        metavar="S",
        help=f"time allowed for each exchange, {_EXCHANGE.range} (default: 3 periods, at "
        "least 50 ms)",
    )
    hwrun.add_argument(
        "--max-tool-error",
        type=_TOOL_ERROR,
        default=_TOOL_ERROR_DEFAULT,
        metavar="MM",
        help="stop every axis and end the run when the tool parts this far from the "
        f"simulation's, {_TOOL_ERROR.range} (default {_TOOL_ERROR_DEFAULT:g})",
    )
    hwrun.add_argument(
        "--bounds",
        choices=BOUNDS,
        help="how the limits are met ('sns' or 'seed'); default: the scenario's",
    )
    hwrun.add_argument("--json", metavar="FILE|-")
    hwrun.add_argument("--plot", metavar="FILE")
    hwrun.add_argument(
        "--log",
        metavar="FILE",
        help="log of every period (.npz or .csv), plus FILE-arm.tsv / FILE-wheels.tsv of "
        "every command and reply",
    )
    hwrun.add_argument(
        "--bag",
        metavar="FILE",
        help="write the hardware run as a ROS 2 bag (.mcap; needs the 'bags' extra)",
    )
    hwrun.add_argument("--quiet", action="store_true")
    hwrun.set_defaults(func=_cmd_hw_run)


def add_hw(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``hw`` command and its subcommands to the top-level parser's commands."""
    hw = sub.add_parser("hw", help="Galil controllers: emulator, bring-up check and the loop")
    hw_sub = hw.add_subparsers(dest="hw_command", parser_class=_Parser, metavar="HW_COMMAND")
    hw.set_defaults(func=_print_help(hw))
    emu = hw_sub.add_parser("emulator", help="serve an emulated Galil controller")
    axes, port = _integer(1, 8), _port(any_port=True)
    emu.add_argument("--axes", type=axes, default=8, metavar="N", help=f"axes, {axes.range}")
    emu.add_argument("--host", default="127.0.0.1")
    emu.add_argument("--port", type=port, default=0, help=f"TCP port, {port.range}")
    emu.set_defaults(func=_cmd_hw_emulator)
    _add_hw_check(hw_sub)
    _add_hw_run(hw_sub)
