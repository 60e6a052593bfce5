"""The fast path: one stack compiled for one robot, solved in a handful of calls.

:func:`wmra.solver.solve` is general: any task, any basis. It makes about 150 numpy-level
calls per step, and on this project's machines that costs 0.4–1 ms
(docs/performance.md). :class:`FastSolver` covers the common case:

- levels of one :class:`EndEffectorTask` (the robot's end-effector, Luh orientation error)
  or one :class:`SphericalTask` each;
- SR, constant or no damping;
- weighted-least-norm joint-limit avoidance;
- gradient projection of the arm's manipulability (analytic, revolute arm joints);
- the speed caps and the position-limit bound.

Per step it makes four Pinocchio calls (joint Jacobians with forward kinematics, two frame
placements, two frame Jacobians) and one compiled kernel (:mod:`wmra.solver._kernels`). It
returns the same velocity as :func:`solve` to round-off (``tests/test_fast.py``).

A stack it cannot compile raises :class:`UnsupportedStackError`, which names what is not
covered; use :func:`solve` for those.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InvalidValueError, WmraError
from ..robot import MobileManipulator, State
from ..tasks.end_effector import ROWS, EndEffectorTask
from ..tasks.spherical import SphericalTask
from . import _kernels as K  # noqa: N812 - the kernels' namespace
from .report import LevelReport, SolveReport
from .stack import SRDamping, Stack

__all__ = ["FastResult", "FastSolver", "UnsupportedStackError"]

logger = logging.getLogger(__name__)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_COMPONENTS = ("D", "alpha", "beta")


class UnsupportedStackError(WmraError):
    """A stack the fast path does not cover (the message says what); use ``solve``."""


@dataclass
class FastResult:
    """What one :meth:`FastSolver.step` computed besides the velocity.

    Attributes:
        qdot: ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` [rad/s, m/s, rad/s].
        errors: Task errors, all levels' rows in order [row units].
        desired: Desired task velocities ṙ [row units / s].
        achieved: J q̇ of the returned velocity [row units / s].
        damping: SR factor per level.
        manipulability: Manipulability of each level's projected Jacobian.
        rank: Rank of each level's projected Jacobian.
        level_rows: Row slice bounds per level (K + 1 values).
        term_scale: Fraction kept per term under the caps (level 1 entry unused).
        scale: Uniform factor of the whole solution (level 1 alone over a cap).
        objective: Arm manipulability (nan without the objective).
        weights: Joint weights W_q.
    """

    qdot: np.ndarray
    errors: np.ndarray
    desired: np.ndarray
    achieved: np.ndarray
    damping: np.ndarray
    manipulability: np.ndarray
    rank: np.ndarray
    level_rows: np.ndarray
    term_scale: np.ndarray
    scale: float
    objective: float
    weights: np.ndarray

    def residuals(self) -> np.ndarray:
        """‖ṙ − J q̇‖ per level."""
        r = self.level_rows
        d = self.desired - self.achieved
        return np.array([float(np.linalg.norm(d[r[i] : r[i + 1]])) for i in range(r.size - 1)])


class FastSolver:
    """``solve(robot, robot.forward(state), stack, dt=dt)`` compiled for one robot and stack.

    The stack's tasks are read at every :meth:`step` (targets and gains may change between
    steps); its structure (levels, rows, damping, limits, objective) is fixed at
    construction.

    Args:
        robot: The robot.
        stack: The stack (see the module docstring for what is covered).

    Raises:
        UnsupportedStackError: Something in the stack the fast path does not cover.
    """

    def __init__(self, robot: MobileManipulator, stack: Stack) -> None:
        self.robot = robot
        self.stack = stack
        levels = stack.active_levels
        if stack.basis is not None:
            raise UnsupportedStackError("a track basis (TrackConstraint) is not covered")
        kinds, rows, starts, comps = [], [], [0], []
        self._tasks = []
        planar, eps = False, 1e-9
        n_sph = 0
        for lv in levels:
            if len(lv.tasks) != 1:
                raise UnsupportedStackError(f"level {lv.name!r} has several tasks")
            task = lv.tasks[0]
            if isinstance(task, EndEffectorTask):
                if task.frame not in (None, robot.ee_frame) or task.orientation != "luh":
                    raise UnsupportedStackError(
                        f"{task.name!r}: only the robot's end-effector with the 'luh' "
                        "orientation error is covered"
                    )
                kinds.append(K.EE)
                rows += [ROWS.index(r) for r in task.rows]
            elif isinstance(task, SphericalTask):
                n_sph += 1
                kinds.append(K.SPHERICAL)
                rows += [0] * task.dim
                comps += [_COMPONENTS.index(c) for c in task.components]
                planar, eps = task.planar, task.eps
            else:
                raise UnsupportedStackError(
                    f"task {task.name!r} ({type(task).__name__}) is not covered; covered: "
                    "EndEffectorTask, SphericalTask"
                )
            self._tasks.append(task)
            starts.append(len(rows))
        if n_sph > 1:
            raise UnsupportedStackError("at most one SphericalTask is covered")
        dkind, da, db = [], [], []
        for lv in levels:
            if lv.damping is None:
                dkind.append(K.NONE), da.append(0.0), db.append(0.0)
            elif isinstance(lv.damping, SRDamping):
                dkind.append(K.SR), da.append(lv.damping.k0), db.append(lv.damping.w0)
            else:
                dkind.append(K.CONST), da.append(float(lv.damping)), db.append(0.0)
        obj = stack.objective if stack.uses_objective else None
        if obj is not None and (obj.measure != "arm" or obj.method != "analytic"):
            raise UnsupportedStackError(
                f"objective {obj!r}: only the analytic 'arm' manipulability is covered"
            )
        if obj is not None and any(k == "prismatic" for k in robot._kinds):
            raise UnsupportedStackError("the analytic arm gradient needs revolute arm joints")
        model = robot.model
        self._data = model.createData()
        self._q = pin.neutral(model)
        self._ee, self._platform = robot._ee_id, robot._platform_id
        n, nv, M, K_ = robot.n, robot.nv, len(rows), len(levels)
        jla = stack.joint_limits
        lo, hi = jla._limits(robot) if jla is not None else (robot.lower, robot.upper)
        obj_rows = list(obj.row_index) if obj is not None else []
        d = robot.drive
        W = np.array([d.wheel_rates(1.0, 0.0), d.wheel_rates(0.0, 1.0)]).T
        header = [nv, n, K_, M, int(planar), int(jla is not None), int(obj is not None),
                  int(stack.position_limits), len(obj_rows), 0]  # fmt: skip
        comps_rows = []
        ci = 0
        for kind, a, b in zip(kinds, starts[:-1], starts[1:], strict=True):
            if kind == K.SPHERICAL:
                comps_rows += comps[ci : ci + (b - a)]
                ci += b - a
            else:
                comps_rows += [0] * (b - a)
        self._ip = np.array(
            header + kinds + starts + rows + comps_rows + dkind + obj_rows
            + list(robot._v_cols), dtype=np.int64,
        )  # fmt: skip
        self._fp = np.concatenate(
            [
                [eps, float(jla.max_weight) if jla is not None else 1e8,
                 float(obj.gain) if obj is not None else 0.0, float(stack.wheel_cap(robot))],
                W.reshape(-1), da, db, np.asarray(stack.joint_caps(robot), dtype=float),
                robot.lower, robot.upper, np.asarray(lo, float), np.asarray(hi, float),
            ]
        ).astype(float)  # fmt: skip
        assert self._ip.size == K.IP_HEADER + 3 * K_ + 1 + 2 * M + len(obj_rows) + nv
        assert self._fp.size == K.FP_HEADER + 2 * K_ + 5 * n
        # anc[k, i]: arm joint k is arm joint i or one of its ancestors
        ids = robot._joint_ids
        anc = np.zeros((n, n), dtype=np.bool_)
        for i, ji in enumerate(ids):
            support = set(model.supports[ji])
            for k, jk in enumerate(ids):
                anc[k, i] = jk in support
        self._anc = anc
        self._starts = np.array(starts)
        self._sph_level = next((i for i, k in enumerate(kinds) if k == K.SPHERICAL), None)
        self._ee_level = next((i for i, k in enumerate(kinds) if k == K.EE), None)
        self._gains = np.zeros(M)
        self._gain_key: tuple[float, ...] = ()
        self._sph_target = np.zeros(3)
        self._ee_T = np.eye(4)
        self._J = np.zeros((M, nv))
        #: World placements of E and P at the last step's state (4 × 4) [m].
        self.T_world_ee = np.eye(4)
        self.T_world_platform = np.eye(4)
        self._J_ee_pin = np.zeros((6, model.nv))
        self._out = np.zeros(K.out_size(nv, K_, M))
        self._M, self._K = M, K_

    def _read_tasks(self, targets: bool = True) -> None:
        tasks = self._tasks
        gains = tuple(t.gain for t in tasks)
        if gains != self._gain_key:  # rebuild the per-row gains only when one changed
            for i, g in enumerate(gains):
                self._gains[self._starts[i] : self._starts[i + 1]] = g
            self._gain_key = gains
        for task in tasks:
            if task._feedforward is not None:
                raise UnsupportedStackError(f"task {task.name!r} has a feed-forward velocity")
        if not targets:
            return
        if self._ee_level is not None:
            self._ee_T = tasks[self._ee_level]._target.homogeneous
        if self._sph_level is not None:
            self._sph_target = tasks[self._sph_level]._target

    def step(
        self,
        state: State,
        dt: float | None = None,
        *,
        ee_target: np.ndarray | None = None,
        spherical_target: np.ndarray | None = None,
    ) -> np.ndarray:
        """Solve the stack at ``state``: the velocity ``solve`` would return.

        Args:
            state: Current state.
            dt: Control period [s] (needed for the position-limit bound, as in ``solve``).
            ee_target: With ``spherical_target``: targets for this step in place of the
                tasks' own (4 × 4 [m]; the spherical rows [m, rad], already capped), for
                a loop that has them precomputed. The tasks are left as they are.
            spherical_target: See ``ee_target``.

        Returns:
            ``[θ̇_1..θ̇_n, Ṡ, φ̇]`` [rad/s, m/s, rad/s]; :meth:`result` has the rest.

        Raises:
            InvalidValueError: A state of the wrong size, or a non-finite state or result.
        """
        robot = self.robot
        arm, base = state.arm, state.base
        if arm.size != robot.n:
            raise InvalidValueError(f"state needs {robot.n} arm values: {state!r}")
        q = self._q
        q[0], q[1] = base[0], base[1]
        q[2], q[3] = math.cos(base[2]), math.sin(base[2])
        if robot._continuous:
            q[:] = robot.to_configuration(state)
        else:
            q[robot._arm_q_idx] = arm
        model, data = robot.model, self._data
        pin.computeJointJacobians(model, data, q)
        T_ee = pin.updateFramePlacement(model, data, self._ee).homogeneous
        T_p = pin.updateFramePlacement(model, data, self._platform).homogeneous
        J_ee = pin.getFrameJacobian(model, data, self._ee, _LWA)
        J_p = pin.getFrameJacobian(model, data, self._platform, _LWA)
        if ee_target is None and spherical_target is None:
            self._read_tasks()
        else:
            self._read_tasks(targets=False)
            if ee_target is not None:
                self._ee_T = ee_target
            if spherical_target is not None:
                self._sph_target = spherical_target
        self.T_world_ee, self.T_world_platform, self._J_ee_pin = T_ee, T_p, J_ee
        out = self._out
        try:
            K.step_kernel(
                J_ee, J_p, T_ee, T_p, arm, float(base[2]), self._ee_T, self._sph_target,
                self._gains, -1.0 if dt is None else float(dt), self._ip, self._fp, self._anc,
                self._J, out,
            )  # fmt: skip
        except (np.linalg.LinAlgError, ZeroDivisionError) as exc:  # NaN reached the SVD
            raise InvalidValueError(f"non-finite velocity: state {state!r} ({exc})") from None
        qdot = out[: robot.nv].copy()
        # a non-finite state propagates through the kinematics into the velocity
        if not math.isfinite(qdot.sum()):
            raise InvalidValueError(f"non-finite velocity: state {state!r} or a task target")
        return qdot

    def J_world_ee(self) -> np.ndarray:
        """The end-effector Jacobian over ``[θ̇.., Ṡ, φ̇]`` at the last step's state."""
        return self._J_ee_pin[:, self.robot._v_cols]

    def J_stack(self) -> np.ndarray:
        """The active levels' task Jacobians stacked, at the last step's state (a copy)."""
        return self._J.copy()

    def result(self) -> FastResult:
        """Everything the last :meth:`step` computed (copies)."""
        nv, M, K_ = self.robot.nv, self._M, self._K
        out = self._out
        p = nv
        e, rdot, achieved = out[p : p + M], out[p + M : p + 2 * M], out[p + 2 * M : p + 3 * M]
        p += 3 * M
        info = out[p : p + 3 * K_].reshape(K_, 3)
        p += 3 * K_
        term_scale = out[p : p + K_ + 1]
        p += K_ + 1
        return FastResult(
            qdot=out[:nv].copy(),
            errors=e.copy(),
            desired=rdot.copy(),
            achieved=achieved.copy(),
            damping=info[:, 0].copy(),
            manipulability=info[:, 1].copy(),
            rank=info[:, 2].astype(int),
            level_rows=self._starts.copy(),
            term_scale=term_scale.copy(),
            scale=float(out[p]),
            objective=float(out[p + 1]),
            weights=out[p + 2 : p + 2 + nv].copy(),
        )

    def log_values(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """What a run log keeps of the last step, cheaply: per level met (1/0), residual
        ‖ṙ − J q̇‖ and damping, then singular (1/0) and the uniform scale.
        """
        nv, M, K_ = self.robot.nv, self._M, self._K
        out, r = self._out, self._starts
        d = out[nv + M : nv + 2 * M] - out[nv + 2 * M : nv + 3 * M]
        rdot = out[nv + M : nv + 2 * M]
        tol = self.stack.tolerance
        residual = np.empty(K_)
        met = np.empty(K_)
        for i in range(K_):
            residual[i] = math.sqrt(float(d[r[i] : r[i + 1]] @ d[r[i] : r[i + 1]]))
            norm = math.sqrt(float(rdot[r[i] : r[i + 1]] @ rdot[r[i] : r[i + 1]]))
            met[i] = 1.0 if residual[i] <= tol * (1.0 + norm) else 0.0
        p = nv + 3 * M
        damping = out[p : p + 3 * K_ : 3].copy()
        scale = float(out[p + 3 * K_ + K_ + 1])
        return met, residual, damping, float(np.any(damping > 0.0)), scale

    def report(self, dt: float | None = None) -> SolveReport:
        """The last :meth:`step` as the :class:`SolveReport` ``solve`` returns (without
        the objective's gradient, which the kernel does not keep).
        """
        res = self.result()
        r = res.level_rows
        tol = self.stack.tolerance
        levels = []
        for i, (lv, task) in enumerate(zip(self.stack.active_levels, self._tasks, strict=True)):
            e = res.errors[r[i] : r[i + 1]]
            rdot, achieved = res.desired[r[i] : r[i + 1]], res.achieved[r[i] : r[i + 1]]
            residual = float(np.linalg.norm(rdot - achieved))
            levels.append(
                LevelReport(
                    name=lv.name,
                    units=tuple(task.units),
                    error=e,
                    desired=rdot,
                    achieved=achieved,
                    error_after=None if dt is None else e - achieved * dt,
                    damping=float(res.damping[i]),
                    manipulability=float(res.manipulability[i]),
                    rank=int(res.rank[i]),
                    met=residual <= tol * (1.0 + float(np.linalg.norm(rdot))),
                    scale=res.scale if i == 0 else float(res.term_scale[i]),
                )
            )
        uses_obj = self.stack.uses_objective
        return SolveReport(
            levels=levels,
            scale=res.scale,
            weights=res.weights,
            objective=res.objective if uses_obj else None,
            gradient=None,
            qdot_reduced=res.qdot,
            objective_scale=float(res.term_scale[self._K]) if uses_obj else 1.0,
        )

    def __repr__(self) -> str:
        return f"FastSolver(robot={self.robot.name!r}, stack={self.stack!r})"
