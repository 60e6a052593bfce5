"""Per-step fusion of the encoder and ICP increments (Eq. 7.7-7.10) with filterpy.

The state is the local increment x = [Δx, Δy, Δz, Δroll, Δpitch, Δyaw] between two
frames, in the older platform frame. Each step starts afresh (F = 0): the prediction is
the encoder increment with covariance Q, the measurement is the ICP increment (H = I)
with covariance R; the update is the Kalman gain's weighted mean. Q and R are learned
from a calibration run against ground truth, separately for translation-dominated and
rotation-dominated motion (four matrices); a step is rotation-dominated when its wheels
move more by turning than by translating (|Δψ| b/2 > |Δs|).

A covariance alone cannot describe the encoder's *systematic* error (a wheelbase error
turns every commanded turn by the same few per cent), and a filter that treats it as
noise drags the fused heading toward the encoder's. So the calibration also fits, per
motion class, a linear bias e ≈ M u of the encoder increment u (least squares), the
prediction is u − M u, and Q is the covariance of what remains. This is in effect a
calibration of the encoder against ground truth (UMBmark-like), which the dissertation
deliberately did not do, so it is off by default (``bias=False``: M = 0, Q the raw
second moment) and reported separately.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidValueError

__all__ = [
    "IncrementFusion",
    "increment_matrix",
    "increment_vector",
    "nees",
    "registration_covariance",
]

_FLOOR = 1e-12
#: indices of Δx, Δy, Δyaw in the 6-vector
PLANAR = np.array([0, 1, 5])


def increment_vector(T: np.ndarray) -> np.ndarray:
    """[Δx, Δy, Δz, Δroll, Δpitch, Δyaw] of a 4 × 4 increment [m, rad]."""
    return np.concatenate([T[:3, 3], pin.rpy.matrixToRpy(T[:3, :3])])


def increment_matrix(v: Sequence[float] | np.ndarray) -> np.ndarray:
    """The 4 × 4 increment of :func:`increment_vector`'s 6-vector."""
    v = np.asarray(v, dtype=float).reshape(6)
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(v[3], v[4], v[5])
    T[:3, 3] = v[:3]
    return T


def registration_covariance(information: np.ndarray) -> np.ndarray:
    """Λ⁻¹ of a registration's information matrix (ω, t ordering), as the covariance of the
    6-vector [Δx, Δy, Δz, Δroll, Δpitch, Δyaw] (small angles: roll, pitch, yaw ≈ ω) up to
    the noise variance. A direction the scene does not constrain gets a variance of
    1 / (1e-9 tr Λ), not infinity.
    """
    info = np.asarray(information, dtype=float)
    reg = 1e-9 * max(float(np.trace(info)), _FLOOR) * np.eye(6)
    cov = np.linalg.inv(info + reg)
    order = np.array([3, 4, 5, 0, 1, 2])  # (ω, t) -> (t, ω)
    return cov[np.ix_(order, order)]


