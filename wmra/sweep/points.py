"""The points of a sweep: start configurations, grids over scenario fields, seeds.

A :class:`Point` is what one run changes: scenario field overrides (dotted names reach
into nested fields, ``gains.gpm``) and, for the odometry, a seed. Its ``key`` names it
in the results file, so a re-run of the same sweep knows which points are done.

Starts are drawn on the client, each from its own generator
``default_rng(SeedSequence([seed, crc32(kind), index]))``: the same seed gives the same
start ``i`` on any machine, whatever the number of points or workers.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InvalidValueError, choices
from ..robot import MobileManipulator, manipulability
from ..scenarios import Scenario, build
from .errors import SweepError

__all__ = [
    "MAX_ATTEMPTS",
    "Point",
    "StartConditions",
    "apply_overrides",
    "grid_points",
    "jsonable",
    "parse_grid",
    "perturb_start",
    "perturbed_starts",
    "random_start",
    "random_starts",
    "seed_points",
    "start_probe",
    "start_rng",
]

#: draws per random start before giving up
MAX_ATTEMPTS = 2000
#: perturbed starts are clipped this far inside the joint limits [rad]
CLIP_INSIDE = 1e-3  # [rad], [m] for a prismatic joint
#: fields a grid cannot sweep (the start has --starts; the rest are not run parameters)
NOT_SWEPT = (
    "name",
    "robot",
    "title",
    "chapter",
    "variants",
    "default_variant",
    "claims",
    "variant",
    "arm_deg",
)


@dataclass(frozen=True)
class Point:
    """One run of a sweep.

    Attributes:
        key: Its name in the results file, unique within the sweep.
        overrides: Scenario fields to override (dotted names for nested fields:
            ``{"gains.gpm": 5.0}``); starts are ``{"arm_deg": (...)}`` [deg].
        seed: The odometry data set's seed (odometry sweeps only).
    """

    key: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    seed: int | None = None

    def params(self) -> dict[str, Any]:
        """The point's parameters, JSON-friendly (tuples as lists)."""
        out: dict[str, Any] = {k: jsonable(v) for k, v in self.overrides.items()}
        if self.seed is not None:
            out["seed"] = self.seed
        return out


def jsonable(x: Any) -> Any:
    """``x`` as JSON values: mappings, sequences and arrays as dicts and lists, numpy
    scalars as Python's, non-finite floats as their names, anything else by ``repr``.
    """
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    return repr(x)


@dataclass(frozen=True)
class StartConditions:
    """What a random start must meet.

    Attributes:
        margin: Share of each joint's range left out at each end (0 ≤ margin < 0.5);
            continuous joints take (−π, π].
        min_manipulability: Arm manipulability √det(J Jᵀ) of the scenario's end-effector
            rows over the arm columns (the log's ``manip_arm``), at least this.
        min_height: The tool at least this high above the floor (world z = 0) [m], at the
            scenario's platform start.
    """

    margin: float = 0.3
    min_manipulability: float = 0.03
    min_height: float = 0.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and 0.0 <= self.margin < 0.5):
            raise InvalidValueError(f"start margin must be in [0, 0.5), got {self.margin!r}")
        for name in ("min_manipulability", "min_height"):
            if not math.isfinite(getattr(self, name)):
                raise InvalidValueError(f"start {name} must be finite")


def start_rng(seed: int, kind: str, index: int) -> np.random.Generator:
    """The generator of start ``index`` of a ``kind`` ("random", "around"), from ``seed``."""
    if seed < 0:
        raise InvalidValueError(f"seed must be >= 0, got {seed}")
    words = [seed, zlib.crc32(kind.encode()), index]
    return np.random.default_rng(np.random.SeedSequence(words))


def _finite_limits(robot: MobileManipulator) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = robot.lower.copy(), robot.upper.copy()
    lo[~np.isfinite(lo)], hi[~np.isfinite(hi)] = -math.pi, math.pi
    return lo, hi


def start_probe(
    robot: MobileManipulator, base: np.ndarray, rows: np.ndarray, arm: np.ndarray
) -> tuple[float, float]:
    """(tool height [m], arm manipulability) at ``arm`` [rad] on platform pose ``base``."""
    kin = robot.forward(robot.state(arm, base))
    z = float(kin.T_world_ee.translation[2])
    return z, manipulability(kin.J_world_ee[rows][:, : robot.n])


