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

Before the first motion command each controller runs the heartbeat program of
:mod:`wmra.hw.heartbeat` (downloaded, started, verified: the run refuses to start
otherwise). Each period's jog line also writes the heartbeat, and each period's position
read also reads the program's state (``TP ABCDEFG;MG _XQ1``): no extra round trip. A
program that has stopped the axes, or been halted, faults the run.

Timeouts, all derived from the period so that a fault is detected within a few periods
(defaults; :func:`exchange_timeout_for`):

- exchange timeout: 3 periods, at least 50 ms (0.15 s at the scenarios' 50 ms). A Galil
  answers a command in about a millisecond on a LAN; 50 ms is the floor for a real
  network's hiccups. A frozen controller is then detected within 4 periods (one period
  to the next exchange, three of waiting), and the other controller is stopped at once;
  the stop of the frozen one goes on a fresh socket;
- supervisor watchdog: 4 periods, at least 50 ms (no command);
- heartbeat: 0.2 s on the controllers' clock (at least 3 periods): the axes stop that
  long after the last heartbeat even when the host is dead or cut off.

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
from ..robot import Kinematics, State
from ..scenarios.build import Setup
from ..scenarios.log import LogWriter, RunLog
from ..scenarios.metrics import compute_metrics
from ..scenarios.rows import log_fields, log_row, run_meta
from ..scenarios.runner import stepper_for
from ..scenarios.why import why_not_met
from .clock import Clock, VirtualClock, WallClock
from .emulator import GalilEmulator
from .errors import TrackingError
from .galil import GalilClient
from .heartbeat import HEARTBEAT_TIMEOUT, Heartbeat
from .supervisor import Supervisor
from .wmra2 import Wmra2Mapping

__all__ = [
    "DEFAULT_MAX_TOOL_ERROR",
    "EXCHANGE_FLOOR",
    "EXCHANGE_PERIODS",
    "HardwareResult",
    "HardwareRig",
    "compare",
    "exchange_timeout_for",
    "run_hardware",
]

logger = logging.getLogger(__name__)

#: ``wmra hw run`` stops a run whose tool parts this far from the simulation's [m]: the
#: emulated WMRA-II runs of the dissertation's scenarios stay within a few millimetres
#: of it (6 mm at most), so 5 cm apart means the hardware no longer does what the model
#: does (a drive that does not follow, a slipping wheel)
DEFAULT_MAX_TOOL_ERROR = 0.05

#: The loop's exchange timeout, in periods
EXCHANGE_PERIODS = 3.0
#: ... and at least this [s]: a real network's hiccups (a Galil answers in ~1 ms on a LAN)
EXCHANGE_FLOOR = 0.05


