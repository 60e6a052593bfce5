"""Figures like the dissertation's, drawn from run logs (PNG, headless).

Positions are plotted in metres and joint angles in degrees (the edge where degrees are
allowed); every figure is built from a :class:`wmra.scenarios.RunLog` alone.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidValueError, choices
from ..limits.joint_acceleration import DEFAULT_RAMP
from ..robot.description import edge_factors
from ..scenarios.log import RunLog

__all__ = ["MEASURES", "plot_hardware", "plot_policies", "plot_run", "plot_variants"]

logger = logging.getLogger(__name__)

MEASURES = {"arm": "manip_arm", "ee": "manip_ee", "stack": "manip_stack"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | Path) -> Path:
    """Lay out, write as PNG and close a figure."""
    path = Path(path)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    _pyplot().close(fig)
    logger.info("plot written to %s", path)
    return path


def _frames(
    ax: Any, pos: np.ndarray, rot: np.ndarray, idx: np.ndarray, plane: tuple[int, int], size: float
) -> None:
    """Draw the x (red) and y (green) axes of frames, projected on ``plane``."""
    i, j = plane
    for axis, colour in ((0, "tab:red"), (1, "tab:green")):
        d = rot[idx][:, :, axis] * size
        ax.quiver(
            pos[idx, i],
            pos[idx, j],
            d[:, i],
            d[:, j],
            color=colour,
            angles="xy",
            scale_units="xy",
            scale=1,
            width=0.003,
        )


def _platform_frames(ax: Any, pose: np.ndarray, idx: np.ndarray, size: float) -> None:
    c, s = np.cos(pose[idx, 2]), np.sin(pose[idx, 2])
    for dx, dy, colour in ((c, s, "tab:red"), (-s, c, "tab:green")):
        ax.quiver(
            pose[idx, 0],
            pose[idx, 1],
            dx * size,
            dy * size,
            color=colour,
            angles="xy",
            scale_units="xy",
            scale=1,
            width=0.003,
        )


def _title(log: RunLog) -> str:
    m = log.meta
    name = m.get("scenario", "run")
    if m.get("variant"):
        name += f" / {m['variant']}"
    if not log.complete:
        name += " (incomplete)"
    return name


def plot_run(log: RunLog, path: str | Path, frames: int = 12) -> Path:
    """One run: top view (and side view), errors, manipulability, platform speed, joints.

    Args:
        log: The run log.
        path: PNG file to write.
        frames: Number of frames drawn along the paths.
    """
    plt = _pyplot()
    n = int(log.meta["n"])
    x = log["progress"]
    idx = np.unique(np.linspace(0, log.rows - 1, max(2, frames)).astype(int))
    ee_des, ee = log["ee_pos_des"], log["ee_pos"]
    pl_des, pl = log["platform_des"], log["platform"]
    spatial = np.ptp(ee[:, 2]) > 1e-6 or np.ptp(ee_des[:, 2]) > 1e-6
    fig, axes = plt.subplots(3, 2, figsize=(13, 13))
    ax = axes[0, 0]
    ax.plot(ee_des[:, 0], ee_des[:, 1], "k--", lw=1, label="end-effector desired")
    ax.plot(ee[:, 0], ee[:, 1], "tab:blue", lw=1.5, label="end-effector actual")
    ax.plot(pl_des[:, 0], pl_des[:, 1], "k:", lw=1, label="platform desired")
    ax.plot(pl[:, 0], pl[:, 1], "tab:orange", lw=1.5, label="platform actual")
    size = 0.04 * max(np.ptp(np.concatenate([ee[:, 0], pl[:, 0]])), 1.0)
    _frames(ax, ee, log["ee_rot"], idx, (0, 1), size)
    _platform_frames(ax, pl, idx, size)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="top view")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    if spatial:
        ax.plot(ee_des[:, 0], ee_des[:, 2], "k--", lw=1, label="end-effector desired")
        ax.plot(ee[:, 0], ee[:, 2], "tab:blue", lw=1.5, label="end-effector actual")
        _frames(ax, ee, log["ee_rot"], idx, (0, 2), size)
        ax.set(xlabel="x [m]", ylabel="z [m]", title="side view")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=8)
    else:
        D, D_des = log["spherical"][:, 0], log["spherical_des"][:, 0]
        ax.plot(x, D_des, "k--", lw=1, label="D desired (capped)")
        ax.plot(x, D, "tab:blue", lw=1.5, label="D actual")
        ax.set(xlabel="end-effector path parameter [m]", ylabel="D [m]", title="D")
        ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.plot(x, 1e3 * np.linalg.norm(ee - ee_des, axis=1), label="end-effector")
    ax.plot(x, 1e3 * np.linalg.norm(pl[:, :2] - pl_des[:, :2], axis=1), label="platform")
    ax.set(xlabel="end-effector path parameter [m]", ylabel="position error [mm]", title="errors")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    for key, label in (
        ("manip_arm", "arm"),
        ("manip_ee", "end-effector, all DoFs"),
        ("manip_stack", "stacked tasks"),
    ):
        ax.plot(x, log[key], label=label)
    ax.set(
        xlabel="end-effector path parameter [m]",
        ylabel="w = sqrt(det(J J^T))",
        title="manipulability",
    )
    ax.legend(fontsize=8)
    ax = axes[2, 0]
    ax.plot(x[1:], log["qdot"][1:, n], "tab:orange")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set(
        xlabel="end-effector path parameter [m]",
        ylabel="platform speed S_dot [m/s]",
        title="platform speed",
    )
    ax = axes[2, 1]
    # [deg], [mm] for a prismatic joint (a log from before joint_kinds: all revolute)
    kinds = log.meta.get("joint_kinds", ["revolute"] * n)
    to_edge = edge_factors(kinds, to_si=False)
    lower = np.asarray(log.meta["lower"], dtype=float) * to_edge
    upper = np.asarray(log.meta["upper"], dtype=float) * to_edge
    arm = log["arm"] * to_edge
    for i in range(n):
        (line,) = ax.plot(x, arm[:, i], lw=1.2, label=f"joint {i + 1}")
        for lim in (lower[i], upper[i]):
            if np.isfinite(lim):  # a continuous joint's are infinite
                ax.axhline(lim, color=line.get_color(), ls="--", lw=0.6)
    ax.set(
        xlabel="end-effector path parameter [m]",
        ylabel="joint angle [deg]" if "prismatic" not in kinds else "joint position [deg, mm]",
        title="joints (dashed: limits)",
    )
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle(_title(log))
    return _save(fig, path)


def plot_variants(logs: Sequence[RunLog], path: str | Path, measure: str = "arm") -> Path:
    """The variants of one scenario: manipulability and platform speed vs x, one axes each.

    Args:
        logs: One log per variant.
        path: PNG file to write.
        measure: Manipulability plotted: "arm", "ee" or "stack".
    """
    if measure not in MEASURES:
        raise InvalidValueError(f"unknown measure {measure!r}; valid choices: {choices(MEASURES)}")
    if not logs:
        raise InvalidValueError("plot_variants needs at least one log")
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(18, 5))
    for log in logs:
        label = log.meta.get("variant") or "run"
        n = int(log.meta["n"])
        x = log["progress"]
        axes[0].plot(x, log[MEASURES[measure]], label=label)
        axes[1].plot(x[1:], log["qdot"][1:, n], label=label)
        err = 1e3 * np.linalg.norm(log["ee_pos"] - log["ee_pos_des"], axis=1)
        axes[2].plot(x, err, label=label)
    axes[0].set(xlabel="end-effector path parameter [m]", ylabel=f"manipulability ({measure})")
    axes[1].set(xlabel="end-effector path parameter [m]", ylabel="platform speed [m/s]")
    axes[2].set(xlabel="end-effector path parameter [m]", ylabel="end-effector error [mm]")
    axes[2].set_yscale("symlog", linthresh=1.0)
    for ax in axes:
        ax.legend(fontsize=8)
    fig.suptitle(str(logs[0].meta.get("scenario", "")))
    return _save(fig, path)


def plot_policies(logs: Sequence[RunLog], path: str | Path) -> Path:
    """One scenario variant under several bounds policies (issue 16), against time: the
    platform's speed and acceleration, the joints' accelerations as a share of their
    bound, the arm's manipulability, the joints against their limits and the tool error.

    Args:
        logs: One log per policy (their ``meta["bounds"]`` label the curves).
        path: PNG file to write.
    """
    if not logs:
        raise InvalidValueError("plot_policies needs at least one log")
    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(18, 9))
    ax = axes.ravel()
    for log in logs:
        label = str(log.meta.get("bounds", "run"))
        n, dt = int(log.meta["n"]), float(log.meta["dt"])
        t, qdot = log["t"], log["qdot"]
        acc = np.diff(qdot, axis=0) / dt
        vmax = np.asarray(log.meta.get("velocity_limit", np.full(n, np.nan)), dtype=float)
        lower = np.asarray(log.meta["lower"], dtype=float)
        upper = np.asarray(log.meta["upper"], dtype=float)
        ax[0].plot(t[1:], qdot[1:, n], label=label)
        ax[1].plot(t[1:-1], acc[1:, n], label=label)
        # the share of each joint's default acceleration bound (v_max / DEFAULT_RAMP)
        share = np.abs(acc[1:, :n]) / (vmax / DEFAULT_RAMP)
        ax[2].plot(t[1:-1], share.max(axis=1), label=label)
        ax[3].plot(t, log["manip_arm"], label=label)
        # each joint's position as a share of its range (−1, 1: at a limit)
        mid, half = 0.5 * (upper + lower), 0.5 * (upper - lower)
        ax[4].plot(t, np.abs((log["arm"] - mid) / half).max(axis=1), label=label)
        ax[5].plot(t, 1e3 * np.linalg.norm(log["ee_pos"] - log["ee_pos_des"], axis=1), label=label)
    ax[0].set(ylabel="platform speed [m/s]")
    ax[1].set(ylabel="platform acceleration [m/s²]")
    ax[2].set(ylabel="joint acceleration / (v_max / 0.5 s), largest joint")
    ax[3].set(ylabel="arm manipulability", yscale="log")
    ax[4].set(ylabel="nearest joint limit (1: at the limit)", ylim=(0.0, 1.05))
    ax[5].set(ylabel="end-effector error [mm]", yscale="symlog")
    for a in ax:
        a.set_xlabel("time [s]")
        a.legend(fontsize=8)
    meta = logs[0].meta
    variant = meta.get("variant") or "default"
    fig.suptitle(f"{meta.get('scenario', '')} / {variant}: bounds policies")
    return _save(fig, path)


def plot_hardware(hw: RunLog, sim: RunLog, path: str | Path) -> Path:
    """Hardware run beside the pure simulation: paths, errors, manipulability."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(18, 5.5))
    ax = axes[0]
    ax.plot(
        sim["ee_pos_des"][:, 0],
        sim["ee_pos_des"][:, 1],
        "k--",
        lw=1,
        label="end-effector commanded",
    )
    ax.plot(
        sim["ee_pos"][:, 0], sim["ee_pos"][:, 1], "tab:blue", lw=1, label="end-effector, simulation"
    )
    ax.plot(
        hw["ee_pos"][:, 0],
        hw["ee_pos"][:, 1],
        "tab:cyan",
        ls=":",
        lw=2,
        label="end-effector, hardware",
    )
    ax.plot(
        sim["platform_des"][:, 0], sim["platform_des"][:, 1], "k:", lw=1, label="platform commanded"
    )
    ax.plot(
        sim["platform"][:, 0],
        sim["platform"][:, 1],
        "tab:orange",
        lw=1,
        label="platform, simulation",
    )
    ax.plot(
        hw["platform"][:, 0],
        hw["platform"][:, 1],
        "tab:red",
        ls=":",
        lw=2,
        label="platform, hardware",
    )
    ax.set(xlabel="x [m]", ylabel="y [m]", title="top view")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    x = sim["progress"]
    for log, label, ls in ((sim, "simulation", "-"), (hw, "hardware", ":")):
        n = min(len(x), log.rows)
        ax = axes[1]
        ax.plot(
            x[:n],
            1e3 * np.linalg.norm(log["ee_pos"][:n] - log["ee_pos_des"][:n], axis=1),
            ls=ls,
            label=f"end-effector, {label}",
        )
        ax.plot(
            x[:n],
            1e3 * np.linalg.norm(log["platform"][:n, :2] - log["platform_des"][:n, :2], axis=1),
            ls=ls,
            label=f"platform, {label}",
        )
        axes[2].plot(x[:n], log["manip_arm"][:n], ls=ls, label=label)
    axes[1].set(
        xlabel="end-effector path parameter [m]", ylabel="position error [mm]", title="errors"
    )
    axes[1].set_yscale("symlog", linthresh=1.0)
    axes[2].set(
        xlabel="end-effector path parameter [m]",
        ylabel="manipulability (arm)",
        title="manipulability",
    )
    for ax in axes[1:]:
        ax.legend(fontsize=8)
    fig.suptitle(_title(hw) + " — hardware vs simulation")
    return _save(fig, path)
