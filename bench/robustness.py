"""Robustness of the scenarios over many start configurations, per bounds policy (issue 16).

Usage::

    python -m bench.robustness [--n 50] [--seed 16] [--robots pmm,wmra,tiago,srs7]
                               [--kinds spherical,track,pick-place] [--sets ...]
                               [--policies seed,sns,sns-noacc] [--workers 1] [--quick]
                               [--json FILE|-] [--plot FILE.png]

Robots: the embedded PMM, WMRA and TIAGo, and ``srs7``, a synthetic 7-DoF
spherical-rotational-spherical arm on a differential base, built here from a URDF string
(:func:`srs7_urdf`) through :meth:`wmra.MobileManipulator.from_urdf`, as a user's robot
would be. Kinds: the robot's spherical scenario (``ee-first-all``), its track scenario
(``mm``) and pick-and-place (``wmra-pick-place`` ``mm``, defined for the WMRA only). The
synthetic robot runs TIAGo's two scenarios with ``robot=`` and its own start
(:data:`SRS7_ARM_DEG`). ``--robots`` also takes :data:`MOUNTED`: example-robot-data's
Panda, UR5, xArm7, Kinova and Z1 arms on a synthetic differential base
(:mod:`bench.mounted`), not in the default set, on TIAGo's two scenarios and the
pick-and-place, each case from a start of its own (:func:`mounted_home`).

Start sets, each start drawn from its own generator, seeded by (``--seed``, robot,
scenario, set, index) through numpy's ``SeedSequence`` (the same seed gives the same
starts on any machine, whatever ``--n``, ``--workers`` or the other sets):

- ``nominal``: the scenario's own start, one run per policy (the reference; not pooled
  into the summary's ``all``);
- ``perturb-10`` / ``perturb-25``: the scenario's ``arm_deg`` plus a uniform ±10° / ±25°
  per joint, clipped to 1e-3 rad inside the joint limits;
- ``random``: uniform inside the joint limits shrunk by 30 % of each joint's range at
  each end, kept when the tool is ≥ 0.35 m above the floor (world z of the tool at the
  scenario's platform start; not checked on the PMM, whose planar arm holds the tool at
  a constant 0.32 m) and the arm manipulability (the log's ``manip_arm``) is ≥ 0.03;
  rejection sampling, at most :data:`MAX_ATTEMPTS` draws per start.

Policies: ``seed`` (``bounds="seed"``), ``sns`` (``bounds="sns"``, with its default joint
and platform acceleration bounds) and ``sns-noacc`` (``bounds="sns",
accelerations=False``). Every policy runs on the same starts; the summary pairs them.

Per run: the metrics, worst tool error, whether it stayed within 1 mm of its waypoints
the whole run, limit crossings, speed-cap violations, accelerations, level-1 scale,
frozen rows, wall time, and a heuristic failure class (:func:`classify`). A run that
raises is a row with its error text. The summary table goes to stdout (to stderr when
``--json -`` takes stdout), the progress bar to stderr.
"""

from __future__ import annotations

import argparse
import csv
import functools
import gzip
import hashlib
import io
import json
import math
import multiprocessing
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from tqdm import tqdm

import wmra
from wmra.limits.joint_acceleration import DEFAULT_RAMP
from wmra.limits.platform_acceleration import DEFAULT_LINEAR, DEFAULT_YAW
from wmra.robot import MobileManipulator
from wmra.scenarios import (
    CAUSES,
    Setup,
    build,
    get_scenario,
    level_cause,
    run,
    scenario_robot,
    why_not_met,
)
from wmra.sweep import StartConditions, perturb_start, random_start
from wmra.sweep.points import MAX_ATTEMPTS, start_probe

from ._io import write_json
from .mounted import MOUNTS, mounted_robot

ROBOTS = ("pmm", "wmra", "tiago", "srs7")
#: example-robot-data's arms on a synthetic base (:mod:`bench.mounted`), run with --robots
MOUNTED = tuple(MOUNTS)
ALL_ROBOTS = ROBOTS + MOUNTED
KINDS = ("spherical", "track", "pick-place")
SETS = ("nominal", "perturb-10", "perturb-25", "random")
#: the sets pooled as "all" in the summary (the nominal start is one reference run)
POOLED = ("perturb-10", "perturb-25", "random")
POLICIES: dict[str, dict[str, Any]] = {
    "seed": {"bounds": "seed"},
    "sns": {"bounds": "sns"},
    "sns-noacc": {"bounds": "sns", "accelerations": False},
}
#: (robot, kind) → (scenario, variant); a pair that is missing is not defined
CASES: dict[tuple[str, str], tuple[str, str]] = {
    ("pmm", "spherical"): ("pmm-spherical", "ee-first-all"),
    ("pmm", "track"): ("pmm-track", "mm"),
    ("wmra", "spherical"): ("wmra-spherical", "ee-first-all"),
    ("wmra", "track"): ("wmra-track", "mm"),
    ("wmra", "pick-place"): ("wmra-pick-place", "mm"),
    ("tiago", "spherical"): ("tiago-spherical", "ee-first-all"),
    ("tiago", "track"): ("tiago-track", "mm"),
    ("srs7", "spherical"): ("tiago-spherical", "ee-first-all"),
    ("srs7", "track"): ("tiago-track", "mm"),
    **{(name, kind): case for name in MOUNTS for kind, case in (
        ("spherical", ("tiago-spherical", "ee-first-all")), ("track", ("tiago-track", "mm")),
        ("pick-place", ("wmra-pick-place", "mm")))},
}  # fmt: skip
PERTURB_DEG = {"perturb-10": 10.0, "perturb-25": 25.0}
RANDOM_MARGIN = 0.30  # share of each joint's range left out at each end
MIN_TOOL_HEIGHT = 0.35  # [m] above the floor (world z = 0)
MIN_MANIP = 0.03  # arm manipulability of a random start
NO_FLOOR_CHECK = {"pmm": "planar arm: the tool is at a constant 0.32 m"}
TOL_MM = 1e-3  # [m] the "within 1 mm" bound
LIMIT_TOL = 1e-9  # [rad], [rad/s] tolerance of a crossing / speed violation
FROZEN_SCALE = 1e-6  # level-1 scale below this …
FROZEN_ERR = 0.01  # … while the tool error is above this [m] is a frozen row
FREEZE_ROWS = 10  # a failed run with at least this many frozen rows is a "freeze"
ACC_TOL = 1e-6  # relative tolerance of an acceleration over the default bounds
WINDOW = 20  # rows up to the first row over 1 mm that the failure class is read from
TRANSIENT_ROWS = 5  # a failure with at most this many rows over 1 mm is transient
CHASE_ROWS = 20  # rows over 1 mm after the first one, most of them scaled: a chase
JSON_DIGITS = 4  # significant digits of the floats in the JSON …
FULL_PRECISION = ("arm_deg",)  # … except the starts
START_PERIODS = 5  # a run's start from rest, left out of "within the acceleration bounds"
ROCK_SHARE = 0.5  # a platform acceleration of at least this share of its default bound …
ROCKING_FLIPS = 20  # … changing sign this many times in a run: the platform rocks
WORSE_MM = (5e-3, 5e-2)  # [m] the larger margins "worse than seed" is also counted by
TRACK_END = 0.01  # [m] the platform this close to a track's end is at it
KAPPA_JUMP = 0.05  # [1/m] a jump of the track's curvature within one period
CLASSES = (
    "track-end",
    "track-junction",
    "start",
    "d-cap",
    "freeze",
    "joint-limit",
    "singularity",
    "damped",
    "scaled",
    "linearisation",
    "other",
    "error",
)

