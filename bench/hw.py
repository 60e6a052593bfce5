"""The hardware loop in real time: two emulators over TCP on the wall clock (a soak).

Usage: ``python -m bench.hw [--variant V] [--time-scale 1,10] [--json FILE|-]``.

The test suite runs the loop in lock-step virtual time (deterministic, load-proof). This
script runs it as a real controller would be run: the loop sleeps out each period on the
wall clock, the emulators integrate their axes in real time and answer over sockets. It
reports, per time scale, the periods whose computation overran the period, the largest
distances from the pure simulation and the wall time, beside the lock-step run of the
same scenario. Overruns and distances depend on the machine and its load: that is what
this measures, once, outside the tests.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

from wmra.hw import GalilClient, GalilEmulator, Wmra2Mapping
from wmra.hw.loop import HardwareRig, compare, run_hardware
from wmra.scenarios import build, get_scenario, run

from ._io import write_json

SCENARIO = "wmra-spherical"
LAG = 0.01  # the emulated motors' lag in the scenario's time [s]


def lockstep_row(variant: str) -> dict:
    """The lock-step run (virtual clock, in-process links): the reference row."""
    sc = get_scenario(SCENARIO).with_variant(variant)
    sim = run(sc, progress=False)
    rig, arm, wheels = HardwareRig.lockstep(lag=LAG)
    t0 = time.perf_counter()
    try:
        hw = run_hardware(build(sc), rig)
    finally:
        arm.close()
        wheels.close()
    return _row("lock-step", None, hw, sim, time.perf_counter() - t0)


def real_time_row(variant: str, time_scale: float) -> dict:
    """One wall-clock run through two TCP emulators at ``time_scale``."""
    sc = get_scenario(SCENARIO).with_variant(variant)
    sim = run(sc, progress=False)
    lag = LAG / time_scale
    with GalilEmulator(axes=8, lag=lag) as arm, GalilEmulator(axes=2, lag=lag) as wheels:
        rig = HardwareRig(
            GalilClient(arm.host, arm.port),
            GalilClient(wheels.host, wheels.port),
            Wmra2Mapping(),
        )
        t0 = time.perf_counter()
        try:
            hw = run_hardware(build(sc), rig, time_scale=time_scale)
        finally:
            rig.arm.close()
            rig.wheels.close()
        wall = time.perf_counter() - t0
    return _row("wall clock, TCP", time_scale, hw, sim, wall)


def _row(clock: str, time_scale: float | None, hw, sim, wall: float) -> dict:
    d = compare(hw.log, sim.log)
    steps = hw.log.rows - 1
    return {
        "clock": clock,
        "time_scale": time_scale,
        "period_ms": None if time_scale is None else 1e3 * hw.log.meta["dt"] / time_scale,
        "steps": steps,
        "overruns": hw.overruns,
        "overrun_share": hw.overruns / steps,
        "sim_vs_hw_ee_max_m": d["sim_vs_hw_ee_max_m"],
        "sim_vs_hw_platform_max_m": d["sim_vs_hw_platform_max_m"],
        "faults": hw.faults,
        "wall_s": wall,
    }


def _scales(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers like 1,10, got {text!r}") from None
    if not values or not all(0.0 < v <= 100.0 for v in values):
        raise argparse.ArgumentTypeError(f"time scales must be in (0, 100], got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    """Run the soak; print a table on stderr, optionally JSON."""
    parser = argparse.ArgumentParser(prog="python -m bench.hw", description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="ee-first-all")
    parser.add_argument("--time-scale", type=_scales, default=[1.0, 10.0], metavar="S,S,...")
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    get_scenario(SCENARIO).with_variant(args.variant)  # validates the name first
    rows = [lockstep_row(args.variant)]
    for scale in args.time_scale:
        rows.append(real_time_row(args.variant, scale))
    err = sys.stderr.write
    err(f"{SCENARIO} / {args.variant} through two emulators ({platform.processor() or '?'})\n")
    err(
        f"  {'clock':<16} {'scale':>5} {'period':>9} {'overruns':>12} "
        f"{'ee vs sim':>10} {'platform':>10} {'wall':>8}\n"
    )
    for r in rows:
        scale = "-" if r["time_scale"] is None else f"{r['time_scale']:g}"
        period = "-" if r["period_ms"] is None else f"{r['period_ms']:.1f} ms"
        err(
            f"  {r['clock']:<16} {scale:>5} {period:>9} "
            f"{r['overruns']:>5} ({100 * r['overrun_share']:4.1f}%) "
            f"{1e3 * r['sim_vs_hw_ee_max_m']:>7.2f} mm "
            f"{1e3 * r['sim_vs_hw_platform_max_m']:>7.2f} mm {r['wall_s']:>6.2f} s\n"
        )
    write_json(args.json, {"scenario": SCENARIO, "variant": args.variant, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
