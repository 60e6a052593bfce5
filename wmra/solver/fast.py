"""The fast path: one stack compiled for one robot, solved in one call per step.

:func:`wmra.solver.solve` is general: any task, any basis. It makes about 150 numpy-level
calls per step, and on this project's machines that costs 0.4–1 ms
(docs/performance.md). :class:`FastSolver` covers the common case:

- levels of :class:`EndEffectorTask` (the robot's end-effector, Luh orientation error,
  any rows), :class:`SphericalTask`, :class:`PlatformTask` and
  :class:`TrackProgressTask`, several per level, with their gains and feed-forwards;
- a track basis (:class:`TrackConstraint`) on a :class:`SineTrack` or a
  :class:`SegmentTrack`;
- SR, constant or no damping;
- weighted-least-norm joint-limit avoidance;
- gradient projection of the manipulability, analytic: of the arm, of the end-effector
  or of the stack (end-effector, platform and progress rows), with revolute and
  prismatic joints;
- the speed caps and the position-limit bound.

Per step it makes one call into a compiled kernel (:mod:`wmra.solver._kernels`), which
computes the forward kinematics and the two frame Jacobians it needs from the robot's
chain (:mod:`wmra.solver.chain`, read from the Pinocchio model and checked against it),
then solves. ``kinematics="pinocchio"`` takes them from four Pinocchio calls instead.
:meth:`FastSolver.rollout` runs a whole resolved-rate run inside the kernel. It returns
the same velocity as :func:`solve` to round-off (``tests/test_fast.py``).

Numba compiles the kernels on their first use ever and caches them on disk;
:meth:`FastSolver.warm_up` loads (or compiles) the one a loop needs before the loop starts,
and says so when it compiles (:func:`compile_notice`).

A stack it cannot compile (another track type, a finite-difference gradient, the
"stack" measure over spherical rows, ...) raises :class:`UnsupportedStackError`, which
names what is not covered; use :func:`solve` for those.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ..bases.track import TrackConstraint
from ..errors import InvalidValueError, UnsupportedStackError, choices
from ..limits.rate_bounds import BOUND_KINDS
from ..robot import MobileManipulator, State, manipulability
from . import _kernels as K  # noqa: N812 - the kernels' namespace
from .chain import compile_chain
from .compile_watch import COMPILE_SECONDS, LOADED, compile_notice
from .compiled_track import COMPILED_TRACKS, compile_track
from .fast_plan import ancestors, compile_stack, task_target
from .fast_result import FastResult
from .plan import pack
from .report import KIND_ROWS, ROW_ORDER, LevelReport, SolveReport
from .solve import joint_bound_codes, platform_bound_codes, saturated_labels
from .stack import Stack

__all__ = [
    "COMPILE_SECONDS",
    "KINEMATICS",
    "FastResult",
    "FastSolver",
    "UnsupportedStackError",
    "compile_notice",
    "task_target",
]

logger = logging.getLogger(__name__)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Values of :class:`FastSolver`'s ``kinematics``.
KINEMATICS = ("compiled", "pinocchio")


class FastSolver:
    """``solve(robot, robot.forward(state), stack, dt=dt)`` compiled for one robot and stack.

    The stack's tasks are read at every :meth:`step` (targets and gains may change between
    steps); its structure (levels, rows, damping, limits, objective) is fixed at
    construction.

    Args:
        robot: The robot.
        stack: The stack (see the module docstring for what is covered).
        kinematics: ``"compiled"`` (forward kinematics inside the kernel, one call per
            step) or ``"pinocchio"`` (four Pinocchio calls per step, then the kernel).

    Raises:
        UnsupportedStackError: Something in the stack the fast path does not cover.
        InvalidValueError: An unknown ``kinematics``.
    """

    def __init__(
        self, robot: MobileManipulator, stack: Stack, kinematics: str = "compiled"
    ) -> None:
        if kinematics not in KINEMATICS:
            raise InvalidValueError(
                f"unknown kinematics {kinematics!r}; valid choices: {choices(KINEMATICS)}"
            )
        self.robot = robot
        self.stack = stack
        self.kinematics = kinematics
        self.chain = compile_chain(robot) if kinematics == "compiled" else None
        self.track = None
        if stack.basis is not None:
            if not isinstance(stack.basis, TrackConstraint):
                raise UnsupportedStackError(
                    f"basis {stack.basis!r} is not covered; covered: TrackConstraint"
                )
            self.track = compile_track(stack.basis.track)
            if self.track is None:
                raise UnsupportedStackError(
                    f"a track basis on a {type(stack.basis.track).__name__} is not covered; "
                    f"covered tracks: {', '.join(COMPILED_TRACKS)}"
                )
        use_basis = self.track is not None
        compiled = compile_stack(robot, stack, use_basis)
        #: the stack as the kernel reads it (see wmra.solver.plan)
        self.plan = compiled.plan
        self._tasks = list(compiled.tasks)
        self._ip, self._fp = pack(self.plan)
        self._anc = ancestors(robot)
        self._data = robot.model.createData()
        self._q = pin.neutral(robot.model)
        self._ee, self._platform = robot.ee_frame_id, robot.platform_frame_id
        nv, M, K_, T = robot.nv, self.plan.rows, self.plan.levels, self.plan.tasks
        self._dim = nv - 1 if use_basis else nv
        self._no_track = (np.zeros(2, dtype=np.int64), np.zeros(1))
        self._no_prediction = np.full(3, np.nan)
        self._starts = compiled.level_rows
        self._task_rows = compiled.task_rows
        self._task_tgt = compiled.task_targets
        self._gff = np.zeros((4, M))  # gain, feed-forward, catch-up speed and accel per row
        self._gain_key = [math.nan] * T
        self._cap_key: list = [None] * T  # the catch-up arrays last copied into _gff
        self._ff_set = [False] * T
        self._tgt = np.zeros(compiled.task_targets[-1][1] if T else 0)
        self._seen: list = [None] * T  # the target arrays last copied into _tgt
        self._J = np.zeros((M, nv))
        # T_ee, T_p, J_ee, J_p at the last step's state (the compiled kernel writes them)
        self._kin = np.zeros(K.kin_size(nv))
        self._kin[[15, 31]] = 1.0
        self._out = np.zeros(K.out_size(nv, K_, M))
        #: views of ``_out`` by field name (the kernel writes into them)
        self._o = {name: self._out[s] for name, s in K.out_layout(nv, K_, M).items()}
        self._qdot = self._o["qdot"]
        self._M, self._K = M, K_
        self._warm_step = self._warm_rollout = False
        self._rest = np.zeros(nv)  # the previous velocity when none is given
        self._bounds_at = (np.zeros(robot.n), self._rest, -1.0)  # the last step's (arm, prev, dt)
        self._s = 0.0  # the last step's arc length on a track [m]

    @property
    def tasks(self) -> tuple:
        """The stack's tasks in the order their targets are packed (level by level)."""
        return tuple(self._tasks)

    def target_width(self, task: object) -> int:
        """Number of values of ``task``'s target in a packed target row."""
        i = self._tasks.index(task)
        a, b = self._task_tgt[i]
        return b - a

    def warm_up(
        self, *, rollout: bool = False, announce: Callable[[str], object] | None = None
    ) -> float:
        """Load the compiled kernel that :meth:`step` (with ``rollout``: :meth:`rollout`)
        calls, compiling it first if numba's cache does not have it, so that a loop (or a
        progress bar) started afterwards does not pause for it.

        It calls the kernel once on scratch arrays of the types :meth:`step` and
        :meth:`rollout` pass (a rollout of no steps; a step on copies of the buffers), so
        this solver's state and results are untouched. :func:`compile_notice` says so
        when numba compiles, to ``announce`` or the logger. :meth:`step` and
        :meth:`rollout` call it on their first call when it has not been called.

        Returns:
            Seconds numba spent compiling: 0.0 when the kernel came from its cache or
            was loaded already in this process (or numba is not installed).
        """
        key = "rollout" if rollout else f"step-{self.kinematics}"
        if rollout and self.chain is None:
            raise UnsupportedStackError("rollout needs kinematics='compiled'")
        seconds = 0.0
        if key not in LOADED:
            t0 = time.perf_counter()
            with compile_notice(announce) as watch:
                if rollout:
                    self._scratch_rollout()
                else:
                    self._scratch_step()
                if self.track is not None:
                    self.track.eval(0.0)
            seconds = watch.seconds
            if seconds == 0.0 and K.HAVE_NUMBA:
                logger.debug(
                    "fast path's %s kernel loaded in %.2f s", key, time.perf_counter() - t0
                )
            LOADED.add(key)
        if rollout:
            self._warm_rollout = True
        else:
            self._warm_step = True
        return seconds

    def _scratch_step(self) -> None:
        """One :meth:`step` kernel call at the robot's home on copies of the buffers."""
        robot = self.robot
        state = robot.state()
        base = np.zeros(3 if self.track is None else 6)
        base[:3] = state.base
        tk, tf = self._no_track if self.track is None else (self.track.tk, self.track.tf)
        args = (state.arm, base, self._rest, self._tgt.copy(), self._gff.copy(), 0.05, self._ip,
                self._fp, self._anc, tk, tf, self._no_prediction)  # fmt: skip
        J, out = self._J.copy(), self._out.copy()
        try:
            if self.chain is not None:
                K.fk_step_kernel(*args, self.chain.ci, self.chain.cf, J, out, self._kin.copy())
            else:
                kin = self._kin.copy()
                T_ee, T_p, J_ee, J_p = self._pinocchio(state)
                self._kin[:] = kin
                K.step_kernel(J_ee, J_p, T_ee, T_p, *args, J, out)
        except (np.linalg.LinAlgError, ZeroDivisionError):  # scratch values: only the
            pass  # compilation matters

    def _scratch_rollout(self) -> None:
        """One :meth:`rollout` kernel call of no steps (k0 = k1): nothing is written."""
        width = self.rollout_width()
        base = np.zeros(3 if self.track is None else 7)
        tk, tf = self._no_track if self.track is None else (self.track.tk, self.track.tf)
        K.run_kernel(
            1, 1, np.zeros(self.robot.n), base, np.zeros((1, self._tgt.size)), self._gff,
            np.zeros((0, self._gff.shape[1])), 0.05,
            float(self.stack.tolerance), np.zeros(1, dtype=np.int64), self._ip, self._fp,
            self._anc, self.chain.ci, self.chain.cf, self._J, self._out, self._kin,
            np.zeros((1, width)), tk, tf, np.full(3, np.nan),
        )  # fmt: skip

    def _read_tasks(self, targets: bool = True) -> None:
        """Gains and feed-forwards (and, with ``targets``, the targets) from the tasks."""
        gff, key, ff_set, seen = self._gff, self._gain_key, self._ff_set, self._seen
        for i, task in enumerate(self._tasks):
            cap = task.catch_up_terms()
            if cap is not self._cap_key[i]:  # a new catch-up (or none): copy it
                a, b = self._task_rows[i]
                gff[2, a:b], gff[3, a:b] = (0.0, 0.0) if cap is None else cap
                self._cap_key[i] = cap
            g, ff = task.rate_terms()
            if g != key[i]:  # rewrite the row gains only when one changed
                a, b = self._task_rows[i]
                gff[0, a:b] = g
                key[i] = g
            if ff is not None:
                a, b = self._task_rows[i]
                gff[1, a:b] = ff
                ff_set[i] = True
            elif ff_set[i]:
                a, b = self._task_rows[i]
                gff[1, a:b] = 0.0
                ff_set[i] = False
            if targets:
                # a task's set_target stores a new array: copy only what changed
                src = task.target_key()
                if src is None or src is not seen[i]:
                    a, b = self._task_tgt[i]
                    self._tgt[a:b] = task_target(task)
                    seen[i] = src

    def step(self, state: State, dt: float | None = None, *, targets: np.ndarray | None = None,
             previous: np.ndarray | None = None,
             predicted: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """Solve the stack at ``state``: the velocity ``solve`` would return.

        Args:
            state: Current state.
            dt: Control period [s] (needed for the position and acceleration bounds, as in
                ``solve``).
            previous: The velocity commanded in the period before (None: at rest), as in
                ``solve``.
            predicted: Where the previous step put the tool [m] (its :meth:`report`'s
                ``predicted_ee``), for ``Stack(second_order=True)``, as in ``solve``.
            targets: A packed target row (:meth:`pack_targets`) in place of the tasks' own
                targets, for a loop that has them precomputed. The tasks are left as they
                are (their gains and feed-forwards are still read).

        Returns:
            ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` [rad/s, m/s, rad/s]; :meth:`result` has the rest.

        Raises:
            InvalidValueError: A state of the wrong size, or a non-finite state or result.
        """
        if not self._warm_step:  # announce numba's first compilation, if it is one
            self.warm_up()
        arm, base = state.arm, state.base
        if arm.size != self.robot.n:
            raise InvalidValueError(f"state needs {self.robot.n} arm values: {state!r}")
        if targets is None:
            self._read_tasks()
            tgt = self._tgt
        else:
            self._read_tasks(targets=False)
            tgt = np.ascontiguousarray(targets, dtype=float)
            if tgt.shape != self._tgt.shape:  # the kernel does not check bounds
                raise InvalidValueError(
                    f"targets need shape {self._tgt.shape} (pack_targets), got {tgt.shape}"
                )
        dt_ = -1.0 if dt is None else float(dt)
        prev = self._rest
        if previous is not None:
            prev = np.ascontiguousarray(previous, dtype=float)
            if prev.shape != (self.robot.nv,):  # the kernel checks that they are finite
                raise InvalidValueError(
                    f"previous must be {self.robot.nv} finite velocities, got {previous!r}"
                )
        pred = self._no_prediction
        if predicted is not None:
            pred = np.ascontiguousarray(predicted, dtype=float)
            if pred.shape != (3,) or not np.all(np.isfinite(pred)):
                raise InvalidValueError(
                    f"predicted must be 3 finite positions [m], got {predicted!r}"
                )
        tk, tf = self._no_track
        if self.track is not None:  # s, κ and dκ/ds at the state (the kernel takes κ̄)
            s = self._s = self.stack.basis.arclength(state)
            _, _, heading, kappa, dkappa = self.track.eval(s)
            base = np.array([base[0], base[1], heading, s, kappa, dkappa])
            tk, tf = self.track.tk, self.track.tf
        self._bounds_at = (arm, prev, dt_)  # for report()'s saturated rows (no copies)
        try:
            if self.chain is not None:
                ok = K.fk_step_kernel(
                    arm, base, prev, tgt, self._gff, dt_, self._ip, self._fp, self._anc, tk,
                    tf, pred, self.chain.ci, self.chain.cf, self._J, self._out, self._kin,
                )  # fmt: skip
            else:
                T_ee, T_p, J_ee, J_p = self._pinocchio(state)
                ok = K.step_kernel(
                    J_ee, J_p, T_ee, T_p, arm, base, prev, tgt, self._gff, dt_, self._ip,
                    self._fp, self._anc, tk, tf, pred, self._J, self._out,
                )  # fmt: skip
        except (np.linalg.LinAlgError, ZeroDivisionError) as exc:  # NaN reached the SVD
            raise InvalidValueError(f"non-finite velocity: state {state!r} ({exc})") from None
        # a non-finite state propagates through the kinematics into the velocity
        if not ok:  # a numpy check here, after the kernel, would cost more than the kernel's
            if not np.all(np.isfinite(prev)):
                raise InvalidValueError(
                    f"previous must be {self.robot.nv} finite velocities, got {previous!r}"
                )
            raise InvalidValueError(f"non-finite velocity: state {state!r} or a task target")
        return self._qdot.copy()

    def pack_targets(self, values: list[np.ndarray]) -> np.ndarray:
        """Per-waypoint targets of every task as rows for :meth:`step` and :meth:`rollout`.

        Args:
            values: One (N, :meth:`target_width`) array per task of :attr:`tasks`, in
                that order, laid out as :func:`task_target` lays out one target.

        Returns:
            (N, total width), C-contiguous.
        """
        if len(values) != len(self._tasks):
            raise InvalidValueError(
                f"pack_targets needs {len(self._tasks)} arrays (one per task), got {len(values)}"
            )
        cols = []
        for task, v, (a, b) in zip(self._tasks, values, self._task_tgt, strict=True):
            v = np.asarray(v, dtype=float)
            if v.ndim != 2 or v.shape[1] != b - a:
                raise InvalidValueError(
                    f"targets of {task.name!r} need shape (N, {b - a}), got {v.shape}"
                )
            cols.append(v)
        return np.ascontiguousarray(np.concatenate(cols, axis=1))

    def pack_speeds(self, values: list[np.ndarray | None]) -> np.ndarray:
        """Per-waypoint catch-up speeds of every task as rows for :meth:`rollout`.

        Args:
            values: One (N, task.dim) array per task of :attr:`tasks`, in that order
                [row units/s], or None: that task's own (:attr:`wmra.tasks.Task.catch_up`,
                0 without one) at every waypoint.

        Returns:
            (N, total rows), C-contiguous.
        """
        if len(values) != len(self._tasks):
            raise InvalidValueError(
                f"pack_speeds needs {len(self._tasks)} entries (one per task), got {len(values)}"
            )
        given = [np.asarray(v, dtype=float) for v in values if v is not None]
        if not given:
            raise InvalidValueError("pack_speeds needs at least one array (the rest may be None)")
        N = len(given[0])
        cols = []
        for task, v, (a, b) in zip(self._tasks, values, self._task_rows, strict=True):
            if v is None:
                cap = task.catch_up_terms()
                cols.append(np.zeros((N, b - a)) if cap is None else np.tile(cap[0], (N, 1)))
                continue
            v = np.asarray(v, dtype=float)
            if v.shape != (N, b - a):
                raise InvalidValueError(
                    f"catch-up speeds of {task.name!r} need shape ({N}, {b - a}), got {v.shape}"
                )
            cols.append(v)
        return np.ascontiguousarray(np.concatenate(cols, axis=1))

    def _pinocchio(self, state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """T_ee, T_p and their Jacobians from Pinocchio (also stored in the kin buffer)."""
        robot, q = self.robot, self._q
        base = state.base
        q[0], q[1] = base[0], base[1]
        q[2], q[3] = math.cos(base[2]), math.sin(base[2])
        if robot._continuous:
            q[:] = robot.to_configuration(state)
        else:
            q[robot._arm_q_idx] = state.arm
        model, data = robot.model, self._data
        pin.computeJointJacobians(model, data, q)
        T_ee = pin.updateFramePlacement(model, data, self._ee).homogeneous
        T_p = pin.updateFramePlacement(model, data, self._platform).homogeneous
        J_ee = pin.getFrameJacobian(model, data, self._ee, _LWA)
        J_p = pin.getFrameJacobian(model, data, self._platform, _LWA)
        nv, kin, cols = robot.nv, self._kin, self.plan.v_cols
        kin[0:16], kin[16:32] = T_ee.reshape(-1), T_p.reshape(-1)
        kin[32 : 32 + 6 * nv] = J_ee[:, cols].reshape(-1)
        kin[32 + 6 * nv :] = J_p[:, cols].reshape(-1)
        return T_ee, T_p, J_ee, J_p

    @property
    def T_world_ee(self) -> np.ndarray:
        """World placement of E at the last step's state (4 × 4, a copy) [m]."""
        return self._kin[0:16].reshape(4, 4).copy()

    @property
    def T_world_platform(self) -> np.ndarray:
        """World placement of P at the last step's state (4 × 4, a copy) [m]."""
        return self._kin[16:32].reshape(4, 4).copy()

    def rollout_layout(self) -> dict[str, slice]:
        """Columns of one row of :meth:`rollout`'s ``rows``, by name (ee_rot row-major)."""
        n, nv, K_ = self.robot.n, self.robot.nv, self._K
        sizes = {"arm": n, "base": 3, "qdot": nv, "level_met": K_, "level_residual": K_,
                 "level_damping": K_, "singular": 1, "scale": 1, "ee_pos": 3, "ee_rot": 9,
                 "platform_z": 1, "manip_arm": 1, "manip_ee": 1, "manip_stack": 1,
                 "level_scale": K_, "level_manip": K_, "held": K_ * (n + 6)}  # fmt: skip
        layout, p = {}, 0
        for name, size in sizes.items():
            layout[name] = slice(p, p + size)
            p += size
        assert p == K.row_size(n, nv, K_)
        return layout

    def rollout_width(self) -> int:
        """Width of one row of :meth:`rollout`'s ``rows`` (every :meth:`rollout_layout` field)."""
        return K.row_size(self.robot.n, self.robot.nv, self._K)

    def rollout(
        self,
        k0: int,
        k1: int,
        arm: np.ndarray,
        base: np.ndarray,
        targets: np.ndarray,
        dt: float,
        log_rows: np.ndarray,
        rows: np.ndarray,
        speeds: np.ndarray | None = None,
        predicted: np.ndarray | None = None,
    ) -> int:
        """Steps k0 … k1 − 1 of a resolved-rate run, entirely in the compiled kernel.

        Step k solves at the state of row k − 1 toward waypoint k and integrates one
        period (the arm by Euler, the platform along the exact arc, as
        :meth:`MobileManipulator.integrate`). It writes row k's state, velocity and level
        values and row k − 1's kinematics (E's pose, P's height, the manipulabilities of
        the arm, of ``J_world_ee[log_rows]`` and of the stack); the step k = N (the number
        of waypoints) writes only the last row's kinematics. The tasks' gains are read
        once per call; their targets are not used.

        Args:
            k0: First step (≥ 1).
            k1: One past the last step (≤ N + 1).
            arm: Arm positions of row k0 − 1, updated in place [rad].
            base: Platform pose of row k0 − 1, updated in place [m, m, rad]. On a track
                (x, y, φ, s, κ, dκ/ds, clips) (:meth:`track_base`); clips counts the
                steps that ran past an end of the track.
            targets: (N, width) packed targets per waypoint (:meth:`pack_targets`).
            dt: Control period [s].
            log_rows: End-effector rows (indices into x, y, z, wx, wy, wz) of the logged
                manipulabilities.
            rows: (N, width) output (:meth:`rollout_layout`).
            speeds: (N, rows) catch-up speeds per waypoint (:meth:`pack_speeds`)
                [row units/s]; None: the tasks' own (:attr:`wmra.tasks.Task.catch_up`)
                throughout.
            predicted: (3,) where the step before k0 put the tool [m]
                (``Stack(second_order=True)``; NaN: none), updated in place to the last
                step's, so that chunks of one run carry it on; None: none before k0.

        Returns:
            k1, or the first step whose velocity is not finite (its row is not written;
            the row before it is complete).

        Raises:
            UnsupportedStackError: The solver was built with ``kinematics="pinocchio"``.
        """
        if self.chain is None:
            raise UnsupportedStackError("rollout needs kinematics='compiled'")
        if not self._warm_rollout:  # announce numba's first compilation, if it is one
            self.warm_up(rollout=True)
        self._read_tasks(targets=False)
        if (targets.ndim != 2 or targets.shape[1] != self._tgt.size
                or targets.dtype != np.float64 or not targets.flags.c_contiguous):  # fmt: skip
            raise InvalidValueError(
                f"rollout targets must be a C-contiguous float array of shape "
                f"(N, {self._tgt.size}) (pack_targets), got {targets.dtype} {targets.shape}"
            )
        # the kernel does not check bounds: every array's shape is checked here
        size = 3 if self.track is None else 7
        N, width = len(targets), self.rollout_width()
        M = self._gff.shape[1]
        speeds = np.zeros((0, M)) if speeds is None else speeds
        checks = (("arm", arm, (self.robot.n,)), ("base", base, (size,)),
                  ("rows", rows, (N, width)), ("speeds", speeds, (len(speeds), M)))  # fmt: skip
        for name, a, shape in checks:
            if a.shape != shape or a.dtype != np.float64 or not a.flags.c_contiguous:
                raise InvalidValueError(
                    f"rollout {name} must be a C-contiguous float array of shape {shape}, "
                    f"got {a.dtype} {a.shape}"
                )
        log_rows = np.ascontiguousarray(log_rows, dtype=np.int64)  # the type warm_up compiled
        if log_rows.ndim != 1 or np.any((log_rows < 0) | (log_rows > 5)):
            raise InvalidValueError(f"rollout log_rows are indices 0..5, got {log_rows}")
        if not 1 <= k0 <= k1 <= N + 1:
            raise InvalidValueError(f"rollout needs 1 <= k0 <= k1 <= {N + 1}, got {k0}, {k1}")
        if len(speeds) not in (0, N) or not np.all(np.isfinite(speeds) & (speeds >= 0.0)):
            raise InvalidValueError(
                f"rollout speeds need one row per waypoint ({N}) of finite speeds >= 0, got "
                f"shape {speeds.shape}"
            )
        tk, tf = self._no_track if self.track is None else (self.track.tk, self.track.tf)
        pred = np.full(3, np.nan) if predicted is None else predicted
        if pred.shape != (3,) or pred.dtype != np.float64 or not pred.flags.c_contiguous:
            raise InvalidValueError(
                f"rollout predicted must be a C-contiguous float array of shape (3,), got "
                f"{pred.dtype} {pred.shape}"
            )
        return int(
            K.run_kernel(
                int(k0),
                int(k1),
                arm,
                base,
                targets,
                self._gff,
                speeds,
                float(dt),
                float(self.stack.tolerance),
                log_rows,
                self._ip,
                self._fp,
                self._anc,
                self.chain.ci,
                self.chain.cf,
                self._J,
                self._out,
                self._kin,
                rows,
                tk,
                tf,
                pred,
            )
        )

    def prediction(self) -> np.ndarray:
        """Where the last :meth:`step` put the tool after its period, x + J_pos q̇ dt [m]
        (NaN without a period): the next step's ``predicted``.
        """
        return self._o["predicted"].copy()

    def track_base(self, state: State) -> np.ndarray:
        """The ``base`` argument of :meth:`rollout` at ``state``: (x, y, φ), or on a track
        (x, y, φ, s, κ(s), dκ/ds(s), 0).
        """
        if self.track is None:
            return state.base.copy()
        s = self.stack.basis.arclength(state)
        _, _, _, kappa, dkappa = self.track.eval(s)
        return np.array([*state.base, s, kappa, dkappa, 0.0])

    def J_world_ee(self) -> np.ndarray:
        """The end-effector Jacobian over ``[θ̇.., Ṡ, φ̇]`` at the last step's state (a copy)."""
        nv = self.robot.nv
        return self._kin[32 : 32 + 6 * nv].reshape(6, nv).copy()

    def J_stack(self) -> np.ndarray:
        """The active levels' task Jacobians stacked, at the last step's state (a copy)."""
        return self._J.copy()

    def result(self) -> FastResult:
        """Everything the last :meth:`step` computed (copies)."""
        o = self._o
        info = o["info"].reshape(self._K, 3)
        return FastResult(
            qdot=o["qdot"].copy(),
            errors=o["error"].copy(),
            desired=o["desired"].copy(),
            achieved=o["achieved"].copy(),
            damping=info[:, 0].copy(),
            manipulability=info[:, 1].copy(),
            rank=info[:, 2].astype(int),
            level_rows=self._starts.copy(),
            term_scale=o["term_scale"].copy(),
            scale=float(o["scale"][0]),
            objective=float(o["objective"][0]),
            weights=o["weights"][: self._dim].copy(),
        )

    def log_values(
        self,
    ) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, float, float, np.ndarray, np.ndarray, np.ndarray
    ]:
        """What a run log keeps of the last step, cheaply: per level met (1/0), residual
        ‖ṙ − J q̇‖ and damping, then singular (1/0), the uniform scale, per level the task
        scale, the manipulability its damping read and what held it (K × (n + 6),
        :func:`wmra.solver.report.held_codes`).
        """
        o, r, K_ = self._o, self._starts, self._K
        rdot = o["desired"]
        d = rdot - o["achieved"]
        tol = self.stack.tolerance
        residual = np.empty(K_)
        met = np.empty(K_)
        for i in range(K_):
            residual[i] = math.sqrt(float(d[r[i] : r[i + 1]] @ d[r[i] : r[i + 1]]))
            norm = math.sqrt(float(rdot[r[i] : r[i + 1]] @ rdot[r[i] : r[i + 1]]))
            met[i] = 1.0 if residual[i] <= tol * (1.0 + norm) else 0.0
        damping = o["info"][::3].copy()
        level_scale = o["term_scale"][:K_].copy()
        level_scale[0] = o["scale"][0]
        return (met, residual, damping, float(np.any(damping > 0.0)), float(o["scale"][0]),
                level_scale, o["info"][1::3].copy(), self._held())  # fmt: skip

    def _bound_codes(self) -> tuple[np.ndarray, np.ndarray]:
        """What set each arm joint's, then the platform's two rates', (lower, upper) rate
        bound in the last step (:func:`wmra.solver.solve.joint_bound_codes` and
        :func:`~wmra.solver.solve.platform_bound_codes` at its arm, previous velocity and
        period; n + 2 codes each).
        """
        arm, prev, dt_ = self._bounds_at
        dt = dt_ if dt_ > 0 else None
        below, above = joint_bound_codes(self.robot, self.stack.limits, arm, dt, prev)
        s_cap = math.inf
        if self.track is not None:  # the turns ahead, as the kernel read them
            caps, accel = self.plan.platform_caps, self.plan.platform_accel
            s_cap = K.turn_cap_on_track(self.track.tk, self.track.tf, float(self._s),
                                        float(prev[self.robot.n]), float(caps[1]),
                                        float(accel[1]), float(accel[0]),
                                        float(dt_))  # fmt: skip
        p_below, p_above = platform_bound_codes(self.stack, self.robot, dt, prev, s_cap)
        return np.concatenate([below, p_below]), np.concatenate([above, p_above])

    def _held(self, codes: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """The last step's saturated rows per level as ``held`` codes (K × (n + 6));
        ``codes``: :meth:`_bound_codes` if the caller has them.
        """
        n = self.robot.n
        held = self._o["saturated"].reshape(self._K, -1).copy()
        kinds = np.r_[0:n, n + 2 : n + 4]  # the joints', then the platform rates' slots
        coded = held[:, kinds]
        if np.any(coded):  # ±1 → ±code of the bound that set that side (as the kernel's)
            below, above = self._bound_codes() if codes is None else codes
            held[:, kinds] = coded * np.where(coded > 0, above, below)
        return held

    def _solver_rows(self, rows: slice) -> np.ndarray:
        """The last step's task rows ``rows`` of the stack in the solver's space: on a track
        the Ṡ column with the basis's φ̇ = κ̄ Ṡ folded in (κ̄ over the step's travel, as
        the kernel took it), the φ̇ column dropped.
        """
        J = self._J[rows]
        if self.track is None:
            return J.copy()
        n = self.robot.n
        kappa = self.track.mean_curvature(self._s, float(self._o["track"][0]))
        return np.column_stack([J[:, :n], J[:, n] + kappa * J[:, n + 1]])

    def report(self, dt: float | None = None) -> SolveReport:
        """The last :meth:`step` as the :class:`SolveReport` ``solve`` returns (without
        the objective's gradient, which the kernel does not keep).

        Which bound holds each saturated joint (``"elbow acceleration (upper)"``) is read
        from the step's own state and previous velocity: call it before changing those
        arrays in place.
        """
        res = self.result()
        r = res.level_rows
        tol = self.stack.tolerance
        side = self._o["saturated"].reshape(self._K, -1)
        codes = self._bound_codes()
        held = self._held(codes)
        names = (*self.robot.arm_joints, *KIND_ROWS)
        kinds = {j: (BOUND_KINDS[a], BOUND_KINDS[b])
                 for j, a, b in zip(names, *codes, strict=True)}  # fmt: skip
        labels = [(j, *kinds[j]) for j in self.robot.arm_joints]
        labels += [(name, *kinds.get(name, ("", ""))) for name in ROW_ORDER]  # fixed slots
        weighted = bool(np.any(res.weights != 1.0))
        levels = []
        for i, lv in enumerate(self.stack.active_levels):
            rows = slice(r[i], r[i + 1])
            levels.append(
                LevelReport.of(
                    lv,
                    res.errors[rows],
                    res.desired[rows],
                    res.achieved[rows],
                    dt=dt,
                    tolerance=tol,
                    damping=res.damping[i],
                    manipulability=res.manipulability[i],
                    rank=res.rank[i],
                    scale=res.scale if i == 0 else res.term_scale[i],
                    saturated=saturated_labels(self.robot, side[i], labels),
                    held=held[i],
                    unweighted_manipulability=(
                        manipulability(self._solver_rows(rows)) if i == 0 and weighted else None
                    ),
                )
            )
        uses_obj = self.stack.uses_objective
        return SolveReport(
            levels=levels,
            scale=res.scale,
            weights=res.weights,
            objective=res.objective if uses_obj else None,
            gradient=None,
            qdot_reduced=res.qdot[: self._dim].copy(),
            objective_scale=float(res.term_scale[self._K]) if uses_obj else 1.0,
            bounds=self.stack.bounds,
            relaxation=float(self._o["relaxation"][0]),
            travel=float(self._o["track"][0]),
            heading_gap=float(self._o["track"][1]),
            travel_solves=int(self._o["track"][2]),
            predicted_ee=None if dt is None else self._o["predicted"].copy(),
            second_order=self._o["second_order"].copy(),
        )

    def __repr__(self) -> str:
        return (
            f"FastSolver(robot={self.robot.name!r}, stack={self.stack!r}, "
            f"kinematics={self.kinematics!r})"
        )