def random_start(
    rng: np.random.Generator,
    robot: MobileManipulator,
    base: np.ndarray,
    rows: np.ndarray,
    conditions: StartConditions,
    check_height: bool = True,
    max_attempts: int = MAX_ATTEMPTS,
) -> tuple[np.ndarray, int, float, float] | None:
    """A uniform draw inside the shrunk joint limits that meets ``conditions``.

    Args:
        rng: The start's generator (one ``uniform`` draw of n joints per attempt).
        robot: The robot (its joint limits).
        base: The platform pose (x [m], y [m], φ [rad]) the conditions are checked at.
        rows: End-effector rows of the manipulability (indices into x y z wx wy wz).
        conditions: What the start must meet.
        check_height: Check the tool height (a planar arm's tool has a fixed height).
        max_attempts: Draws before giving up.

    Returns:
        (arm [rad], attempts, tool height [m], manipulability), or None.
    """
    lo, hi = _finite_limits(robot)
    span = hi - lo
    a, b = lo + conditions.margin * span, hi - conditions.margin * span
    for attempt in range(1, max_attempts + 1):
        arm = rng.uniform(a, b)
        z, w = start_probe(robot, base, rows, arm)
        if (not check_height or z >= conditions.min_height) and w >= conditions.min_manipulability:
            return arm, attempt, z, w
    return None


def perturb_start(
    rng: np.random.Generator,
    robot: MobileManipulator,
    arm0: np.ndarray,
    amplitude: float | np.ndarray,
) -> np.ndarray:
    """``arm0`` plus a uniform ±``amplitude`` per joint [rad, or m for a prismatic joint;
    one value for all joints or one per joint], clipped inside the limits by
    :data:`CLIP_INSIDE` [rad or m].
    """
    lo, hi = _finite_limits(robot)
    d = rng.uniform(-amplitude, amplitude, robot.n)
    out: np.ndarray = np.clip(arm0 + d, lo + CLIP_INSIDE, hi - CLIP_INSIDE)
    return out


def _start_frame(
    scenario: Scenario, robot: MobileManipulator | None
) -> tuple[MobileManipulator, np.ndarray, np.ndarray]:
    setup = build(scenario, robot)
    return setup.robot, setup.state0.base.copy(), setup.ee_task.row_index


def random_starts(
    scenario: Scenario,
    n: int,
    *,
    seed: int = 0,
    conditions: StartConditions | None = None,
    robot: MobileManipulator | None = None,
) -> list[Point]:
    """``n`` random starts (points ``start-0000`` …) of a scenario (its variant applied).

    Raises:
        SweepError: A start meets the conditions in none of :data:`MAX_ATTEMPTS` draws.
    """
    _check_count(n)
    conditions = conditions or StartConditions()
    robot, base, rows = _start_frame(scenario, robot)
    check_height = not scenario.planar
    points = []
    for i in range(n):
        got = random_start(
            start_rng(seed, "random", i), robot, base, rows, conditions, check_height
        )
        if got is None:
            raise SweepError(
                f"no random start {i} of {scenario.name} in {MAX_ATTEMPTS} draws with margin "
                f"{conditions.margin}, manipulability >= {conditions.min_manipulability} and "
                f"the tool >= {conditions.min_height} m high; lower them"
            )
        points.append(Point(f"start-{i:04d}", {"arm_deg": _edge(robot, got[0])}))
    return points


def perturbed_starts(
    scenario: Scenario,
    n: int,
    around_deg: float,
    *,
    seed: int = 0,
    robot: MobileManipulator | None = None,
) -> list[Point]:
    """``n`` starts: the scenario's ``arm_deg`` plus a uniform ±``around_deg`` per joint
    [deg], [mm] for a prismatic joint (clipped inside the limits), points
    ``around-0000`` ….
    """
    _check_count(n)
    if not (math.isfinite(around_deg) and around_deg > 0):
        raise InvalidValueError(f"--around must be > 0 [deg, mm], got {around_deg!r}")
    robot = robot if robot is not None else _start_frame(scenario, None)[0]
    arm0 = robot.arm_from_edge_units(scenario.arm_deg)
    amp = robot.arm_from_edge_units(np.full(robot.n, float(around_deg)))
    points = []
    for i in range(n):
        arm = perturb_start(start_rng(seed, "around", i), robot, arm0, amp)
        points.append(Point(f"around-{i:04d}", {"arm_deg": _edge(robot, arm)}))
    return points


def seed_points(n: int, first: int = 0) -> list[Point]:
    """Odometry seeds ``first`` … ``first + n − 1`` (points ``seed-0000`` …)."""
    _check_count(n)
    if first < 0:
        raise InvalidValueError(f"seed must be >= 0, got {first}")
    return [Point(f"seed-{s:04d}", seed=s) for s in range(first, first + n)]


def _check_count(n: int) -> None:
    if not (isinstance(n, int) and n >= 1):
        raise InvalidValueError(f"the number of points must be an integer >= 1, got {n!r}")


