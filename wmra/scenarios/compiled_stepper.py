"""The compiled stepper: whole chunks of steps inside the kernel
(:meth:`wmra.solver.fast.FastSolver.rollout`).

Targets are precomputed for every waypoint; the platform moves by the exact arc (or
along its track, as ``TrackConstraint.integrate``); one kinematics pass per step (row k's
kinematics come from step k + 1's pass, so row k1 − 1 of a chunk is logged with the next
chunk, and the last chunk runs one kinematics-only step past the end). The rows of each
chunk are logged in bulk.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from ..errors import InvalidValueError
from ..robot import Kinematics, State
from ..solver.fast import FastSolver, task_target
from ..solver.report import SolveReport
from .build import Setup
from .log import LogWriter
from .rows import rows_block
from .stepper import LogValues, Stepper

__all__ = ["CompiledStepper", "capped_spherical", "precomputed_speeds", "precomputed_targets"]

logger = logging.getLogger(__name__)


class CompiledStepper(Stepper):
    """Steps in the compiled kernel, for a stack the fast path covers.

    Args:
        setup: The built scenario.
        fast: Its :class:`~wmra.solver.fast.FastSolver`.
    """

    kind = "fast"

    def __init__(self, setup: Setup, fast: FastSolver) -> None:
        super().__init__(setup)
        self.fast = fast
        self._targets: np.ndarray | None = None
        self._speeds: np.ndarray | None = None
        self.arm, self.base = setup.state0.arm.copy(), fast.track_base(setup.state0)
        self.predicted = np.full(3, np.nan)  # where the last step put the tool [m]
        self._layout = fast.rollout_layout()
        N = len(setup.trajectory)
        self._rows = np.zeros((N, fast.rollout_width()))
        self._done = 1  # rows logged (row 0 by the run loop)

    def prepare(
        self, announce: Callable[[str], object] | None = None, *, single: bool = False
    ) -> None:
        """Load the kernel now, or compile it on its first use ever (announced)."""
        self.fast.warm_up(rollout=not single, announce=announce)

    def solve(
        self,
        state: State,
        kin: Kinematics,
        dt: float,
        previous: np.ndarray | None = None,
        predicted: np.ndarray | None = None,
    ) -> tuple[np.ndarray, SolveReport | None, LogValues | None]:
        qdot = self.fast.step(state, dt, previous=previous, predicted=predicted)
        self.predicted = self.fast.prediction()
        return qdot, None, self.fast.log_values()

    def prediction(self) -> np.ndarray | None:
        return None if np.isnan(self.predicted[0]) else self.predicted.copy()

    def advance(self, k0: int, k1: int, writer: LogWriter) -> None:
        setup = self.setup
        N = len(setup.trajectory)
        if self._targets is None:
            self._targets = precomputed_targets(setup, self.fast)
            self._speeds = precomputed_speeds(setup, self.fast)
        end = k1 + 1 if k1 == N else k1  # the last chunk: the kinematics of row N - 1
        reached = self.fast.rollout(
            k0, end, self.arm, self.base, self._targets, setup.scenario.dt,
            setup.ee_task.row_index, self._rows, self._speeds, self.predicted,
        )  # fmt: skip
        if reached < end:  # step `reached` gave a non-finite velocity
            self._flush(reached, writer)
            raise InvalidValueError(
                f"non-finite velocity at step {reached} (waypoint {reached}): a non-finite "
                "target or an unreachable state"
            )
        self._flush(min(end - 1, N), writer)  # row end - 1 waits for step end's kinematics

    def _flush(self, upto: int, writer: LogWriter) -> None:
        """Log the rows done … upto − 1."""
        if upto <= self._done:
            return
        R = self._rows[self._done : upto]
        c = {name: R[:, cols] for name, cols in self._layout.items()}
        manips = np.column_stack([c["manip_arm"], c["manip_ee"], c["manip_stack"]])
        held = c["held"].reshape(len(R), c["level_met"].shape[1], -1)
        values = (c["level_met"], c["level_residual"], c["level_damping"], c["singular"][:, 0],
                  c["scale"][:, 0], c["level_scale"], c["level_manip"], held)  # fmt: skip
        writer.extend(
            rows_block(
                self.setup, self._done, c["arm"], c["base"], c["qdot"], c["ee_pos"],
                c["ee_rot"].reshape(-1, 3, 3), c["platform_z"][:, 0], manips, values,
            )
        )  # fmt: skip
        self._done = upto

    def finish(self, label: str) -> None:
        if self.fast.track is not None and self.base[6] > 0:
            logger.warning(
                "%s: the platform reached an end of its track in %d steps; held at the end",
                label,
                int(self.base[6]),
            )
        super().finish(label)


def precomputed_targets(setup: Setup, fast: FastSolver) -> np.ndarray:
    """Every waypoint's targets for every task of the fast path, packed (N, width):
    what :meth:`Setup.set_targets` would give each task, as :func:`task_target` lays it out.
    """
    traj = setup.trajectory
    N = len(traj)
    values = []
    for task in fast.tasks:
        if task is setup.ee_task or task is setup.orientation_task:
            ee = np.zeros((N, 4, 4))
            ee[:, :3, :3] = traj.ee_rotation
            ee[:, :3, 3] = traj.ee_position
            ee[:, 3, 3] = 1.0
            values.append(ee.reshape(N, 16))
        elif task is setup.spherical_task:  # the rows' targets, then planar and eps
            fixed = task_target(task)[task.dim :]
            values.append(np.column_stack([capped_spherical(setup), np.tile(fixed, (N, 1))]))
        elif task is setup.platform_task:
            fixed = task_target(task)[3:]  # heading radius, lookahead
            values.append(np.column_stack([traj.platform_pose, np.tile(fixed, (N, 1))]))
        elif task is setup.progress_task:
            values.append(np.asarray(traj.track_s, dtype=float).reshape(N, 1))
        else:  # a task the setup does not aim at its waypoints
            raise InvalidValueError(f"task {task.name!r} has no waypoints in this scenario")
    return fast.pack_targets(values)


def precomputed_speeds(setup: Setup, fast: FastSolver) -> np.ndarray | None:
    """Every waypoint's catch-up speeds (:attr:`Setup.catch_up_speeds`) for every task of
    the fast path, packed (N, rows) by :meth:`FastSolver.pack_speeds`; None without any.
    """
    speeds = [setup.catch_up_speeds.get(task.name) for task in fast.tasks]
    if all(v is None for v in speeds):
        return None
    return fast.pack_speeds(speeds)


def capped_spherical(setup: Setup) -> np.ndarray:
    """The spherical task's rows at every waypoint, D capped as ``SphericalTask.set_target``
    caps it.
    """
    task = setup.spherical_task
    N = len(setup.trajectory)
    idx = [("D", "alpha", "beta").index(c) for c in task.components]
    rows = np.array(setup.spherical_targets[:, idx], dtype=float)
    if "D" in task.components and task.d_max is not None:
        i = task.components.index("D")
        a = task.components.index("alpha") if "alpha" in task.components else None
        if callable(task.d_max):
            caps = np.array([float(task.d_max(r[a] if a is not None else 0.0)) for r in rows])
        else:
            caps = np.full(N, float(task.d_max))
        rows[:, i] = np.minimum(rows[:, i], caps)
    return rows