#: The synthetic robot's start [deg]: tool 0.74 m ahead of the base at 0.73 m height,
#: D = 0.89 m (tiago-spherical caps D at 1.0 m), arm manipulability 0.087.
SRS7_ARM_DEG = (30.0, 30.0, -30.0, 90.0, 30.0, 45.0, 0.0)
#: srs7's joints: axis, offset along the parent's z [m], limit ±[deg], speed [rad/s]
SRS7_JOINTS = (
    ("z", 0.10, 170.0, 1.7),
    ("y", 0.20, 120.0, 1.7),
    ("z", 0.00, 170.0, 1.7),
    ("y", 0.40, 120.0, 1.7),
    ("z", 0.00, 170.0, 2.2),
    ("y", 0.40, 120.0, 2.3),
    ("z", 0.00, 175.0, 2.3),
)
SRS7_TOOL = 0.15  # [m] flange to tool
SRS7_WHEEL = (0.15, 0.55)  # radius, separation [m]


def _inertial(mass: float = 1.0) -> str:
    return (
        f'<inertial><mass value="{mass}"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
        'ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def srs7_urdf() -> str:
    """URDF text of ``srs7``: a 7-DoF S-R-S arm (z y z y z y z, 0.4 + 0.4 + 0.15 m after
    the shoulder, shoulder 0.70 m above the floor) on a 0.7 × 0.5 m differential base.
    """
    radius, separation = SRS7_WHEEL
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="srs7">',
        f'<link name="base_footprint">{_inertial()}</link>',
        '<link name="base_link"><visual><geometry><box size="0.7 0.5 0.3"/></geometry>'
        f"</visual>{_inertial(20.0)}</link>",
        '<joint name="base_joint" type="fixed"><parent link="base_footprint"/>'
        f'<child link="base_link"/><origin xyz="0 0 {radius + 0.1}"/></joint>',
    ]
    for side, y in (("left", separation / 2), ("right", -separation / 2)):
        parts.append(
            f'<link name="wheel_{side}_link"><collision><origin rpy="1.5708 0 0"/><geometry>'
            f'<cylinder radius="{radius}" length="0.05"/></geometry></collision>'
            f"{_inertial()}</link>"
        )
        parts.append(
            f'<joint name="wheel_{side}_joint" type="continuous"><parent link="base_footprint"/>'
            f'<child link="wheel_{side}_link"/><origin xyz="0 {y} {radius}"/>'
            '<axis xyz="0 1 0"/><limit effort="10" velocity="10"/></joint>'
        )
    parts.append(f'<link name="arm_base_link">{_inertial()}</link>')
    parts.append(
        '<joint name="arm_mount" type="fixed"><parent link="base_link"/>'
        '<child link="arm_base_link"/><origin xyz="0.15 0 0.15"/></joint>'
    )
    parent = "arm_base_link"
    for i, (axis, z, limit, speed) in enumerate(SRS7_JOINTS, 1):
        xyz = {"z": "0 0 1", "y": "0 1 0"}[axis]
        lim = math.radians(limit)
        parts.append(f'<link name="link_{i}">{_inertial()}</link>')
        parts.append(
            f'<joint name="joint_{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link_{i}"/><origin xyz="0 0 {z}"/><axis xyz="{xyz}"/>'
            f'<limit lower="{-lim:.9f}" upper="{lim:.9f}" effort="50" velocity="{speed}"/>'
            "</joint>"
        )
        parent = f"link_{i}"
    parts.append(f'<link name="ee_link">{_inertial()}</link>')
    parts.append(
        f'<joint name="ee_joint" type="fixed"><parent link="{parent}"/><child link="ee_link"/>'
        f'<origin xyz="0 0 {SRS7_TOOL}"/></joint>'
    )
    parts.append("</robot>")
    return "\n".join(parts)


def srs7_robot() -> MobileManipulator:
    """Load ``srs7`` from its URDF (written to a temporary file)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "srs7.urdf"
        path.write_text(srs7_urdf(), encoding="utf-8")
        return MobileManipulator.from_urdf(
            path,
            ee_frame="ee_link",
            arm_joints=[f"joint_{i}" for i in range(1, 8)],
            wheel_joints=("wheel_left_joint", "wheel_right_joint"),
            platform_frame="base_link",
            arm_base_frame="arm_base_link",
            name="srs7",
            home=np.radians(SRS7_ARM_DEG).tolist(),
        )


_ROBOTS: dict[tuple[str, str], MobileManipulator] = {}


def case_robot(robot: str, kind: str) -> MobileManipulator:
    """The robot of a case, with its scenario's joint limits (loaded once per process)."""
    if robot in MOUNTS:  # its own limits in every case
        return mounted_robot(robot)
    sc = get_scenario(CASES[robot, kind][0])
    key = (robot, sc.joint_limits)
    if key not in _ROBOTS:
        _ROBOTS[key] = srs7_robot() if robot == "srs7" else scenario_robot(sc)
    return _ROBOTS[key]


def nominal_arm_deg(robot: str, kind: str) -> tuple[float, ...]:
    """The start of a case [deg]: its scenario's, srs7's own, or a mounted arm's
    (:func:`mounted_home`).
    """
    if robot in MOUNTS:
        return mounted_home(robot, kind)
    return SRS7_ARM_DEG if robot == "srs7" else get_scenario(CASES[robot, kind][0]).arm_deg


