"""Registration against a reference frame and the EKF-fused pose built from it.

:class:`ReferenceRegistrar` registers each new frame against a reference: its
predecessor (``"consecutive"``) or a keyframe (``"keyframe"``: kept until the encoder
says the platform moved ``keyframe_distance`` or turned ``keyframe_angle``, or a
registration is rejected). Errors then accumulate only when the reference changes.

:class:`FusedPose` fuses each step's motion *from the reference* (Eq. 7.7-7.10: encoder
prediction, ICP measurement) and chains the result at each change of reference. The
encoder's covariance over n steps is Q(n) = Q_step (α n + β n²): random per-step errors
grow like n, systematic ones (a wheelbase error) like n²; :func:`calibrate_fusion` fits
α, β on the calibration run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidValueError, choices
from .ekf import PLANAR, IncrementFusion, increment_vector
from .icp import Frame, FrameRegistration, RegistrationResult, planar, se2

__all__ = [
    "REGISTRATIONS",
    "FusedPose",
    "ReferenceRegistrar",
    "RegistrationStep",
    "calibrate_fusion",
    "relative",
    "vectors",
]

REGISTRATIONS = ("keyframe", "consecutive")


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar motion from pose a to pose b (x, y, φ), as a 4 × 4 in a's frame."""
    return np.linalg.inv(se2(*a)) @ se2(*b)


@dataclass(frozen=True)
class RegistrationStep:
    """One registration against the reference.

    Attributes:
        ref_k: Frame index of the reference.
        since: Registered frames since the reference (1 for its successor).
        new_ref: Whether this frame became the reference.
        enc_step: Encoder motion since the previous registered frame [4 × 4].
        rel_enc: Encoder motion since the reference [4 × 4].
        rel_icp: ICP's motion since the reference (the encoder's where rejected).
        inc: ICP's motion since the previous registered frame.
        result: The registration itself.
    """

    ref_k: int
    since: int
    new_ref: bool
    enc_step: np.ndarray
    rel_enc: np.ndarray
    rel_icp: np.ndarray
    inc: np.ndarray
    result: RegistrationResult


class ReferenceRegistrar:
    """Registers frames against their predecessor or a keyframe, seeded by the encoder.

    Args:
        reg: The frame registration.
        kind: "keyframe" or "consecutive".
        keyframe_distance: New keyframe after this much motion [m] ...
        keyframe_angle: ... or this much turning [rad].
    """

    def __init__(
        self,
        reg: FrameRegistration,
        kind: str = "keyframe",
        keyframe_distance: float = 0.3,
        keyframe_angle: float = math.radians(10.0),
    ) -> None:
        if kind not in REGISTRATIONS:
            raise InvalidValueError(
                f"unknown registration {kind!r}; valid choices: {choices(REGISTRATIONS)}"
            )
        self.reg, self.kind = reg, kind
        self.keyframe_distance, self.keyframe_angle = keyframe_distance, keyframe_angle
        self._ref: Frame | None = None

    def step(self, frame: Frame, k: int, enc_pose: np.ndarray) -> RegistrationStep | None:
        """Register frame k (encoder pose ``enc_pose``); None for the very first frame."""
        enc_pose = np.asarray(enc_pose, dtype=float).copy()
        if self._ref is None:
            self._set_ref(frame, k, enc_pose)
            self._last_enc = enc_pose
            return None
        enc_step = relative(self._last_enc, enc_pose)
        rel_enc = relative(self._ref_enc, enc_pose)
        result = self.reg.register(frame, self._ref, rel_enc)
        self._since += 1
        if self.kind == "consecutive":
            inc = rel_icp = result.T_P
            new_ref = True
        else:
            if result.accepted:
                inc = np.linalg.inv(self._T_ref_last) @ result.T_P
                rel_icp = result.T_P
            else:
                inc = enc_step
                rel_icp = self._T_ref_last @ enc_step
            moved = planar(rel_enc)
            new_ref = bool(
                not result.accepted
                or np.hypot(*moved[:2]) > self.keyframe_distance
                or abs(moved[2]) > self.keyframe_angle
            )
            self._T_ref_last = rel_icp
        out = RegistrationStep(
            self._ref_k, self._since, new_ref, enc_step, rel_enc, rel_icp, inc, result
        )
        if new_ref:
            self._set_ref(frame, k, enc_pose)
        self._last_enc = enc_pose
        return out

    def _set_ref(self, frame: Frame, k: int, enc_pose: np.ndarray) -> None:
        self._ref, self._ref_k, self._ref_enc = frame, k, enc_pose
        self._since, self._T_ref_last = 0, np.eye(4)


