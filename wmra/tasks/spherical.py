"""Spherical control variables D, α, β of the end-effector seen from the platform (ch. 5)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from .._jit import njit
from ..errors import InvalidValueError, choices
from ..robot import Kinematics, MobileManipulator
from .platform import wrap_angle
from .task import KernelRows, Task

__all__ = ["COMPONENTS", "SphericalTask", "reach_limit", "reach_sphere", "spherical_rows"]

#: the kernel's code for this task kind (its branch in the kernel's task loop)
KIND = 1
COMPONENTS = ("D", "alpha", "beta")
_UNITS = {"D": "m", "alpha": "rad", "beta": "rad"}


@njit(cache=True, inline="always")
def spherical_rows(T_ee, T_p, J_ee, J_p, phi, comps, target, planar, eps, e, J):
    """The task's rows, compiled once for both paths (Eq. 5.6-5.8, Errata 2).

    Δ = p_E − p_P and J_Δ = J_pos(E) − J_pos(P) (z rows zeroed when ``planar``); per
    component (0: D, 1: α, 2: β) its error target − value (α wrapped) and its chain-rule
    row (class docstring); a row whose direction is undefined (D < eps for D, ρ < eps
    for α and β) is zero, with zero error.

    Args:
        T_ee: T_world_ee (4 × 4) [m].
        T_p: T_world_platform (4 × 4) [m].
        J_ee: World-aligned Jacobian of E (6 × nv).
        J_p: World-aligned Jacobian of P (6 × nv).
        phi: Platform heading [rad].
        comps: Component codes (m).
        target: Desired values (m) [m, rad].
        planar: Measure in the horizontal plane.
        eps: Guard distance [m].
        e: Output error (m) [m, rad].
        J: Output Jacobian (m × nv).
    """
    nv = J_ee.shape[1]
    dx = T_ee[0, 3] - T_p[0, 3]
    dy = T_ee[1, 3] - T_p[1, 3]
    dz = 0.0 if planar else T_ee[2, 3] - T_p[2, 3]
    Jd = np.empty((3, nv))
    for a in range(3):
        for j in range(nv):
            Jd[a, j] = 0.0 if (planar and a == 2) else J_ee[a, j] - J_p[a, j]
    D = math.sqrt(dx * dx + dy * dy + dz * dz)
    rho = math.hypot(dx, dy)
    for i in range(comps.size):
        c = comps[i]
        for j in range(nv):
            J[i, j] = 0.0
        if c == 0:  # D
            e[i] = target[i] - D
            if D < eps:
                e[i] = 0.0
            else:
                for j in range(nv):
                    J[i, j] = (dx * Jd[0, j] + dy * Jd[1, j] + dz * Jd[2, j]) / D
        elif rho < eps:  # α, β undefined
            e[i] = 0.0
        elif c == 1:  # α
            e[i] = wrap_angle(target[i] - wrap_angle(math.atan2(dy, dx) - phi))
            for j in range(nv):
                J[i, j] = (dx * Jd[1, j] - dy * Jd[0, j]) / (rho * rho)
            J[i, nv - 1] -= 1.0  # − ∇φ
        else:  # β
            e[i] = target[i] - math.atan2(dz, rho)
            for j in range(nv):
                grad_rho = (dx * Jd[0, j] + dy * Jd[1, j]) / rho
                J[i, j] = (rho * Jd[2, j] - dz * grad_rho) / (D * D)


def reach_limit(l_max: float, l_a: float) -> Callable[[float], float]:
    """The PMM's stretch limit D_max(α) = √(L_max² − l_A² sin²α) + l_A cos α (Eq. 5.17);
    the returned function also takes β, and ignores it (a planar arm).

    Args:
        l_max: Full stretch of the arm L_max [m].
        l_a: Offset of the arm base along the platform x-axis l_A [m].
    """
    if not (l_max > 0 and l_max >= abs(l_a)):
        raise InvalidValueError(f"reach_limit needs l_max > |l_a| >= 0 [m], got {l_max}, {l_a}")

    def d_max(alpha: float, beta: float = 0.0) -> float:
        s = l_a * math.sin(alpha)
        return math.sqrt(l_max * l_max - s * s) + l_a * math.cos(alpha)

    return d_max


def reach_sphere(
    l_max: float, offset: tuple[float, float, float]
) -> Callable[[float, float], float]:
    """The stretch limit of an arm whose reach is a sphere about its shoulder.

    With the shoulder at a = ``offset`` in the platform frame P and the reach L_max, the
    largest D along u(α, β) = (cos β cos α, cos β sin α, sin β) with |D u − a| ≤ L_max is

        D_max(α, β) = u·a + √((u·a)² − |a|² + L_max²)

    (Eq. 5.17 in three dimensions; it is Eq. 5.17 for a = (l_A, 0, 0) and β = 0).

    Args:
        l_max: Reach of the arm from its shoulder [m].
        offset: The shoulder's position in the platform frame [m]; inside the sphere.
    """
    a = np.asarray(offset, dtype=float)
    if a.shape != (3,) or not (l_max > 0 and float(a @ a) < l_max * l_max):
        raise InvalidValueError(
            f"reach_sphere needs l_max > |offset| [m] and a 3-vector offset, got {l_max}, {offset}"
        )
    a2 = float(a @ a)

    def d_max(alpha: float, beta: float = 0.0) -> float:
        cb = math.cos(beta)
        ua = cb * math.cos(alpha) * a[0] + cb * math.sin(alpha) * a[1] + math.sin(beta) * a[2]
        return ua + math.sqrt(ua * ua - a2 + l_max * l_max)

    return d_max


class SphericalTask(Task):
    """Any subset of D, α, β (Eq. 5.6-5.8).

    With Δ = p_E − p_P in world coordinates (P the platform frame, at axle height):
    D = |Δ|, α = atan2(Δy, Δx) − φ wrapped to (−π, π], β = atan2(Δz, √(Δx² + Δy²)).
    Their Jacobians follow from J_Δ = J_pos(E) − J_pos(P) by the chain rule
    (SPEC section 6; Errata 2 corrects the dissertation's ∂D):

        ∇D = Δᵀ J_Δ / D,   ∇α = (Δx ∇Δy − Δy ∇Δx)/ρ² − ∇φ,
        ∇β = (ρ ∇Δz − Δz ∇ρ)/D²,   ρ = √(Δx² + Δy²),  ∇ρ = (Δx ∇Δx + Δy ∇Δy)/ρ.

    At D < ``eps`` the D row, at ρ < ``eps`` the α and β rows are set to zero (their
    directions are undefined there) and the error of those rows to zero.

    Args:
        components: Which of ``"D", "alpha", "beta"``, in row order.
        target: Desired values, one per component [m, rad, rad].
        d_max: Stretch limit for the desired D [m]: a number, or a function of the
            desired α (e.g. :func:`reach_limit`); the target D is capped at it.
        planar: Measure D in the horizontal plane (the PMM's D, Eq. 5.23).
        eps: Guard distance [m].
        gain: Feedback gain [1/s].
        name: Report label.
    """

    def __init__(
        self,
        components: Sequence[str] = ("D", "alpha"),
        target: Sequence[float] | None = None,
        *,
        d_max: float | Callable[[float], float] | None = None,
        planar: bool = False,
        eps: float = 1e-9,
        gain: float = 1.0,
        name: str | None = None,
    ) -> None:
        components = tuple(components)
        bad = [c for c in components if c not in COMPONENTS]
        if bad or not components or len(set(components)) != len(components):
            raise InvalidValueError(
                f"SphericalTask components {list(components)}: each once, from "
                f"{choices(COMPONENTS)}"
            )
        if planar and "beta" in components:
            raise InvalidValueError("SphericalTask: 'beta' is undefined with planar=True")
        self.components = components
        self._comps = np.array([COMPONENTS.index(c) for c in components], dtype=np.int64)
        self.units = tuple(_UNITS[c] for c in components)
        self.planar = bool(planar)
        self.eps = float(eps)
        self.d_max = d_max
        super().__init__(gain=gain, name=name or "spherical_" + "".join(c[0] for c in components))
        self._target = np.zeros(len(components))
        if target is not None:
            self.set_target(target)

    @property
    def dim(self) -> int:
        return len(self.components)

    @property
    def target(self) -> np.ndarray:
        """Desired values (after the D cap) [m, rad, rad] (a copy)."""
        return self._target.copy()

    def set_target(self, target: Sequence[float] | np.ndarray) -> None:
        """Set the desired values, capping D at the stretch limit (stored as a copy)."""
        arr = self._finite("SphericalTask target", target, (self.dim,)).copy()
        if "D" in self.components and self.d_max is not None:
            i = self.components.index("D")
            if callable(self.d_max):
                alpha = arr[self.components.index("alpha")] if "alpha" in self.components else 0.0
                cap = float(self.d_max(alpha))
            else:
                cap = float(self.d_max)
            arr[i] = min(arr[i], cap)
        self._target = arr

    # -- geometry -------------------------------------------------------------------------
    def _delta(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        robot = kin.robot
        delta = (
            kin.placement(robot._ee_id).translation - kin.placement(robot._platform_id).translation
        )
        J_delta = kin.jacobian(robot._ee_id)[:3] - kin.jacobian(robot._platform_id)[:3]
        if self.planar:
            delta = delta.copy()
            delta[2] = 0.0
            J_delta = J_delta.copy()
            J_delta[2] = 0.0
        return delta, J_delta

    def _values(self, delta: np.ndarray, phi: float) -> np.ndarray:
        rho = math.hypot(delta[0], delta[1])
        out = {
            "D": float(np.linalg.norm(delta)),
            "alpha": wrap_angle(math.atan2(delta[1], delta[0]) - phi),
            "beta": math.atan2(delta[2], rho),
        }
        return np.array([out[c] for c in self.components])

    def values(self, kin: Kinematics) -> np.ndarray:
        """Current (D, α, β) for the task's components [m, rad, rad]."""
        return self._values(self._delta(kin)[0], kin.state.phi)

    def compiled_target(self) -> np.ndarray:
        """What :func:`spherical_rows` reads: the targets (after the D cap) [m, rad], then
        ``planar`` (0 or 1) and ``eps`` [m] — each spherical task carries its own.
        """
        return np.concatenate([self._target, [float(self.planar), self.eps]])

    def target_key(self) -> object:
        return self._target

    def kernel_rows(self, robot: MobileManipulator, stack: object) -> KernelRows:
        m = self.dim
        return KernelRows(KIND, tuple(int(c) for c in self._comps), (-2,) * m, m + 2)

    def compute(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        robot = kin.robot
        e, J = np.empty(self.dim), np.empty((self.dim, robot.nv))
        spherical_rows(
            np.ascontiguousarray(kin.placement(robot._ee_id).homogeneous),
            np.ascontiguousarray(kin.placement(robot._platform_id).homogeneous),
            np.ascontiguousarray(kin.jacobian(robot._ee_id)),
            np.ascontiguousarray(kin.jacobian(robot._platform_id)),
            kin.state.phi, self._comps, self._target, self.planar, self.eps, e, J,
        )  # fmt: skip
        return e, J

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[0]

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return self.compute(kin)[1]

    def compute_jacobian_derivative(self, kin: Kinematics) -> np.ndarray:
        """∂J/∂q_k from the position Hessians of E and P (see class docstring)."""
        robot = kin.robot
        delta, Jd = self._delta(kin)
        Hd = (
            kin.jacobian_derivative(robot._ee_id)[:3]
            - kin.jacobian_derivative(robot._platform_id)[:3]
        )
        if self.planar:
            Hd = Hd.copy()
            Hd[2] = 0.0
        nv = robot.nv
        D = float(np.linalg.norm(delta))
        rho = math.hypot(delta[0], delta[1])
        dx, dy, dz = delta
        out = np.zeros((self.dim, nv, nv))
        # G[j, k] = J_Δ[:, j] · J_Δ[:, k];  dH[j, k] = Δ · H_Δ[:, j, k]
        G = Jd.T @ Jd
        dH = np.einsum("a,ajk->jk", delta, Hd)
        for i, c in enumerate(self.components):
            if c == "D":
                if D >= self.eps:
                    g = delta @ Jd  # D ∇D
                    out[i] = (G + dH) / D - np.outer(g, g) / D**3
            elif rho >= self.eps:
                r2 = rho * rho
                if c == "alpha":
                    num = dx * Jd[1] - dy * Jd[0]
                    dnum = np.outer(Jd[1], Jd[0]) - np.outer(Jd[0], Jd[1]) + dx * Hd[1] - dy * Hd[0]
                    dr2 = 2.0 * (dx * Jd[0] + dy * Jd[1])
                    out[i] = dnum / r2 - np.outer(num, dr2) / (r2 * r2)
                else:
                    g_rho = (dx * Jd[0] + dy * Jd[1]) / rho
                    dg_rho = (
                        np.outer(Jd[0], Jd[0]) + np.outer(Jd[1], Jd[1]) + dx * Hd[0] + dy * Hd[1]
                    ) / rho - np.outer(g_rho, g_rho) / rho
                    num = rho * Jd[2] - dz * g_rho
                    dnum = (
                        np.outer(Jd[2], g_rho) + rho * Hd[2] - np.outer(g_rho, Jd[2]) - dz * dg_rho
                    )
                    dD2 = 2.0 * (delta @ Jd)
                    out[i] = dnum / (D * D) - np.outer(num, dD2) / D**4
        return out
