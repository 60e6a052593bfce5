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
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InvalidValueError, choices
from .bias import EncoderBias
from .ekf import PLANAR, IncrementFusion, increment_vector, nees
from .icp import Frame, FrameRegistration, RegistrationResult, planar, se2

__all__ = [
    "CHI2_3_95",
    "REGISTRATIONS",
    "FusedPose",
    "ReferenceRegistrar",
    "RegistrationStep",
    "calibrate_fusion",
    "consistency",
    "fusion_inputs",
    "q_scale",
    "relative",
    "vectors",
]

REGISTRATIONS = ("keyframe", "consecutive", "graph")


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
        kind: "keyframe", "consecutive" or "graph" (registers as "keyframe"; the graph
            over its keyframes is :mod:`wmra.odometry.graph`'s).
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


def q_scale(
    fusion: IncrementFusion,
    growth: dict[str, tuple[float, float]],
    rel_enc: np.ndarray,
    since: int,
) -> float:
    """α n + β n² of the motion class of ``rel_enc``, n = max(1, since): how much the
    encoder's per-step covariance has grown over the steps since the reference.
    """
    a, b = growth[fusion.motion_class(rel_enc)]
    n = max(1, int(since))
    return a * n + b * n * n


def fusion_inputs(
    steps: dict[str, np.ndarray],
) -> Iterator[tuple[np.ndarray, np.ndarray | None, int, bool, np.ndarray | None]]:
    """Per step of :meth:`PipelineSteps.arrays`, what :meth:`FusedPose.update` takes:
    (rel_enc, rel_icp or None if rejected, since, new_ref, information or None).
    """
    for enc, icp, ok, n, new, info in zip(
        steps["rel_encoder"], steps["rel_icp"], steps["accepted"], steps["since"],
        steps["new_ref"], steps["information"], strict=True,
    ):  # fmt: skip
        yield enc, (icp if ok else None), int(n), bool(new), (info if ok else None)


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
        self.bias = EncoderBias() if fusion.online_bias else None
        self._T_ref = se2(*start)
        self.pose = np.asarray(start, dtype=float).copy()
        self.fused = np.zeros(6)
        self.covariance = np.zeros((6, 6))

    def predict(self, rel_enc: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The encoder's motion with the learned bias removed, and the covariance that
        adds (None without the online bias).
        """
        if self.bias is None:
            return np.asarray(rel_enc, dtype=float), None
        enc = np.array(rel_enc, dtype=float)
        enc[PLANAR], cov = self.bias.correct(enc[PLANAR])
        extra = np.zeros((6, 6))
        extra[np.ix_(PLANAR, PLANAR)] = cov
        return enc, extra

    def q_scale(self, rel_enc: np.ndarray, since: int) -> float:
        """α n + β n² of the step's motion class (:func:`q_scale`)."""
        return q_scale(self.fusion, self.growth, rel_enc, since)

    def update(
        self,
        rel_enc: np.ndarray,
        rel_icp: np.ndarray | None,
        since: int,
        new_ref: bool,
        information: np.ndarray | None = None,
    ) -> np.ndarray:
        """Fuse one step's motions from the reference (6-vectors; the registration's
        information matrix if any); the new pose.
        """
        q = self.q_scale(rel_enc, since)
        enc, extra = self.predict(rel_enc)
        fused, self.covariance = self.fusion.fuse(enc, rel_icp, q, information, extra)
        self.fused = fused
        if self.bias is not None and rel_icp is not None and new_ref:
            c = self.fusion.motion_class(rel_enc)
            R = self.fusion.measurement_covariance(c, information)[np.ix_(PLANAR, PLANAR)]
            Q = self.fusion.prediction_covariance(c, q)[np.ix_(PLANAR, PLANAR)]
            self.bias.observe(np.asarray(rel_enc)[PLANAR], np.asarray(rel_icp)[PLANAR], R + Q)
        T = self._T_ref @ se2(fused[0], fused[1], fused[5])  # planar: Δz, roll, pitch dropped
        self.pose = planar(T)
        if new_ref:
            self._T_ref = T
        return self.pose.copy()


def calibrate_fusion(
    steps: dict[str, np.ndarray],
    half_base: float,
    bias: bool = False,
    per_registration: bool = True,
    online_bias: bool = True,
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
        per_registration: Fuse each registration with its own covariance s² Λ⁻¹ (from
            its information matrix, s² learned here) rather than one R per class.
        online_bias: Remove the encoder's systematic error learned online from ICP
            (:mod:`wmra.odometry.bias`); α, β are then fitted to what it leaves.
    """
    per_step = IncrementFusion.calibrate(
        steps["encoder"], steps["icp"], steps["truth"], steps["accepted"], half_base, bias=bias
    )
    info = steps.get("information") if per_registration else None
    rel = IncrementFusion.calibrate(
        steps["rel_encoder"], steps["rel_icp"], steps["rel_truth"], steps["accepted"],
        half_base, information=info,
    )  # fmt: skip
    fusion = IncrementFusion(per_step.Q, rel.R, half_base, per_step.M, R_scale=rel.R_scale)
    growth = _growth(fusion, steps, steps["rel_encoder"])
    if online_bias:
        # the same filter on the calibration run: growth of what the bias leaves
        fusion = replace(fusion, online_bias=True)
        growth = _growth(fusion, steps, _debiased(fusion, growth, steps))
    return fusion, growth


#: χ² with 3 degrees of freedom: 95 % of a consistent estimator's NEES lie below it
CHI2_3_95 = 7.814727903251178


def consistency(
    fusion: IncrementFusion, growth: dict[str, tuple[float, float]], steps: dict[str, np.ndarray]
) -> dict[str, dict[str, float]]:
    """Normalised estimation error squared of the filter's inputs and output on a run
    with ground truth, per step, in (Δx, Δy, Δyaw) from the reference.

    - ``encoder``: the prediction (bias removed if online) against Q(n) (+ the bias's
      uncertainty);
    - ``icp``: the accepted registrations against their R;
    - ``fused``: the EKF's estimate against its covariance P.

    A consistent estimate has a mean NEES of 3 and 95 % of its steps below
    :data:`CHI2_3_95`; larger means the covariance claims too much.

    Returns:
        Per input: ``mean``, ``median``, ``within_95`` (fraction below the bound), ``n``.
    """
    fused = FusedPose(fusion, growth, np.zeros(3))
    rows: dict[str, list[float]] = {"encoder": [], "icp": [], "fused": []}
    for (enc, icp, n, new, info), truth in zip(
        fusion_inputs(steps), steps["rel_truth"], strict=True
    ):
        c = fusion.motion_class(enc)
        pred, extra = fused.predict(enc)
        Q = fusion.prediction_covariance(c, fused.q_scale(enc, n), extra)
        rows["encoder"].append(_nees1(pred - truth, Q))
        if icp is not None:
            rows["icp"].append(_nees1(icp - truth, fusion.measurement_covariance(c, info)))
        fused.update(enc, icp, n, new, info)
        rows["fused"].append(_nees1(fused.fused - truth, fused.covariance))
    out = {}
    for name, v in rows.items():
        a = np.array(v)
        out[name] = {
            "mean": float(a.mean()) if a.size else 0.0,
            "median": float(np.median(a)) if a.size else 0.0,
            "within_95": float(np.mean(a < CHI2_3_95)) if a.size else 0.0,
            "n": int(a.size),
        }
    return out


def _nees1(e6: np.ndarray, P6: np.ndarray) -> float:
    e = np.asarray(e6, dtype=float)[PLANAR]
    e[2] = math.remainder(e[2], 2 * math.pi)
    return float(nees(e[None], np.asarray(P6)[np.ix_(PLANAR, PLANAR)][None])[0])


def _debiased(
    fusion: IncrementFusion, growth: dict[str, tuple[float, float]], steps: dict[str, np.ndarray]
) -> np.ndarray:
    """The encoder motions from the reference with the online bias removed, causally."""
    fused = FusedPose(fusion, growth, np.zeros(3))
    out = []
    for enc, icp, n, new, info in fusion_inputs(steps):
        out.append(fused.predict(enc)[0])
        fused.update(enc, icp, n, new, info)
    return np.array(out).reshape(-1, 6)


def _growth(
    fusion: IncrementFusion, steps: dict[str, np.ndarray], rel_encoder: np.ndarray
) -> dict[str, tuple[float, float]]:
    """α, β per motion class: eᵀ Q_step⁻¹ e / 3 ≈ α n + β n² on the errors of
    ``rel_encoder`` against the truth.
    """
    growth = {}
    for c in IncrementFusion.CLASSES:
        sel = np.array([fusion.motion_class(e) == c for e in steps["rel_encoder"]])
        n = steps["since"][sel].astype(float)
        e = (rel_encoder[sel] - steps["rel_truth"][sel])[:, PLANAR]
        Qi = np.linalg.inv(fusion.Q[c][np.ix_(PLANAR, PLANAR)])
        r = np.einsum("ij,jk,ik->i", e, Qi, e) / len(PLANAR)
        coef = (
            np.linalg.lstsq(np.column_stack([n, n * n]), r, rcond=None)[0]
            if len(n) >= 2
            else np.array([1.0, 0.0])
        )
        a, b = (max(0.0, float(v)) for v in coef)
        growth[c] = (a, b) if a + b > 0 else (1.0, 0.0)
    return growth


def vectors(step: RegistrationStep) -> tuple[np.ndarray, np.ndarray]:
    """(rel_enc, rel_icp) of a step as 6-vectors."""
    return increment_vector(step.rel_enc), increment_vector(step.rel_icp)