@functools.cache
def mounted_home(robot: str, kind: str) -> tuple[float, ...]:
    """A mounted arm's start of a case [deg]: the first random start (the ``random``
    set's rules) from a generator of its own, (0, robot, scenario, "home", 0), the
    conditions checked at the scenario's platform start.
    """
    scenario, variant = CASES[robot, kind]
    rob = mounted_robot(robot)
    finite = np.isfinite(rob.lower) & np.isfinite(rob.upper)
    mid = np.zeros(rob.n)  # any start: the platform's pose is what the probe needs
    mid[finite] = (rob.lower[finite] + rob.upper[finite]) / 2
    sc = get_scenario(scenario).with_variant(variant, arm_deg=tuple(rob.arm_to_edge_units(mid)))
    setup = build(sc, rob)
    conditions = StartConditions(RANDOM_MARGIN, MIN_MANIP, MIN_TOOL_HEIGHT)
    got = random_start(start_rng(0, robot, scenario, "home", 0), rob, setup.state0.base.copy(),
                       setup.ee_task.row_index, conditions, True, MAX_ATTEMPTS)  # fmt: skip
    if got is None:
        raise RuntimeError(f"no start of {robot}/{kind} in {MAX_ATTEMPTS} draws")
    return tuple(rob.arm_to_edge_units(got[0]).tolist())


# ---------------------------------------------------------------------------------- starts


@dataclass(frozen=True)
class Start:
    """One start configuration (or why none was found)."""

    arm_deg: tuple[float, ...] | None
    attempts: int
    tool_z: float | None
    manip_arm: float | None
    error: str | None = None


def start_rng(seed: int, robot: str, scenario: str, start_set: str, index: int):
    """The generator of one start: the same on every machine for the same arguments."""
    words = [seed, zlib.crc32(robot.encode()), zlib.crc32(scenario.encode())]
    words += [zlib.crc32(start_set.encode()), index]
    return np.random.default_rng(np.random.SeedSequence(words))


@functools.cache
def _start_probe(robot_name: str, kind: str):
    """(robot, platform start pose, ee-task row indices) of a case."""
    scenario, variant = CASES[robot_name, kind]
    robot = case_robot(robot_name, kind)
    sc = get_scenario(scenario).with_variant(variant, arm_deg=nominal_arm_deg(robot_name, kind))
    setup = build(sc, robot)
    return robot, setup.state0.base.copy(), setup.ee_task.row_index


def make_start(seed: int, robot_name: str, kind: str, start_set: str, index: int) -> Start:
    """Start ``index`` of a set (see the module docstring), drawn by the sweeps' own
    samplers (:func:`wmra.sweep.random_start`, :func:`wmra.sweep.perturb_start`) from
    this set's generator.
    """
    scenario = CASES[robot_name, kind][0]
    rng = start_rng(seed, robot_name, scenario, start_set, index)
    robot, base, rows = _start_probe(robot_name, kind)

    def probe(arm: np.ndarray) -> tuple[float, float]:
        return start_probe(robot, base, rows, arm)

    if start_set == "nominal":
        arm = robot.arm_from_edge_units(nominal_arm_deg(robot_name, kind))
        z, w = probe(arm)
        return Start(tuple(nominal_arm_deg(robot_name, kind)), 1, z, w)
    if start_set in PERTURB_DEG:
        arm0 = robot.arm_from_edge_units(nominal_arm_deg(robot_name, kind))
        amp = robot.arm_from_edge_units(np.full(robot.n, PERTURB_DEG[start_set]))
        arm = perturb_start(rng, robot, arm0, amp)
        z, w = probe(arm)
        return Start(tuple(robot.arm_to_edge_units(arm).tolist()), 1, z, w)
    if start_set != "random":
        raise ValueError(f"unknown start set {start_set!r}; valid: {', '.join(SETS)}")
    conditions = StartConditions(RANDOM_MARGIN, MIN_MANIP, MIN_TOOL_HEIGHT)
    got = random_start(rng, robot, base, rows, conditions, robot_name not in NO_FLOOR_CHECK,
                       MAX_ATTEMPTS)  # fmt: skip
    if got is None:
        return Start(None, MAX_ATTEMPTS, None, None, f"no start found in {MAX_ATTEMPTS} draws")
    arm, attempts, z, w = got
    return Start(tuple(robot.arm_to_edge_units(arm).tolist()), attempts, z, w)


# ------------------------------------------------------------------------------------ runs


def _max(x: np.ndarray) -> float:
    return float(np.max(x)) if x.size else 0.0


