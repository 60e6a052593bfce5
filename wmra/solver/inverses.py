"""Generalised inverses of Jacobians (ch. 4)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import DimensionError, InvalidValueError
from ..robot import manipulability

__all__ = ["damped_inverse", "pinv", "sr_damping", "sr_inverse", "weighted_least_norm"]


def pinv(J: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """Moore-Penrose pseudo-inverse J# = Jᵀ(JJᵀ)⁻¹ for full row rank (Eq. 4.3), via SVD.

    Singular values below ``rcond`` · σ_max are treated as zero, so a rank-deficient J
    gives the least-squares, least-norm solution of Eq. 4.6.
    """
    return np.linalg.pinv(np.asarray(J, dtype=float), rcond=rcond)


def sr_damping(w: float, k0: float, w0: float) -> float:
    """Adaptive SR factor k_SR = k0 (1 − w/w0)² for w < w0, else 0 (Eq. 4.9).

    Args:
        w: Manipulability of the Jacobian being inverted.
        k0: Factor at the singularity (w = 0).
        w0: Manipulability at which damping starts.
    """
    if w0 <= 0.0 or w >= w0:
        return 0.0
    return k0 * (1.0 - w / w0) ** 2


def damped_inverse(J: np.ndarray, k: float) -> np.ndarray:
    """Jᵀ(JJᵀ + k I)⁻¹ (Eq. 4.8); k = 0 gives the pseudo-inverse."""
    J = np.asarray(J, dtype=float)
    if k < 0 or not math.isfinite(k):
        raise InvalidValueError(f"damping factor must be finite and >= 0, got {k}")
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    if k > 0.0:
        inv = s / (s * s + k)
    else:
        tol = 1e-10 * (s[0] if s.size else 0.0)
        inv = np.divide(1.0, s, out=np.zeros_like(s), where=s > tol)
    return (Vt.T * inv) @ U.T


def sr_inverse(J: np.ndarray, k0: float, w0: float) -> tuple[np.ndarray, float, float]:
    """Singularity-robust inverse with the adaptive factor (Eq. 4.8-4.9).

    Returns:
        ``(J_star, k_SR, w)``: the inverse, the factor used and J's manipulability.
    """
    J = np.asarray(J, dtype=float)
    w = manipulability(J)
    k = sr_damping(w, k0, w0)
    return damped_inverse(J, k), k, w


def weighted_least_norm(
    J: np.ndarray, rdot: np.ndarray, Wq: np.ndarray, Wr: np.ndarray | None = None
) -> np.ndarray:
    """Weighted least-norm solution (Eq. 4.19).

    q̇ = W_q⁻¹ Jᵀ W_r^½ [W_r^½ J W_q⁻¹ Jᵀ W_r^½]⁻¹ W_r^½ ṙ, minimising q̇ᵀ W_q q̇.

    Args:
        J: Jacobian (m × k).
        rdot: Task velocity (m,).
        Wq: Joint weights, the diagonal (k,) of W_q (> 0).
        Wr: Task weights, the diagonal (m,) of W_r (> 0); identity if omitted.
    """
    J = np.asarray(J, dtype=float)
    Wq = np.asarray(Wq, dtype=float).reshape(-1)
    if Wq.size != J.shape[1] or np.any(Wq <= 0):
        raise DimensionError(f"Wq needs {J.shape[1]} positive weights, got {Wq.tolist()}")
    wr = np.ones(J.shape[0]) if Wr is None else np.sqrt(np.asarray(Wr, dtype=float).reshape(-1))
    Jw = (wr[:, None] * J) / np.sqrt(Wq)[None, :]
    return (pinv(Jw) @ (wr * np.asarray(rdot, dtype=float))) / np.sqrt(Wq)