def exchange_timeout_for(
    period: float, periods: float = EXCHANGE_PERIODS, floor: float = EXCHANGE_FLOOR
) -> float:
    """The exchange timeout for a loop period [s]: ``periods`` periods, at least ``floor``."""
    value = max(float(periods) * float(period), float(floor))
    if not 0.0 < value < math.inf:
        raise InvalidValueError(f"the exchange timeout must be a finite number > 0 s, got {value}")
    return value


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
            timeout: Exchange timeout [s] of the emulators' clock (between runs:
                :func:`run_hardware` sets its own, from the period, for a run).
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
            timeout: Exchange timeout [s] of the virtual clock (between runs, as above).
            transcripts: Transcript files of the arm's and the wheels' client.
        """
        clock = VirtualClock()
        arm = GalilEmulator(axes=8, lag=lag, clock=clock)
        wheels = GalilEmulator(axes=2, lag=lag, clock=clock)
        rig = cls.in_process(arm, wheels, timeout=timeout, transcripts=transcripts)
        return rig, arm, wheels

    def stop_all(self, reason: str) -> None:
        """ST on both controllers: first on every healthy, idle link, then on fresh
        sockets for the broken or busy ones (a frozen controller's stop waits out its
        timeout, so it must not delay the other's).
        """
        late = []
        for client in (self.arm, self.wheels):
            try:
                if client.broken is None and client.stop_if_idle():
                    continue
            except Exception:
                logger.exception("ST failed on %s:%d", client.host, client.port)
            late.append(client)
        for client in late:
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
    #: time spent in the loop, from the first motion command to the stop [s of the clock]
    loop_time: float = 0.0
    #: the exchange timeout used [s], and the heartbeat timeout [s]
    exchange_timeout: float = 0.0
    heartbeat_timeout: float = HEARTBEAT_TIMEOUT


def _read(
    rig: HardwareRig, heartbeats: tuple[Heartbeat, Heartbeat]
) -> tuple[np.ndarray, tuple[float, float]]:
    """Every encoder, and the heartbeat programs' state (one line per controller)."""
    out = []
    for client, axes, hb in (
        (rig.arm, rig.mapping.arm_axes, heartbeats[0]),
        (rig.wheels, rig.mapping.wheel_axes, heartbeats[1]),
    ):
        counts, status = client.commands([f"TP {axes}", hb.status_query])
        out.append(client.parse_counts("TP", axes, counts))
        hb.check(status)
    return rig.mapping.arm_angles(out[0]), rig.mapping.wheel_angles(out[1])


def _jog(client: GalilClient, speeds: dict[str, int], hb: Heartbeat) -> None:
    """The period's jog speeds and heartbeat, on one line when they fit."""
    client.commands([GalilClient.jog_command(speeds), hb.beat()])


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
    heartbeat_timeout: float = HEARTBEAT_TIMEOUT,
    exchange_timeout: float | None = None,
    max_steps: int | None = None,
    max_tool_error: float | None = None,
    reference: np.ndarray | None = None,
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
        heartbeat_timeout: Time after the last heartbeat at which the controllers' own
            program stops every axis [s of the controllers' clock] (at least 3 periods).
        exchange_timeout: Time allowed for each exchange [s of the rig's clock] (default
            :func:`exchange_timeout_for` the period: 3 periods, at least 50 ms); the
            clients' own timeouts are restored afterwards.
        max_steps: Run only this many periods (None: the whole trajectory).
        max_tool_error: Stop the run when the tool, as the encoders place it, is further
            than this from where it should be [m] (None: never; ``wmra hw run`` gives
            :data:`DEFAULT_MAX_TOOL_ERROR` with the simulation as ``reference``). The axes
            are stopped at once and :class:`~wmra.hw.errors.TrackingError` says why the
            levels were not met.
        reference: Where the tool should be at each waypoint [m], (waypoints, 3): e.g.
            the simulation's ``ee_pos`` (a scenario whose tool gives way by design, such
            as a platform-first one, then stops only where the hardware parts from the
            model). None: the waypoints themselves.

    Raises:
        HeartbeatError: A controller refused or did not start the heartbeat program
            (nothing has moved), or its program stopped the axes during the run.
        TrackingError: The tool passed ``max_tool_error`` (the log is kept up to that
            period, ``complete`` false).
    """
    if not 0.0 < time_scale < float("inf"):
        raise InvalidValueError(f"time_scale must be a finite number > 0, got {time_scale}")
    robot, traj = setup.robot, setup.trajectory
    period = setup.scenario.dt / time_scale
    if not 3.0 * period <= float(heartbeat_timeout) < math.inf:
        raise InvalidValueError(
            f"heartbeat_timeout must be at least 3 periods ({3.0 * period:.4g} s at a "
            f"{period:.4g} s period), got {heartbeat_timeout}"
        )
    if exchange_timeout is None:
        timeout = exchange_timeout_for(period)
    else:
        timeout = float(exchange_timeout)
        if not 0.0 < timeout < math.inf:
            raise InvalidValueError(
                f"exchange_timeout must be a finite number > 0 s, got {exchange_timeout}"
            )
    steps = len(traj) - 1 if max_steps is None else int(max_steps)
    if max_steps is not None and not 1 <= steps <= len(traj) - 1:
        raise InvalidValueError(f"max_steps must be in [1, {len(traj) - 1}], got {max_steps}")
    if max_tool_error is not None and not 0.0 < float(max_tool_error) < math.inf:
        raise InvalidValueError(
            f"max_tool_error must be a finite distance > 0 m or None, got {max_tool_error}"
        )
    if reference is not None:
        reference = np.asarray(reference, dtype=float)
        if reference.shape != (len(traj), 3) or not np.all(np.isfinite(reference)):
            raise InvalidValueError(
                f"reference must be {len(traj)} finite tool positions (one per waypoint, "
                f"shape ({len(traj)}, 3)), got shape {reference.shape}"
            )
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
        clock=rig.clock,
    )
    # the run loop's stepper (the fast path when it covers the stack); its kernel loaded
    # (or, the first time ever, compiled) now, before the controllers are touched: inside
    # the real-time loop the watchdog would trip over the pause, and once the heartbeat
    # program runs the controllers stop the axes after heartbeat_timeout without a beat
    stepper = stepper_for(setup, "auto")
    stepper.prepare(single=True)
    saved = (rig.arm.timeout, rig.wheels.timeout)
    rig.arm.timeout = rig.wheels.timeout = timeout
    heartbeats = (
        Heartbeat(rig.arm, "arm", heartbeat_timeout),
        Heartbeat(rig.wheels, "wheels", heartbeat_timeout),
    )
    try:
        return _run(
            setup, rig, heartbeats, supervisor, stepper, faults, timeout, time_scale, accel,
            steps, log_path, progress, (max_tool_error, reference),
        )  # fmt: skip
    finally:
        rig.arm.timeout, rig.wheels.timeout = saved


def _check_tracking(
    setup: Setup,
    k: int,
    kin: Kinematics,
    tracking: tuple[float | None, np.ndarray | None],
    writer: LogWriter,
    rig: HardwareRig,
) -> None:
    """Stop every axis and raise :class:`TrackingError` if the tool is further than the
    limit [m] from where it should be at waypoint ``k``: the reference's row k, else the
    waypoint (the log's ``ee_pos`` against ``ee_pos_des``).
    """
    limit, reference = tracking
    if limit is None:
        return
    target = setup.trajectory.ee_position[k] if reference is None else reference[k]
    error = float(np.linalg.norm(kin.T_world_ee.translation - target))
    if error > limit:
        rig.stop_all("tracking lost")  # now; the session records the fault as it ends
        raise TrackingError(error, limit, k * setup.scenario.dt, why_not_met(writer.snapshot()),
                            "its waypoint" if reference is None else "its reference")  # fmt: skip


def _start(
    rig: HardwareRig,
    heartbeats: tuple[Heartbeat, Heartbeat],
    state: State,
    accel: float,
    time_scale: float,
) -> None:
    """The controllers' set-up: heartbeat programs running, then the axes jogging at 0."""
    m = rig.mapping
    began = False
    try:
        for hb in heartbeats:  # refuses (HeartbeatError) before any motion command
            hb.install()
        # the controllers start where the model starts
        rig.arm.servo_here(m.arm_axes)
        rig.wheels.servo_here(m.wheel_axes)
        rig.arm.define_position(m.arm_counts(state.arm))
        rig.wheels.define_position({a: 0 for a in m.wheel_axes})
        controllers = ((rig.arm, m.arm, heartbeats[0]), (rig.wheels, m.wheels, heartbeats[1]))
        for client, maps, hb in controllers:
            acc = {
                a.axis: max(1024, min(67_107_840, round(accel * a.counts_per_rad * time_scale**2)))
                for a in maps
            }
            client.acceleration(acc)
            client.deceleration(acc)
            _jog(client, {a.axis: 0 for a in maps}, hb)
            hb.verify()  # still running: the first motion command follows
            began = True
            client.begin("".join(a.axis for a in maps))
    except BaseException:
        if began:
            rig.stop_all("set-up failed")
        for hb in heartbeats:
            if hb.installed and hb.client.broken is None:
                try:
                    hb.halt()
                except Exception:
                    logger.exception("HX failed on %s", hb.client.address)
        raise


def _run(
    setup: Setup,
    rig: HardwareRig,
    heartbeats: tuple[Heartbeat, Heartbeat],
    supervisor: Supervisor,
    stepper: Any,
    faults: list[str],
    timeout: float,
    time_scale: float,
    accel: float,
    steps: int,
    log_path: str | Path | None,
    progress: bool,
    tracking: tuple[float | None, np.ndarray | None],
) -> HardwareResult:
    robot, m, clock = setup.robot, rig.mapping, rig.clock
    dt, period = setup.scenario.dt, setup.scenario.dt / time_scale
    state = setup.state0
    _start(rig, heartbeats, state, accel, time_scale)
    t_start = clock.now()
    meta = run_meta(setup) | {
        "hardware": True,
        "time_scale": time_scale,
        "heartbeat_timeout": heartbeats[0].timeout,
        "exchange_timeout": timeout,
    }
    writer = LogWriter(log_path, log_fields(robot, len(setup.stack.active_levels)), steps + 1, meta)
    kin = robot.forward(state)
    writer.append(log_row(setup, 0, state, kin, np.zeros(robot.nv), None))
    wheels_prev = (0.0, 0.0)
    next_tick = clock.now()
    previous = np.zeros(robot.nv)  # the last commanded velocity, for acceleration bounds
    completed = False
    overruns = 0
    try:
        with (
            supervisor.session(),
            tqdm(total=steps, desc="hardware", disable=not progress, leave=False) as bar,
        ):
            for k in range(1, steps + 1):
                setup.set_targets(k)
                # with Stack(second_order=True) the gap to the last step's prediction
                # also holds the drives' own tracking error (the CLI leaves it off)
                qdot, report, values = stepper.solve(state, kin, dt, previous,
                                                     stepper.prediction())  # fmt: skip
                previous = qdot
                arm_rates, wheel_rates = supervisor.command(qdot, state, dt)
                _jog(rig.arm, m.arm_jog(arm_rates * time_scale), heartbeats[0])
                _jog(rig.wheels, m.wheel_jog(*(wheel_rates * time_scale)), heartbeats[1])
                next_tick += period
                slack = next_tick - clock.now()
                if slack < 0.0:
                    overruns += 1
                clock.sleep(max(0.0, slack))
                arm, wheels = _read(rig, heartbeats)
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
                _check_tracking(setup, k, kin, tracking, writer, rig)
        completed = True
        loop_time = clock.now() - t_start
        for hb in heartbeats:  # a clean exit: the axes are stopped, the watchdog ends
            hb.halt()
    except BaseException as exc:
        writer.close(False, error=f"{type(exc).__name__}: {exc}", faults=faults)
        raise
    log = writer.close(completed, faults=faults, commands_sent=rig.commands_sent, overruns=overruns)
    if overruns:
        logger.warning("%d of %d periods overran %.4g s", overruns, steps, period)
    return HardwareResult(
        log, compute_metrics(log), rig.commands_sent, faults, overruns, loop_time, timeout,
        heartbeats[0].timeout,
    )  # fmt: skip