def _edge(robot: MobileManipulator, arm: np.ndarray) -> tuple[float, ...]:
    """A start as a scenario's ``arm_deg``: [deg], [mm] for a prismatic joint."""
    return tuple(float(x) for x in robot.arm_to_edge_units(arm))


# ----------------------------------------------------------------------------- overrides


def apply_overrides(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """The scenario with ``overrides`` (dotted names for nested dataclass fields).

    Raises:
        InvalidValueError: An unknown field (the message lists the valid ones), or a
            value the scenario rejects.
    """
    flat: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for name, value in overrides.items():
        _field_value(scenario, name)
        top, _, sub = name.partition(".")
        if sub:
            nested.setdefault(top, {})[sub] = value
        else:
            flat[top] = tuple(value) if isinstance(value, list) else value
    for top, changes in nested.items():
        flat[top] = dataclasses.replace(getattr(scenario, top), **changes)
    return scenario.with_variant(None, **flat) if flat else scenario


def _parse_value(text: str, current: Any, name: str) -> Any:
    """A command-line value for a field whose value now is ``current``."""
    t = text.strip()
    if t.lower() == "none":
        return None
    if isinstance(current, bool):
        if t.lower() in ("true", "false"):
            return t.lower() == "true"
        raise InvalidValueError(f"{name}={text!r}: valid choices: 'true', 'false'")
    if isinstance(current, (int, float)) or current is None:
        try:
            value = float(t)
        except ValueError:
            if current is None or isinstance(current, str):
                return t
            raise InvalidValueError(f"{name}={text!r} is not a number") from None
        if not math.isfinite(value):
            raise InvalidValueError(f"{name}={text!r} is not finite")
        return int(value) if isinstance(current, int) and value.is_integer() else value
    if isinstance(current, str):
        try:  # fields that take a name or a number ("auto" or a time)
            value = float(t)
            return value if math.isfinite(value) else t
        except ValueError:
            return t
    raise InvalidValueError(
        f"scenario field {name!r} holds a {type(current).__name__}, which a grid cannot "
        "set from the command line (numbers, names, true/false and none only)"
    )


def parse_grid(scenario: Scenario, specs: Sequence[str]) -> dict[str, list[Any]]:
    """``["gains.gpm=1,5,10", "step=0.002,0.005"]`` → {field: values}, each value parsed
    as the field's type and checked by building the scenario with it.

    Raises:
        InvalidValueError: A malformed spec, an unknown field, a field given twice, a
            field that cannot be swept, or a value the scenario rejects.
    """
    grid: dict[str, list[Any]] = {}
    for spec in specs:
        name, sep, values = spec.partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise InvalidValueError(f"--set {spec!r}: expected FIELD=V1,V2,...")
        if name in grid:
            raise InvalidValueError(f"--set {name} given twice")
        if name.partition(".")[0] in NOT_SWEPT:
            raise InvalidValueError(
                f"--set {name}: not a field a grid sweeps (starts: --starts); "
                f"not sweepable: {choices(NOT_SWEPT)}"
            )
        current = _field_value(scenario, name)
        parsed = [_parse_value(v, current, name) for v in values.split(",")]
        for v in parsed:
            apply_overrides(scenario, {name: v})  # the scenario's own checks, now
        grid[name] = parsed
    return grid


def _field_value(scenario: Scenario, name: str) -> Any:
    """The value of field ``name`` (dotted for nested fields) of ``scenario``."""
    top, _, sub = name.partition(".")
    fields = [f.name for f in dataclasses.fields(scenario)]
    if top not in fields:
        raise InvalidValueError(
            f"unknown scenario field {top!r}; valid choices: {choices(sorted(fields))}"
        )
    value = getattr(scenario, top)
    if sub:
        if not dataclasses.is_dataclass(value):
            raise InvalidValueError(f"scenario field {top!r} has no fields ({name!r})")
        names = [f.name for f in dataclasses.fields(value)]
        if sub not in names:
            raise InvalidValueError(
                f"unknown field {sub!r} of {top!r}; valid choices: "
                f"{choices(f'{top}.{n}' for n in names)}"
            )
        return getattr(value, sub)
    return value


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[Point]:
    """The product of a grid's values, one point each (key ``f1=v1|f2=v2``)."""
    names = list(grid)
    if not names:
        raise InvalidValueError("an empty grid")
    points = []
    for combo in itertools.product(*(grid[n] for n in names)):
        over = dict(zip(names, combo, strict=True))
        key = "|".join(f"{n}={jsonable(v)}" for n, v in over.items())
        points.append(Point(key, over))
    if len({p.key for p in points}) != len(points):
        raise InvalidValueError("a grid with repeated values")
    return points
