"""What a solve did, level by level."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..limits.rate_bounds import BOUND_KINDS

__all__ = [
    "KIND_ROWS",
    "ROW_ORDER",
    "WEIGHTS_RATIO",
    "LevelReport",
    "SolveReport",
    "held_codes",
    "held_labels",
]

#: The bound rows after the arm joints, in this order in the report's saturated rows on
#: both paths (then any other limit's rows in row order) and in a run log's ``held``.
#: "platform" and "platform yaw" are its forward speed and yaw rate rows, each bounded
#: by its acceleration or its speed cap (labelled like a joint's: "platform yaw
#: acceleration (upper)", "platform yaw speed (lower)").
ROW_ORDER = ("left wheel speed", "right wheel speed", "platform", "platform yaw",
             "track extent", "arm manipulability")  # fmt: skip
#: The slots of ``ROW_ORDER`` whose code says which bound held them, as an arm joint's
KIND_ROWS = ("platform", "platform yaw")

#: A damped level whose manipulability is this far below its Jacobian's own without the
#: joint weights is damped by the joint-limit weights (a joint near its limit), not by
#: a singularity of the kinematics.
WEIGHTS_RATIO = 100.0

#: A joint's bound kinds as :func:`held_codes` writes them: their codes in
#: :data:`wmra.limits.rate_bounds.BOUND_KINDS`.
_KIND_CODES = {kind: code for code, kind in enumerate(BOUND_KINDS) if code}


def held_codes(arm_joints: tuple[str, ...], saturated: tuple[str, ...]) -> np.ndarray:
    """A level's saturated rows (:attr:`LevelReport.saturated`) as a run log's ``held``
    row: one slot per arm joint then per :data:`ROW_ORDER` name, 0 inside, +k / −k at the
    upper / lower bound, k on an arm joint or a :data:`KIND_ROWS` slot the bound that
    held it (1 acceleration, 2 speed, 3 position), else 1. Rows of other limits are left
    out.
    """
    slots = {name: i for i, name in enumerate((*arm_joints, *ROW_ORDER))}
    out = np.zeros(len(slots))
    for label in saturated:
        text, side = label.rsplit(" ", 1)
        sign = 1.0 if side == "(upper)" else -1.0
        if text in slots:
            out[slots[text]] = sign
            continue
        name, _, kind = text.rpartition(" ")
        if name in slots and kind in _KIND_CODES:
            out[slots[name]] = sign * _KIND_CODES[kind]
    return out


def held_labels(arm_joints: tuple[str, ...], held: np.ndarray) -> tuple[str, ...]:
    """The labels of a ``held`` row (:func:`held_codes`), in slot order."""
    names = (*arm_joints, *ROW_ORDER)
    kinds = {v: k for k, v in _KIND_CODES.items()}
    out = []
    for i in np.flatnonzero(held).tolist():
        code = held[i]
        side = "(upper)" if code > 0 else "(lower)"
        kind = kinds.get(int(abs(code))) if i < len(arm_joints) or names[i] in KIND_ROWS else None
        out.append(f"{names[i]} {kind} {side}" if kind else f"{names[i]} {side}")
    return tuple(out)


@dataclass
class LevelReport:
    """One priority level of one solve.

    Attributes:
        name: Level label.
        units: Unit of each row.
        error: Task error before the step, e [row units].
        desired: Desired task velocity ṙ [row units / s].
        achieved: Task velocity J q̇ of the returned (capped) solution [row units / s].
        error_after: Predicted error after the step, e − J q̇ dt (None without dt).
        damping: SR factor k used on this level's projected Jacobian.
        manipulability: Manipulability of the projected Jacobian Ĵ_k.
        rank: Numerical rank of Ĵ_k.
        met: Whether ‖ṙ − J q̇‖ ≤ tolerance (1 + ‖ṙ‖).
        scale: Under ``bounds="sns"`` the level's task scale (1: its whole step; less:
            the largest share any velocity inside the bounds could give it); under
            ``"seed"`` the fraction of its contribution kept under the bounds (level 1:
            the uniform factor of the whole solution).
        saturated: What the level held at a bound (``bounds="sns"``): labels of the
            limit rows, each naming the bound, e.g. ``"elbow acceleration (upper)"`` (a
            joint's acceleration, speed or position bound), ``"left wheel speed
            (lower)"``, ``"platform yaw acceleration (upper)"`` (or ``"platform yaw
            speed (upper)"``, its cap), ``"track extent
            (upper)"``, ``"arm manipulability (lower)"``.
        unweighted_manipulability: Level 1 under joint weights (a weighting): the
            manipulability of its Jacobian without them (None otherwise). Far above
            ``manipulability`` (:data:`WEIGHTS_RATIO`), the weights of a joint near its
            limit, not the kinematics, are what its damping read.
        held: ``saturated`` as a run log's ``held`` row (:func:`held_codes`' layout,
            n + 6 slots), made by the solver from the rows themselves
            (:func:`wmra.solver.solve.held_row`); None under ``"seed"`` or in a report
            made without it.
    """

    name: str
    units: tuple[str, ...]
    error: np.ndarray
    desired: np.ndarray
    achieved: np.ndarray
    error_after: np.ndarray | None
    damping: float
    manipulability: float
    rank: int
    met: bool
    scale: float = 1.0
    saturated: tuple[str, ...] = ()
    unweighted_manipulability: float | None = None
    held: np.ndarray | None = None

    @classmethod
    def of(
        cls,
        level: Any,
        error: np.ndarray,
        desired: np.ndarray,
        achieved: np.ndarray,
        *,
        dt: float | None,
        tolerance: float,
        damping: float,
        manipulability: float,
        rank: int,
        scale: float,
        saturated: tuple[str, ...] = (),
        unweighted_manipulability: float | None = None,
        held: np.ndarray | None = None,
    ) -> LevelReport:
        """The report of ``level`` (a :class:`~wmra.solver.stack.Level`): its units from
        its tasks, the predicted error after a step of ``dt`` [s], and met as
        ‖ṙ − J q̇‖ ≤ tolerance (1 + ‖ṙ‖).
        """
        residual = float(np.linalg.norm(desired - achieved))
        return cls(
            name=level.name,
            units=tuple(u for task in level.tasks for u in task.units),
            error=error,
            desired=desired,
            achieved=achieved,
            error_after=None if dt is None else error - achieved * dt,
            damping=float(damping),
            manipulability=float(manipulability),
            rank=int(rank),
            met=residual <= tolerance * (1.0 + float(np.linalg.norm(desired))),
            scale=float(scale),
            saturated=tuple(saturated),
            unweighted_manipulability=(
                None if unweighted_manipulability is None else float(unweighted_manipulability)
            ),
            held=None if held is None else np.asarray(held, dtype=float),
        )

    @property
    def residual(self) -> float:
        """‖ṙ − J q̇‖: how much this level gave way [row units / s]."""
        return float(np.linalg.norm(self.desired - self.achieved))

    @property
    def error_norm(self) -> float:
        """‖e‖ before the step."""
        return float(np.linalg.norm(self.error))

    @property
    def why(self) -> str:
        """Why the level was not met, in a few words (``"met"`` if it was).

        Each cause that acted, in this order: its task scaled (by the bounds that held
        it, naming them, or by the speed caps under ``bounds="seed"``), its SR damping on
        near a singularity (of the level's Jacobian as it is solved: projected and
        weighted), or by the joint-limit weights where its Jacobian without them is far
        from singular (:attr:`unweighted_manipulability`, level 1), fewer directions
        than rows left to it (by the levels above, or a singular Jacobian); else the
        residual it was left with.
        """
        if self.met:
            return "met"
        m = len(self.desired)
        causes = []
        if self.scale < 1.0:
            by = (
                "the bounds at " + ", ".join(self.saturated) if self.saturated else "the speed caps"
            )
            causes.append(f"scaled to {self.scale:.3g} by {by}")
        if self.damping > 0.0:
            w, free = self.manipulability, self.unweighted_manipulability
            if free is not None and free > WEIGHTS_RATIO * w:
                causes.append(f"damped by the joint-limit weights (w = {w:.2g}, {free:.2g} "
                              "without them)")  # fmt: skip
            else:
                causes.append(f"damped near a singularity (w = {w:.2g})")
        if self.rank < m:
            causes.append(f"{self.rank} of its {m} directions left by the levels above")
        if not causes:
            causes.append(f"left a residual of {self.residual:.3g}")
        return "; ".join(causes)


@dataclass
class SolveReport:
    """The result of :func:`wmra.solver.solve` besides the velocity.

    Attributes:
        levels: One report per active level, in priority order.
        scale: Uniform factor (≤ 1) applied to respect the speed caps.
        weights: Diagonal of the joint weights W_q in the solver's space (ones without
            joint-limit avoidance).
        objective: Value of the manipulability objective (None without one).
        gradient: Its gradient in the solver's space (None without one).
        qdot_reduced: The solution in the solver's space ([θ̇.., Ṡ] on a track).
        objective_scale: Fraction of the gradient-projection term kept under the caps.
        bounds: The bounds policy (``Stack.bounds``).
        relaxation: 1 when the bounds could all be met; else the factor by which the
            soft (acceleration) bounds were widened about their centres so they could be
            (e.g. a yaw-acceleration bound against a track's change of curvature), or inf
            when even the hard bounds could not be met (each widened just enough).
        travel: On a track, the travel Δs [m] the step's basis averaged the curvature
            over (0: κ at the point; ``TrackConstraint``).
        heading_gap: How far the step turns the platform other than its track does over
            the travel it makes [rad] (0 without a track basis or a period).
        travel_solves: Solves the step took to find its travel (1 without a search).
        predicted_ee: Where the step's first-order model puts the tool after it,
            x + J_pos q̇ dt [m] (None without a period): the next step's ``predicted``.
        second_order: The gap δ [m] of ``Stack(second_order=True)`` fed forward this
            step (0: none).
    """

    levels: list[LevelReport]
    scale: float
    weights: np.ndarray
    objective: float | None = None
    gradient: np.ndarray | None = None
    qdot_reduced: np.ndarray = field(default_factory=lambda: np.zeros(0))
    objective_scale: float = 1.0
    bounds: str = "seed"
    relaxation: float = 1.0
    travel: float = 0.0
    heading_gap: float = 0.0
    travel_solves: int = 1
    predicted_ee: np.ndarray | None = None
    second_order: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def feasible(self) -> bool:
        """Whether the velocity met every bound as given."""
        return self.relaxation == 1.0

    @property
    def capped(self) -> bool:
        """Whether a speed cap shortened any term."""
        return (
            self.scale < 1.0
            or self.objective_scale < 1.0
            or any(lv.scale < 1.0 for lv in self.levels)
        )

    @property
    def gave_way(self) -> int | None:
        """Index of the first level that was not met (None if all were)."""
        for i, lv in enumerate(self.levels):
            if not lv.met:
                return i
        return None

    @property
    def gave_way_by(self) -> float:
        """Residual of the level that gave way (0 if none did)."""
        i = self.gave_way
        return 0.0 if i is None else self.levels[i].residual

    @property
    def singular(self) -> bool:
        """Whether SR damping was active on any level."""
        return any(lv.damping > 0.0 for lv in self.levels)

    @property
    def why(self) -> str:
        """Why the first level not met was not, e.g. ``"level 1 end-effector: scaled to
        0.42 by the bounds at elbow acceleration (upper)"`` (:attr:`LevelReport.why`),
        or ``"every level met"``; with the bounds widened to be met (:attr:`relaxation`)
        that is said first.
        """
        out = []
        if math.isinf(self.relaxation):
            out.append("no velocity met every bound (each widened to fit)")
        elif self.relaxation > 1.0:
            out.append(f"acceleration bounds widened x{self.relaxation:.3g} to be met")
        i = self.gave_way
        if i is None:
            out.append("every level met")
        else:
            lv = self.levels[i]
            out.append(f"level {i + 1} {lv.name}: {lv.why}")
        return "; ".join(out)

    def summary(self) -> str:
        """A few readable lines, one per level."""
        lines = []
        for i, lv in enumerate(self.levels):
            unit = ",".join(sorted(set(lv.units)))
            lines.append(
                f"level {i + 1} {lv.name}: |e| = {lv.error_norm:.3g} [{unit}], residual = "
                f"{lv.residual:.3g} [{unit}/s], k = {lv.damping:.3g}, "
                f"w = {lv.manipulability:.3g}, {'met' if lv.met else 'GAVE WAY: ' + lv.why}"
            )
        if math.isinf(self.relaxation):
            lines.append("bounds: no velocity meets them all (crossed); each widened to fit")
        elif self.relaxation > 1.0:
            lines.append(f"bounds: acceleration bounds widened x{self.relaxation:.3g} to be met")
        if self.bounds == "sns":
            for i, lv in enumerate(self.levels):
                if lv.saturated or lv.scale < 1.0:
                    lines.append(
                        f"level {i + 1}: task scale {lv.scale:.4f}, saturated: "
                        f"{', '.join(lv.saturated) or 'none'}"
                    )
            if self.objective_scale < 1.0:
                lines.append(f"bounds: gradient term kept {self.objective_scale:.3f}")
            return "\n".join(lines)
        if self.scale < 1.0:
            lines.append(f"speed caps: solution scaled by {self.scale:.4f}")
        cut = [
            f"{i + 1}: {lv.scale:.3f}" for i, lv in enumerate(self.levels[1:], 1) if lv.scale < 1.0
        ]
        if cut:
            lines.append("speed caps: lower levels kept " + ", ".join(cut))
        if self.objective_scale < 1.0:
            lines.append(f"speed caps: gradient term kept {self.objective_scale:.3f}")
        return "\n".join(lines)
