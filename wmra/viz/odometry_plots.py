"""Figures of the square-path odometry experiment (like the dissertation's Fig. 7.8-7.19)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .plots import _pyplot

__all__ = ["plot_square"]

logger = logging.getLogger(__name__)

_STYLE = {
    "truth": ("k", "-", "ground truth"),
    "encoder": ("tab:red", "--", "encoder"),
    "icp": ("tab:green", "-", "ICP"),
    "icp_optimised": ("tab:blue", "-", "ICP-optimised (EKF)"),
    "icp_updated": ("tab:purple", ":", "ICP-updated"),
}


def plot_square(
    truth: np.ndarray,
    t: np.ndarray,
    estimates: dict[str, np.ndarray],
    path: str | Path,
    title: str = "",
) -> Path:
    """Top view of the estimated paths, and position and heading errors over time.

    Args:
        truth: (N, 3) true poses (x, y, φ) [m, m, rad].
        t: (N,) times [s].
        estimates: Method → (N, 3) estimated poses.
        path: PNG file.
        title: Figure title.
    """
    plt = _pyplot()
    path = Path(path)
    fig, axes = plt.subplots(1, 3, figsize=(18, 5.5))
    c, ls, label = _STYLE["truth"]
    axes[0].plot(truth[:, 0], truth[:, 1], color=c, ls=ls, label=label)
    for name, est in estimates.items():
        c, ls, label = _STYLE.get(name, ("gray", "-", name))
        axes[0].plot(est[:, 0], est[:, 1], color=c, ls=ls, label=label)
        err = np.linalg.norm(est[:, :2] - truth[:, :2], axis=1)
        head = np.degrees(np.abs(np.remainder(est[:, 2] - truth[:, 2] + np.pi, 2 * np.pi) - np.pi))
        axes[1].plot(t, 1e3 * err, color=c, ls=ls, label=label)
        axes[2].plot(t, head, color=c, ls=ls, label=label)
    axes[0].set(xlabel="x [m]", ylabel="y [m]", title="paths (top view)")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[1].set(xlabel="t [s]", ylabel="position error [mm]", title="position error")
    axes[2].set(xlabel="t [s]", ylabel="heading error [deg]", title="heading error")
    for ax in axes:
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    logger.info("plot written to %s", path)
    return path
