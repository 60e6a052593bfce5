"""placo's own virtual environment, created on first use, and the jobs run in it.

placo 0.10.2 requires ``pin==3.8.0``; wmra requires ``pin>=4.1``. The environment lives in
``$WMRA_BENCH_CACHE`` (default ``~/.cache/wmra-bench``)/``placo-venv`` and is created with
``python -m venv`` + ``pip install placo==0.10.2`` (from the package registry) the first
time it is needed: about 50 packages, 0.6 GB, 17-19 s (16 s of CPU) on a shared
2-core Intel Xeon. It is reused while ``import placo`` works in it.
When it cannot be created, or the worker fails,
:class:`~bench.contenders.MissingContenderError` says why in one line.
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

from .contenders import MissingContenderError

__all__ = ["PLACO_VERSION", "placo_python", "placo_rows"]

logger = logging.getLogger(__name__)

PLACO_VERSION = "0.10.2"
WORKER = Path(__file__).with_name("placo_worker.py")
#: What to do when placo's environment cannot be created or its worker fails.
FIX = "see bench/placo_env.py, or run with --no-placo"


def _cache() -> Path:
    return Path(os.environ.get("WMRA_BENCH_CACHE", Path.home() / ".cache" / "wmra-bench"))


def _run(cmd: list[str], stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, input=stdin, capture_output=True, text=True, check=False)


def _last_line(proc: subprocess.CompletedProcess) -> str:
    """The line that says why: pip's last ``ERROR:`` line, else the last line of output."""
    lines = [ln.strip() for ln in f"{proc.stdout or ''}\n{proc.stderr or ''}".splitlines()]
    lines = [ln for ln in lines if ln]
    errors = [ln for ln in lines if ln.startswith(("ERROR", "Error"))]
    return (errors or lines or [f"exit status {proc.returncode}"])[-1]


def placo_python() -> Path:
    """The placo environment's Python, created (about 20 s, once) if missing.

    Raises:
        MissingContenderError: ``python -m venv`` or ``pip install placo`` failed (its one
            line says which, and pip's or venv's reason).
    """
    venv = _cache() / "placo-venv"
    python = venv / "bin" / "python"
    if python.exists() and _run([str(python), "-c", "import placo"]).returncode == 0:
        return python
    sys.stderr.write(
        f"creating placo's environment in {venv} "
        f"(placo=={PLACO_VERSION}; once: about 20 s, 0.6 GB)\n"
    )
    steps = (
        ("python -m venv", [sys.executable, "-m", "venv", "--clear", str(venv)]),
        (
            f"pip install placo=={PLACO_VERSION}",
            [str(python), "-m", "pip", "install", "--quiet", f"placo=={PLACO_VERSION}"],
        ),
    )
    for what, cmd in steps:
        try:
            proc = _run(cmd)
        except OSError as exc:
            why = f"its venv could not be created: {what}: {exc}"
            raise MissingContenderError("placo", why, FIX, "placo's venv") from exc
        if proc.returncode != 0:
            why = f"its venv could not be created: {what}: {_last_line(proc)}"
            raise MissingContenderError("placo", why, FIX, "placo's venv")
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

    Raises:
        MissingContenderError: placo's environment could not be created, or its worker failed.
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
        proc = _run([str(python), str(WORKER)], stdin=json.dumps(job))
    if proc.returncode != 0:
        why = f"its worker failed: {_last_line(proc)}"
        raise MissingContenderError("placo", why, FIX, "placo's worker failed")
    doc = json.loads(proc.stdout)
    return doc["pinocchio"], doc["rows"]
