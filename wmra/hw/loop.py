"""The controllers in the loop (SPEC section 10): solve, guard, jog, read back, repeat.

Each period: the targets of the next waypoint; one stack solve at the *measured* state;
the supervisor's safe rates; arm rates and wheel rates as jog speeds [counts/s]; then the
encoders of all axes are read, and the measured deltas — not the commanded ones — give
the new joint angles and, through the wheel odometry (Eq. 3.19), the new platform pose.
Whatever the hardware failed to execute is in the next step's error.

Time is the rig's :class:`~wmra.hw.clock.Clock`. On real controllers it is the wall clock
and the loop sleeps out each period; a period whose computation took longer than the
period is an *overrun* (the robot then moved further than planned). With emulators on a
:class:`~wmra.hw.clock.VirtualClock` (:meth:`HardwareRig.in_process`) the loop runs in
lock-step: each period's sleep advances the emulators' clock, nothing waits, there are
no overruns, and the run gives the same result on any machine under any load.

``time_scale`` runs a wall-clock loop faster than the scenario's clock (a period of
dt/time_scale wall seconds, speeds and accelerations scaled to match), for real-time
emulated runs (``python -m bench.hw``).

The scenarios' waypoint scheme commands the whole error to the next waypoint in one
period (gain 1/dt); through axes that ramp at AC/DC it needs fast ramps. Measured on the
emulator (wmra-spherical, largest end-effector distance from the pure simulation):
7.8 mm with unbounded ramps, 19 mm at 100 rad/s² (joint side, the default), divergence
(0.45 m) at 50 rad/s².
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..base import integrate_odometry
from ..errors import InvalidValueError
from ..limits import joint_accelerations, platform_accelerations
from ..robot import State
from ..scenarios.build import Setup
from ..scenarios.log import LogWriter, RunLog
from ..scenarios.metrics import compute_metrics
from ..scenarios.rows import log_fields, log_row, run_meta
from ..scenarios.runner import stepper_for
from .clock import Clock, VirtualClock, WallClock
from .emulator import GalilEmulator
from .galil import GalilClient
from .supervisor import Supervisor
from .wmra2 import Wmra2Mapping

__all__ = ["HardwareResult", "HardwareRig", "compare", "run_hardware"]

logger = logging.getLogger(__name__)


@dataclass
class HardwareRig:
    """The two controllers, how the robot maps onto them, and the clock they run on."""

    arm: GalilClient
    wheels: GalilClient
    mapping: Wmra2Mapping
    clock: Clock = field(default_factory=WallClock)

    @classmethod
    def in_process(
        cls,
        arm: GalilEmulator,
        wheels: GalilEmulator,
        mapping: Wmra2Mapping | None = None,
        *,
        timeout: float = 1.0,
        transcripts: tuple[str | None, str | None] = (None, None),
    ) -> HardwareRig:
        """Clients wired in-process into two emulators that share one clock.

        Args:
            arm: The arm's emulator.
            wheels: The wheels' emulator (on the same clock as ``arm``).
            mapping: Axis mapping (default WMRA-II).
            timeout: Exchange timeout [s] of the emulators' clock.
            transcripts: Transcript files of the arm's and the wheels' client.
        """
        if arm.clock is not wheels.clock:
            raise InvalidValueError("the arm's and the wheels' emulators must share one clock")
        return cls(
            GalilClient.in_process(arm, timeout=timeout, transcript=transcripts[0]),
            GalilClient.in_process(wheels, timeout=timeout, transcript=transcripts[1]),
            Wmra2Mapping() if mapping is None else mapping,
            arm.clock,
        )

    @classmethod
    def lockstep(
        cls,
        *,
        lag: float = 0.01,
        timeout: float = 1.0,
        transcripts: tuple[str | None, str | None] = (None, None),
    ) -> tuple[HardwareRig, GalilEmulator, GalilEmulator]:
        """Two WMRA-II emulators (8 arm axes, 2 wheel axes) on a new virtual clock.

        Returns the rig and the two emulators (arm, wheels); close the emulators after.

        Args:
            lag: The emulated motors' lag [s].
            timeout: Exchange timeout [s] of the virtual clock.
            transcripts: Transcript files of the arm's and the wheels' client.
        """
        clock = VirtualClock()
        arm = GalilEmulator(axes=8, lag=lag, clock=clock)
        wheels = GalilEmulator(axes=2, lag=lag, clock=clock)
        rig = cls.in_process(arm, wheels, timeout=timeout, transcripts=transcripts)
        return rig, arm, wheels

    def stop_all(self, reason: str) -> None:
        """ST on both controllers, on fresh sockets if a link is broken."""
        for client in (self.arm, self.wheels):
            try:
                if client.broken is None:
                    client.stop()
                    continue
            except Exception:
                logger.exception("ST failed on %s:%d", client.host, client.port)
            client.emergency_stop()

    @property
    def commands_sent(self) -> int:
        """Command lines sent on both links."""
        return self.arm.commands_sent + self.wheels.commands_sent


@dataclass
class HardwareResult:
    """What :func:`run_hardware` returns: the log (same fields as a simulation run),
    its metrics, the commands sent, the faults, and the periods whose computation
    overran the period (the loop then reads late and the robot moved further).
    """

    log: RunLog
    metrics: dict[str, Any]
    commands_sent: int
    faults: list[str]
    overruns: int = 0


def _read(rig: HardwareRig) -> tuple[np.ndarray, tuple[float, float]]:
    arm = rig.mapping.arm_angles(rig.arm.tell_position(rig.mapping.arm_axes))
    wheels = rig.mapping.wheel_angles(rig.wheels.tell_position(rig.mapping.wheel_axes))
    return arm, wheels


def compare(hw: RunLog, sim: RunLog) -> dict[str, float]:
    """Largest distances between a hardware run and the pure simulation [m]."""
    n = min(hw.rows, sim.rows)
    ee = np.linalg.norm(hw["ee_pos"][:n] - sim["ee_pos"][:n], axis=1)
    pl = np.linalg.norm(hw["platform"][:n, :2] - sim["platform"][:n, :2], axis=1)
    return {"sim_vs_hw_ee_max_m": float(ee.max()), "sim_vs_hw_platform_max_m": float(pl.max())}


def run_hardware(
    setup: Setup,
    rig: HardwareRig,
    *,
    time_scale: float = 1.0,
    accel: float = 100.0,
    max_joint_accel: float | None = None,
    max_wheel_accel: float | None = None,
    log_path: str | Path | None = None,
    progress: bool = False,
    deadline: float | None = None,
) -> HardwareResult:
    """Run a built scenario on the controllers.

    Args:
        setup: The scenario (:func:`wmra.scenarios.build`).
        rig: The controllers (and their clock).
        time_scale: Run this many times faster than the scenario's clock (> 0).
        accel: Axis acceleration and deceleration (AC, DC) [rad/s² of the joint].
        max_joint_accel: The supervisor's slew limit on joint rates [rad/s²]. None: the
            stack's acceleration limits (the solver's bounds, checked again), or 100 when
            it has none (the seed policy's commands change fast).
        max_wheel_accel: The supervisor's slew limit on wheel rates [rad/s²]. None: from
            the stack's platform acceleration limit, or 400 when it has none.
        log_path: Log file (.npz or .csv), kept loadable throughout.
        progress: Show a tqdm bar.
        deadline: The supervisor's watchdog deadline [s of the rig's clock] (default four
            periods, at least 50 ms).
    """
    if not 0.0 < time_scale < float("inf"):
        raise InvalidValueError(f"time_scale must be a finite number > 0, got {time_scale}")
    robot, sc, traj, m = setup.robot, setup.scenario, setup.trajectory, rig.mapping
    clock = rig.clock
    dt, period = sc.dt, sc.dt / time_scale
    faults: list[str] = []

    def stop(reason: str) -> None:
        if reason != "session ended":
            faults.append(reason)
        rig.stop_all(reason)

    accels = joint_accelerations(setup.stack.limits, robot)
    if max_joint_accel is None and not np.any(np.isfinite(accels)):
        max_joint_accel = 100.0
    if max_wheel_accel is None and not math.isfinite(platform_accelerations(setup.stack.limits)[0]):
        max_wheel_accel = 400.0
    supervisor = Supervisor(
        robot,
        stop,
        limits=setup.stack.limits,  # the solver's caps and position limits, enforced again
        deadline=max(4 * period, 0.05) if deadline is None else float(deadline),
        max_joint_accel=max_joint_accel,
        max_wheel_accel=max_wheel_accel,
        clock=clock,
    )
    # the controllers start where the model starts
    state = setup.state0
    rig.arm.servo_here(m.arm_axes)
    rig.wheels.servo_here(m.wheel_axes)
    rig.arm.define_position(m.arm_counts(state.arm))
    rig.wheels.define_position({a: 0 for a in m.wheel_axes})
    for client, maps in ((rig.arm, m.arm), (rig.wheels, m.wheels)):
        acc = {
            a.axis: max(1024, min(67_107_840, round(accel * a.counts_per_rad * time_scale**2)))
            for a in maps
        }
        client.acceleration(acc)
        client.deceleration(acc)
        client.jog({a.axis: 0 for a in maps})
        client.begin("".join(a.axis for a in maps))
    meta = run_meta(setup) | {"hardware": True, "time_scale": time_scale}
    writer = LogWriter(log_path, log_fields(robot, len(setup.stack.active_levels)), len(traj), meta)
    kin = robot.forward(state)
    writer.append(log_row(setup, 0, state, kin, np.zeros(robot.nv), None))
    wheels_prev = (0.0, 0.0)
    # the run loop's stepper (the fast path when it covers the stack); its kernel loaded
    # (or, the first time ever, compiled) now, not inside the real-time loop, where the
    # supervisor's watchdog would trip over the pause
    stepper = stepper_for(setup, "auto")
    stepper.prepare(single=True)
    next_tick = clock.now()
    previous = np.zeros(robot.nv)  # the last commanded velocity, for acceleration bounds
    completed = False
    overruns = 0
    try:
        with (
            supervisor.session(),
            tqdm(total=traj.steps, desc="hardware", disable=not progress, leave=False) as bar,
        ):
            for k in range(1, len(traj)):
                setup.set_targets(k)
                qdot, report, values = stepper.solve(state, kin, dt, previous)
                previous = qdot
                arm_rates, wheel_rates = supervisor.command(qdot, state, dt)
                rig.arm.jog(m.arm_jog(arm_rates * time_scale))
                rig.wheels.jog(m.wheel_jog(*(wheel_rates * time_scale)))
                next_tick += period
                slack = next_tick - clock.now()
                if slack < 0.0:
                    overruns += 1
                clock.sleep(max(0.0, slack))
                arm, wheels = _read(rig)
                d_left = (wheels[0] - wheels_prev[0]) * robot.drive.wheel_radius
                d_right = (wheels[1] - wheels_prev[1]) * robot.drive.wheel_radius
                wheels_prev = wheels
                pose = integrate_odometry(
                    [state.x, state.y, state.phi], d_left, d_right, robot.drive.wheel_separation
                )
                r = robot.drive.wheel_radius
                s_dot, phi_dot = robot.drive.platform_rates(d_left / r / dt, d_right / r / dt)
                applied = np.concatenate([(arm - state.arm) / dt, [s_dot, phi_dot]])  # measured
                state = State(arm, pose)
                kin = robot.forward(state)
                writer.append(log_row(setup, k, state, kin, applied, report, values=values))
                bar.update()
        completed = True
    except BaseException as exc:
        writer.close(False, error=f"{type(exc).__name__}: {exc}", faults=faults)
        raise
    log = writer.close(completed, faults=faults, commands_sent=rig.commands_sent, overruns=overruns)
    if overruns:
        logger.warning("%d of %d periods overran %.4g s", overruns, traj.steps, period)
    return HardwareResult(log, compute_metrics(log), rig.commands_sent, faults, overruns)
