"""``wmra fk``: forward kinematics, the end-effector Jacobian and manipulability.

Arm angles and the platform heading are read in degrees; the JSON document is in metres and
radians.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from ..errors import WmraError
from ..models import load_robot, robot_names
from ..robot.description import edge_factors
from ._options import _Parser

__all__ = ["add_fk"]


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
    arm = robot.home if arm_deg is None else robot.arm_from_edge_units(arm_deg)
    state = robot.state(arm, [base[0], base[1], math.radians(base[2])])
    kin = robot.forward(state)
    T = kin.T_world_ee
    J = kin.J_world_ee
    return {
        "robot": robot_name,
        "dof": robot.nv,
        "arm_joints": list(robot.arm_joints),
        "arm_units": ["m" if u == "mm" else "rad" for u in robot.edge_units],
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
    kinds = ["prismatic" if u == "m" else "revolute" for u in doc["arm_units"]]
    edge = np.asarray(doc["arm"]) * edge_factors(kinds, to_si=False)  # [deg], [mm]
    arm = ", ".join(f"{a:.2f}" for a in edge)
    units = "deg" if set(doc["arm_units"]) == {"rad"} else "deg; mm for a prismatic joint"
    out(f"arm joints [{units}]: {arm}\n")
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


def add_fk(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``fk`` command to the top-level parser's commands."""
    fk = sub.add_parser("fk", help="forward kinematics, Jacobian and manipulability")
    fk.add_argument("robot", metavar="ROBOT", help=f"one of {', '.join(robot_names())}")
    fk.add_argument("--arm", metavar="DEG,DEG,...", help="arm joint angles [deg] (default: home)")
    fk.add_argument(
        "--base", metavar="X,Y,PHI_DEG", default="0,0,0", help="platform pose [m, m, deg]"
    )
    fk.add_argument("--json", action="store_true", help="print JSON (metres, radians)")
    fk.set_defaults(func=_cmd_fk)
