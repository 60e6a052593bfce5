"""placo's own virtual environment, created on first use, and the jobs run in it.

placo 0.10.2 requires ``pin==3.8.0``; wmra requires ``pin>=4.1``. The environment lives in
``$WMRA_BENCH_CACHE`` (default ``~/.cache/wmra-bench``)/``placo-venv`` and is created with
``python -m venv`` + ``pip install placo==0.10.2`` (from the package registry) the first
time it is needed.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import wmra

__all__ = ["PLACO_VERSION", "placo_python", "placo_rows"]

logger = logging.getLogger(__name__)

PLACO_VERSION = "0.10.2"
WORKER = Path(__file__).with_name("placo_worker.py")


def _cache() -> Path:
    return Path(os.environ.get("WMRA_BENCH_CACHE", Path.home() / ".cache" / "wmra-bench"))


def placo_python() -> Path:
    """The placo environment's Python, created (a few minutes, once) if missing."""
    venv = _cache() / "placo-venv"
    python = venv / "bin" / "python"
    ok = python.exists() and subprocess.run(
        [str(python), "-c", "import placo"], capture_output=True, check=False
    ).returncode == 0  # fmt: skip
    if not ok:
        sys.stderr.write(f"creating placo's environment in {venv} (placo=={PLACO_VERSION})\n")
        subprocess.run([sys.executable, "-m", "venv", "--clear", str(venv)], check=True)
        subprocess.run(
            [str(python), "-m", "pip", "install", "--quiet", f"placo=={PLACO_VERSION}"],
            check=True,
        )
    return python


def _urdf_for_placo(robot: wmra.MobileManipulator, directory: Path) -> Path:
    """The robot's URDF with package:// paths made absolute (placo takes no package dirs)."""
    xml = robot.urdf_xml or ""
    for pkg in robot.package_dirs:
        root = Path(pkg)
        for name in ("example-robot-data",):
            if (root / name).is_dir():
                xml = xml.replace(f"package://{name}/", f"{root / name}/")
    path = directory / f"{robot.name}.urdf"
    path.write_text(xml, encoding="utf-8")
    return path


def placo_rows(
    robots: list[tuple[wmra.MobileManipulator, dict[str, float]]], blocks: int, per_block: int
) -> tuple[str, list[dict]]:
    """Time placo's frame + posture step on each (robot, locked joint values).

    Returns:
        (placo's pinocchio version, result rows).
    """
    python = placo_python()
    with tempfile.TemporaryDirectory(prefix="wmra-placo-") as tmp:
        specs = []
        for robot, locked in robots:
            specs.append(
                {
                    "robot": robot.name,
                    "urdf": str(_urdf_for_placo(robot, Path(tmp))),
                    "nv": robot.nv,
                    "ee_frame": robot.ee_frame,
                    "arm": dict(zip(robot.arm_joints, robot.home.tolist(), strict=True)),
                    "locked": locked,
                }
            )
        job = {"robots": specs, "blocks": blocks, "per_block": per_block, "dt": 0.05}
        proc = subprocess.run(
            [str(python), str(WORKER)],
            input=json.dumps(job),
            capture_output=True,
            text=True,
            check=False,
        )
    if proc.returncode != 0:
        raise RuntimeError(f"placo worker failed: {proc.stderr.strip().splitlines()[-1:]}")
    doc = json.loads(proc.stdout)
    return doc["pinocchio"], doc["rows"]