def run_record(log: dict[str, np.ndarray], setup: Setup) -> dict:
    """The per-run measures from a run's log arrays (row 0 is the start, rows 1… the steps).

    Accelerations are |Δq̇| / dt between consecutive rows, row 0 at rest. The ``at_first``
    block describes the 20 rows up to the first row over 1 mm (the window the failure
    class is read from).
    """
    robot, dt = setup.robot, setup.scenario.dt
    n = robot.n
    arm, qdot, scale = log["arm"], log["qdot"], log["scale"]
    vmax = robot.velocity_limit
    err = np.linalg.norm(log["ee_pos"] - log["ee_pos_des"], axis=1)
    crossing = np.any((arm < robot.lower - LIMIT_TOL) | (arm > robot.upper + LIMIT_TOL), axis=1)
    excess = np.abs(qdot[:, :n]) - vmax
    acc_signed = np.diff(qdot, axis=0) / dt  # row k - 1: the change into row k
    acc = np.abs(acc_signed)
    acc_ratio = acc[:, :n] / (vmax / DEFAULT_RAMP)
    over_acc = (
        np.any(acc_ratio > 1.0 + ACC_TOL, axis=1)
        | (acc[:, n] > DEFAULT_LINEAR * (1.0 + ACC_TOL))
        | (acc[:, n + 1] > DEFAULT_YAW * (1.0 + ACC_TOL))
    )
    # the largest acceleration as a multiple of sns's default bounds, after the start
    later_acc = acc[START_PERIODS:]
    bound_ratio = max(
        _max(acc_ratio[START_PERIODS:]),
        _max(later_acc[:, n]) / DEFAULT_LINEAR,
        _max(later_acc[:, n + 1]) / DEFAULT_YAW,
    )
    s, e = scale[1:], err[1:]
    frozen = (s < FROZEN_SCALE) & (e > FROZEN_ERR)
    over = np.flatnonzero(e > TOL_MM) + 1
    k1 = int(over[0]) if over.size else None
    k_worst = int(np.argmax(e) + 1) if e.size else 0
    manip, stack = log["manip_arm"], log["manip_stack"]
    rec: dict[str, Any] = {
        "err_max": _max(e),
        "err_final": float(e[-1]) if e.size else 0.0,
        "within_1mm": bool(_max(e) <= TOL_MM),
        "rows_over_1mm": int(over.size),
        "first_row_over_1mm": k1,
        "worst_row": k_worst,
        "steps": int(e.size),
        "limit_crossing_rows": int(np.count_nonzero(crossing)),
        "limit_crossing_max": max(
            0.0, _max(np.maximum(robot.lower - arm, arm - robot.upper).max(axis=1))
        ),
        "speed_violation_rows": int(np.count_nonzero(np.any(excess > LIMIT_TOL, axis=1))),
        "speed_excess_max": max(0.0, _max(excess)),
        "joint_acc_max": _max(acc[:, :n]),
        "joint_acc_ratio_max": _max(acc_ratio),
        "platform_lin_acc_max": _max(acc[:, n]),
        "platform_yaw_acc_max": _max(acc[:, n + 1]),
        "platform_yaw_rate_max": _max(np.abs(qdot[:, n + 1])),
        "platform_acc_flips": _flips(acc_signed[:, n], DEFAULT_LINEAR),
        "platform_yaw_acc_flips": _flips(acc_signed[:, n + 1], DEFAULT_YAW),
        "acc_over_default_rows": int(np.count_nonzero(over_acc)),
        "acc_bound_ratio_after_start": bound_ratio,
        "scale_min": float(np.min(s)) if s.size else 1.0,
        "scale_median": float(np.median(s)) if s.size else 1.0,
        "scale_below_1_rows": int(np.count_nonzero(s < 1.0 - 1e-9)),
        "frozen_rows": int(np.count_nonzero(frozen)),
        "first_frozen_row": int(np.flatnonzero(frozen)[0] + 1) if frozen.any() else None,
        "manip_arm_start": float(manip[0]),
        "manip_stack_start": float(stack[0]),
        "start_d": float(log["spherical"][0, 0]),
        "start_d_des": float(log["spherical_des"][0, 0]),
    }
    # a spherical start farther out than the capped D target: level 2 asks for the whole
    # gap in one period (gain 1/dt)
    rec["start_d_capped"] = bool(
        setup.spherical_task is not None and rec["start_d"] > rec["start_d_des"] + 1e-6
    )
    if rec["first_frozen_row"] is not None:
        rec["frozen_at_limit"] = bool(log["limit_margin"][rec["first_frozen_row"]] < 1e-3)
    if over.size:
        w = slice(max(1, k1 - WINDOW), k1 + 1)
        later = over[over > k1]
        kappa, at_end = None, False
        if setup.constraint is not None:
            track_s = log["track_s"]
            kappa = abs(setup.track.curvature(track_s[k1]) - setup.track.curvature(track_s[k1 - 1]))
            s_worst = float(track_s[k_worst])
            at_end = s_worst < TRACK_END or s_worst > setup.track.length - TRACK_END
        rec["at_first"] = {
            "t": float(log["t"][k1]),
            "scale_min": float(np.min(scale[w])),
            "manip_arm_min": float(np.min(manip[w])),
            "manip_stack_min": float(np.min(stack[w])),
            "limit_margin_min": float(np.min(log["limit_margin"][w])),
            "speed_ratio_max": float(np.max(np.abs(qdot[w, :n]) / vmax)),
            "acc_ratio_max": float(np.max(acc_ratio[w.start - 1 : w.stop - 1])),
            "damping_max": float(np.max(log["level_damping"][w, 0])),
            "level1_met": bool(log["level_met"][k1, 0] > 0.5),
            "yaw_rate_max": float(np.max(np.abs(qdot[w, n + 1]))),
            "track_curvature_jump": kappa,
        }
        rec["worst_at_track_end"] = bool(at_end)
        rec["transient"] = bool(over.size <= TRANSIENT_ROWS)
        rec["recovered"] = bool(rec["err_final"] <= TOL_MM)
        # the tool behind its waypoint for many rows while level 1 is scaled: the 1/dt gain
        # asks for the whole lag in one period, and the caps cut that request down
        chase = later[s[later - 1] < 1.0 - 1e-9] if later.size else later
        rec["chase"] = bool(later.size >= CHASE_ROWS and chase.size >= later.size // 2)
    return rec


def classify(rec: dict) -> str | None:
    """A first, heuristic class of a failed run (None when it stayed within 1 mm).

    The first rule that holds, read in the :data:`WINDOW` rows up to the first row over
    1 mm (``at_first``):

    - ``error``: the run raised (or no start was found);
    - ``track-end``: on a track, the platform at either end of it (within 1 cm) at the
      worst row: the tool's path goes beyond what the arm reaches from there;
    - ``track-junction``: at most :data:`TRANSIENT_ROWS` rows over 1 mm, the first where the
      platform crossed a jump of its track's curvature (> 0.05 1/m in one period);
    - ``start``: at most :data:`TRANSIENT_ROWS` rows over 1 mm, the first in rows 1-3 (the
      first period from rest: an acceleration bound, or a large level-2 correction);
    - ``d-cap``: a spherical run whose start is farther out than its capped D target, the
      first row over 1 mm within the first :data:`WINDOW` rows (level 2 asks the platform
      to close the gap in one period);
    - ``freeze``: ≥ :data:`FREEZE_ROWS` rows with level 1's scale < 1e-6 while the tool is
      > 1 cm off;
    - ``joint-limit``: a joint within 0.01 rad of a position limit in the window;
    - ``singularity``: the arm's or the stack's manipulability below 10 % of its start in
      the window;
    - ``damped``: level 1 not met while its SR damping is on in the window (its weighted
      Jacobian near singular: the joint-limit weights or a singular direction);
    - ``scaled``: level 1 scaled (scale < 0.999) in the window: a speed cap or an
      acceleration bound;
    - ``linearisation``: level 1 met (unscaled) in the step that left the tool over 1 mm:
      the one-period error of the first-order step (e.g. a platform yawing fast under a
      long arm);
    - ``other``.
    """
    if rec.get("error"):
        return "error"
    if rec["within_1mm"]:
        return None
    first = rec["at_first"]
    k1 = rec["first_row_over_1mm"]
    if rec["worst_at_track_end"]:
        return "track-end"
    if rec["transient"] and (first["track_curvature_jump"] or 0.0) > KAPPA_JUMP:
        return "track-junction"
    if rec["transient"] and k1 <= 3:
        return "start"
    if rec["start_d_capped"] and k1 <= WINDOW:
        return "d-cap"
    if rec["frozen_rows"] >= FREEZE_ROWS:
        return "freeze"
    if first["limit_margin_min"] < 0.01:
        return "joint-limit"
    if (
        first["manip_arm_min"] < 0.1 * rec["manip_arm_start"]
        or first["manip_stack_min"] < 0.1 * rec["manip_stack_start"]
    ):
        return "singularity"
    if first["damping_max"] > 0.0 and not first["level1_met"]:
        return "damped"
    if first["scale_min"] < 0.999:
        return "scaled"
    if first["level1_met"]:
        return "linearisation"
    return "other"


#: the metrics kept per run (``ee_pos_err_max`` is the row's ``err_max``)
METRICS = (
    "ee_pos_err_rms",
    "ee_rot_err_max",
    "platform_pos_err_max",
    "manip_arm_min",
    "joint_limit_margin_min",
    "platform_speed_max",
    "level1_met_fraction",
    "singular_steps",
)


@dataclass(frozen=True)
class Job:
    """One run: a case, a start and a policy."""

    robot: str
    kind: str
    start_set: str
    index: int
    policy: str
    start: Start
    catch_up: float | None = None  # Gains.catch_up of the acceleration-bounded policies
    second_order: bool = True  # False: Scenario.second_order off under the sns policies


def sort_key(row: dict) -> tuple:
    """Rows in a stable order, whatever the workers did first."""
    return (
        ALL_ROBOTS.index(row["robot"]),
        KINDS.index(row["kind"]),
        SETS.index(row["start_set"]),
        row["index"],
        list(POLICIES).index(row["policy"]),
    )


def run_job(job: Job) -> dict:
    """Run one job; a run that raises is a row with its error text."""
    scenario, variant = CASES[job.robot, job.kind]
    row: dict[str, Any] = {
        "robot": job.robot,
        "kind": job.kind,
        "scenario": scenario,
        "variant": variant,
        "start_set": job.start_set,
        "index": job.index,
        "policy": job.policy,
        "arm_deg": None if job.start.arm_deg is None else list(job.start.arm_deg),
        "start_attempts": job.start.attempts,
        "start_tool_z": job.start.tool_z,
        "error": job.start.error,
    }
    if job.start.arm_deg is None:
        row["class"] = "error"
        return row
    t0 = time.perf_counter()
    try:
        robot = case_robot(job.robot, job.kind)
        policy = POLICIES[job.policy]
        extra: dict[str, Any] = {}
        bounded = policy["bounds"] == "sns" and policy.get("accelerations", True)
        if job.catch_up is not None and bounded:
            extra["gains"] = {"catch_up": job.catch_up}
        if not job.second_order and policy["bounds"] == "sns":
            extra["second_order"] = False
        result = run(scenario, variant, robot=robot, arm_deg=job.start.arm_deg, **policy, **extra)
        row["solver"] = result.log.meta["solver"]
        row.update({k: result.metrics.get(k) for k in METRICS})
        row.update(run_record(result.log.arrays, result.setup))
        if not row["within_1mm"]:  # the run's own reports: why its levels were not met
            row["why"] = " | ".join(why_not_met(result.log, top=2))
            k1 = row["first_row_over_1mm"]  # and what held level 1 as the tool fell behind
            row["cause"] = level_cause(result.log, np.arange(max(1, k1 - WINDOW), k1 + 1))
    except Exception as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    row["class"] = classify(row)
    return {k: v for k, v in row.items() if v is not None or k in ("error", "class")}


# --------------------------------------------------------------------------------- summary


def _ok(rows: Iterable[dict]) -> list[dict]:
    return [r for r in rows if not r.get("error")]


def _median(xs: Sequence[float]) -> float | None:
    return float(statistics.median(xs)) if xs else None


def summarize(rows: Sequence[dict]) -> list[dict]:
    """One summary row per robot × kind × start set × policy, and per robot × kind ×
    policy over all sets (``start_set`` = ``"all"``), with the pairing against ``seed``.
    """
    by_start: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        key = (r["robot"], r["kind"], r["start_set"], r["index"])
        by_start.setdefault(key, {})[r["policy"]] = r
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        for s in (r["start_set"], "all") if r["start_set"] in POOLED else (r["start_set"],):
            groups.setdefault((r["robot"], r["kind"], s, r["policy"]), []).append(r)
    # the second bound: within max(1 mm, 2× the nominal start's error), per
    # robot × kind × policy (the nominal run of the same policy)
    nominal = {
        (r["robot"], r["kind"], r["policy"]): r["err_max"]
        for r in rows
        if r["start_set"] == "nominal" and not r.get("error")
    }
    out = []
    order = (*SETS, "all")
    for key in sorted(
        groups,
        key=lambda k: (
            ALL_ROBOTS.index(k[0]),
            KINDS.index(k[1]),
            order.index(k[2]),
            list(POLICIES).index(k[3]),
        ),
    ):
        group = groups[key]
        ok = _ok(group)
        errs = [r["err_max"] for r in ok]
        classes = {c: sum(r.get("class") == c for r in group) for c in CLASSES}
        causes = {c: sum(r.get("cause") == c for r in group) for c in CAUSES}
        s: dict[str, Any] = {
            "robot": key[0],
            "kind": key[1],
            "start_set": key[2],
            "policy": key[3],
            "runs": len(group),
            "errors": sum(1 for r in group if r.get("error")),
            "within_1mm": sum(r["within_1mm"] for r in ok),
            "share_within_1mm": (sum(r["within_1mm"] for r in ok) / len(group)) if group else None,
            "nominal_bound": _nominal_bound(nominal.get((key[0], key[1], key[3]))),
            "within_nominal_bound": _within_nominal(ok, nominal.get((key[0], key[1], key[3]))),
            "err_median": _median(errs),
            "err_worst": max(errs) if errs else None,
            "runs_with_limit_crossing": sum(r["limit_crossing_rows"] > 0 for r in ok),
            "limit_crossing_rows": sum(r["limit_crossing_rows"] for r in ok),
            "limit_crossing_max": max((r["limit_crossing_max"] for r in ok), default=None),
            "runs_with_speed_violation": sum(r["speed_violation_rows"] > 0 for r in ok),
            "speed_violation_rows": sum(r["speed_violation_rows"] for r in ok),
            "scale_median": _median([r["scale_median"] for r in ok]),
            "scale_min": min((r["scale_min"] for r in ok), default=None),
            "platform_lin_acc_max": max((r["platform_lin_acc_max"] for r in ok), default=None),
            "platform_yaw_acc_max": max((r["platform_yaw_acc_max"] for r in ok), default=None),
            "joint_acc_max": max((r["joint_acc_max"] for r in ok), default=None),
            "speed_excess_max": max((r["speed_excess_max"] for r in ok), default=None),
            "runs_over_default_acc": sum(r["acc_over_default_rows"] > 0 for r in ok),
            "runs_frozen": sum(r["frozen_rows"] > 0 for r in ok),
            "runs_rocking": sum(
                max(r["platform_acc_flips"], r["platform_yaw_acc_flips"]) > ROCKING_FLIPS
                for r in ok
            ),
            "runs_rocking_within_1mm": sum(
                max(r["platform_acc_flips"], r["platform_yaw_acc_flips"]) > ROCKING_FLIPS
                and r["within_1mm"]
                for r in ok
            ),
            "platform_acc_flips_max": max(
                (max(r["platform_acc_flips"], r["platform_yaw_acc_flips"]) for r in ok),
                default=None,
            ),
            "runs_failed_transient": sum(bool(r.get("transient")) for r in ok),
            "runs_failed_recovered": sum(bool(r.get("recovered")) for r in ok),
            "runs_chase": sum(bool(r.get("chase")) for r in ok),
            "classes": {c: k for c, k in classes.items() if k},
            "causes": {c: k for c, k in causes.items() if k},
            "wall_s_total": sum(r.get("wall_s", 0.0) for r in group),
        }
        if key[3] != "seed":
            pairs = [
                (p[key[3]], p["seed"])
                for (rb, kd, st, _), p in by_start.items()
                if (rb, kd) == key[:2] and (st == key[2] or (key[2] == "all" and st in POOLED))
                if key[3] in p and "seed" in p
                if not p[key[3]].get("error") and not p["seed"].get("error")
            ]
            s["paired"] = len(pairs)
            s["worse_than_seed_by_1mm"] = sum(
                a["err_max"] > b["err_max"] + TOL_MM for a, b in pairs
            )
            for margin in WORSE_MM:
                s[f"worse_than_seed_by_{1e3 * margin:g}mm"] = sum(
                    a["err_max"] > b["err_max"] + margin for a, b in pairs
                )
            # worse where the seed run itself kept to sns's acceleration bounds (after its
            # start): the other worse runs are where seed moved faster than they allow
            s["worse_than_seed_in_bounds"] = sum(
                a["err_max"] > b["err_max"] + TOL_MM
                and b["acc_bound_ratio_after_start"] <= 1.0 + ACC_TOL
                for a, b in pairs
            )
            s["better_than_seed_by_1mm"] = sum(
                b["err_max"] > a["err_max"] + TOL_MM for a, b in pairs
            )
            s["seed_frozen_of_pairs"] = sum(b["frozen_rows"] > 0 for _, b in pairs)
        out.append(s)
    return out


def _flips(acc: np.ndarray, bound: float) -> int:
    """How often a platform acceleration [m/s² or rad/s²] reverses between consecutive
    periods with both at least :data:`ROCK_SHARE` of its default ``bound``: the
    platform rocking between its acceleration bounds, a lurch a person in the chair
    feels.
    """
    big = np.abs(acc) >= ROCK_SHARE * bound
    flip = np.sign(acc[1:]) != np.sign(acc[:-1])
    return int(np.count_nonzero(flip & big[1:] & big[:-1]))


def _nominal_bound(nominal_err: float | None) -> float | None:
    """max(1 mm, 2× the nominal run's worst error) [m], None without a nominal run."""
    return None if nominal_err is None else max(TOL_MM, 2.0 * nominal_err)


def _within_nominal(ok: Sequence[dict], nominal_err: float | None) -> int | None:
    """Runs whose worst error stays within :func:`_nominal_bound`."""
    bound = _nominal_bound(nominal_err)
    return None if bound is None else sum(r["err_max"] <= bound for r in ok)


def _f(x: float | None, fmt: str) -> str:
    return "n/a" if x is None else format(x, fmt)


def summary_table(summary: Sequence[dict]) -> str:
    """The summary as a Markdown table (also the one in docs/robustness.md).

    Columns: runs within 1 mm; runs within max(1 mm, 2× the same policy's nominal-start
    error) (the bound, in brackets); median and worst tool error [mm]; runs with a limit
    crossing (and the deepest [rad]); runs over a speed cap (and the largest excess
    [rad/s]); median of the runs'
    median level-1 scale / smallest scale; largest platform linear [m/s²] / yaw
    [rad/s²] and joint [rad/s²] acceleration; runs with a frozen row; against ``seed`` on
    the same starts, runs worse / better by > 1 mm, and worse by > 5 mm / > 5 cm / by
    > 1 mm where the seed run kept to sns's acceleration bounds after its start;
    failure classes (:func:`classify`).
    """
    head = (
        "| robot | kind | starts | policy | ≤ 1 mm | ≤ max(1 mm, 2× nominal) "
        "| err median / worst [mm] | crossings "
        "| speed viol. | scale med / min | plat. acc lin / yaw | joint acc | frozen "
        "| vs seed worse / better | worse > 5 mm / > 5 cm / seed in bounds "
        "| failure classes |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for s in summary:
        cls = ", ".join(f"{c} {k}" for c, k in s["classes"].items()) or "-"
        if s["runs_chase"]:
            cls += f" (chase {s['runs_chase']})"
        vs, margins = "-", "-"
        if s["policy"] != "seed":
            vs = f"{s['worse_than_seed_by_1mm']} / {s['better_than_seed_by_1mm']}"
            margins = " / ".join(
                str(s[k])
                for k in ("worse_than_seed_by_5mm", "worse_than_seed_by_50mm",
                          "worse_than_seed_in_bounds")
            )  # fmt: skip
        med = None if s["err_median"] is None else 1e3 * s["err_median"]
        worst = None if s["err_worst"] is None else 1e3 * s["err_worst"]
        cross = str(s["runs_with_limit_crossing"])
        if s["runs_with_limit_crossing"]:
            cross += f" ({s['limit_crossing_max']:.1e})"
        speed = str(s["runs_with_speed_violation"])
        if s["runs_with_speed_violation"]:
            speed += f" (+{s['speed_excess_max']:.1e})"
        lines.append(
            f"| {s['robot']} | {s['kind']} | {s['start_set']} | {s['policy']} "
            f"| {s['within_1mm']}/{s['runs']} | {_nominal_cell(s)} "
            f"| {_f(med, '.3g')} / {_f(worst, '.4g')} "
            f"| {cross} | {speed} "
            f"| {_f(s['scale_median'], '.3g')} / {_f(s['scale_min'], '.2g')} "
            f"| {_f(s['platform_lin_acc_max'], '.3g')} / {_f(s['platform_yaw_acc_max'], '.3g')} "
            f"| {_f(s['joint_acc_max'], '.3g')} | {s['runs_frozen']} | {vs} | {margins} "
            f"| {cls} |"
        )
    return "\n".join(lines) + "\n"


def _nominal_cell(s: dict) -> str:
    if s.get("within_nominal_bound") is None:
        return "n/a"
    return f"{s['within_nominal_bound']}/{s['runs']} ({1e3 * s['nominal_bound']:.3g} mm)"


# ------------------------------------------------------------------------------------ plot


def plot(rows: Sequence[dict], path: str) -> None:
    """Per robot × kind, the CDF of each run's worst tool error, per policy and start set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [c for c in CASES if any((r["robot"], r["kind"]) == c for r in rows)]
    cols = min(3, max(1, len(cases)))
    nrows = math.ceil(len(cases) / cols)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(4.6 * cols, 3.4 * nrows), squeeze=False, sharex=True
    )
    colors = {"seed": "tab:blue", "sns": "tab:red", "sns-noacc": "tab:green"}
    styles = {"perturb-10": ":", "perturb-25": "--", "random": "-"}
    errs = [r["err_max"] for r in _ok(rows)]
    lo = max(1e-7, min(errs, default=1e-6) / 2)
    hi = max(errs, default=1.0) * 2
    for ax, case in zip(axes.flat, cases, strict=False):
        for policy in POLICIES:
            for start_set in POOLED:
                sel = [
                    r
                    for r in rows
                    if (r["robot"], r["kind"]) == case
                    and r["policy"] == policy
                    and r["start_set"] == start_set
                ]
                if not sel:
                    continue
                # a run that raised counts as an error beyond the axis (never reaches 1)
                x = np.sort([r["err_max"] if not r.get("error") else math.inf for r in sel])
                x = np.r_[lo, x]
                y = np.arange(len(x)) / (len(x) - 1)
                ax.step(
                    np.clip(x, lo, hi),
                    y,
                    where="post",
                    color=colors[policy],
                    ls=styles[start_set],
                    lw=1.3,
                    label=f"{policy}, {start_set}",
                )
        ax.axvline(TOL_MM, color="0.4", lw=0.8)
        ax.set_xscale("log")
        ax.set_xlim(lo, hi)
        ax.set_ylim(0, 1.02)
        scenario, variant = CASES[case]
        ax.set_title(f"{case[0]}: {scenario} {variant}", fontsize=9)
        ax.grid(True, which="major", alpha=0.3)
    for ax in axes.flat[len(cases) :]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("worst tool error [m]")
    for ax in axes[:, 0]:
        ax.set_ylabel("share of starts ≤ x")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(POLICIES), fontsize=8)
    fig.suptitle("Worst tool error per start (CDF; grey line: 1 mm)", fontsize=11)
    fig.tight_layout(rect=(0, 0.03 + 0.03 * len(POOLED) / max(1, nrows), 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------ main


def _jsonable(x: Any) -> Any:
    """JSON values: floats to :data:`JSON_DIGITS` digits (starts in full), NaN/inf to null."""
    if isinstance(x, dict):
        return {k: x[k] if k in FULL_PRECISION else _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (float, np.floating)):  # 4 significant digits keep the file small
        return float(f"{x:.{JSON_DIGITS}g}") if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _csv(text: str, valid: Sequence[str], what: str) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in items if s not in valid]
    if bad or not items:
        raise SystemExit(f"unknown {what} {bad or text!r}; valid: {', '.join(valid)}")
    return items


def _blas() -> list[dict[str, Any]] | None:
    """The BLAS libraries loaded here and the kernels they chose (threadpoolctl)."""
    try:
        import threadpoolctl
    except ImportError:
        return None
    import scipy.linalg  # noqa: F401  (its own OpenBLAS, which numba's LAPACK calls use)

    return [
        {k: i.get(k) for k in ("prefix", "version", "architecture")}
        for i in threadpoolctl.threadpool_info()
        if i.get("user_api") == "blas"
    ]


def _numpy_simd() -> list[str] | None:
    """The SIMD targets numpy dispatches to here (what ``numpy.show_runtime`` calls
    found): on an AVX-512 machine numpy's own sin, cos, exp … round differently from
    the AVX2 ones, which a singular passage carries to millimetres. None if numpy does
    not say.
    """
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        return None
    return [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]


def numerics() -> dict[str, Any]:
    """What decides the rows' last bits besides the code and the seed: the BLAS kernels
    and numpy's SIMD targets, and the variables that pin them (``OPENBLAS_CORETYPE``,
    ``NPY_DISABLE_CPU_FEATURES``; docs/robustness.md, *How to run it*).
    """
    return {
        "blas": _blas(),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
        "numpy_simd": _numpy_simd(),
        "npy_disable_cpu_features": os.environ.get("NPY_DISABLE_CPU_FEATURES"),
    }


def _git_state() -> dict[str, Any] | None:
    """The checkout's commit, its uncommitted library files and a hash of their diff
    (read-only git calls), to tell which library the rows measured.
    """
    root = Path(__file__).resolve().parents[1]
    try:
        head, tree = subprocess.run(
            ["git", "rev-parse", "HEAD", "HEAD:wmra"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--", "wmra"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.splitlines()
        diff = subprocess.run(
            ["git", "diff", "HEAD", "--", "wmra"], cwd=root, capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return {
        "commit": head,
        "wmra_tree": tree,
        "uncommitted": [line.strip() for line in status],
        "wmra_diff_sha256": hashlib.sha256(diff).hexdigest() if diff else None,
    }


def _library(git: dict[str, Any] | None) -> Any:
    """What of the git state names the library (not the commit: others may land)."""
    return None if git is None else {k: v for k, v in git.items() if k != "commit"}


def _init_worker() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def write_rows(path: str, rows: list[dict]) -> None:
    """The rows as a gzip CSV, byte-for-byte the same for the same rows (no timestamp in
    the gzip header), columns in the first row's order plus any later ones.
    """
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in _jsonable(rows):
        writer.writerow({k: json.dumps(v) if isinstance(v, (list, dict)) else v
                         for k, v in row.items()})  # fmt: skip
    with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as gz:
        gz.write(buffer.getvalue().encode())


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; summary table on stdout (stderr with ``--json -``)."""
    parser = argparse.ArgumentParser(
        prog="python -m bench.robustness", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--n", type=int, default=50, help="starts per set (default 50)")
    parser.add_argument("--seed", type=int, default=16, help="seed of the starts (default 16)")
    parser.add_argument(
        "--robots",
        default=",".join(ROBOTS),
        help=f"comma list of {', '.join(ALL_ROBOTS)} (default {','.join(ROBOTS)}; the "
        "others are example-robot-data's arms on a synthetic base, bench/mounted.py)",
    )
    parser.add_argument("--kinds", default=",".join(KINDS))
    parser.add_argument("--sets", default=",".join(SETS))
    parser.add_argument("--policies", default=",".join(POLICIES))
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument(
        "--catch-up",
        type=float,
        metavar="A",
        help="catch-up acceleration of the acceleration-bounded policy (Gains.catch_up) "
        "[m/s², rad/s²]; default: the scenarios' 'auto'",
    )
    parser.add_argument(
        "--no-second-order",
        action="store_true",
        help="do not feed the tool's second-order error forward under the sns policies "
        "(Scenario.second_order, on there by default)",
    )
    parser.add_argument(
        "--quick", action="store_true", help="smoke run: 3 starts per set, the PMM only"
    )
    parser.add_argument("--json", metavar="FILE|-")
    parser.add_argument(
        "--rows",
        metavar="FILE.csv.gz",
        help="write the per-run rows there (gzip CSV) and keep only meta and summary in --json",
    )
    parser.add_argument("--plot", metavar="FILE.png")
    args = parser.parse_args(argv)
    if args.rows is not None and not args.rows.endswith(".csv.gz"):
        raise SystemExit(f"--rows {args.rows!r}: the rows file must end in .csv.gz")
    robots = _csv(args.robots, ALL_ROBOTS, "robots")
    kinds = _csv(args.kinds, KINDS, "kinds")
    sets = _csv(args.sets, SETS, "start sets")
    policies = _csv(args.policies, list(POLICIES), "policies")
    n = args.n
    if args.quick:
        n = min(n, 3)
        if args.robots == ",".join(ROBOTS):
            robots = ["pmm"]
    if n < 1:
        raise SystemExit("--n must be ≥ 1")
    if args.catch_up is not None and not (math.isfinite(args.catch_up) and args.catch_up > 0):
        raise SystemExit(f"--catch-up must be a finite acceleration > 0, got {args.catch_up}")
    cases = [(rb, kd) for rb in robots for kd in kinds if (rb, kd) in CASES]
    not_defined = [f"{rb}/{kd}" for rb in robots for kd in kinds if (rb, kd) not in CASES]
    git_start = _git_state()
    t0 = time.perf_counter()
    starts = {
        (rb, kd, st, i): make_start(args.seed, rb, kd, st, i)
        for rb, kd in cases
        for st in sets
        for i in range(1 if st == "nominal" else n)
    }
    jobs = [
        Job(rb, kd, st, i, pol, start, args.catch_up, not args.no_second_order)
        for (rb, kd, st, i), start in starts.items()
        for pol in policies
    ]
    rows: list[dict] = []
    bar = tqdm(total=len(jobs), desc="robustness", unit="run", file=sys.stderr)
    if args.workers > 1:
        ctx = multiprocessing.get_context("spawn" if sys.platform == "darwin" else "fork")
        with ctx.Pool(args.workers, initializer=_init_worker) as pool:
            for row in pool.imap_unordered(run_job, jobs, chunksize=4):
                rows.append(row)
                bar.update()
    else:
        for job in jobs:
            rows.append(run_job(job))
            bar.update()
    bar.close()
    wall = time.perf_counter() - t0
    rows.sort(key=sort_key)
    summary = summarize(rows)
    out = sys.stderr if args.json == "-" else sys.stdout
    out.write(summary_table([s for s in summary if s["start_set"] != "all"]))
    out.write("\nAll start sets together:\n\n")
    out.write(summary_table([s for s in summary if s["start_set"] == "all"]))
    if not_defined:
        out.write(
            f"\nnot defined: {', '.join(not_defined)} (pick-and-place is wmra-pick-place, "
            "the WMRA's only)\n"
        )
    out.write(f"\n{len(rows)} runs in {wall:.1f} s with {args.workers} worker(s)\n")
    doc = {
        "meta": {
            "command": "python -m bench.robustness "
            + " ".join(sys.argv[1:] if argv is None else argv),
            "seed": args.seed,
            "n": n,
            "robots": robots,
            "kinds": kinds,
            "start_sets": sets,
            "policies": {p: POLICIES[p] for p in policies},
            "catch_up": args.catch_up,
            "second_order": not args.no_second_order,
            "cases": {f"{rb}/{kd}": list(CASES[rb, kd]) for rb, kd in cases},
            "not_defined": not_defined,
            "srs7_urdf": "bench.robustness.srs7_urdf()",
            "mounted": {
                rb: {
                    "urdf": MOUNTS[rb].urdf,
                    "mount_xyz": MOUNTS[rb].xyz,
                    "mount_rpy": MOUNTS[rb].rpy,
                    "home_deg": {
                        kd: list(mounted_home(rb, kd)) for kd in kinds if (rb, kd) in CASES
                    },
                }
                for rb in robots
                if rb in MOUNTS
            },
            "srs7_arm_deg": list(SRS7_ARM_DEG),
            "random_start": {
                "margin": RANDOM_MARGIN,
                "min_tool_height_m": MIN_TOOL_HEIGHT,
                "min_manip_arm": MIN_MANIP,
                "max_attempts": MAX_ATTEMPTS,
                "no_floor_check": NO_FLOOR_CHECK,
            },
            "workers": args.workers,
            "wall_s": wall,
            "machine": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "pinocchio": pin.__version__,
            "wmra": wmra.__version__,
            # OpenBLAS picks its kernels by the CPU, and their last bits differ: the rows
            # are bitwise reproducible with the same kernels (OPENBLAS_CORETYPE)
            **numerics(),
            "git": git_start,
            # the tree changed while the runs ran: the rows may mix library versions
            "git_changed_during_run": _library(_git_state()) != _library(git_start),
        },
        "summary": summary,
        "rows": rows,
    }
    if args.rows is not None:
        write_rows(args.rows, rows)
        doc["rows"] = args.rows
    write_json(args.json, _jsonable(doc))
    if args.plot:
        plot(rows, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
