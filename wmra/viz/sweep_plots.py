"""The figure of a sweep: the tool-error distribution of starts, a grid's errors (a heat
map for two fields), or the odometry errors per seed with their mean ± sd.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..sweep import NOMINAL, Sweep
from ..sweep.summary import ERROR_METRIC
from .plots import _pyplot, _save

__all__ = ["plot_sweep"]

#: the odometry panels
PANELS = (("final_pos_err_m", "m"), ("final_heading_err_deg", "deg"), ("ape_rmse_m", "m"))


def _err(row: dict[str, Any]) -> float:
    v = (row.get("metrics") or {}).get(ERROR_METRIC) if row["status"] == "ok" else None
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else math.nan


def plot_sweep(
    sweep: Sweep, rows: Sequence[dict[str, Any]], summary: dict[str, Any], path: str | Path
) -> Path:
    """Write the sweep's figure (PNG).

    Args:
        sweep: The sweep.
        rows: Its rows.
        summary: :func:`wmra.sweep.summarize` of them.
        path: PNG file.
    """
    plt = _pyplot()
    if sweep.kind == "odometry":
        fig = _odometry(plt, rows, summary)
    elif "grid" in sweep.origin and len(sweep.origin["grid"]) == 2:
        fig = _heat_map(plt, sweep, rows)
    elif "grid" in sweep.origin:
        fig = _grid_line(plt, sweep, rows, summary)
    else:
        fig = _distribution(plt, sweep, rows, summary)
    return _save(fig, path)


def _bounds(ax: Any, summary: dict[str, Any], horizontal: bool = False) -> None:
    line = ax.axhline if horizontal else ax.axvline
    line(1e3 * summary["tol_m"], color="k", ls=":", lw=1, label=f"{1e3 * summary['tol_m']:g} mm")
    if summary.get("bound_m") is not None and summary["bound_m"] > summary["tol_m"]:
        line(
            1e3 * summary["bound_m"],
            color="tab:red",
            ls="--",
            lw=1,
            label=f"2x nominal, {1e3 * summary['bound_m']:.3g} mm",
        )


def _distribution(
    plt: Any, sweep: Sweep, rows: Sequence[dict[str, Any]], summary: dict[str, Any]
) -> Any:
    errs = np.sort([e for r in rows if r["key"] != NOMINAL and math.isfinite(e := _err(r))])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    if errs.size:
        mm = 1e3 * np.maximum(errs, 1e-9)
        ax1.step(mm, np.arange(1, mm.size + 1) / mm.size, where="post")
        ax1.set_xscale("log")
        tol = 1e3 * summary["tol_m"]  # the bins reach the bound, so it is seen in context
        lo, hi = min(mm.min(), 0.5 * tol), max(mm.max(), 2.0 * tol)
        bins = np.logspace(np.log10(lo), np.log10(hi), 40)
        ax2.hist(mm, bins=bins)
        ax2.set_xscale("log")
    for ax in (ax1, ax2):
        _bounds(ax, summary)
        ax.set_xlabel("worst tool error [mm]")
        ax.grid(True, alpha=0.3)
    ax1.set_ylabel("share of starts")
    ax2.set_ylabel("starts")
    ax1.legend(loc="lower right", fontsize=8)
    o = sweep.origin
    what = (
        f"±{o['around_deg']:g}° around the nominal start"
        if o.get("starts") == "around"
        else f"random starts, margin {o.get('margin')}"
    )
    fig.suptitle(f"{sweep.label()}: {errs.size} {what}, seed {o.get('seed')}")
    return fig


def _grid_values(
    sweep: Sweep, rows: Sequence[dict[str, Any]]
) -> tuple[list[str], dict[str, Any], dict[str, dict[str, Any]]]:
    grid = sweep.origin["grid"]
    names = list(grid)
    by_key = {r["key"]: r for r in rows}
    return names, grid, by_key


def _grid_line(
    plt: Any, sweep: Sweep, rows: Sequence[dict[str, Any]], summary: dict[str, Any]
) -> Any:
    names, grid, by_key = _grid_values(sweep, rows)
    name = names[0]
    values = grid[name]
    errs = [1e3 * _err(by_key.get(f"{name}={v}", {"status": "missing"})) for v in values]
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.arange(len(values))
    ax.bar(x, errs)
    ax.set_xticks(x, [str(v) for v in values])
    ax.set_xlabel(name)
    ax.set_ylabel("worst tool error [mm]")
    if all(e > 0 for e in errs if math.isfinite(e)):
        ax.set_yscale("log")
    _bounds(ax, summary, horizontal=True)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3, axis="y")
    fig.suptitle(f"{sweep.label()}: {name}")
    return fig


def _heat_map(plt: Any, sweep: Sweep, rows: Sequence[dict[str, Any]]) -> Any:
    names, grid, by_key = _grid_values(sweep, rows)
    a, b = names
    Z = np.full((len(grid[a]), len(grid[b])), math.nan)
    for i, va in enumerate(grid[a]):
        for j, vb in enumerate(grid[b]):
            Z[i, j] = 1e3 * _err(by_key.get(f"{a}={va}|{b}={vb}", {"status": "missing"}))
    fig, ax = plt.subplots(figsize=(1.2 * len(grid[b]) + 3, 0.8 * len(grid[a]) + 2.5))
    finite = Z[np.isfinite(Z)]
    data = np.log10(np.maximum(Z, 1e-6)) if finite.size and finite.min() > 0 else Z
    im = ax.imshow(data, cmap="viridis_r", aspect="auto")
    for i in range(Z.shape[0]):
        for j in range(Z.shape[1]):
            ax.text(
                j,
                i,
                "error" if math.isnan(Z[i, j]) else f"{Z[i, j]:.3g}",
                ha="center",
                va="center",
                fontsize=8,
                bbox={"facecolor": "w", "alpha": 0.7, "lw": 0},
            )
    ax.set_xticks(range(len(grid[b])), [str(v) for v in grid[b]])
    ax.set_yticks(range(len(grid[a])), [str(v) for v in grid[a]])
    ax.set_xlabel(b)
    ax.set_ylabel(a)
    fig.colorbar(im, ax=ax, label="log10 worst tool error [mm]" if data is not Z else "[mm]")
    fig.suptitle(f"{sweep.label()}: worst tool error [mm]")
    return fig


def _odometry(plt: Any, rows: Sequence[dict[str, Any]], summary: dict[str, Any]) -> Any:
    """Per-seed errors with their mean ± sd (top) and each seed's paths (bottom)."""
    ok = [r for r in rows if r["status"] == "ok"]
    methods = list(summary.get("methods", {}))
    with_paths = [r for r in ok if isinstance(r.get("metrics", {}).get("paths"), dict)][:5]
    cols = max(len(PANELS), len(with_paths))
    fig = plt.figure(figsize=(4.2 * cols, 9.0 if with_paths else 4.5))
    grid = fig.add_gridspec(2 if with_paths else 1, cols)
    for c, (name, unit) in enumerate(PANELS):
        ax = fig.add_subplot(grid[0, c])
        for i, m in enumerate(methods):
            xs = [r["metrics"].get(f"{m}.{name}") for r in ok]
            xs = [x for x in xs if isinstance(x, (int, float))]
            ax.plot(np.full(len(xs), i), xs, "o", alpha=0.6)
            st = summary["methods"][m][name]
            if st["mean"] is not None:
                ax.errorbar(i + 0.15, st["mean"], yerr=st["sd"] or 0.0, fmt="k_", capsize=4)
        ax.set_xticks(range(len(methods)), methods, rotation=75 if len(methods) > 5 else 20,
                      fontsize=7 if len(methods) > 5 else 8)  # fmt: skip
        ax.set_ylabel(f"{name} [{unit}]")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3, axis="y")
    for c, r in enumerate(with_paths):
        _paths(fig.add_subplot(grid[1, c]), r)
    fig.suptitle(
        f"odometry square: {len(ok)} seeds, mean ± sd" + (", and their paths" if with_paths else "")
    )
    return fig


def _paths(ax: Any, row: dict[str, Any]) -> None:
    """One seed's true path, the encoder's and each pipeline's fused estimate [m]."""
    paths = row["metrics"]["paths"]
    for name, xy in paths.items():
        a = np.asarray(xy, dtype=float)
        style = {"truth": ("k", "-", 2.0), "encoder": ("0.5", "--", 1.0)}.get(name)
        color, ls, lw = style if style is not None else (None, "-", 0.9)
        ax.plot(a[:, 0], a[:, 1], color=color, ls=ls, lw=lw, label=name)
    ax.set_aspect("equal")
    ax.set_title(f"seed {row['params'].get('seed')}", fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6, loc="center")
