"""Keyframe pose graph with loop closure (Open3D's pose-graph optimisation).

The ``"graph"`` registration is the keyframe registration plus a graph over its
keyframes: nodes are the keyframes' platform poses, each new keyframe is joined to its
predecessor by the motion the pipeline measured (ICP's, or the EKF's fusion of it with
the encoder), and :class:`LoopCloser` joins it to *earlier* keyframes it sees again:

- candidates: keyframes at least ``min_gap`` keyframes back whose pose, chained from the
  keyframe registrations, lies within ``radius`` and ``angle`` of the new one's (the
  nearest ``max_candidates``);
- check: the registration from that guess must pass the frame registration's gates
  (fitness, jump from the guess, degeneracy) and reach ``min_fitness``.

:func:`optimise` solves the graph with Open3D's Levenberg-Marquardt and its line
process, which down-weights loop closures that disagree with the rest; node 0 is held
fixed. Edge information matrices are the registrations' own, Λ / s² (ω, t ordering;
:attr:`~wmra.odometry.icp.RegistrationResult.information` and the noise variance s²
learned on the calibration run), or the inverse of the EKF's covariance.

Edge convention (Open3D's): an edge from node ``i`` (older) to ``j`` (newer) holds
T_ij = T_i⁻¹ T_j, the motion from i to j in i's frame; Open3D stores it as
``PoseGraphEdge(j, i, T_ij)`` (source j, target i).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidValueError
from .icp import Frame, FrameRegistration, planar
from .threads import open3d, open3d_threads

__all__ = ["GraphEdge", "LoopCloser", "LoopEdge", "optimise", "planar_information"]


@dataclass(frozen=True)
class LoopEdge:
    """A loop closure found at run time.

    Attributes:
        older: Frame index of the earlier keyframe; newer: of the new keyframe.
        T: The registered motion from the older keyframe to the newer [4 × 4].
        information: The registration's information matrix (ω, t), up to s².
        fitness: The registration's fitness.
        seconds: Registration wall time [s].
    """

    older: int
    newer: int
    T: np.ndarray
    information: np.ndarray
    fitness: float
    seconds: float


@dataclass(frozen=True)
class GraphEdge:
    """An edge of the graph to optimise: nodes by index, T_ij, information (ω, t)."""

    i: int
    j: int
    T: np.ndarray
    information: np.ndarray
    loop: bool = False


@dataclass
class _Keyframe:
    k: int
    frame: Frame
    T_world: np.ndarray


@dataclass
class LoopCloser:
    """Finds loop closures for the keyframes of one pipeline as they are made.

    Args:
        reg: The registration (the pipeline's).
        radius: Candidate keyframes within this distance of the new one [m] ...
        angle: ... and this heading difference [rad].
        min_gap: Only keyframes at least this many keyframes back.
        max_candidates: Register against at most this many (the nearest).
        min_fitness: A loop closure needs at least this fitness.
    """

    reg: FrameRegistration
    radius: float = 1.0
    angle: float = math.radians(30.0)
    min_gap: int = 10
    max_candidates: int = 2
    min_fitness: float = 0.5
    keyframes: list[_Keyframe] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (self.radius > 0 and self.angle > 0 and self.min_gap >= 1):
            raise InvalidValueError(
                "LoopCloser needs radius > 0 [m], angle > 0 [rad] and min_gap >= 1, got "
                f"{self.radius}, {self.angle}, {self.min_gap}"
            )

    def add(self, k: int, frame: Frame, rel_from_ref: np.ndarray | None) -> list[LoopEdge]:
        """Frame k became a keyframe; its motion from the previous keyframe (None for
        the first). Returns the loop closures it makes.
        """
        if rel_from_ref is None or not self.keyframes:
            T_world = np.eye(4)
        else:
            T_world = self.keyframes[-1].T_world @ rel_from_ref
        new = _Keyframe(k, frame, T_world)
        edges = [self._close(old, new) for old in self._candidates(new)]
        self.keyframes.append(new)
        return [e for e in edges if e is not None]

    def _candidates(self, new: _Keyframe) -> list[_Keyframe]:
        pose = planar(new.T_world)
        near = []
        for old in self.keyframes[: max(0, len(self.keyframes) - self.min_gap + 1)]:
            p = planar(old.T_world)
            d = float(np.hypot(*(p[:2] - pose[:2])))
            if d < self.radius and abs(math.remainder(p[2] - pose[2], 2 * math.pi)) < self.angle:
                near.append((d, old))
        near.sort(key=lambda item: item[0])
        return [old for _, old in near[: self.max_candidates]]

    def _close(self, old: _Keyframe, new: _Keyframe) -> LoopEdge | None:
        guess = np.linalg.inv(old.T_world) @ new.T_world
        t0 = time.perf_counter()
        result = self.reg.register(new.frame, old.frame, guess)
        seconds = time.perf_counter() - t0
        if not result.accepted or result.partial or result.fitness < self.min_fitness:
            return None
        return LoopEdge(old.k, new.k, result.T_P, result.information, result.fitness, seconds)


def planar_information(cov_planar: np.ndarray, stiff: float = 1e8) -> np.ndarray:
    """A 6 × 6 information (ω, t) from a covariance of (Δx, Δy, Δyaw); z, roll and
    pitch held by ``stiff`` (a planar platform does not move in them).
    """
    info = np.diag([stiff, stiff, 0.0, 0.0, 0.0, stiff])
    inv = np.linalg.inv(np.asarray(cov_planar, dtype=float))
    idx = [3, 4, 2]  # (x, y, yaw) in (ωx, ωy, ωz, tx, ty, tz)
    info[np.ix_(idx, idx)] = inv
    return info


def optimise(
    poses: Sequence[np.ndarray],
    edges: Sequence[GraphEdge],
    max_correspondence_distance: float = 0.05,
    preference_loop_closure: float = 1.0,
) -> list[np.ndarray]:
    """The optimised node poses (node 0 fixed) of a pose graph.

    Args:
        poses: Initial node poses T_world_i [4 × 4].
        edges: The edges (odometry and loop closures).
        max_correspondence_distance: Open3D's line-process scale [m].
        preference_loop_closure: Weight of loop closures against odometry edges.

    Returns:
        The node poses after Levenberg-Marquardt (the poses unchanged without loops).
    """
    if not any(e.loop for e in edges):
        return [np.array(p, dtype=float) for p in poses]
    o3d = open3d()
    reg = o3d.pipelines.registration
    graph = reg.PoseGraph()
    for p in poses:
        graph.nodes.append(reg.PoseGraphNode(np.asarray(p, dtype=float)))
    for e in edges:
        graph.edges.append(
            reg.PoseGraphEdge(e.j, e.i, np.asarray(e.T, dtype=float),
                              np.asarray(e.information, dtype=float), uncertain=e.loop)
        )  # fmt: skip
    option = reg.GlobalOptimizationOption(
        max_correspondence_distance=max_correspondence_distance,
        edge_prune_threshold=0.25,
        preference_loop_closure=preference_loop_closure,
        reference_node=0,
    )
    # one thread: its normal equations are summed in parallel (.threads)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error), open3d_threads(1):
        reg.global_optimization(
            graph,
            reg.GlobalOptimizationLevenbergMarquardt(),
            reg.GlobalOptimizationConvergenceCriteria(),
            option,
        )
    return [np.asarray(n.pose).copy() for n in graph.nodes]
