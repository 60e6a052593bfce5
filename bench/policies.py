"""Every scenario variant under the three bounds policies, as docs/results.md's table.

Usage::

    python -m bench.policies [--scenarios NAME,...]

Each cell is *seed · sns without acceleration bounds · sns* (the default: joint and
platform acceleration bounds, the speed ramps, and the scenario's manipulability floor
where it has one), from each run's metrics (:func:`wmra.scenarios.compute_metrics`):
the tool's worst error, the platform's, the arm's smallest manipulability, the smallest
joint-limit margin, the largest platform and joint accelerations. Deterministic: the
same table on any machine.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from wmra.scenarios import SCENARIOS, get_scenario, run

POLICIES: dict[str, dict[str, object]] = {
    "seed": {"bounds": "seed"},
    "sns-noacc": {"bounds": "sns", "accelerations": False},
    "sns": {"bounds": "sns"},
}
#: (column head, metric key, scale to the shown unit)
COLUMNS = (
    ("tool error max [mm]", "ee_pos_err_max", 1e3),
    ("platform error max [m]", "platform_pos_err_max", 1.0),
    ("min arm manipulability", "manip_arm_min", 1.0),
    ("min joint margin [rad]", "joint_limit_margin_min", 1.0),
    ("platform acc. max [m/s²]", "platform_acc_max", 1.0),
    ("joint acc. max [rad/s²]", "joint_acc_max", 1.0),
)


def table(names: Sequence[str]) -> str:
    """The Markdown table of the scenarios ``names``, every variant, every policy."""
    head = "| run | " + " | ".join(c[0] for c in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for name in names:
        for variant in get_scenario(name).variant_names:
            docs = [run(name, variant, **kw).metrics for kw in POLICIES.values()]
            cells = [" · ".join(f"{scale * d[key]:.3g}" for d in docs) for _, key, scale in COLUMNS]
            lines.append(f"| {name} / {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """The command line: the table on stdout."""
    parser = argparse.ArgumentParser(prog="python -m bench.policies", description=__doc__)
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), metavar="NAME,...")
    args = parser.parse_args(argv)
    names = [s for s in args.scenarios.split(",") if s]
    bad = [s for s in names if s not in SCENARIOS]
    if bad:
        parser.error(f"unknown scenarios {bad}; valid choices: {', '.join(SCENARIOS)}")
    sys.stdout.write(table(names))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
