"""Free translation along a track: the track-constrained base (ch. 6, SPEC section 7)."""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import InvalidValueError, choices
from ..robot import Kinematics, MobileManipulator, State
from ..trajectories.track import Track

__all__ = ["CURVATURES", "GIVE_WAY_INERTIA", "TrackConstraint"]

#: How :meth:`TrackConstraint.basis` reads the curvature: at the platform's point, or
#: averaged over the travel the step is predicted to make.
CURVATURES = ("period", "point")

#: The default weight of the platform's change of speed in level 1's give-way on a track
#: (:class:`TrackConstraint`): 8 took the rocking track runs of ``bench.robustness`` from
#: 70 to 18 (4: 23, 16: 16, with larger losses of the failed runs' tools).
GIVE_WAY_INERTIA = 8.0

#: A predicted travel shorter than this [m] reads the curvature at the point.
_MIN_TRAVEL = 1e-12

logger = logging.getLogger(__name__)


class TrackConstraint:
    """Restrict the platform to a track, leaving its speed Ṡ along it free.

    The heading is tied to the travelled distance by the track's *signed* curvature,
    φ̇ = κ Ṡ (Eq. 6.1 with Errata 5), so the velocity space shrinks to
    q̇_AS = [θ̇_1 … θ̇_n, Ṡ] (n + 1) and q̇ = B q̇_AS with the basis

        B = [[I_n, 0], [0, 1], [0, κ(s)]]        ((n+2) × (n+1)).

    Every task Jacobian J becomes J B, whose last column is J_Ṡ = J_S + κ J_φ
    (Eq. 6.4, 6.14, 8.18). The platform is parametrised by its arc length s along the
    track, so integration puts it exactly on the track with no drift.

    Which κ the step's basis holds (``curvature``):

    - ``"point"``: κ(s) at the platform, Eq. 6.1 as the dissertation has it. Over a period
      the platform then turns by κ(s) Ṡ dt in the solver's model, but by ∫κ ds along the
      track. Where the curvature jumps (a line meeting an arc, or two arcs turning
      opposite ways) the two differ by Δκ times the travel past the jump, and the tool,
      a lever arm away, is off by that angle for one period.
    - ``"period"`` (default): the mean curvature over the travel the step is predicted to
      make, κ̄ = (φ(s + Δs) − φ(s)) / Δs. It equals κ(s) on a line or an arc and is
      within |dκ/ds| Δs / 2 of it on a smooth track. The first solve takes
      Δs = Ṡ⁻ dt, the previous period's speed (the ``previous`` velocity of
      :func:`wmra.solver.solve`). Where the Ṡ it finds makes the platform turn by other
      than the track over Ṡ dt (by more than
      :data:`wmra.solver._track_eval.HEADING_TOL`: a jump of curvature inside the
      period and a change of speed), the step is solved again at the travel it made,
      then on the secant of the last two, up to ``travel_solves`` solves
      (:func:`wmra.solver._track_eval.next_travel`). Without a period or a previous
      velocity, or at rest, it is κ(s).

    How level 1 gives way on the track (``give_way_inertia`` μ): when the bounds scale
    level 1 (its task out of reach this period), the saturation-in-the-null-space policy
    moves on to the task velocity nearest the asked one that the bounds allow,
    min ‖Ĵ x − r‖² + k ‖x‖² (:func:`wmra.solver.sns.closest_inside`). On a track the
    platform's one rate Ṡ also turns it (φ̇ = κ Ṡ), and with the arm stretched that turn
    is often the only way left to move the tool sideways: the nearest velocity then
    swings Ṡ from one end of its acceleration bound to the other, period after period
    (the platform rocking at ±1 m/s², about 1 Hz, in 70 of 750 track runs of
    ``bench.robustness``). μ (Ṡ − Ṡ⁻)² added to that distance (Ṡ⁻ the previous
    period's speed) makes the give-way keep the platform's speed unless changing it
    closes √μ times as much task velocity: measured, the rocking track runs 70 → 18 at
    μ = 8 with every run's share within 1 mm as before (docs/robustness.md). It acts
    only under ``bounds="sns"`` with the platform's acceleration bounded
    (:class:`wmra.limits.PlatformAccelerationLimit`, there by default) and a period;
    the scale s itself and a level that fits are unchanged. 0 turns it off.

    Args:
        track: The platform's track.
        curvature: ``"period"`` or ``"point"`` (above).
        travel_solves: Under ``"period"``, the most solves of one step's travel search
            (≥ 1; 1: the previous speed's travel only).
        give_way_inertia: μ ≥ 0 (above) [(task velocity)² per (m/s)² of Ṡ's change].
    """

    def __init__(
        self,
        track: Track,
        curvature: str = "period",
        travel_solves: int = 8,
        give_way_inertia: float = GIVE_WAY_INERTIA,
    ) -> None:
        if not isinstance(track, Track):
            raise InvalidValueError(
                f"TrackConstraint needs a wmra Track, got {type(track).__name__}"
            )
        if curvature not in CURVATURES:
            raise InvalidValueError(
                f"unknown track curvature {curvature!r}; valid choices: {choices(CURVATURES)}"
            )
        if (
            isinstance(travel_solves, bool)
            or not isinstance(travel_solves, int | np.integer)
            or (travel_solves < 1)
        ):
            raise InvalidValueError(
                f"travel_solves must be an integer >= 1 (1: the previous speed's travel only), "
                f"got {travel_solves!r}"
            )
        mu = give_way_inertia
        if isinstance(mu, bool) or not isinstance(mu, int | float) or not (0 <= mu < math.inf):
            raise InvalidValueError(
                f"give_way_inertia must be a finite number >= 0 (0: off), got {mu!r}"
            )
        self.track = track
        self.curvature = curvature
        self.travel_solves = int(travel_solves)
        self.give_way_inertia = float(mu)

    def arclength(self, state: State) -> float:
        """Arc length s [m] of the platform on the track."""
        return self.track.arclength_of(state.x, state.y)

    def state_at(self, robot: MobileManipulator, arm: np.ndarray, s: float) -> State:
        """The state with the given arm positions and the platform at arc length s [m]."""
        return robot.state(arm, self.track.pose(s))

    def reduced_dim(self, robot: MobileManipulator) -> int:
        """Dimension n + 1 of the reduced velocity space."""
        return robot.nv - 1

    def travel(
        self, robot: MobileManipulator, dt: float | None, previous: np.ndarray | None
    ) -> float:
        """The travel Δs [m] the step's basis averages the curvature over: Ṡ⁻ dt under
        ``"period"`` (0 without ``dt`` or ``previous``), 0 under ``"point"``.

        Args:
            robot: The robot.
            dt: Control period [s], or None.
            previous: The velocity commanded in the period before ``[θ̇.., Ṡ, φ̇]``, or None.
        """
        if self.curvature == "point" or dt is None or previous is None:
            return 0.0
        return float(previous[robot.n]) * float(dt)

    def mean_curvature(self, s: float, travel: float) -> float:
        """κ̄ = (φ(s + Δs) − φ(s)) / Δs [1/m] over [s, s + Δs] (clipped to the track), or
        κ(s) when the clipped travel is below 1e-12 m.

        Args:
            s: Arc length [m].
            travel: Δs [m] (either sign).
        """
        end = min(max(s + travel, 0.0), self.track.length)
        ds = end - s
        if abs(ds) < _MIN_TRAVEL:
            return self.track.curvature(s)
        return math.remainder(self.track.heading(end) - self.track.heading(s), math.tau) / ds

    def heading_gap(self, s: float, kappa: float, travel: float) -> float:
        """|κ̄(travel) − κ| |travel| [rad]: how far a step whose basis held ``kappa``
        [1/m] and which travelled ``travel`` [m] from arc length ``s`` [m] turns the
        platform other than the track does.
        """
        return abs(self.mean_curvature(s, travel) - kappa) * abs(travel)

    def basis(self, kin: Kinematics, travel: float = 0.0) -> np.ndarray:
        """B, shape (n+2, n+1), with κ̄ over ``travel`` [m] (:meth:`travel`; 0: κ(s))."""
        n = kin.robot.n
        B = np.zeros((n + 2, n + 1))
        B[:n, :n] = np.eye(n)
        B[n, n] = 1.0
        B[n + 1, n] = self.mean_curvature(self.arclength(kin.state), travel)
        return B

    def basis_derivative(self, kin: Kinematics) -> np.ndarray:
        """∂B/∂q_AS_k, shape (n+2, n+1, n+1): only the Ṡ direction changes κ (dκ/ds).

        Under ``"period"`` the step's κ̄ − κ(s) is held fixed over the step's
        linearisation, so this is dκ/ds there too: κ̄ is the step's prediction of where the
        platform goes, not a function of the state for the objective's gradient to climb
        (differentiated, it would peak at Δκ / Δs where the curvature jumps, and the
        gradient would jolt Ṡ there). :func:`wmra.solver.solve` holds it fixed in its
        finite-difference gradients too.
        """
        n = kin.robot.n
        dB = np.zeros((n + 2, n + 1, n + 1))
        dB[n + 1, n, n] = self.track.curvature_rate(self.arclength(kin.state))
        return dB

    def integrate(
        self, robot: MobileManipulator, state: State, qdot: np.ndarray, dt: float
    ) -> State:
        """Advance along the track: θ += θ̇ dt, s += Ṡ dt, pose = track(s).

        Args:
            robot: The robot.
            state: Current state (on the track).
            qdot: Full ``[θ̇.., Ṡ, φ̇]`` (φ̇ is implied by the track and ignored) or
                reduced ``[θ̇.., Ṡ]`` velocity.
            dt: Duration [s].
        """
        qdot = np.asarray(qdot, dtype=float).reshape(-1)
        if qdot.size not in (robot.nv, robot.nv - 1):
            raise InvalidValueError(
                f"track velocity needs {robot.nv - 1} (reduced) or {robot.nv} values, "
                f"got {qdot.size}"
            )
        if not (np.all(np.isfinite(qdot)) and math.isfinite(dt)):
            raise InvalidValueError("track integration needs a finite velocity and dt")
        s = self.arclength(state) + qdot[robot.n] * dt
        if not 0.0 <= s <= self.track.length:
            logger.warning(
                "platform reached the end of its track (s = %.4f m of %.4f m); held at the end",
                s,
                self.track.length,
            )
            s = min(max(s, 0.0), self.track.length)
        return self.state_at(robot, state.arm + qdot[: robot.n] * dt, s)

    def __repr__(self) -> str:
        return (
            f"TrackConstraint(track={self.track!r}, curvature={self.curvature!r}, "
            f"travel_solves={self.travel_solves}, give_way_inertia={self.give_way_inertia})"
        )
