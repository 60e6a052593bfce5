"""What one full-scale odometry square costs, in source trees side by side.

Usage: ``python -m bench.odometry_square [--tree DIR ...] [--repeat N] [--json FILE|-]``.
Each tree (default: this one) runs, in its own process and alternating with the others,
one 2 m square at 640 × 480 and 30 Hz with the offline keyframe pipeline (the data set
and one registration per frame, as ``wmra odometry square --mode offline`` runs it), and
reports the wall time, the frames, the mean registration time, and the median time of
one frame's rendering as the pipeline renders it. A tree from before issue 20 (e.g.
``git worktree add /tmp/before e9c65e2``) renders whole images through Open3D; after,
the pipeline's pixels of a box room in numpy.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from ._io import write_json

#: run in each tree's process: works with the API before and after issue 20
_PROBE = """
import json, statistics, time
import numpy as np
from wmra.odometry import SquareConfig, run_square
from wmra.odometry.sensor import DepthCamera, Intrinsics, build_room
config = SquareConfig(seed=0)
camera = DepthCamera(build_room(), Intrinsics())
T = np.eye(4)
T[2, 3] = 0.17
try:
    from wmra.odometry.streams import frame_rng
    render = lambda k: camera.render(T, frame_rng(0, k), 4)
except ImportError:
    rng = np.random.default_rng(0)
    render = lambda k: camera.render(T, rng)
render(0)
times = []
for k in range(20):
    t0 = time.perf_counter()
    render(k)
    times.append(time.perf_counter() - t0)
t0 = time.perf_counter()
run = run_square(config, modes=("offline",), registrations=("keyframe",))
import wmra
print(json.dumps({"square_s": time.perf_counter() - t0, "frames": len(run.t), "wmra": wmra.__file__,
                  "registration_ms": 1e3 * run.icp_seconds,
                  "render_ms": 1e3 * statistics.median(times)}))
"""


def _run(tree: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    # in the tree: `python -c` puts the working directory first on the path
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env, check=True,
        cwd=tree,
    )  # fmt: skip
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print one JSON line per run on stderr, optionally the JSON."""
    parser = argparse.ArgumentParser(
        prog="python -m bench.odometry_square", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--tree", action="append", metavar="DIR", help="a source tree")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", metavar="FILE|-")
    args = parser.parse_args(argv)
    trees = [Path(t).resolve() for t in (args.tree or [Path(__file__).resolve().parents[1]])]
    runs: dict[str, list[dict[str, float]]] = {str(t): [] for t in trees}
    for _ in range(max(1, args.repeat)):
        for tree in trees:
            result = _run(tree)
            sys.stderr.write(json.dumps({"tree": str(tree), **result}) + "\n")
            runs[str(tree)].append(result)
    write_json(args.json, {"python": sys.version.split()[0], "runs": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
