"""Per-frame cost of the odometry pipeline at 640 × 480: render, prepare, register.

Usage: ``python -m bench.odometry [--repeat 5] [--json FILE|-]``. For each pair of pixel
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

from wmra.odometry import DepthCamera, FrameRegistration, build_room, planar, se2

from ._io import write_json

STRIDES = ((4, 2), (8, 4), (8, 8), (16, 8))
VOXELS = (0.02, 0.04, 0.08)
STARTS = ((0.3, 0.2, 0.4), (1.5, 0.5, 2.0), (1.0, 1.6, -1.0), (2.0, 2.0, -2.5), (1.0, 0.0, 0.0))


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a table on stderr, optionally JSON."""
    parser = argparse.ArgumentParser(
        prog="python -m bench.odometry", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    camera = DepthCamera(build_room())
    rng = np.random.default_rng(0)
    step = se2(0.02, 0.003, math.radians(1.5))
    guess = se2(0.016, 0.0, math.radians(1.2))
    pairs, render_times = [], []
    for x, y, a in STARTS:
        A = se2(x, y, a)
        A[2, 3] = 0.17
        t0 = time.perf_counter()
        d0 = camera.render(A, rng)
        render_times.append(time.perf_counter() - t0)
        pairs.append((d0, camera.render(A @ step, rng)))
    rows = [
        {
            "stage": "render",
            "strides": None,
            "min_ms": 1e3 * min(render_times),
            "median_ms": 1e3 * statistics.median(render_times),
        }
    ]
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
