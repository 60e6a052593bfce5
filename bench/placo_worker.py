"""placo's frame + posture step, timed inside placo's own virtual environment.

placo 0.10 pins ``pin==3.8``, which cannot share an environment with wmra (``pin>=4.1``),
so :mod:`bench.contenders` runs this file with that environment's Python. It imports
only placo, numpy and the standard library. It reads a JSON job on stdin:
``{"robots": [{"robot", "urdf", "nv", "ee_frame", "arm": {joint: rad},
"locked": {joint: value}}], "blocks", "per_block", "dt"}``. It writes one JSON row per
robot on stdout, in the format of ``python -m bench``.

The step is ``solver.solve(True)`` (the QP with joint and velocity limits, integrated into
the robot state) plus ``robot.update_kinematics()``. The tasks are a soft frame task on the
end-effector (target 1 cm ahead of its start) and a soft joints task (posture) on the arm.
placo's base is its floating base (6 DoF), so the QP has more variables than wmra's
planar, nonholonomic base. The locked joints and the wheels are masked.
"""

from __future__ import annotations

import json
import statistics
import sys
import time

import numpy as np
import pinocchio
import placo


def _time(step, blocks: int, per_block: int) -> tuple[float, float]:
    step()  # warm-up
    per_call = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(per_block):
            step()
        per_call.append((time.perf_counter() - t0) / per_block)
    return 1e6 * min(per_call), 1e6 * statistics.median(per_call)


def bench_robot(spec: dict, blocks: int, per_block: int, dt: float) -> dict:
    """Time placo's step on one robot; one result row."""
    robot = placo.RobotWrapper(spec["urdf"], placo.Flags.ignore_collisions)
    for name, value in {**spec["locked"], **spec["arm"]}.items():
        robot.set_joint(name, float(value))
    robot.update_kinematics()
    solver = placo.KinematicsSolver(robot)
    solver.dt = dt
    solver.enable_joint_limits(True)
    solver.enable_velocity_limits(True)
    for name in robot.joint_names():
        if name not in spec["arm"]:
            solver.mask_dof(name)
    start = robot.get_T_world_frame(spec["ee_frame"])
    target = start.copy()
    target[:3, 3] += start[:3, :3] @ np.array([0.01, 0.0, 0.0])
    frame = solver.add_frame_task(spec["ee_frame"], target)
    frame.configure("ee", "soft", 1.0, 1.0)
    posture = solver.add_joints_task()
    posture.set_joints({k: float(v) for k, v in spec["arm"].items()})
    posture.configure("posture", "soft", 1e-3)
    state = robot.state.q.copy()

    def step() -> None:
        solver.solve(True)
        robot.update_kinematics()

    lo, med = _time(step, blocks, per_block)
    robot.state.q = state
    return {
        "library": "placo",
        "robot": spec["robot"],
        "nv": spec["nv"],
        "step": "placo_solve",
        "min_us": lo,
        "median_us": med,
    }


def main() -> int:
    """Read the job on stdin, write the rows on stdout."""
    job = json.load(sys.stdin)
    rows = [
        bench_robot(spec, int(job["blocks"]), int(job["per_block"]), float(job["dt"]))
        for spec in job["robots"]
    ]
    json.dump({"pinocchio": pinocchio.__version__, "rows": rows}, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
