"""Figures of the square-path odometry experiment (like the dissertation's Fig. 7.8-7.19)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .plots import _pyplot, _save

__all__ = ["plot_obstacle", "plot_square"]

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
    return _save(fig, path)


def plot_obstacle(
    runs: list[dict],
    obstacle: tuple[float, float],
    size: tuple[float, float],
    goal: tuple[float, float],
    path: str | Path,
) -> Path:
    """Map, plan and paths of the obstacle runs, one panel per control mode."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(runs), figsize=(7 * len(runs), 6.5), squeeze=False)
    for ax, run in zip(axes[0], runs, strict=True):
        grid = run["grid"]
        extent = [
            grid.origin[0],
            grid.origin[0] + grid.shape[1] * grid.resolution,
            grid.origin[1],
            grid.origin[1] + grid.shape[0] * grid.resolution,
        ]
        ax.imshow(grid.occupied, origin="lower", extent=extent, cmap="Greys", alpha=0.6)
        x0, y0 = obstacle[0] - size[0] / 2, obstacle[1] - size[1] / 2
        ax.add_patch(
            plt.Rectangle(
                (x0, y0), size[0], size[1], fill=False, ec="tab:red", lw=2, label="true obstacle"
            )
        )
        wp = np.array(run["waypoints"])
        ax.plot(wp[:, 0], wp[:, 1], "o--", color="tab:orange", label="planned waypoints")
        ax.plot(run["truth"][:, 0], run["truth"][:, 1], "k-", label="true path")
        ax.plot(
            run["estimate"][:, 0], run["estimate"][:, 1], "tab:blue", ls=":", label="estimated path"
        )
        ax.plot(*goal, "g*", ms=15, label="goal")
        ax.set(
            xlabel="x [m]",
            ylabel="y [m]",
            title=f"{run['control']}: final error {run['final_pos_err_m']:.3f} m",
        )
        ax.set_aspect("equal")
        ax.legend(fontsize=8, loc="lower left")
    return _save(fig, path)
