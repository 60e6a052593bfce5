"""Per-frame cost of the odometry pipeline at 640 × 480: render, prepare, register.

Usage: ``python -m bench.odometry [--repeat 5] [--json FILE|-]``. Rendering is timed for
the rooms' boxes cast in numpy, whole and at the pipelines' pixel stride 4, beside the
same room as a mesh cast by Open3D (Embree), interleaved. For each pair of pixel
strides (source / target cloud) it times the three stages over a fixed set of frame
pairs with known motion (2 cm, 1.5°), reports min and median per stage, the registration
error, and the frame rate the pipeline (prepare + register, the part a robot runs)
sustains on this machine; then the same for voxel-grid downsampling at several cell
sizes.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time

import numpy as np

from wmra.odometry import (
    BoxScene,
    DepthCamera,
    FrameRegistration,
    build_room,
    frame_rng,
    planar,
    se2,
)

from ._io import write_json

STRIDES = ((4, 2), (8, 4), (8, 8), (16, 8))
VOXELS = (0.02, 0.04, 0.08)
STARTS = ((0.3, 0.2, 0.4), (1.5, 0.5, 2.0), (1.0, 1.6, -1.0), (2.0, 2.0, -2.5), (1.0, 0.0, 0.0))


#: the ray casters timed: the rooms' boxes in numpy (what the experiments use) at every
#: pixel and at the pipelines' stride 4, and the same room as a mesh through Embree
RENDERS = (("boxes (numpy)", 1), ("boxes (numpy)", 4), ("mesh (Open3D Embree)", 1))


def _render_rows(room: BoxScene, repeat: int) -> list[dict[str, object]]:
    """Median and min time of one noisy frame per caster and stride, interleaved."""
    cameras = {"boxes (numpy)": DepthCamera(room), "mesh (Open3D Embree)": DepthCamera(room.mesh())}
    times: dict[tuple[str, int], list[float]] = {key: [] for key in RENDERS}
    for r in range(repeat):
        for i, (x, y, a) in enumerate(STARTS):
            A = se2(x, y, a)
            A[2, 3] = 0.17
            for scene, stride in RENDERS:
                t0 = time.perf_counter()
                cameras[scene].render(A, frame_rng(0, i + r * len(STARTS)), stride)
                times[(scene, stride)].append(time.perf_counter() - t0)
    return [
        {
            "stage": "render",
            "scene": scene,
            "stride": stride,
            "min_ms": 1e3 * min(ts),
            "median_ms": 1e3 * statistics.median(ts),
        }
        for (scene, stride), ts in times.items()
    ]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a table on stderr, optionally JSON."""
    parser = argparse.ArgumentParser(
        prog="python -m bench.odometry", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    room = build_room()
    camera = DepthCamera(room)
    step = se2(0.02, 0.003, math.radians(1.5))
    guess = se2(0.016, 0.0, math.radians(1.2))
    pairs = []
    for i, (x, y, a) in enumerate(STARTS):
        A = se2(x, y, a)
        A[2, 3] = 0.17
        pairs.append((camera.render(A, frame_rng(0, 2 * i)),
                      camera.render(A @ step, frame_rng(0, 2 * i + 1))))  # fmt: skip
    rows = _render_rows(room, max(1, args.repeat))
    configs = [({"stride": s, "target_stride": t}, [s, t], None) for s, t in STRIDES]
    configs += [({"voxel": v}, None, v) for v in VOXELS]
    for kwargs, strides, voxel in configs:
        reg = FrameRegistration(camera.intrinsics, camera.T_PK, **kwargs)
        prep, regt, errs = [], [], []
        for _ in range(max(1, args.repeat)):
            for d0, d1 in pairs:
                t0 = time.perf_counter()
                a = reg.prepare(d0)
                t1 = time.perf_counter()
                b = reg.prepare(d1)
                t2 = time.perf_counter()
                result = reg.register(b, a, guess)
                t3 = time.perf_counter()
                prep += [t1 - t0, t2 - t1]
                regt.append(t3 - t2)
                e = planar(result.T_P_icp) - planar(step)
                errs.append((math.hypot(*e[:2]), abs(math.degrees(e[2]))))
        e = np.array(errs)
        per_frame = statistics.median(prep) + statistics.median(regt)
        rows.append(
            {
                "stage": "prepare+register",
                "strides": strides,
                "voxel_m": voxel,
                "prepare_median_ms": 1e3 * statistics.median(prep),
                "register_median_ms": 1e3 * statistics.median(regt),
                "frame_rate_hz": 1.0 / per_frame,
                "trans_err_rms_mm": 1e3 * float(np.sqrt(np.mean(e[:, 0] ** 2))),
                "rot_err_rms_deg": float(np.sqrt(np.mean(e[:, 1] ** 2))),
            }
        )
    for r in rows:
        sys.stderr.write(json.dumps(r) + "\n")
    doc = {"machine": platform.machine(), "python": platform.python_version(), "rows": rows}
    write_json(args.json, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
