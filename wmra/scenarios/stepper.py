"""The stepper interface: how the run loop advances a built scenario.

:func:`wmra.scenarios.run` has one chunked loop (progress, checkpoints, interruption)
over a stepper; the stepper solves each step and logs its row. Two kinds:

- :class:`~wmra.scenarios.general_stepper.GeneralStepper`: :func:`wmra.solver.solve`
  step by step (any tasks);
- :class:`~wmra.scenarios.compiled_stepper.CompiledStepper`: whole chunks inside the
  compiled kernel (:meth:`wmra.solver.fast.FastSolver.rollout`).

The hardware loop (:func:`wmra.hw.loop.run_hardware`) uses the same stepper's
:meth:`Stepper.solve` at each measured state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from ..robot import Kinematics, State
from ..solver.report import SolveReport
from .build import Setup
from .log import LogWriter

__all__ = ["LogValues", "Stepper"]

#: what a log row keeps of a solve when there is no report: per level met (1/0),
#: residual, damping; singular (0/1), level 1's scale; per level the task scale, the
#: manipulability its damping read, and what held it (levels × (n + 6),
#: :func:`wmra.solver.report.held_codes`)
LogValues = tuple[
    np.ndarray, np.ndarray, np.ndarray, float, float, np.ndarray, np.ndarray, np.ndarray
]


class Stepper(ABC):
    """Advances a built scenario: solves its steps and logs their rows.

    Args:
        setup: The built scenario (robot, trajectories, stack, its start).
    """

    #: the log's ``solver`` field
    kind: str = "stepper"

    def __init__(self, setup: Setup) -> None:
        self.setup = setup

    def prepare(  # noqa: B027 - nothing to load by default
        self, announce: Callable[[str], object] | None = None, *, single: bool = False
    ) -> None:
        """Load what the steps need before the loop (and its progress bar) starts:
        what :meth:`advance` calls, or with ``single`` what :meth:`solve` calls.
        """

    @abstractmethod
    def advance(self, k0: int, k1: int, writer: LogWriter) -> None:
        """Run steps k0 … k1 − 1 (step k aims at waypoint k) and log their rows.

        Raises:
            InvalidValueError: A step gave a non-finite velocity (the rows before it are
                logged).
        """

    def finish(self, label: str) -> None:
        """After the last step: leave the tasks at the last waypoint."""
        self.setup.set_targets(len(self.setup.trajectory) - 1)

    @abstractmethod
    def solve(
        self,
        state: State,
        kin: Kinematics,
        dt: float,
        previous: np.ndarray | None = None,
        predicted: np.ndarray | None = None,
    ) -> tuple[np.ndarray, SolveReport | None, LogValues | None]:
        """One step's velocity at a (measured) state, the tasks' targets already set:
        (q̇ [rad/s, m/s, rad/s], the report or None, the log values or None).
        ``previous`` is the last commanded velocity, for the acceleration bounds (None:
        at rest); ``predicted`` where the last step put the tool [m], for
        ``Stack(second_order=True)`` (None: no feed-forward).
        """

    @abstractmethod
    def prediction(self) -> np.ndarray | None:
        """Where the last :meth:`solve` put the tool after its period [m] (x + J_pos q̇
        dt), the next call's ``predicted``; None before the first.
        """