def nees(errors: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared eᵢᵀ Pᵢ⁻¹ eᵢ of each row.

    Args:
        errors: (N, m) estimation errors.
        covariances: (N, m, m) the covariances the estimator claimed.

    Returns:
        (N,) NEES; a consistent estimator's mean is m (χ² with m degrees of freedom).
    """
    e = np.asarray(errors, dtype=float)
    P = np.asarray(covariances, dtype=float)
    return np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])


@dataclass
class IncrementFusion:
    """The four covariances and the per-step fusion.

    Args:
        Q: Encoder increment covariance per class ("translation", "rotation"), 6 × 6.
        R: ICP increment covariance per class, 6 × 6.
        half_base: Half the wheel separation b/2 [m] (classifies the motion).
        M: Encoder bias model per class, 6 × 6 (None: no bias correction).
        planar: Fuse only Δx, Δy, Δyaw (the ground robot's; Δz, Δroll, Δpitch stay the
            encoder's zeros). The full 6-D filter lets ICP's z and roll residuals, which
            carry no information about a planar platform, pull the heading through their
            correlations (measured: fused heading error 1.28 % vs 0.54 % for ICP alone).
        R_scale: Per class, the noise variance s² of ICP's residuals: a registration
            with an information matrix Λ (:func:`registration_covariance`) is fused with
            R = s² Λ⁻¹, its own covariance, instead of the class's constant R. Learned
            so that ICP's normalised estimation error squared is its 3 degrees of
            freedom on the calibration run (:meth:`calibrate`).
        online_bias: Remove the encoder's systematic error, learned online from ICP,
            from the prediction (:class:`~wmra.odometry.bias.EncoderBias`; applied by
            :class:`~wmra.odometry.tracker.FusedPose`).
    """

    Q: dict[str, np.ndarray]
    R: dict[str, np.ndarray]
    half_base: float
    M: dict[str, np.ndarray] | None = None
    planar: bool = True
    R_scale: dict[str, float] | None = None
    online_bias: bool = False

    CLASSES = ("translation", "rotation")

    def __post_init__(self) -> None:
        for name in ("Q", "R"):
            mats = getattr(self, name)
            for c in self.CLASSES:
                if c not in mats or np.shape(mats[c]) != (6, 6) or not np.all(np.isfinite(mats[c])):
                    raise InvalidValueError(
                        f"IncrementFusion.{name}[{c!r}] must be a finite 6 x 6 matrix"
                    )

    def motion_class(self, enc: np.ndarray) -> str:
        """The motion class: rotation when turning moves the wheels more than translating."""
        return (
            "rotation"
            if abs(enc[5]) * self.half_base > math.hypot(enc[0], enc[1])
            else "translation"
        )

    def measurement_covariance(self, c: str, information: np.ndarray | None) -> np.ndarray:
        """R of one registration: s² Λ⁻¹ if R_scale and Λ are given, else the class's R."""
        if self.R_scale is None or information is None or not np.any(information):
            return self.R[c]
        return self.R_scale[c] * registration_covariance(information)

    def prediction_covariance(
        self, c: str, q_scale: float = 1.0, extra_q: np.ndarray | None = None
    ) -> np.ndarray:
        """Q of an encoder increment of class c spanning ``q_scale`` steps' growth, plus
        ``extra_q`` (6 × 6) if given.
        """
        return self.Q[c] * float(q_scale) + (0.0 if extra_q is None else extra_q)

    def fuse(
        self,
        enc: np.ndarray,
        icp: np.ndarray | None,
        q_scale: float = 1.0,
        information: np.ndarray | None = None,
        extra_q: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fused increment and its covariance (ICP None: the encoder's, with Q).

        Args:
            enc: Encoder increment (6-vector).
            icp: ICP increment (6-vector) or None.
            q_scale: Steps the encoder increment spans (Q grows with it, a random walk).
            information: The registration's information matrix (ω, t ordering), if any.
            extra_q: A 6 × 6 covariance added to the prediction's (e.g. the uncertainty
                of a bias removed from ``enc``).
        """
        from filterpy.kalman import KalmanFilter

        c = self.motion_class(enc)
        enc = np.asarray(enc, dtype=float).reshape(6)
        if self.M is not None:
            enc = enc - self.M[c] @ enc
        idx = PLANAR if self.planar else np.arange(6)
        m = len(idx)
        kf = KalmanFilter(dim_x=m, dim_z=m)
        kf.F = np.zeros((m, m))
        kf.B = np.eye(m)
        kf.Q = self.prediction_covariance(c, q_scale, extra_q)[np.ix_(idx, idx)]
        kf.H = np.eye(m)
        kf.R = self.measurement_covariance(c, information)[np.ix_(idx, idx)]
        kf.predict(u=enc[idx].reshape(m, 1))  # x = u, P = Q
        if icp is not None:
            kf.update(np.asarray(icp, dtype=float).reshape(6)[idx].reshape(m, 1))
        out = enc.copy()
        out[idx] = kf.x.reshape(m)
        P = np.zeros((6, 6))
        P[np.ix_(idx, idx)] = kf.P
        return out, P

    @classmethod
    def calibrate(
        cls,
        encoder: np.ndarray,
        icp: np.ndarray,
        truth: np.ndarray,
        accepted: np.ndarray,
        half_base: float,
        bias: bool = False,
        information: np.ndarray | None = None,
    ) -> IncrementFusion:
        """Learn Q, R (and the encoder bias M) from a calibration run.

        Args:
            encoder: (N, 6) encoder increments.
            icp: (N, 6) ICP increments.
            truth: (N, 6) true increments.
            accepted: (N,) whether each ICP increment was accepted.
            half_base: b/2 [m].
            bias: Fit the encoder bias model M (see the module docstring).
            information: (N, 6, 6) the registrations' information matrices: also learn
                R_scale, the s² that makes ICP's mean NEES in (Δx, Δy, Δyaw) 3.
        """
        encoder, icp, truth = (np.asarray(a, dtype=float) for a in (encoder, icp, truth))
        probe = cls(
            {c: np.eye(6) for c in cls.CLASSES}, {c: np.eye(6) for c in cls.CLASSES}, half_base
        )
        classes = np.array([probe.motion_class(e) for e in encoder])
        Q, R, M, S = {}, {}, {}, {}
        for c in cls.CLASSES:
            sel = classes == c
            if np.count_nonzero(sel) < 10:
                raise InvalidValueError(f"calibration run has fewer than 10 {c}-dominated steps")
            e_enc = encoder[sel] - truth[sel]
            if bias:
                U = encoder[sel]
                # ridge-regularised least squares e ≈ U Mᵀ
                A = U.T @ U + 1e-12 * np.eye(6)
                M[c] = np.linalg.solve(A, U.T @ e_enc).T
                e_enc = e_enc - U @ M[c].T
            ok = sel & np.asarray(accepted, dtype=bool)
            e_icp = icp[ok] - truth[ok] if np.count_nonzero(ok) >= 10 else e_enc * 10.0
            Q[c] = e_enc.T @ e_enc / len(e_enc) + _FLOOR * np.eye(6)
            R[c] = e_icp.T @ e_icp / len(e_icp) + _FLOOR * np.eye(6)
            if information is not None:
                S[c] = _noise_variance(icp[ok] - truth[ok], np.asarray(information)[ok])
        return cls(Q, R, half_base, M if bias else None, R_scale=S or None)


def _noise_variance(errors: np.ndarray, information: np.ndarray) -> float:
    """s² with mean NEES of the planar errors under s² Λ⁻¹ equal to 3 (1.0 if none)."""
    keep = np.array([np.any(info) for info in information], dtype=bool)
    if np.count_nonzero(keep) < 10:
        return 1.0
    P = np.array(
        [registration_covariance(info)[np.ix_(PLANAR, PLANAR)] for info in information[keep]]
    )
    return float(np.mean(nees(errors[keep][:, PLANAR], P)) / len(PLANAR))
