"""Trajectories in the TUM RGB-D format, for ``evo`` and the other SLAM benchmarks' tools.

One pose per line, ``timestamp tx ty tz qx qy qz qw`` (time [s], position [m], the unit
quaternion of the orientation, scalar last), space-separated, ``#`` comments. The planar
poses (x, y, φ) of the odometry experiments are the ground frame's base_footprint: tz = 0,
q = (0, 0, sin φ/2, cos φ/2). Every number is written as Python's shortest repr, so a
reader gets the same floats back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import DimensionError

__all__ = ["read_tum", "write_tum", "write_tum_set"]


def write_tum(path: str | Path, t: np.ndarray, poses: np.ndarray, comment: str = "") -> Path:
    """Write planar poses (N, 3) (x, y, φ) [m, m, rad] at times t (N,) [s]."""
    t = np.asarray(t, dtype=float).reshape(-1)
    poses = np.asarray(poses, dtype=float)
    if poses.shape != (len(t), 3):
        raise DimensionError(f"TUM poses must be ({len(t)}, 3) (x, y, phi), got {poses.shape}")
    lines = [f"# {comment}"] if comment else []
    lines.append("# timestamp tx ty tz qx qy qz qw")
    for ti, (x, y, phi) in zip(t, poses, strict=True):
        h = 0.5 * float(phi)
        vals = (float(ti), float(x), float(y), 0.0, 0.0, 0.0, math.sin(h), math.cos(h))
        lines.append(" ".join(repr(v) for v in vals))
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,) [s], poses (N, 7): tx ty tz qx qy qz qw) of a TUM file."""
    data = np.loadtxt(path, comments="#", ndmin=2)
    if data.shape[1] != 8:
        raise DimensionError(f"{path}: a TUM line has 8 numbers, not {data.shape[1]}")
    return data[:, 0], data[:, 1:]


def write_tum_set(
    directory: str | Path,
    t: np.ndarray,
    estimates: Mapping[str, np.ndarray],
    truth: np.ndarray | None,
    prefix: str = "",
) -> list[Path]:
    """``truth.tum`` and ``<prefix><method>.tum`` per estimate in ``directory`` (made)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    if truth is not None:
        out.append(write_tum(d / "truth.tum", t, truth, "ground truth"))
    for name, est in estimates.items():
        out.append(write_tum(d / f"{prefix}{name}.tum", t, est, f"estimate: {prefix}{name}"))
    return out
