"""Time-scaling of a sampled path: a speed ramp from rest and back to rest.

The dissertation samples its paths at equal steps, so the desired speed jumps from 0 to
``step / dt`` in the first period and back to 0 after the last: a velocity step that no
acceleration-bounded robot can follow (and that a person in the wheelchair feels). With
a ramp of K periods at each end the path parameter advances with a trapezoidal speed
profile: constant acceleration over the first K steps, the nominal speed, constant
deceleration over the last K steps.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValueError

__all__ = ["ramp_parameters"]


def ramp_parameters(u: np.ndarray, ramp_steps: int) -> np.ndarray:
    """Path parameters from ``u[0]`` to ``u[-1]`` with a speed ramp at each end.

    With the nominal step δ = u[1] − u[0], the length L = u[-1] − u[0] and K =
    ``ramp_steps``, the ramped samples are p_k = u[0] + P(k), k = 0 … n, with
    n = ⌈L/δ + K⌉ (the ramps cost K/2 steps each) and the trapezoid

        P(k) = v k² / (2K)               for k ≤ K,
        P(k) = v (k − K/2)               for K ≤ k ≤ n − K,
        P(k) = L − v (n − k)² / (2K)     for k ≥ n − K,

    whose cruise step v = L / (n − K) ≤ δ makes P(n) = L exactly. The step grows by
    v / K per period over the first ramp and shrinks by as much over the last; a path
    shorter than 2K steps gets a triangle (K = ⌊n/2⌋).

    Args:
        u: Equally spaced path parameters [path units], at least two, increasing (the
            last spacing may be shorter, as :meth:`wmra.trajectories.Path.parameters`
            gives them).
        ramp_steps: K, periods of each ramp; 0 returns ``u`` unchanged.

    Returns:
        The ramped parameters, (n + 1,), from ``u[0]`` to ``u[-1]``.

    Raises:
        InvalidValueError: ``ramp_steps`` negative or not an integer, or ``u`` not
            increasing.
    """
    if isinstance(ramp_steps, bool) or not isinstance(ramp_steps, (int, np.integer)):
        raise InvalidValueError(f"ramp_steps must be an integer >= 0, got {ramp_steps!r}")
    if ramp_steps < 0:
        raise InvalidValueError(f"ramp_steps must be >= 0, got {ramp_steps}")
    u = np.asarray(u, dtype=float)
    if ramp_steps == 0:
        return u
    if u.ndim != 1 or u.size < 2 or not np.all(np.diff(u) > 0):
        raise InvalidValueError("a ramp needs at least two increasing path parameters")
    length, delta = float(u[-1] - u[0]), float(u[1] - u[0])
    n = max(2, math.ceil(length / delta + ramp_steps - 1e-9))
    K = min(int(ramp_steps), n // 2)
    v = length / (n - K)
    k = np.arange(n + 1, dtype=float)
    p = v * (k - 0.5 * K)  # the cruise
    head, tail = k <= K, k >= n - K
    p[head] = v * k[head] ** 2 / (2 * K)
    p[tail] = length - v * (n - k[tail]) ** 2 / (2 * K)
    p[-1] = length
    return u[0] + p
