"""The general stepper: :func:`wmra.solver.solve` at every step (any tasks, any basis)."""

from __future__ import annotations

import numpy as np

from ..robot import Kinematics, State
from ..solver.report import SolveReport
from ..solver.solve import solve
from .build import Setup
from .log import LogWriter
from .rows import log_row
from .stepper import LogValues, Stepper

__all__ = ["GeneralStepper"]


class GeneralStepper(Stepper):
    """Each step: aim the tasks at waypoint k, solve at the current state, integrate over
    one period (on the track when there is one), log row k.
    """

    kind = "reference"

    def __init__(self, setup: Setup) -> None:
        super().__init__(setup)
        self.state = setup.state0
        self.kin: Kinematics | None = None  # of ``state``, computed when first needed
        self.qdot = np.zeros(setup.robot.nv)  # the last step's velocity (at rest first)
        self.predicted: np.ndarray | None = None  # where the last step put the tool [m]

    def solve(
        self,
        state: State,
        kin: Kinematics,
        dt: float,
        previous: np.ndarray | None = None,
        predicted: np.ndarray | None = None,
    ) -> tuple[np.ndarray, SolveReport | None, LogValues | None]:
        qdot, report = solve(self.setup.robot, kin, self.setup.stack, dt=dt, previous=previous,
                             predicted=predicted)  # fmt: skip
        self.predicted = report.predicted_ee
        return qdot, report, None

    def prediction(self) -> np.ndarray | None:
        return self.predicted

    def advance(self, k0: int, k1: int, writer: LogWriter) -> None:
        setup, robot, dt = self.setup, self.setup.robot, self.setup.scenario.dt
        if self.kin is None:
            self.kin = robot.forward(self.state)
        for k in range(k0, k1):
            setup.set_targets(k)
            qdot, report, _ = self.solve(self.state, self.kin, dt, self.qdot, self.predicted)
            self.qdot = qdot
            self.state = setup.stack.integrate(robot, self.state, qdot, dt)
            self.kin = robot.forward(self.state)
            writer.append(log_row(setup, k, self.state, self.kin, qdot, report))

    def finish(self, label: str) -> None:
        """The tasks already aim at the last waypoint."""
