"""Resolved-rate controller: tasks tied to trajectories, solved by a stack each step."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InvalidValueError
from .robot import MobileManipulator, State
from .solver.report import SolveReport
from .solver.solve import solve
from .solver.stack import Stack
from .tasks.task import Task

__all__ = ["Binding", "Controller"]


@dataclass(frozen=True)
class Binding:
    """Ties a task to a trajectory.

    Args:
        task: The task whose target follows the trajectory.
        target: ``target(t)`` → the task's target at time t [s] (what ``task.set_target``
            accepts).
        velocity: ``velocity(t)`` → the task's feed-forward velocity at time t (task
            rows per second), used when the controller's feed-forward is on.
    """

    task: Task
    target: Callable[[float], Any]
    velocity: Callable[[float], Sequence[float] | np.ndarray] | None = None


class Controller:
    """One control step: targets from the trajectories, then one stack solve.

    Each task asks for ṙ = feed-forward + gain · e (see :class:`wmra.tasks.Task`).

    - ``feedforward=False`` (the dissertation's waypoint-error scheme): the targets are
      the trajectories' values at the next waypoint t + dt; with gains 1/dt the whole
      error to the next waypoint is corrected in one period (Eq. 9.4).
    - ``feedforward=True``: ṙ = v_d(t) + gain · (x_d(t) − x(t)), the targets and
      velocities taken at t; the error then decays by (1 − gain·dt) per period.

    Only the caller's state, time and (optionally) last command enter a step: the
    controller keeps no memory between steps. Pass the velocity commanded in the period
    before as ``previous``: the stack's acceleration bounds
    (:class:`~wmra.limits.JointAccelerationLimit`, the scenarios' default) and a track
    basis's curvature over the period read it. Without it each step starts from rest,
    and acceleration bounds then cap every speed at a_max dt.

    Args:
        robot: The robot.
        stack: The stack of tasks.
        bindings: Task-trajectory pairs.
        dt: Control period [s].
        feedforward: Add the trajectories' velocities.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        stack: Stack,
        bindings: Sequence[Binding] = (),
        *,
        dt: float,
        feedforward: bool = False,
    ) -> None:
        dt = float(dt)
        if not math.isfinite(dt) or dt <= 0:
            raise InvalidValueError(f"dt must be a finite number > 0 [s], got {dt}")
        tasks = set(map(id, stack.tasks))
        for b in bindings:
            if id(b.task) not in tasks:
                raise InvalidValueError(f"bound task {b.task.name!r} is not in the stack")
            if feedforward and b.velocity is None:
                raise InvalidValueError(
                    f"feed-forward is on but the binding of {b.task.name!r} has no velocity"
                )
        self.robot = robot
        self.stack = stack
        self.bindings = tuple(bindings)
        self.dt = dt
        self.feedforward = bool(feedforward)

    def step(
        self,
        state: State,
        t: float,
        previous: np.ndarray | None = None,
        predicted: np.ndarray | None = None,
    ) -> tuple[np.ndarray, SolveReport]:
        """Velocity ``[θ̇.., Ṡ, φ̇]`` for the period starting at time t [s], and the report.

        Args:
            state: The robot's state.
            t: Time at the start of the period [s].
            previous: The velocity commanded in the period before ``[θ̇.., Ṡ, φ̇]``
                [rad/s, m/s, rad/s] (None: at rest), as :func:`wmra.solver.solve` takes it.
            predicted: The previous report's ``predicted_ee`` [m], for
                ``Stack(second_order=True)`` (None: no feed-forward this step).
        """
        # waypoint scheme: aim at the next waypoint; feed-forward: track x_d(t), v_d(t)
        t_target = float(t) if self.feedforward else float(t) + self.dt
        for b in self.bindings:
            b.task.set_target(b.target(t_target))
            b.task.feedforward = b.velocity(t_target) if self.feedforward else None
        kin = self.robot.forward(state)
        return solve(self.robot, kin, self.stack, dt=self.dt, previous=previous,
                     predicted=predicted)  # fmt: skip

    def advance(self, state: State, qdot: np.ndarray) -> State:
        """The state one period later under ``qdot`` (on the track if there is one)."""
        return self.stack.integrate(self.robot, state, qdot, self.dt)
