"""The tables of docs/performance.md from one ``python -m bench`` JSON file.

Usage: ``python -m bench.report docs/results/bench.json`` (Markdown on stdout). Every
number on that page's tables comes from the file, so regenerating the file and running
this regenerates them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROBOTS = (("pmm", "PMM"), ("wmra", "WMRA"), ("tiago", "TIAGo"))
STEPS = ("floor", "ln", "sr", "priority2", "priority2_gpm_fd", "priority2_gpm_analytic")
SNS_STEPS = ("priority2_gpm_sns_noacc", "priority2_gpm_sns", "priority2_gpm_sns_saturated")


def _index(rows: list[dict]) -> dict[tuple[str, str, str], float]:
    return {(r["library"], r["robot"], r["step"]): r["min_us"] for r in rows if "min_us" in r}


def _f(v: float | None) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return f"{v:.0f}" if v >= 100 else f"{v:.1f}"


def steps_table(t: dict) -> list[str]:
    """One control step per robot, library and stack [µs]."""
    out = [
        "| robot (nv) | floor | ln | sr | priority2 | + gpm fd | + gpm analytic | pink | placo |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, label in ROBOTS:
        nv = 5 if key == "pmm" else 9
        for lib, what in (("wmra", "fast"), ("wmra-pinocchio-kinematics", "Pinocchio kinematics"),
                          ("wmra-reference", "reference")):  # fmt: skip
            cells = [_f(t.get(("pinocchio", key, "floor"))) if lib == "wmra" else ""]
            cells += [_f(t.get((lib, key, s))) for s in STEPS[1:]]
            fast = lib == "wmra"
            cells += [_f(t.get(("pink", key, "pink_solve_ik"))) if fast else "",
                      _f(t.get(("placo", key, "placo_solve"))) if fast else ""]  # fmt: skip
            out.append(f"| {label} ({nv}), {what} | " + " | ".join(cells) + " |")
    return out


def sns_table(t: dict) -> list[str]:
    """The two-level + gradient step under each bounds policy [µs]."""
    out = [
        "| robot | seed | sns, no acceleration bounds | sns | sns, caps binding | pink "
        "| sns ÷ seed | pink ÷ sns |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, label in ROBOTS:
        seed = t.get(("wmra", key, "priority2_gpm_analytic"))
        sns = [t.get(("wmra", key, s)) for s in SNS_STEPS]
        pink = t.get(("pink", key, "pink_solve_ik"))
        ratio = f"{sns[1] / seed:.1f}×" if seed and sns[1] else ""
        vs = f"{pink / sns[1]:.1f}×" if pink and sns[1] else ""
        cells = [_f(seed), *(_f(v) for v in sns), _f(pink), ratio, vs]
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    return out


def chains_table(t: dict, rows: list[dict]) -> list[str]:
    """The synthetic chains' fast step against nv [µs]."""
    chains = sorted({(r["nv"], r["robot"]) for r in rows if r["robot"].startswith("chain")})
    out = [
        "| nv | floor | fast: priority2 + gpm | ÷ floor | Pinocchio kinematics | reference | pink "
        "| placo |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for nv, key in chains:
        floor = t.get(("pinocchio", key, "floor"))
        fast = t.get(("wmra", key, "priority2_gpm_analytic"))
        ratio = f"{fast / floor:.1f}" if floor and fast else ""
        cells = [_f(floor), _f(fast), ratio,
                 _f(t.get(("wmra-pinocchio-kinematics", key, "priority2_gpm_analytic"))),
                 _f(t.get(("wmra-reference", key, "priority2_gpm_analytic"))),
                 _f(t.get(("pink", key, "pink_solve_ik"))),
                 _f(t.get(("placo", key, "placo_solve")))]  # fmt: skip
        out.append(f"| {nv} | " + " | ".join(cells) + " |")
    return out


def runs_table(t: dict) -> list[str]:
    """wmra-spherical's whole run [ms]."""
    out = ["| path | `run()` | its loop (`wall_time_s`) |", "|---|---|---|"]
    for lib, what in (("wmra", "fast (`solver=\"auto\"`, the default)"),
                      ("wmra-reference", "general (`solver=\"reference\"`)")):  # fmt: skip
        run, loop = t.get((lib, "wmra", "scenario")), t.get((lib, "wmra", "scenario_loop"))
        if run is None:
            continue
        out.append(f"| {what} | {run / 1000:.1f} ms | {loop / 1000:.1f} ms |")
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the page's tables from the JSON file given on the command line."""
    parser = argparse.ArgumentParser(prog="python -m bench.report", description=__doc__)
    parser.add_argument("json", type=Path, help="a python -m bench --json file")
    args = parser.parse_args(argv)
    data = json.loads(args.json.read_text())
    rows = data["rows"]
    t = _index(rows)
    out = sys.stdout.write
    for title, lines in (("One control step [µs]", steps_table(t)),
                         ("Bounds policies [µs]", sns_table(t)),
                         ("Scaling [µs]", chains_table(t, rows)),
                         ("Whole run", runs_table(t))):  # fmt: skip
        out(f"### {title}\n\n" + "\n".join(lines) + "\n\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
