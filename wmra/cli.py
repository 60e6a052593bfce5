"""The ``wmra`` command.

Degrees and the dissertation's conventions only at this edge: arm angles and the platform
heading are given in degrees on the command line; everything printed as JSON is in metres
and radians.

Bad input prints one line ``wmra: error: ...`` on stderr and exits with code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import numpy as np

from . import __version__
from .errors import WmraError, choices
from .models import load_robot, robot_names

__all__ = ["main"]

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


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


def _cmd_demo(args: argparse.Namespace) -> int:
    # The WMRA in the initial configuration of the dissertation's spherical experiment.
    doc = _fk_document("wmra", [45, 90, 90, 90, 0, 0, 90], [0.0, 0.0, -14.1])
    _print_table(doc)
    return 0


def _build_parser() -> argparse.ArgumentParser:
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

    demo = sub.add_parser("demo", help="the flagship demonstration")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``wmra`` command; returns the exit code."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    if getattr(args, "robot", None) is not None and args.robot not in robot_names():
        parser.error(f"unknown robot {args.robot!r}; valid robots: {choices(robot_names())}")
    try:
        return args.func(args)
    except WmraError as exc:
        parser.error(str(exc).splitlines()[0])
    except BrokenPipeError:
        # the reader (e.g. `| head`) went away: stop quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
