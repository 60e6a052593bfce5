"""What a sweep runs: a scenario (or the odometry square) and its points.

A :class:`Sweep` is plain data: the scenario configuration (its variant applied), the
robot when it is not the scenario's own (a :class:`~wmra.MobileManipulator` from a URDF,
as ``run(..., robot=...)`` takes it), or the odometry square's configuration, and the
points. That is what is sent to each worker, once. :class:`PointRunner` runs points in
one process: it holds the robot and, for the odometry, the calibration run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import socket
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..errors import InvalidValueError, choices
from ..robot import MobileManipulator
from ..scenarios import Scenario, build, get_scenario, run, scenario_robot
from ..scenarios.runner import stepper_for
from .points import (
    Point,
    StartConditions,
    apply_overrides,
    grid_points,
    jsonable,
    parse_grid,
    perturbed_starts,
    random_starts,
    seed_points,
)

if TYPE_CHECKING:
    from ..odometry import SquareConfig, SquareRun

__all__ = ["NOMINAL", "OdometrySpec", "PointRunner", "Sweep", "worker_name"]

logger = logging.getLogger(__name__)

#: the key of the scenario's own run (its start and values), in every scenario sweep
NOMINAL = "nominal"
#: metrics that measure the machine, not the run: kept out of the rows' metrics
MACHINE_METRICS = ("wall_time_s",)


@dataclass(frozen=True)
class OdometrySpec:
    """The odometry square of a seed sweep (``wmra odometry square``'s options).

    Attributes:
        config: The square; its ``seed`` is the calibration run's base (the calibration
            data set is :func:`wmra.odometry.calibration_config` of it, seed + 1000),
            and each point replaces the seed by its own.
        modes: "offline" and/or "online".
        registrations: "keyframe", "consecutive" and/or "graph".
        bias: Also fit the encoder's systematic error on the calibration run.
    """

    config: SquareConfig
    modes: tuple[str, ...] = ("offline",)
    registrations: tuple[str, ...] = ("keyframe",)
    bias: bool = False

    @property
    def pipelines(self) -> list[tuple[str, str]]:
        """(mode, registration) of every pipeline evaluated."""
        return [(m, r) for m in self.modes for r in self.registrations]

    @property
    def single(self) -> bool:
        """One pipeline: its metrics are named ``method.metric`` (else
        ``mode/registration/method.metric``, the encoder once as ``encoder.metric``).
        """
        return len(self.pipelines) == 1


@dataclass(frozen=True)
class Sweep:
    """A set of runs: one scenario (or the odometry square), many points.

    Build one with :meth:`starts`, :meth:`grid` or :meth:`seeds`.

    Attributes:
        points: The points, in order.
        scenario: The scenario configuration, its variant applied (None for odometry).
        robot: The robot, when not the scenario's own.
        odometry: The odometry square (seed sweeps).
        origin: How the points were made (for the results file's header).
    """

    points: tuple[Point, ...]
    scenario: Scenario | None = None
    robot: MobileManipulator | None = None
    odometry: OdometrySpec | None = None
    origin: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if (self.scenario is None) == (self.odometry is None):
            raise InvalidValueError("a sweep has either a scenario or an odometry square")
        keys = [p.key for p in self.points]
        if len(set(keys)) != len(keys):
            raise InvalidValueError("a sweep's point keys must be unique")

    @property
    def kind(self) -> str:
        """The kind of points: "scenario" or "odometry"."""
        return "scenario" if self.scenario is not None else "odometry"

    # ------------------------------------------------------------------ constructors

    @staticmethod
    def _scenario(scenario: str | Scenario, variant: str | None) -> Scenario:
        base = get_scenario(scenario) if isinstance(scenario, str) else scenario
        return base.with_variant(variant)

    @classmethod
    def starts(
        cls,
        scenario: str | Scenario,
        n: int,
        *,
        variant: str | None = None,
        seed: int = 0,
        around: float | None = None,
        conditions: StartConditions | None = None,
        robot: MobileManipulator | None = None,
        overrides: Mapping[str, Any] | None = None,
    ) -> Sweep:
        """``n`` start configurations of a scenario, plus its nominal run.

        Args:
            scenario: A name or a :class:`Scenario`.
            n: Number of starts.
            variant: The variant (default: the scenario's).
            seed: Seed of the starts (>= 0).
            around: Perturb the scenario's own start by up to ±``around`` per joint, [deg]
                ([mm] for a prismatic joint); None: uniform random starts under
                ``conditions``.
            conditions: What a random start must meet (:class:`StartConditions`).
            robot: A robot other than the scenario's (e.g. from a URDF).
            overrides: Scenario fields set for every point (dotted names).
        """
        sc = apply_overrides(cls._scenario(scenario, variant), overrides or {})
        if around is not None:
            pts = perturbed_starts(sc, n, around, seed=seed, robot=robot)
            origin: dict[str, Any] = {"starts": "around", "around_deg": around, "seed": seed}
        else:
            conditions = conditions or StartConditions()
            pts = random_starts(sc, n, seed=seed, conditions=conditions, robot=robot)
            origin = {"starts": "random", "seed": seed, **dataclasses.asdict(conditions)}
        origin["overrides"] = {k: jsonable(v) for k, v in (overrides or {}).items()}
        return cls((Point(NOMINAL), *pts), scenario=sc, robot=robot, origin=origin)

    @classmethod
    def grid(
        cls,
        scenario: str | Scenario,
        grid: Mapping[str, Sequence[Any]] | Sequence[str],
        *,
        variant: str | None = None,
        robot: MobileManipulator | None = None,
    ) -> Sweep:
        """The product of values of scenario fields, plus the nominal run.

        Each value is checked by building the scenario with it (the other fields as
        they are), so a value the scenario or its tasks reject raises here, not in a run.

        Args:
            scenario: A name or a :class:`Scenario`.
            grid: {field: values} (dotted names for nested fields, ``gains.gpm``), or
                command-line specs ``["gains.gpm=1,5,10", "step=0.002,0.005"]``.
            variant: The variant (default: the scenario's).
            robot: A robot other than the scenario's.

        Raises:
            InvalidValueError: An unknown field or a value the scenario rejects.
        """
        sc = cls._scenario(scenario, variant)
        if isinstance(grid, Mapping):
            values = {k: list(v) for k, v in grid.items()}
        else:
            values = parse_grid(sc, grid)
        for name, vs in values.items():  # each value built once, before any run
            for v in vs:
                build(apply_overrides(sc, {name: v}), robot)
        origin = {"grid": {k: [jsonable(v) for v in vs] for k, vs in values.items()}}
        return cls((Point(NOMINAL), *grid_points(values)), scenario=sc, robot=robot, origin=origin)

    @classmethod
    def seeds(
        cls,
        n: int,
        *,
        seed: int = 0,
        config: SquareConfig | None = None,
        mode: str | Sequence[str] = "offline",
        registration: str | Sequence[str] = "keyframe",
        bias: bool = False,
    ) -> Sweep:
        """The odometry square over seeds ``seed`` … ``seed + n − 1``, one calibration run.

        Args:
            n: Number of seeds.
            seed: The first seed; the calibration run is that of ``seed``
                (:func:`wmra.odometry.calibration_config`, seed + 1000), shared by all.
            config: The square (default ``SquareConfig()``: 2 m, one loop, 640 × 480 at
                30 Hz); its seed is replaced.
            mode: "offline" (the default) and/or "online" ("online" needs
                ``config.online_rate_hz``); several are evaluated on the same squares.
            registration: "keyframe", "consecutive" and/or "graph".
            bias: Also fit the encoder's systematic error on the calibration run.
        """
        from ..odometry import MODES, REGISTRATIONS, SquareConfig

        modes = (mode,) if isinstance(mode, str) else tuple(mode)
        regs = (registration,) if isinstance(registration, str) else tuple(registration)
        for name, values, valid in (("mode", modes, MODES), ("registration", regs, REGISTRATIONS)):
            bad = [v for v in values if v not in valid]
            if bad or not values:
                raise InvalidValueError(
                    f"unknown {name} {bad[0] if bad else values!r}; valid choices: {choices(valid)}"
                )
        base = dataclasses.replace(config or SquareConfig(), seed=seed)
        if base.online_rate_hz is None and "online" in modes:
            raise InvalidValueError(
                "an online odometry sweep needs a fixed online_rate_hz (a measured rate "
                "differs between workers and machines)"
            )
        spec = OdometrySpec(base, modes, regs, bias)
        origin = {"seeds": n, "first_seed": seed}
        return cls(tuple(seed_points(n, seed)), odometry=spec, origin=origin)

    # ---------------------------------------------------------------------- identity

    def identity(self) -> dict[str, Any]:
        """What makes two sweeps the same (the points aside: a sweep can be extended)."""
        doc: dict[str, Any] = {"kind": self.kind}
        if self.scenario is not None:
            doc["scenario"] = jsonable(self.scenario.describe())
        if self.robot is not None:
            doc["robot"] = {
                "name": self.robot.name,
                "n": self.robot.n,
                "lower": self.robot.lower.tolist(),
                "upper": self.robot.upper.tolist(),
            }
        if self.odometry is not None:
            o = self.odometry
            doc["odometry"] = {
                "config": jsonable(dataclasses.asdict(o.config)),
                "modes": list(o.modes),
                "registrations": list(o.registrations),
                "bias": o.bias,
            }
        origin = {k: v for k, v in self.origin.items() if k not in ("seeds",)}
        doc["origin"] = jsonable(origin)
        return doc

    def fingerprint(self) -> str:
        """A short hash of :meth:`identity`."""
        text = json.dumps(self.identity(), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def label(self) -> str:
        """A one-line name: ``tiago-track/mm`` or ``odometry-square``."""
        if self.scenario is None:
            return "odometry-square"
        v = self.scenario.variant
        return self.scenario.name + (f"/{v}" if v else "")


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


class PointRunner:
    """Runs a sweep's points in this process (a Dask worker, or the client itself),
    loading the robot once, not per point.

    Args:
        sweep: The sweep.
    """

    def __init__(self, sweep: Sweep) -> None:
        self.sweep = sweep
        self._robots: dict[tuple[str, str], MobileManipulator] = {}

    def robot_for(self, scenario: Scenario) -> MobileManipulator:
        """The sweep's robot, or the scenario's own loaded once per joint-limit set (a
        grid may sweep ``joint_limits``).
        """
        if self.sweep.robot is not None:
            return self.sweep.robot
        key = (scenario.robot, scenario.joint_limits)
        if key not in self._robots:
            self._robots[key] = scenario_robot(scenario)
        return self._robots[key]

    def warm_up(self) -> float:
        """Load the compiled kernels the sweep's runs use, once (numba's cache or a
        compile); returns the seconds it took.
        """
        t0 = time.perf_counter()
        if self.sweep.scenario is not None:
            sc = self.sweep.scenario
            stepper_for(build(sc, self.robot_for(sc))).prepare()
        return time.perf_counter() - t0

    def run(self, point: Point, calibration: SquareRun | None = None) -> dict[str, Any]:
        """One point's row; a point that raises is a row with its error text."""
        t0 = time.perf_counter()
        row: dict[str, Any] = {"key": point.key, "params": point.params(), "status": "ok"}
        try:
            if self.sweep.kind == "scenario":
                row["metrics"], row["solver"] = self._scenario_metrics(point)
            else:
                row["metrics"] = odometry_metrics(self.sweep, point, calibration)
        except Exception as exc:  # a failing point is a row, never the end of the sweep
            row["status"] = "error"
            row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            logger.debug("point %s failed:\n%s", point.key, traceback.format_exc())
        row["wall_s"] = time.perf_counter() - t0
        row["worker"] = worker_name()
        return row

    def _scenario_metrics(self, point: Point) -> tuple[dict[str, Any], str]:
        """The run's metrics (numbers only) and the path it ran on ("fast" or
        "reference": a worker without numba runs the general one).
        """
        assert self.sweep.scenario is not None
        sc = apply_overrides(self.sweep.scenario, point.overrides)
        result = run(sc, robot=self.robot_for(sc))
        metrics = {
            k: v
            for k, v in result.metrics.items()
            if k not in MACHINE_METRICS and (v is None or isinstance(v, (bool, int, float)))
        }
        return metrics, str(result.log.meta["solver"])


def odometry_square(sweep: Sweep, point: Point) -> SquareRun:
    """The square of a point's seed (the first half of an odometry point)."""
    from ..odometry import run_square

    o = sweep.odometry
    assert o is not None and point.seed is not None
    config = dataclasses.replace(o.config, seed=point.seed)
    return run_square(config, modes=o.modes, registrations=o.registrations)


def odometry_calibration(sweep: Sweep) -> SquareRun:
    """The calibration run every point of an odometry sweep shares."""
    from ..odometry import calibration_config, run_square

    o = sweep.odometry
    assert o is not None
    return run_square(calibration_config(o.config), modes=o.modes, registrations=o.registrations)


def odometry_evaluate(sweep: Sweep, calibration: SquareRun, square: SquareRun) -> dict[str, Any]:
    """The metrics of a square against the calibration: ``evaluate``'s documents,
    flattened (``encoder.final_pos_err_m``, ``offline/graph/icp_optimised.…`` with several
    pipelines), the per-frame ICP time left out; the consistency as ``nees_…``.
    """
    from ..odometry import evaluate

    o = sweep.odometry
    assert o is not None
    out: dict[str, Any] = {}
    for mode, reg in o.pipelines:
        doc = evaluate(calibration, square, mode, reg, bias=o.bias)
        prefix = "" if o.single else f"{mode}/{reg}/"
        for method, values in doc["methods"].items():
            if not o.single and (
                method == "encoder" or (method, mode) == ("icp_updated", "offline")
            ):
                if method == "encoder":  # the same for every pipeline: once
                    out.update({f"encoder.{k}": x for k, x in values.items()})
                continue  # offline, icp_updated is icp_optimised
            out.update({f"{prefix}{method}.{k}": x for k, x in values.items()})
        for k, v in doc.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "icp_ms_per_frame":
                out[prefix + k] = v
        for run_name, per in doc["nees"].items():
            for what, st in per.items():
                out[f"{prefix}nees_{run_name}_{what}_mean"] = st["mean"]
                out[f"{prefix}nees_{run_name}_{what}_within_95"] = st["within_95"]
    out["paths"] = odometry_paths(sweep, calibration, square)
    return out


#: every how many frames a path is kept in a row (and its last frame)
PATH_EVERY = 10


def odometry_paths(
    sweep: Sweep, calibration: SquareRun, square: SquareRun
) -> dict[str, list[list[float]]]:
    """The paths of a point, every :data:`PATH_EVERY` frames, (x, y) [m] rounded to 0.1
    mm: the truth, the encoder and each pipeline's EKF-fused estimate.
    """
    from ..odometry import estimate

    o = sweep.odometry
    assert o is not None
    keep = sorted({*range(0, len(square.t), PATH_EVERY), len(square.t) - 1})

    def rows(poses: Any) -> list[list[float]]:
        return [[round(float(poses[k][0]), 4), round(float(poses[k][1]), 4)] for k in keep]

    out = {"truth": rows(square.truth), "encoder": rows(square.encoder)}
    for mode, reg in o.pipelines:
        est = estimate(calibration, square, mode, reg, bias=o.bias)
        out[f"{mode}/{reg}"] = rows(est["icp_optimised"])
    return out


def odometry_metrics(sweep: Sweep, point: Point, calibration: SquareRun | None) -> dict[str, Any]:
    """Both halves of an odometry point in one call."""
    if calibration is None:
        raise InvalidValueError("an odometry point needs the sweep's calibration run")
    return odometry_evaluate(sweep, calibration, odometry_square(sweep, point))