class FusedPose:
    """The pose from fused motions relative to the reference, chained at each new one.

    Args:
        fusion: The EKF and its covariances.
        growth: Per motion class (α, β) of Q(n) = Q_step (α n + β n²).
        start: Initial pose (x, y, φ) [m, m, rad].
    """

    def __init__(
        self,
        fusion: IncrementFusion,
        growth: dict[str, tuple[float, float]],
        start: np.ndarray,
    ) -> None:
        self.fusion, self.growth = fusion, growth
        self._T_ref = se2(*start)
        self.pose = np.asarray(start, dtype=float).copy()

    def update(
        self, rel_enc: np.ndarray, rel_icp: np.ndarray | None, since: int, new_ref: bool
    ) -> np.ndarray:
        """Fuse one step's motions from the reference (6-vectors); the new pose."""
        a, b = self.growth[self.fusion.motion_class(rel_enc)]
        n = max(1, int(since))
        fused, _ = self.fusion.fuse(rel_enc, rel_icp, q_scale=a * n + b * n * n)
        T = self._T_ref @ se2(fused[0], fused[1], fused[5])  # planar: Δz, roll, pitch dropped
        self.pose = planar(T)
        if new_ref:
            self._T_ref = T
        return self.pose.copy()


def calibrate_fusion(
    steps: dict[str, np.ndarray], half_base: float, bias: bool = False
) -> tuple[IncrementFusion, dict[str, tuple[float, float]]]:
    """The EKF and its error growth from a calibration run's registration steps.

    Q comes from the encoder's per-step errors; R from ICP's errors against its
    reference (keyframe registrations do not accumulate error within a keyframe, so
    their per-step differences are not the measurement the filter sees); α, β from the
    encoder's errors against the reference (least squares on eᵀ Q_step⁻¹ e / 3 of
    Δx, Δy, Δyaw).

    Args:
        steps: :meth:`PipelineSteps.arrays` of the calibration run.
        half_base: b/2 [m].
        bias: Also fit the encoder bias model (an encoder calibration).
    """
    per_step = IncrementFusion.calibrate(
        steps["encoder"], steps["icp"], steps["truth"], steps["accepted"], half_base, bias=bias
    )
    rel = IncrementFusion.calibrate(
        steps["rel_encoder"], steps["rel_icp"], steps["rel_truth"], steps["accepted"], half_base
    )
    fusion = IncrementFusion(per_step.Q, rel.R, half_base, per_step.M)
    growth = {}
    for c in IncrementFusion.CLASSES:
        sel = np.array([fusion.motion_class(e) == c for e in steps["rel_encoder"]])
        n = steps["since"][sel].astype(float)
        e = (steps["rel_encoder"][sel] - steps["rel_truth"][sel])[:, PLANAR]
        Qi = np.linalg.inv(fusion.Q[c][np.ix_(PLANAR, PLANAR)])
        r = np.einsum("ij,jk,ik->i", e, Qi, e) / len(PLANAR)
        coef = (
            np.linalg.lstsq(np.column_stack([n, n * n]), r, rcond=None)[0]
            if len(n) >= 2
            else np.array([1.0, 0.0])
        )
        a, b = (max(0.0, float(v)) for v in coef)
        growth[c] = (a, b) if a + b > 0 else (1.0, 0.0)
    return fusion, growth


def vectors(step: RegistrationStep) -> tuple[np.ndarray, np.ndarray]:
    """(rel_enc, rel_icp) of a step as 6-vectors."""
    return increment_vector(step.rel_enc), increment_vector(step.rel_icp)
