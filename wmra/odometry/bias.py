"""The encoder's systematic error, learned online from ICP (no ground truth).

Why: a Kalman filter that treats a *biased* prediction as noise leaks the bias into its
estimate. The wheel errors (E_d, E_s, E_b of UMBmark) turn every commanded turn and
every straight metre by the same few per cent, so each fused step inherits a small
share K of the same error, and the shares add up linearly, while ICP's own errors are
random and add up like √n. On the 2 m square the encoder's error over one keyframe
(10° of turn, 7 % of it) is ten times ICP's, so even a 1–7 % Kalman weight on the
encoder made the fused heading worse than ICP's alone (docs/results.md). The fix is the
one UMBmark applies offline, done online against ICP: estimate the bias, remove it from
the prediction, and give the filter only what remains.

Model, for the encoder's planar motion (x, y, ψ) since the reference, path length
s = √(x² + y²):

    ψ_true  = ψ (1 + k_r) + k_c s                      (E_b: turn scale; E_d: curvature)
    δ       = k_r ψ + k_c s                             (the heading error it accumulates)
    (x, y)_true = R(δ/2) (x, y)                         (heading error at mid-path)

Linearised, the ICP-minus-encoder residual is r = H b with b = (k_r, k_c):

    H = [[−y ψ/2, −y s/2],
         [ x ψ/2,  x s/2],
         [ ψ,      s    ]]

b is estimated by recursive least squares (a linear Kalman filter with a constant
state) from independent ICP measurements: one per keyframe, the motion from the
previous keyframe, with covariance R_icp + Q_encoder.

The distance scale (E_s) is left out on purpose: ICP's own translation is biased toward
zero motion between close frames (notes/odometry.md), so a scale learned from it is
ICP's bias, not the wheels' (measured on the 2 m square: with a learned scale the
online consecutive-frame EKF ended 0.32 m off where ICP alone ended 0.29 m; without it,
0.18 m). The heading errors are what make the encoder drift; the distance scale is the
one wheel parameter measured with a tape.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValueError

__all__ = ["EncoderBias"]

#: Prior standard deviations of (k_r [1], k_c [rad/m]): a wheelchair's effective
#: wheelbase is off by several per cent (E_b), and it curves a few degrees per metre.
PRIOR_SD = (0.15, 0.1)


class EncoderBias:
    """Recursive least-squares estimate of the encoder's systematic error.

    Args:
        prior_sd: Prior standard deviations of (k_r, k_c) [1, rad/m].
    """

    def __init__(self, prior_sd: tuple[float, float] = PRIOR_SD) -> None:
        sd = np.asarray(prior_sd, dtype=float)
        if sd.shape != (2,) or not np.all(np.isfinite(sd)) or np.any(sd <= 0):
            raise InvalidValueError(
                f"EncoderBias prior_sd must be two positive numbers (k_r, k_c), got {prior_sd}"
            )
        self.b = np.zeros(2)
        self.P = np.diag(sd**2)
        self.observations = 0

    @staticmethod
    def jacobian(enc: np.ndarray) -> np.ndarray:
        """H(enc) of the residual r = H b for a planar encoder motion (x, y, ψ) [m, rad]."""
        x, y, psi = (float(v) for v in np.asarray(enc, dtype=float).reshape(-1)[:3])
        s = math.hypot(x, y)
        return np.array([[-y * psi / 2, -y * s / 2], [x * psi / 2, x * s / 2], [psi, s]])

    def correct(self, enc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The encoder motion with the bias removed, and the covariance that the bias's
        uncertainty adds to it (H P Hᵀ).

        Args:
            enc: Planar encoder motion (x, y, ψ) [m, m, rad].
        """
        enc = np.asarray(enc, dtype=float).reshape(3)
        kr, kc = self.b
        s = math.hypot(enc[0], enc[1])
        delta = kr * enc[2] + kc * s
        c, sn = math.cos(delta / 2), math.sin(delta / 2)
        x = c * enc[0] - sn * enc[1]
        y = sn * enc[0] + c * enc[1]
        H = self.jacobian(enc)
        return np.array([x, y, enc[2] + delta]), H @ self.P @ H.T

    def observe(self, enc: np.ndarray, icp: np.ndarray, cov: np.ndarray) -> None:
        """Update from one independent measurement of the motion (x, y, ψ).

        Args:
            enc: The encoder's motion [m, m, rad].
            icp: ICP's motion over the same interval.
            cov: 3 × 3 covariance of the residual icp − enc (ICP's and the encoder's
                random error).
        """
        enc = np.asarray(enc, dtype=float).reshape(3)
        r = np.asarray(icp, dtype=float).reshape(3) - enc
        r[2] = math.remainder(r[2], 2 * math.pi)
        H = self.jacobian(enc)
        S = H @ self.P @ H.T + np.asarray(cov, dtype=float)
        K = np.linalg.solve(S, H @ self.P).T
        self.b = self.b + K @ (r - H @ self.b)
        IKH = np.eye(2) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ cov @ K.T  # Joseph form: stays symmetric PSD
        self.observations += 1
