"""Check a robot's Jacobians against finite differences: the first test for a new URDF.

>>> import wmra
>>> print(wmra.check_jacobians(wmra.load_robot("pmm")).ok)
True

A column j of a Jacobian over ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` is the frame's velocity when only
velocity j is 1; for the platform that is the nonholonomic planar velocity (v_x, v_y = 0,
ω) of the planar root joint. Here each column is differenced centrally by stepping the
configuration with ``pinocchio.integrate`` (so the planar joint's cos/sin coordinates stay
consistent): linear rows from the frame origin's positions, angular rows from
log3(R(+h) R(−h)ᵀ), world-aligned like :meth:`wmra.Kinematics.jacobian`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import InvalidValueError
from .robot import MobileManipulator, State

__all__ = ["JacobianCheck", "check_jacobians", "finite_difference_jacobian"]

logger = logging.getLogger(__name__)


def finite_difference_jacobian(
    robot: MobileManipulator, state: State, frame: str, step: float = 1e-6
) -> np.ndarray:
    """Central-difference world-aligned 6 × (n+2) Jacobian of ``frame`` at ``state``.

    Args:
        robot: The robot.
        state: Where to differentiate.
        frame: Frame name.
        step: Step along each velocity direction [rad or m].
    """
    if not 0 < step < 1e-2:
        raise InvalidValueError(f"step must be in (0, 0.01), got {step}")
    model = robot.model
    data = model.createData()  # leaves the robot's own kinematics untouched
    fid = robot.frame_id(frame)
    q = robot.to_configuration(state)
    J = np.zeros((6, robot.nv))
    for j in range(robot.nv):
        e = np.zeros(robot.nv)
        e[j] = 1.0
        v = robot.velocity_to_pinocchio(e)
        placements = []
        for sign in (1.0, -1.0):
            pin.framesForwardKinematics(model, data, pin.integrate(model, q, sign * step * v))
            placements.append(pin.SE3(data.oMf[fid]))
        plus, minus = placements
        J[:3, j] = (plus.translation - minus.translation) / (2 * step)
        J[3:, j] = pin.log3(plus.rotation @ minus.rotation.T) / (2 * step)
    return J


@dataclass(frozen=True)
class JacobianCheck:
    """Result of :func:`check_jacobians`.

    Attributes:
        robot: Robot name.
        errors: Frame → largest |J − J_fd| entry over the sampled states [m/rad, 1].
        tolerance: Pass threshold on every entry.
        samples: Number of random states.
    """

    robot: str
    errors: dict[str, float]
    tolerance: float
    samples: int

    @property
    def ok(self) -> bool:
        """Whether every frame's Jacobian matches within the tolerance."""
        return all(err <= self.tolerance for err in self.errors.values())

    def __str__(self) -> str:
        lines = [f"Jacobians of {self.robot!r} vs finite differences ({self.samples} states):"]
        for frame, err in self.errors.items():
            verdict = "ok" if err <= self.tolerance else "MISMATCH"
            lines.append(f"  {frame:<24} max error {err:.2e}  {verdict}")
        return "\n".join(lines)


def check_jacobians(
    robot: MobileManipulator,
    frames: Sequence[str] | None = None,
    *,
    samples: int = 5,
    seed: int = 0,
    step: float = 1e-6,
    tolerance: float = 1e-6,
) -> JacobianCheck:
    """Compare :meth:`Kinematics.jacobian` with finite differences at random states.

    Args:
        robot: The robot.
        frames: Frames to check; default the end-effector, platform and arm-base frames.
        samples: Number of random states (within the joint limits).
        seed: Random seed.
        step: Finite-difference step [rad or m].
        tolerance: Largest accepted entry difference (central differences with a 1e-6
            step are accurate to ~1e-9 on these models).

    Returns:
        A :class:`JacobianCheck`; ``.ok`` says whether all frames pass.
    """
    if samples < 1:
        raise InvalidValueError(f"samples must be >= 1, got {samples}")
    if not tolerance > 0:
        raise InvalidValueError(f"tolerance must be > 0, got {tolerance}")
    names = list(frames) if frames is not None else list(
        dict.fromkeys([robot.ee_frame, robot.platform_frame, robot.arm_base_frame])
    )  # fmt: skip
    for name in names:
        robot.frame_id(name)  # FrameError listing the valid frames
    rng = np.random.default_rng(seed)
    errors = dict.fromkeys(names, 0.0)
    for _ in range(samples):
        state = robot.random_state(rng)
        kin = robot.forward(state)
        for name in names:
            J_fd = finite_difference_jacobian(robot, state, name, step)
            errors[name] = max(errors[name], float(np.max(np.abs(kin.jacobian(name) - J_fd))))
    result = JacobianCheck(robot.name, errors, tolerance, samples)
    logger.info("%s", result)
    return result
