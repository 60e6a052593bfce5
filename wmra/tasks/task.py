"""Base class of all tasks.

A task computes only its error e(q) = target − value(q) and its Jacobian J(q) over the
robot's velocity vector ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` (so that ė = −J q̇ while the target is
still), and holds its target (a copy), its gain and an optional feed-forward velocity.
Priorities, weights and damping belong to the :class:`wmra.solver.Stack` that composes
tasks. The task velocity a solver asks for is

    ṙ = feed-forward + gain · e          (resolved-rate feedback, SPEC section 5)

With the feed-forward off and gain = 1/dt this is the dissertation's waypoint-error
scheme (each step corrects the whole error to the next waypoint, Eq. 9.4).

An optional braking-aware cap (:attr:`Task.catch_up`, the rows' own speed v and an
acceleration a) limits the feedback term of each row to

    |gain · e_i| ≤ v_i + √(2 a_i max(|e_i| − v_i dt, 0))

so a task whose error is one step of its targets' motion is corrected as before, and one
that has fallen further behind asks for no more speed than it can brake from at a_i,
instead of the whole lag in one period: under acceleration bounds that request overshoots
and swings (the classic deadbeat-with-saturation oscillation).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .._jit import njit
from ..errors import DimensionError, InvalidValueError, UnsupportedStackError
from ..robot import Kinematics, MobileManipulator

if TYPE_CHECKING:
    from ..solver.stack import Stack

__all__ = ["KernelRows", "Task", "catch_up_feedback"]


@njit(cache=True, inline="always")
def catch_up_feedback(fb, e, v, a, dt):
    """One row's feedback ``fb`` = gain · e capped by :attr:`Task.catch_up` (compiled; both
    paths use it): |fb| ≤ v + √(2 a max(|e| − v dt, 0)) [row units/s]; ``a`` ≤ 0 or
    ``dt`` ≤ 0: no cap.

    Args:
        fb: gain · e [row units/s].
        e: The row's error [row units].
        v: The row's own speed [row units/s].
        a: The catch-up acceleration [row units/s²].
        dt: The control period [s].
    """
    if a <= 0.0 or dt <= 0.0:
        return fb
    lag = abs(e) - v * dt
    cap = v + (math.sqrt(2.0 * a * lag) if lag > 0.0 else 0.0)
    if fb > cap:
        return cap
    if fb < -cap:
        return -cap
    return fb


class KernelRows(NamedTuple):
    """How a task's rows enter the fast path's kernel (:class:`wmra.solver.fast.FastSolver`).

    Attributes:
        kind: The task kind's code: the branch of the kernel's task loop that calls its
            compiled row function.
        row_param: One integer per row, handed to the row function (e.g. the end-effector
            row index, the spherical component).
        gradient_rows: Per row, for the "stack" manipulability gradient: the end-effector
            row whose Hessian differentiates it, -1 for a constant row, -2 when not
            covered.
        target_size: Floats per task in the kernel's target array
            (``compiled_target().size``).
    """

    kind: int
    row_param: tuple[int, ...]
    gradient_rows: tuple[int, ...]
    target_size: int


class Task(ABC):
    """A control objective with an error and a Jacobian.

    Args:
        gain: Feedback gain [1/s] applied to the error.
        name: Label used in solver reports.
    """

    #: Unit of each error row, for reports.
    units: tuple[str, ...] = ()

    def __init__(self, *, gain: float = 1.0, name: str | None = None) -> None:
        self.gain = gain
        self.name = name or type(self).__name__
        self._feedforward: np.ndarray | None = None
        self._catch_up: tuple[np.ndarray, np.ndarray] | None = None

    # -- configuration ----------------------------------------------------------------
    @property
    def gain(self) -> float:
        """Feedback gain [1/s]."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        value = float(value)
        if not math.isfinite(value) or value < 0.0:
            raise InvalidValueError(f"task gain must be a finite number >= 0 [1/s], got {value}")
        self._gain = value

    @property
    def feedforward(self) -> np.ndarray | None:
        """Feed-forward task velocity (same rows and units as the error, per second)."""
        return None if self._feedforward is None else self._feedforward.copy()

    @feedforward.setter
    def feedforward(self, value: Sequence[float] | np.ndarray | None) -> None:
        if value is None:
            self._feedforward = None
            return
        v = np.array(value, dtype=float).reshape(-1)
        if v.size != self.dim:
            raise DimensionError(
                f"{self.name}: feed-forward needs {self.dim} values ({', '.join(self.units)}), "
                f"got {v.size}"
            )
        if not np.all(np.isfinite(v)):
            raise InvalidValueError(f"{self.name}: feed-forward must be finite, got {v.tolist()}")
        self._feedforward = v

    @property
    def catch_up(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The braking-aware cap's (speed [row units/s], acceleration [row units/s²]) per
        row (copies), or None (no cap).
        """
        if self._catch_up is None:
            return None
        return self._catch_up[0].copy(), self._catch_up[1].copy()

    @catch_up.setter
    def catch_up(
        self,
        value: tuple[float | Sequence[float] | np.ndarray, float | Sequence[float] | np.ndarray]
        | None,
    ) -> None:
        if value is None:
            self._catch_up = None
            return
        try:
            speed, accel = value
        except (TypeError, ValueError) as exc:
            raise InvalidValueError(
                f"{self.name}: catch_up is (speed, acceleration) per row or None, got {value!r}"
            ) from exc
        try:
            v, a = (self._per_row(x) for x in (speed, accel))
        except ValueError as exc:
            raise InvalidValueError(
                f"{self.name}: catch_up needs one value or {self.dim} per row "
                f"({', '.join(self.units)}), got {value!r}"
            ) from exc
        # a NaN fails the comparisons, an inf the finite sum (a scenario sets this per step)
        if not (math.isfinite(float(v.sum() + a.sum())) and v.min() >= 0 and a.min() > 0):
            raise InvalidValueError(
                f"{self.name}: catch_up needs speeds >= 0 and accelerations > 0 per row "
                f"({', '.join(self.units)}), got {v.tolist()}, {a.tolist()}"
            )
        self._catch_up = (v, a)

    def _per_row(self, x: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """x as a new float array of one value per row (a scalar repeated); ValueError if
        it is neither.
        """
        arr = np.array(x, dtype=float)
        if arr.shape == (self.dim,):
            return arr
        return np.broadcast_to(arr, (self.dim,)).copy()

    def catch_up_terms(self) -> tuple[np.ndarray, np.ndarray] | None:
        """:attr:`catch_up` as stored (not copied): for a solver that reads it at every
        step. Do not modify the arrays.
        """
        return self._catch_up

    def rate_terms(self) -> tuple[float, np.ndarray | None]:
        """(gain [1/s], feed-forward [row units/s] or None) as stored, not copied: for a
        solver that reads them at every step. Do not modify the array.
        """
        return self._gain, self._feedforward

    @property
    @abstractmethod
    def dim(self) -> int:
        """Number of task rows."""

    # -- the task's mathematics ---------------------------------------------------------
    @abstractmethod
    def compute_error(self, kin: Kinematics) -> np.ndarray:
        """Task error e = target − value, shape (dim,)."""

    @abstractmethod
    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        """Task Jacobian J = ∂value/∂q over ``[θ̇.., Ṡ, φ̇]``, shape (dim, n+2)."""

    def compute(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """(error, Jacobian) at once. Built-in tasks compute both in one compiled call
        (the function the fast path's kernel calls); by default the two methods above.
        """
        return self.compute_error(kin), self.compute_jacobian(kin)

    # -- the fast path ------------------------------------------------------------------
    def kernel_rows(self, robot: MobileManipulator, stack: Stack) -> KernelRows:
        """How this task enters the kernel; a task without compiled rows raises.

        Raises:
            UnsupportedStackError: The task (or this configuration of it) has no compiled
                row function; the general :func:`wmra.solver.solve` still runs it.
        """
        raise UnsupportedStackError(
            f"task {self.name!r} ({type(self).__name__}) has no compiled rows; use solve()"
        )

    def compiled_target(self) -> np.ndarray:
        """The task's floats as its compiled row function reads them (target, then any
        constant parameters), ``kernel_rows(...).target_size`` values.
        """
        raise UnsupportedStackError(f"task {self.name!r} has no compiled rows")

    def target_key(self) -> object | None:
        """An object whose identity changes whenever :meth:`compiled_target` does (the
        stored target array), so the fast path copies it only then; None: every step.
        """
        return None

    def compute_jacobian_derivative(self, kin: Kinematics) -> np.ndarray | None:
        """∂J/∂q_k along each velocity direction k, shape (dim, n+2, n+2), or ``None``
        when the task has no analytic derivative (then gradients fall back to finite
        differences).
        """
        return None

    def task_velocity(
        self, kin: Kinematics, error: np.ndarray | None = None, dt: float | None = None
    ) -> np.ndarray:
        """Desired task velocity ṙ = feed-forward + gain · e, the feedback capped by
        :attr:`catch_up` when one is set and a period is known.

        Args:
            kin: Kinematics of the current state.
            error: The task error if already computed.
            dt: The control period [s] (None: no cap).
        """
        e = self.compute_error(kin) if error is None else error
        rdot = self.gain * e
        if self._catch_up is not None and dt is not None and dt > 0:
            v, a = self._catch_up
            rdot = np.array([catch_up_feedback(rdot[i], e[i], v[i], a[i], dt)
                             for i in range(rdot.size)])  # fmt: skip
        if self._feedforward is not None:
            rdot = rdot + self._feedforward
        return rdot

    @staticmethod
    def _finite(name: str, value: object, shape: tuple[int, ...] | None = None) -> np.ndarray:
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidValueError(f"{name} must be numbers, got {value!r}") from exc
        if shape is not None and arr.shape != shape:
            raise DimensionError(f"{name} must have shape {shape}, got {arr.shape}")
        # one reduction first; the exact test only if the sum is not finite (NaN, inf, or
        # finite values so large that their sum overflows)
        if not math.isfinite(arr.sum()) and not np.all(np.isfinite(arr)):
            raise InvalidValueError(f"{name} must be finite, got {arr.tolist()}")
        return arr

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim}, gain={self.gain})"
