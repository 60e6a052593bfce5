"""One control step, side by side: wmra, pink, placo and the Pinocchio floor.

Usage::

    python -m bench [--robots pmm,wmra,tiago,chains] [--blocks 15] [--per-block 100]
                    [--no-pink] [--no-placo] [--scenarios] [--icp] [--json FILE|-]

Every contender is timed in this one process, on the same machine and in the same run
(placo in its own environment, see :mod:`bench.placo_env`, right after), so that ratios
are meaningful. Each time is the mean per call over a block; the table gives the min
and the median over blocks, in µs. The JSON is a list of rows
``{"library", "robot", "nv", "step", "min_us", "median_us"}`` (plus the machine and
versions under ``"meta"`` when written with ``--json``). The step names are those of
:mod:`bench.contenders`, plus ``pink_solve_ik`` and ``placo_solve``. The chains
(``chainN``, nv = 5 … 30) give the scaling curve. ``--scenarios`` adds the whole
``wmra-spherical`` run by both paths (step ``scenario``: ``run()`` in total, robot
loaded beforehand; ``scenario_loop``: the run loop alone, its min; µs); ``--icp`` adds the
odometry's registration of one 640×480 frame (step ``icp_frame``).

A contender that cannot be loaded does not stop the run: one line on stderr says what is
missing and how to get it (pink: ``pip install 'wmra[bench]'``; placo: why its venv could
not be created; the ICP row: the ``odometry`` extra), and its rows come out as
``n/a (missing: …)`` in the table and with ``min_us``/``median_us`` null and a ``missing``
field in the JSON (the full lines are under ``"meta"``/``"missing"``). The exit code is 0
when wmra's own rows ran.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import sys
import tempfile
from pathlib import Path

import pinocchio as pin

import wmra
from wmra.solver._kernels import HAVE_NUMBA

from ._io import write_json
from .chains import chain_robot
from .contenders import STEPS, MissingContenderError, pink_step, require_pink, time_call, wmra_steps

ROBOTS = ("pmm", "wmra", "tiago", "chains")
CHAIN_NV = (5, 10, 15, 20, 25, 30)
LOCKED = {"tiago": {"torso_lift_joint": 0.15}}


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _machine() -> str:
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} cores"


def _robots(names: list[str], tmp: Path) -> list[wmra.MobileManipulator]:
    out = []
    for name in names:
        if name == "chains":
            out += [chain_robot(nv - 2, tmp)[0] for nv in CHAIN_NV]
        else:
            out.append(wmra.load_robot(name))
    return out


def _row(library: str, robot: wmra.MobileManipulator, step: str, t: tuple[float, float]) -> dict:
    return {
        "library": library,
        "robot": robot.name,
        "nv": robot.nv,
        "step": step,
        "min_us": t[0],
        "median_us": t[1],
    }


def _missing_row(library: str, robot: str, nv: int, step: str, why: MissingContenderError) -> dict:
    """The row of a contender that could not run: no times, ``missing``: what it lacks."""
    return {"library": library, "robot": robot, "nv": nv, "step": step,
            "min_us": None, "median_us": None, "missing": why.missing}  # fmt: skip


def _report(why: MissingContenderError, missing: dict[str, str]) -> None:
    """Say once, in one line on stderr, what a contender misses; keep it for the JSON."""
    if why.contender not in missing:
        missing[why.contender] = str(why)
        sys.stderr.write(f"{why}\n")


def table(rows: list[dict]) -> str:
    """Rows as a text table: one line per (robot, step), with the ratio to the floor.

    A row that could not run (``min_us`` None) reads ``n/a (missing: <what it lacks>)``.
    """
    floor = {r["robot"]: r["min_us"] for r in rows if r["step"] == "floor" and r["min_us"]}
    lines = [
        f"{'robot':<9} {'nv':>3}  {'library':<26} {'step':<24} {'min µs':>10} "
        f"{'median µs':>10} {'÷floor':>7}"
    ]
    for r in rows:
        head = f"{r['robot']:<9} {r['nv']:>3}  {r['library']:<26} {r['step']:<24} "
        if r["min_us"] is None:
            lines.append(f"{head}n/a (missing: {r.get('missing', 'unknown')})")
            continue
        ratio = r["min_us"] / floor[r["robot"]] if r["robot"] in floor else float("nan")
        lines.append(f"{head}{r['min_us']:>10.1f} {r['median_us']:>10.1f} {ratio:>7.1f}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the table on stderr, optionally JSON."""
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated")
    parser.add_argument("--blocks", type=int, default=15)
    parser.add_argument("--per-block", type=int, default=100)
    parser.add_argument("--no-pink", action="store_true")
    parser.add_argument("--no-placo", action="store_true")
    parser.add_argument("--scenarios", action="store_true", help="add wmra-spherical's run")
    parser.add_argument("--icp", action="store_true", help="add one ICP frame registration")
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.robots.split(",") if n.strip()]
    bad = [n for n in names if n not in ROBOTS]
    if bad or args.blocks < 1 or args.per_block < 1:
        parser.error(f"robots from {', '.join(ROBOTS)}; blocks and per-block >= 1")
    rows: list[dict] = []
    missing: dict[str, str] = {}  # contender -> the one line that said what it misses
    if not HAVE_NUMBA:
        sys.stderr.write(
            "wmra: numba is not installed, so the fast path runs as plain Python and its rows "
            "are not comparable — pip install 'wmra[bench]'\n"
        )
    pink_missing = None
    if not args.no_pink:
        try:
            require_pink()
        except MissingContenderError as why:
            pink_missing = why
            _report(why, missing)
    with tempfile.TemporaryDirectory(prefix="wmra-bench-") as tmp:
        robots = _robots(names, Path(tmp))
        for robot in robots:
            fast, reference = wmra_steps(robot), wmra_steps(robot, fast=False)
            pin_kin = wmra_steps(robot, kinematics="pinocchio")
            for step in STEPS:
                per_block = args.per_block if step != "priority2_gpm_fd" else max(
                    1, args.per_block // 5
                )  # fmt: skip
                if step == "floor":
                    t = time_call(fast[step], args.blocks, per_block)
                    rows.append(_row("pinocchio", robot, step, t))
                    continue
                if step != "priority2_gpm_fd":
                    t = time_call(fast[step], args.blocks, per_block)
                    rows.append(_row("wmra", robot, step, t))
                if step == "priority2_gpm_analytic":
                    t = time_call(pin_kin[step], args.blocks, per_block)
                    rows.append(_row("wmra-pinocchio-kinematics", robot, step, t))
                t = time_call(reference[step], args.blocks, max(1, per_block // 2))
                rows.append(_row("wmra-reference", robot, step, t))
            if pink_missing is not None:
                why = pink_missing
                rows.append(_missing_row("pink", robot.name, robot.nv, "pink_solve_ik", why))
            elif not args.no_pink:
                t = time_call(pink_step(robot), args.blocks, max(1, args.per_block // 2))
                rows.append(_row("pink", robot, "pink_solve_ik", t))
            sys.stderr.write(f"{robot.name}: done\n")
        placo_pin = placo_version = None
        if not args.no_placo:
            from .placo_env import PLACO_VERSION, placo_rows

            try:
                placo_pin, placo = placo_rows(
                    [(r, LOCKED.get(r.name, {})) for r in robots], args.blocks, args.per_block
                )
                placo_version = PLACO_VERSION
            except MissingContenderError as why:
                _report(why, missing)
                placo = [_missing_row("placo", r.name, r.nv, "placo_solve", why) for r in robots]
            rows += placo
    if args.scenarios:
        from .scenarios import measure

        for solver in ("auto", "reference"):
            s = measure("wmra-spherical", "ee-first-all", 5 if solver == "auto" else 3, solver)
            common = {"library": s["library"], "robot": "wmra", "nv": s["nv"]}
            rows.append({**common, "step": "scenario", "min_us": 1e6 * s["min_s"],
                         "median_us": 1e6 * s["median_s"]})  # fmt: skip
            rows.append({**common, "step": "scenario_loop", "min_us": 1e6 * s["min_loop_s"],
                         "median_us": 1e6 * s["min_loop_s"]})  # fmt: skip
    if args.icp:
        try:
            rows.append(_icp_row(args.blocks))
        except MissingContenderError as why:
            _report(why, missing)
            rows.append(_missing_row("wmra", "kinect-640x480", 0, "icp_frame", why))
    order = {n: i for i, n in enumerate([r.name for r in robots])}
    rows.sort(key=lambda r: (order.get(r["robot"], 99), r["library"] != "pinocchio"))
    sys.stderr.write(table(rows))
    meta = {
        "machine": _machine(),
        "python": platform.python_version(),
        "wmra": wmra.__version__,
        "pinocchio": pin.__version__,
        "pink": _version("pin-pink"),
        "qpsolvers": _version("qpsolvers"),
        "quadprog": _version("quadprog"),
        "placo": placo_version,
        "placo_pinocchio": placo_pin,
        "numba": _version("numba"),
        "blocks": args.blocks,
        "per_block": args.per_block,
        "missing": missing,
    }
    write_json(args.json, {"meta": meta, "rows": rows} if args.json != "-" else rows)
    return 0


def _icp_row(blocks: int) -> dict:
    import math

    import numpy as np

    try:
        import open3d  # noqa: F401  (wmra.odometry imports it on first use)
    except (ImportError, OSError) as exc:  # OSError: Open3D's libusb-1.0 is missing
        raise MissingContenderError(
            "icp", f"open3d does not import ({exc})", "pip install 'wmra[odometry]'"
        ) from exc
    from wmra.odometry import DepthCamera, FrameRegistration, build_room, se2

    camera = DepthCamera(build_room())
    rng = np.random.default_rng(0)
    A = se2(1.5, 0.5, 2.0)
    A[2, 3] = 0.17
    step = se2(0.02, 0.003, math.radians(1.5))
    d0, d1 = camera.render(A, rng), camera.render(A @ step, rng)
    reg = FrameRegistration(camera.intrinsics, camera.T_PK)
    guess = se2(0.016, 0.0, math.radians(1.2))
    f0 = reg.prepare(d0)

    def frame() -> object:
        return reg.register(reg.prepare(d1), f0, guess)

    lo, med = time_call(frame, max(3, blocks // 3), 3)
    return {"library": "wmra", "robot": "kinect-640x480", "nv": 0, "step": "icp_frame",
            "min_us": lo, "median_us": med}  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
