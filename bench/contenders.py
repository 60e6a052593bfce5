"""One control step of each contender, on one robot, as a zero-argument callable.

Every wmra step solves one stack at one state. Library ``wmra`` is the fast path,
:class:`wmra.solver.fast.FastSolver`: one compiled kernel, with the kinematics compiled
from the Pinocchio model (``wmra-pinocchio-kinematics``: the same kernel fed by four
Pinocchio calls).
``wmra-reference`` is the general path, ``robot.forward(state)`` (one forward-kinematics
pass, shared by all tasks) followed by ``solve(robot, kin, stack, dt)``. Both give the
same velocity. The stacks differ:

- ``ln``: the end-effector pose task (6 rows), exact pseudo-inverse (least norm).
- ``sr``: the same task with SR damping (Eq. 4.8-4.9).
- ``priority2``: level 1 as ``sr``; level 2 is the spherical D/α task toward a platform
  target (Eq. 5.10's first two terms), also SR-damped.
- ``priority2_gpm_fd`` / ``priority2_gpm_analytic``: ``priority2`` plus gradient
  projection of the arm's manipulability, the gradient by finite differences / from
  Pinocchio's kinematic Hessians.

``floor`` is Pinocchio alone: joint Jacobians (with forward kinematics), the end-effector
frame placement and its world-aligned Jacobian. pink's step is ``solve_ik`` with a
FrameTask and a PostureTask, and its default limits. It runs on the same Pinocchio model
(planar root joint), so its base also has the lateral velocity that wmra's nonholonomic
base lacks.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

import wmra
from wmra.objectives import ManipulabilityObjective
from wmra.solver import Level, SRDamping, Stack, solve
from wmra.solver.fast import FastSolver
from wmra.tasks import EndEffectorTask, SphericalTask

__all__ = [
    "BENCH_EXTRA",
    "STEPS",
    "MissingContenderError",
    "pink_step",
    "require_pink",
    "time_call",
    "wmra_steps",
]

STEPS = ("floor", "ln", "sr", "priority2", "priority2_gpm_fd", "priority2_gpm_analytic",
         "priority2_gpm_sns_noacc", "priority2_gpm_sns", "priority2_gpm_sns_saturated")  # fmt: skip
DT = 0.05  # [s]
#: How to get the contenders that install with wmra (see pyproject.toml's ``bench`` extra).
BENCH_EXTRA = "pip install 'wmra[bench]'"


class MissingContenderError(Exception):
    """A contender that cannot run here. ``str()`` is one line: the contender, what is
    missing and the fix (``"pink: not installed (no module pink) — pip install 'wmra[bench]'"``).

    ``missing`` is the short form for its rows' ``missing`` field and the table's
    ``n/a (missing: …)`` (default: the fix).
    """

    def __init__(
        self, contender: str, reason: str, fix: str = BENCH_EXTRA, missing: str | None = None
    ) -> None:
        self.contender, self.reason, self.fix = contender, " ".join(reason.split()), fix
        self.missing = fix if missing is None else missing
        super().__init__(f"{contender}: {self.reason} — {fix}")


def time_call(step: Callable[[], object], blocks: int, per_block: int) -> tuple[float, float]:
    """(min, median) over ``blocks`` blocks of the mean time per call [µs]."""
    step()  # warm-up (caches, first allocations)
    per_call = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(per_block):
            step()
        per_call.append((time.perf_counter() - t0) / per_block)
    return 1e6 * min(per_call), 1e6 * statistics.median(per_call)


def _start(robot: wmra.MobileManipulator) -> wmra.State:
    return robot.state(robot.home, [0.0, 0.0, 0.0])


def _targets(robot: wmra.MobileManipulator, state: wmra.State) -> tuple[pin.SE3, np.ndarray]:
    kin = robot.forward(state)
    T = kin.T_world_ee
    target = pin.SE3(T.rotation, T.translation + T.rotation @ np.array([0.01, 0.0, 0.0]))
    return target, kin.T_world_platform.translation


def wmra_steps(
    robot: wmra.MobileManipulator, fast: bool = True, kinematics: str = "compiled"
) -> dict[str, Callable[[], object]]:
    """The wmra contenders (and the Pinocchio floor) on ``robot``, by step name.

    ``fast``: the steps the fast path covers run through :class:`FastSolver` (the
    finite-difference gradient always runs through the general ``solve``), with its
    ``kinematics`` (``"compiled"``: inside the kernel; ``"pinocchio"``: four Pinocchio
    calls per step).
    """
    state = _start(robot)
    T_target, _ = _targets(robot, state)
    kin0 = robot.forward(state)
    # level 2: the start's D and alpha, D 5 cm shorter (the platform moving up)
    sph = SphericalTask(("D", "alpha"), gain=1.0 / DT)
    sph.set_target(sph.values(kin0) + np.array([-0.05, 0.0]))
    sr = SRDamping(k0=0.1, w0=0.001)

    def ee() -> EndEffectorTask:
        return EndEffectorTask(T_target, gain=1.0 / DT)

    stacks = {
        "ln": Stack([Level(ee())]),
        "sr": Stack([Level(ee(), sr)]),
        "priority2": Stack([Level(ee(), sr), Level(sph, SRDamping(k0=0.1, w0=0.01))]),
        "priority2_gpm_fd": Stack(
            [Level(ee(), sr), Level(sph, SRDamping(k0=0.1, w0=0.01))],
            objective=ManipulabilityObjective("arm", gain=5.0, method="fd"),
        ),
        "priority2_gpm_analytic": Stack(
            [Level(ee(), sr), Level(sph, SRDamping(k0=0.1, w0=0.01))],
            objective=ManipulabilityObjective("arm", gain=5.0, method="analytic"),
        ),
        # saturation in the null space: on the same stack and limits as the step above ...
        "priority2_gpm_sns_noacc": Stack(
            [Level(ee(), sr), Level(sph, SRDamping(k0=0.1, w0=0.01))],
            objective=ManipulabilityObjective("arm", gain=5.0, method="analytic"),
            bounds="sns",
            max_joint_acceleration=None,
            max_platform_acceleration=None,
        ),
        # ... with its acceleration bounds, the previous velocity where repeating the step
        # settles (level 2 then saturates a joint and a wheel and is scaled) ...
        "priority2_gpm_sns": Stack(
            [Level(ee(), sr), Level(sph, SRDamping(k0=0.1, w0=0.01))],
            objective=ManipulabilityObjective("arm", gain=5.0, method="analytic"),
            bounds="sns",
        ),
        # ... and from rest with caps that bind: every level saturates joints and scales
        "priority2_gpm_sns_saturated": Stack(
            [Level(ee(), sr), Level(sph, SRDamping(k0=0.1, w0=0.01))],
            objective=ManipulabilityObjective("arm", gain=5.0, method="analytic"),
            bounds="sns",
            max_joint_speed=0.2,
        ),
    }
    steps: dict[str, Callable[[], object]] = {"floor": _floor(robot, state)}
    for name, stack in stacks.items():
        previous = None
        if name == "priority2_gpm_sns":  # steady: the step's own velocity as the previous
            previous = solve(robot, kin0, stack, dt=DT, previous=np.zeros(robot.nv))[0]
            for _ in range(50):
                previous = solve(robot, kin0, stack, dt=DT, previous=previous)[0]
        if fast and name != "priority2_gpm_fd":
            solver = FastSolver(robot, stack, kinematics=kinematics)
            steps[name] = _fast_step(solver, state, previous)
        else:
            steps[name] = _solve_step(robot, state, stack, previous)
    return steps


def _fast_step(
    solver: FastSolver, state: wmra.State, previous: np.ndarray | None = None
) -> Callable[[], object]:
    def step() -> object:
        return solver.step(state, DT, previous=previous)

    return step


def _solve_step(
    robot: wmra.MobileManipulator,
    state: wmra.State,
    stack: Stack,
    previous: np.ndarray | None = None,
) -> Callable[[], object]:
    def step() -> object:
        kin = robot.forward(state)
        return solve(robot, kin, stack, dt=DT, previous=previous)

    return step


def _floor(robot: wmra.MobileManipulator, state: wmra.State) -> Callable[[], object]:
    model, data = robot.model, robot.model.createData()
    q = robot.to_configuration(state)
    fid = robot.frame_id(robot.ee_frame)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def step() -> object:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, fid)
        return pin.getFrameJacobian(model, data, fid, lwa)

    return step


def require_pink(solver: str = "quadprog") -> None:
    """Raise :class:`MissingContenderError` unless pink and its QP ``solver`` import."""
    try:
        import pink  # noqa: F401
        import qpsolvers
    except ImportError as exc:
        raise MissingContenderError("pink", f"not installed (no module {exc.name or exc})") from exc
    if solver not in qpsolvers.available_solvers:
        raise MissingContenderError("pink", f"its QP solver {solver} is not installed")


def pink_step(robot: wmra.MobileManipulator, solver: str = "quadprog") -> Callable[[], object]:
    """pink's ``solve_ik`` (FrameTask + PostureTask, default limits) on ``robot``.

    Raises:
        MissingContenderError: pink or its QP solver is not installed (extra ``bench``).
    """
    require_pink(solver)
    import pink
    from pink.tasks import FrameTask, PostureTask

    state = _start(robot)
    T_target, _ = _targets(robot, state)
    q = robot.to_configuration(state)
    configuration = pink.Configuration(robot.model, robot.model.createData(), q)
    frame = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=1.0)
    frame.set_target(T_target)
    posture = PostureTask(cost=1e-3)
    posture.set_target(q)
    tasks = [frame, posture]

    def step() -> object:
        configuration.update(q)
        return pink.solve_ik(configuration, tasks, dt=DT, solver=solver)

    return step
