"""The safety supervisor: every velocity command passes through it before any controller.

States: ``disarmed`` → :meth:`Supervisor.arm` → ``armed`` → (any fault) → ``faulted``,
latched until an explicit :meth:`Supervisor.rearm`. Each command:

1. is rejected if any component is not finite — nothing is sent, the supervisor faults
   and stops the axes;
2. has the rate of every joint moving toward a position limit bounded so it can still
   stop, at ``max_joint_accel``, ``limit_margin`` short of the limit (v h + v²/2a ≤
   room over the horizon h of this period and the command's latency); at the margin
   that rate is 0, motion away is allowed, and the bound holds after step 4 too;
3. is scaled by one factor so every joint rate, wheel rate and the platform's forward
   speed and yaw rate respect their caps (the direction of the command is kept; the
   platform's caps are the solver's :class:`~wmra.limits.PlatformSpeedLimit`, under
   sns 1 rad/s of yaw);
4. is slew-limited: its change from the previous command is scaled so no component
   changes faster than ``max_joint_accel`` / ``max_wheel_accel``.

A watchdog faults and stops when no command arrives within ``deadline`` while armed.
:meth:`Supervisor.session` stops the axes on every way out — normal exit, exception,
KeyboardInterrupt or SIGTERM — and re-raises.
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from ..errors import InvalidValueError
from ..limits import (
    Limit,
    joint_accelerations,
    platform_accelerations,
    platform_speeds,
    position_range,
)
from ..limits import joint_caps as limit_joint_caps
from ..limits import wheel_cap as limit_wheel_cap
from ..robot import MobileManipulator, State
from .clock import Clock, Timer, WallClock
from .errors import HardwareError

__all__ = ["DEFAULT_JOINT_ACCEL", "DEFAULT_WHEEL_ACCEL", "STATES", "Supervisor",
           "SupervisorFaultError"]  # fmt: skip

#: Slew limits when the stack bounds no acceleration [rad/s²]
DEFAULT_JOINT_ACCEL, DEFAULT_WHEEL_ACCEL = 5.0, 20.0


def _slew_limits(
    robot: MobileManipulator,
    limits: Sequence[Limit],
    joint: float | Sequence[float] | None,
    wheel: float | None,
) -> tuple[np.ndarray, float]:
    """Per-joint and wheel slew limits [rad/s²]: given, else the stack's acceleration
    limits', else the defaults.
    """
    if joint is None:
        acc = joint_accelerations(limits, robot)
        acc = np.where(np.isfinite(acc), acc, DEFAULT_JOINT_ACCEL)
    else:
        acc = np.broadcast_to(np.asarray(joint, dtype=float), (robot.n,)).copy()
    if wheel is None:
        lin, yaw = platform_accelerations(limits)
        d = robot.drive
        bound = (lin + yaw * d.wheel_separation / 2) / d.wheel_radius
        wheel = bound if math.isfinite(bound) else DEFAULT_WHEEL_ACCEL
    if np.any(acc <= 0) or not wheel > 0:
        raise ValueError(f"slew limits must be > 0, got {acc.tolist()} and {wheel}")
    return acc, float(wheel)


logger = logging.getLogger(__name__)

STATES = ("disarmed", "armed", "faulted")


class SupervisorFaultError(HardwareError):
    """The supervisor refused a command or is faulted."""


class Supervisor:
    """Guards the commands of one robot.

    Args:
        robot: The robot (joint limits, speed limits, wheel geometry).
        stop: Called with the reason whenever the axes must stop (sends ST).
        limits: The stack's limits (:mod:`wmra.limits`), so the guard enforces the same
            caps as the solver: the tightest :class:`JointSpeedLimit` and
            :class:`WheelSpeedLimit` caps, and position limits inside both the robot's and
            every :class:`JointPositionLimit`'s. The robot's own caps and limits hold
            in any case: limits only tighten them.
        joint_caps: Arm rate caps [rad/s], overriding ``limits``'.
        wheel_cap: Wheel rate cap [rad/s], overriding ``limits``'.
        platform_caps: The platform's (forward [m/s], yaw [rad/s]) caps, overriding the
            tightest :class:`~wmra.limits.PlatformSpeedLimit` of ``limits`` (inf: none).
        max_joint_accel: Largest change of a joint rate [rad/s²], one or per joint. None:
            the tightest :class:`~wmra.limits.JointAccelerationLimit` of ``limits`` (so the
            slew limit agrees with the solver's bounds), else 5.
        max_wheel_accel: Largest change of a wheel rate [rad/s²]. None: what the
            :class:`~wmra.limits.PlatformAccelerationLimit` of ``limits`` allows a wheel,
            (a + α b/2)/r for linear a, yaw α, track b and wheel radius r, else 20.
        limit_margin: Distance to a position limit inside which motion toward it is
            stopped [rad].
        latency: How late a command acts after the reading it was computed from [s]
            (None: one period).
        deadline: Watchdog deadline [s].
        clock: Where the deadline is measured (default the wall clock; the watchdog then
            runs in a thread, on a :class:`~wmra.hw.clock.VirtualClock` as its timer).
    """

    def __init__(
        self,
        robot: MobileManipulator,
        stop: Callable[[str], None],
        *,
        limits: Sequence[Limit] | None = None,
        joint_caps: np.ndarray | None = None,
        wheel_cap: float | None = None,
        platform_caps: tuple[float, float] | None = None,
        max_joint_accel: float | Sequence[float] | None = None,
        max_wheel_accel: float | None = None,
        limit_margin: float = math.radians(1.0),
        deadline: float = 0.2,
        latency: float | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.robot = robot
        self.clock: Clock = WallClock() if clock is None else clock
        self._stop = stop
        # the robot's own caps and limits always hold; the limits can only tighten them
        limits = () if limits is None else tuple(limits)
        caps = np.minimum(robot.velocity_limit, limit_joint_caps(limits, robot))
        drive_cap = robot.drive.max_wheel_speed
        wheel = min(
            math.inf if drive_cap is None else float(drive_cap), limit_wheel_cap(limits, robot)
        )
        self.lower, self.upper = robot.lower.copy(), robot.upper.copy()
        inner = position_range(limits, robot)
        if inner is not None:
            self.lower, self.upper = (
                np.maximum(self.lower, inner[0]),
                np.minimum(self.upper, inner[1]),
            )
        self.joint_caps = caps if joint_caps is None else np.asarray(joint_caps, float)
        self.wheel_cap = float(wheel) if wheel_cap is None else float(wheel_cap)
        lin, yaw = platform_speeds(limits) if platform_caps is None else platform_caps
        if not (float(lin) > 0 and float(yaw) > 0):
            raise InvalidValueError(
                f"platform caps must be > 0 [m/s, rad/s] (inf: none), got {lin} and {yaw}"
            )
        self.platform_caps = (float(lin), float(yaw))
        self.max_joint_accel, self.max_wheel_accel = _slew_limits(
            robot, limits, max_joint_accel, max_wheel_accel
        )
        self.limit_margin = float(limit_margin)
        self.deadline = float(deadline)
        self.latency = latency
        self.state = "disarmed"
        self.fault_reason: str | None = None
        self._prev = np.zeros(robot.n + 2)  # last [arm rates, left, right] sent
        self._last_tick = self.clock.now()
        self._lock = threading.Lock()
        self._watchdog: Timer | None = None
        self.stops = 0

    # -- states -------------------------------------------------------------------------
    def arm(self) -> None:
        """Allow commands (not from ``faulted``: :meth:`rearm` first)."""
        with self._lock:
            if self.state == "faulted":
                raise SupervisorFaultError(
                    f"faulted ({self.fault_reason}); rearm() explicitly first"
                )
            self.state = "armed"
            self._prev[:] = 0.0
            # the deadline counts from arming: time spent before is no missed command
            self._last_tick = self.clock.now()

    def rearm(self) -> None:
        """Clear a latched fault (the state becomes ``disarmed``)."""
        with self._lock:
            logger.warning("supervisor re-armed after fault: %s", self.fault_reason)
            self.state, self.fault_reason = "disarmed", None

    def fault(self, reason: str) -> None:
        """Latch a fault and stop the axes."""
        with self._lock:
            first = self.state != "faulted"
            self.state, self.fault_reason = "faulted", self.fault_reason or reason
            self._prev[:] = 0.0
        if first:
            logger.error("supervisor fault: %s", reason)
        self._send_stop(reason)

    def _send_stop(self, reason: str) -> None:
        self.stops += 1
        try:
            self._stop(reason)
        except Exception:  # a failing stop must not hide the fault
            logger.exception("stop failed (%s)", reason)

    # -- commands -----------------------------------------------------------------------
    def command(self, qdot: np.ndarray, state: State, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The safe (arm rates [rad/s], wheel rates (left, right) [rad/s]) for ``qdot``.

        Raises:
            SupervisorFaultError: Not armed, faulted, or a non-finite command (then faulted).
        """
        n = self.robot.n
        qdot = np.asarray(qdot, dtype=float).reshape(-1)
        if self.state != "armed":
            raise SupervisorFaultError(
                f"supervisor is {self.state}"
                + (f" ({self.fault_reason})" if self.fault_reason else "")
            )
        if qdot.shape != (n + 2,) or not np.all(np.isfinite(qdot)):
            self.fault(f"rejected command {qdot.tolist()} (non-finite or wrong size)")
            raise SupervisorFaultError("non-finite command rejected; axes stopped")
        arm = qdot[:n].copy()
        # 2. no motion toward a limit inside the margin
        arm = self._limit_guard(arm, state.arm, dt)
        wheels = np.array(self.robot.drive.wheel_rates(qdot[n], qdot[n + 1]))
        cmd = np.concatenate([arm, wheels])
        caps = np.concatenate([self.joint_caps, [self.wheel_cap, self.wheel_cap]])
        # 3. one factor for the caps (the platform's: its rates scale with the wheels')
        with np.errstate(divide="ignore"):
            ratio = max(np.max(np.abs(cmd) / caps),
                        abs(qdot[n]) / self.platform_caps[0],
                        abs(qdot[n + 1]) / self.platform_caps[1])  # fmt: skip
        if ratio > 1.0:
            cmd = cmd / ratio
        # 4. slew limit on the change
        step = np.concatenate([self.max_joint_accel, [self.max_wheel_accel] * 2]) * dt
        delta = cmd - self._prev
        with np.errstate(divide="ignore", invalid="ignore"):
            over = np.max(np.abs(delta) / step)
        if over > 1.0:
            cmd = self._prev + delta / over
        # the limit guard is hard: the slew limit must not undo a needed slow-down
        cmd[:n] = self._limit_guard(cmd[:n], state.arm, dt)
        with self._lock:
            self._prev = cmd.copy()
            self._last_tick = self.clock.now()
        return cmd[:n], cmd[n:]

    def _limit_guard(self, arm: np.ndarray, q: np.ndarray, dt: float) -> np.ndarray:
        """Rates toward a limit no faster than can still stop short of it.

        Over the horizon h = dt + latency (the command holds until the next one arrives
        and acts late), then braking at a: v h + v²/(2a) ≤ room, room the distance to
        limit − margin; so v ≤ a (√(h² + 2 room/a) − h).
        """
        arm = arm.copy()
        lo, hi = self.lower, self.upper
        a, h = self.max_joint_accel, dt + (dt if self.latency is None else self.latency)
        for sign, room in ((1.0, hi - self.limit_margin - q), (-1.0, q - lo - self.limit_margin)):
            room = np.maximum(room, 0.0)
            with np.errstate(invalid="ignore"):
                v_max = a * (np.sqrt(h * h + 2.0 * room / a) - h)
            toward = sign * arm > 0
            arm[toward] = sign * np.minimum(sign * arm[toward], v_max[toward])
        return arm

    # -- watchdog -----------------------------------------------------------------------
    def check(self) -> bool:
        """Fault if armed and no command came within the deadline; True while healthy."""
        if self.state == "armed" and self.clock.now() - self._last_tick > self.deadline:
            self.fault(f"watchdog: no command for more than {self.deadline:.3g} s")
            return False
        return self.state != "faulted"

    def start_watchdog(self) -> None:
        """Check the deadline every quarter deadline, on the supervisor's clock."""
        if self._watchdog is not None:
            return
        self._watchdog = self.clock.every(self.deadline / 4, self.check, "wmra-watchdog")

    def stop_watchdog(self) -> None:
        """End the watchdog."""
        if self._watchdog is not None:
            self._watchdog.cancel()
            self._watchdog = None

    @contextlib.contextmanager
    def session(self) -> Iterator[Supervisor]:
        """Armed, watched; the axes stop on every exit path (SIGTERM included)."""
        previous = None
        if threading.current_thread() is threading.main_thread():

            def on_term(signum: int, frame: object) -> None:
                raise KeyboardInterrupt("SIGTERM")

            previous = signal.signal(signal.SIGTERM, on_term)
        self.arm()
        self.start_watchdog()
        try:
            yield self
        except BaseException as exc:
            self.fault(f"{type(exc).__name__}: {exc}")
            raise
        else:
            self._send_stop("session ended")
            with self._lock:
                if self.state == "armed":
                    self.state = "disarmed"
        finally:
            self.stop_watchdog()
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
