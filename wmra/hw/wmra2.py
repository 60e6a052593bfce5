"""The WMRA-II mapping: joints and wheels ↔ controller axes and encoder counts.

Arm joints 1-7 on axes A-G of one controller (H: the gripper), the two wheels on axes
A (left) and B (right) of another (SPEC section 10). Counts per radian follow from the
gear ratio and the encoder resolution (quadrature counts per motor revolution):
k = ratio · counts_per_rev / 2π. Each axis has a sign (the motor's positive direction
against the joint's) and an offset (the joint angle at count 0). The defaults are
*assumptions* documented here — the dissertation does not list them — and belong in
the configuration of a real robot.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import DimensionError, InvalidValueError
from .galil import AXES

__all__ = ["AxisMap", "Wmra2Mapping"]


@dataclass(frozen=True)
class AxisMap:
    """One joint or wheel on one controller axis.

    Args:
        axis: Controller axis letter.
        ratio: Gear ratio (motor revolutions per joint revolution).
        counts_per_rev: Encoder counts per motor revolution (quadrature).
        sign: +1 or −1 (motor direction against the joint's).
        offset: Joint angle at count 0 [rad].
    """

    axis: str
    ratio: float
    counts_per_rev: int
    sign: int = 1
    offset: float = 0.0

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise InvalidValueError(f"axis {self.axis!r} is not one of {AXES}")
        if not (math.isfinite(self.ratio) and self.ratio > 0 and self.counts_per_rev > 0):
            raise InvalidValueError(f"axis {self.axis}: ratio and counts_per_rev must be > 0")
        if self.sign not in (1, -1):
            raise InvalidValueError(f"axis {self.axis}: sign must be +1 or -1, got {self.sign}")

    @property
    def counts_per_rad(self) -> float:
        """Encoder counts per joint radian."""
        return self.ratio * self.counts_per_rev / (2 * math.pi)

    def counts(self, angle: float) -> int:
        """Encoder reading at a joint angle [rad] (rounded)."""
        return round(self.sign * (angle - self.offset) * self.counts_per_rad)

    def angle(self, counts: int) -> float:
        """Joint angle [rad] at an encoder reading."""
        return self.offset + self.sign * counts / self.counts_per_rad

    def rate_counts(self, rate: float) -> int:
        """Jog speed [counts/s] for a joint rate [rad/s] (rounded)."""
        return round(self.sign * rate * self.counts_per_rad)


def _default_arm() -> tuple[AxisMap, ...]:
    # harmonic drives 100:1 on joints 1-6, 50:1 on 7; 500-line encoders read in quadrature
    ratios = (100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 50.0)
    return tuple(AxisMap(a, r, 2000) for a, r in zip("ABCDEFG", ratios, strict=True))


def _default_wheels() -> tuple[AxisMap, AxisMap]:
    # 19.7:1 gearboxes on the wheel motors, 500-line encoders in quadrature; the right
    # motor is mounted mirrored
    return (AxisMap("A", 19.7, 2000, 1), AxisMap("B", 19.7, 2000, -1))


@dataclass(frozen=True)
class Wmra2Mapping:
    """The arm's and the wheels' axes.

    Args:
        arm: One :class:`AxisMap` per arm joint, in joint order (arm controller).
        wheels: (left, right) :class:`AxisMap` (wheel controller).
    """

    arm: tuple[AxisMap, ...] = field(default_factory=_default_arm)
    wheels: tuple[AxisMap, AxisMap] = field(default_factory=_default_wheels)

    def __post_init__(self) -> None:
        for name, maps in (("arm", self.arm), ("wheels", self.wheels)):
            letters = [m.axis for m in maps]
            if len(set(letters)) != len(letters):
                raise InvalidValueError(f"{name} axes repeat: {letters}")
        if len(self.wheels) != 2:
            raise InvalidValueError("wheels needs (left, right)")

    @property
    def arm_axes(self) -> str:
        """Arm axis letters in joint order."""
        return "".join(m.axis for m in self.arm)

    @property
    def wheel_axes(self) -> str:
        """Wheel axis letters (left, right)."""
        return "".join(m.axis for m in self.wheels)

    def _check(self, values: Sequence[float] | np.ndarray, n: int, what: str) -> np.ndarray:
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.shape != (n,):
            raise DimensionError(f"{what} needs {n} values, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InvalidValueError(f"{what} must be finite, got {arr.tolist()}")
        return arr

    def arm_counts(self, q: Sequence[float] | np.ndarray) -> dict[str, int]:
        """Encoder readings of the arm at joint angles q [rad]."""
        q = self._check(q, len(self.arm), "arm angles")
        return {m.axis: m.counts(v) for m, v in zip(self.arm, q, strict=True)}

    def arm_angles(self, counts: Mapping[str, int]) -> np.ndarray:
        """Joint angles [rad] from the arm's encoder readings."""
        return np.array([m.angle(counts[m.axis]) for m in self.arm])

    def arm_jog(self, qdot: Sequence[float] | np.ndarray) -> dict[str, int]:
        """Jog speeds [counts/s] for arm joint rates [rad/s]."""
        qdot = self._check(qdot, len(self.arm), "arm rates")
        return {m.axis: m.rate_counts(v) for m, v in zip(self.arm, qdot, strict=True)}

    def wheel_jog(self, left: float, right: float) -> dict[str, int]:
        """Jog speeds [counts/s] for wheel rates [rad/s]."""
        rates = self._check([left, right], 2, "wheel rates")
        return {m.axis: m.rate_counts(v) for m, v in zip(self.wheels, rates, strict=True)}

    def wheel_angles(self, counts: Mapping[str, int]) -> tuple[float, float]:
        """Wheel angles (left, right) [rad] from the wheel encoder readings."""
        left, right = (m.angle(counts[m.axis]) for m in self.wheels)
        return left, right
