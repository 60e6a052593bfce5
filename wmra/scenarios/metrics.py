"""The metrics document of a run, computed from its log alone."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .log import RunLog

__all__ = [
    "METRIC_KEYS",
    "REVERSAL_SPEED",
    "compute_metrics",
    "count_reversals",
    "metrics_table",
]

#: Platform speed [m/s] below which the sign of Ṡ is not trusted (no reversal counted).
REVERSAL_SPEED = 1e-3

METRIC_KEYS = (
    "ee_pos_err_max",
    "ee_pos_err_rms",
    "ee_rot_err_max",
    "platform_pos_err_max",
    "platform_pos_err_rms",
    "level1_met_fraction",
    "level2_met_fraction",
    "manip_arm_min",
    "manip_arm_mean",
    "manip_ee_min",
    "manip_ee_mean",
    "manip_stack_min",
    "manip_stack_mean",
    "platform_speed_min",
    "platform_speed_max",
    "platform_reversals",
    "platform_acc_max",
    "platform_yaw_acc_max",
    "joint_acc_max",
    "joint_limit_margin_min",
    "singular_steps",
    "steps",
    "wall_time_s",
)


def count_reversals(speed: np.ndarray, threshold: float = REVERSAL_SPEED) -> int:
    """Sign changes of the platform speed, ignoring |Ṡ| < threshold [m/s]."""
    signs = np.sign(speed[np.abs(speed) >= threshold])
    return int(np.count_nonzero(signs[1:] != signs[:-1])) if signs.size else 0


def _rot_err(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """‖log(R_desᵀ R)‖ per row [rad]: atan2(sin θ, cos θ) from the skew part and the
    trace, accurate at small and large angles alike (as ``pin.log3``).
    """
    M = np.einsum("kji,kjl->kil", R_des, R)  # R_desᵀ R
    sin = 0.5 * np.linalg.norm(
        np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], 1),
        axis=1,
    )
    cos = 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0)
    return np.arctan2(sin, cos)


def compute_metrics(log: RunLog) -> dict[str, Any]:
    """Metrics of SPEC section 8 / issue 4 from a run log ([m], [rad], [m/s], [s]; the
    accelerations [m/s²], [rad/s²] between consecutive commanded velocities).

    Errors are between each waypoint and the state reached by the step aimed at it;
    ``ee_rot_err_max`` is None when the end-effector orientation is not a task (the PMM);
    ``level2_met_fraction`` is None with a single level.
    """
    meta = log.meta
    n = int(meta["n"])
    steps = log.rows - 1
    rows = slice(1, None)
    ee_err = np.linalg.norm(log["ee_pos"] - log["ee_pos_des"], axis=1)[rows]
    pl_err = np.linalg.norm(log["platform"][:, :2] - log["platform_des"][:, :2], axis=1)[rows]
    rotational = any(r in ("wx", "wy", "wz") for r in meta.get("ee_rows", []))
    rot_err = _rot_err(log["ee_rot_des"], log["ee_rot"])[rows] if rotational else None
    met = log["level_met"][rows]
    speed = log["qdot"][rows, n]

    def rms(x: np.ndarray) -> float:
        return float(math.sqrt(np.mean(np.square(x)))) if x.size else 0.0

    def stat(x: np.ndarray, f: Any) -> float:
        return float(f(x)) if x.size else 0.0

    out: dict[str, Any] = {
        "scenario": meta.get("scenario"),
        "variant": meta.get("variant"),
        "bounds": meta.get("bounds", "seed"),
        "complete": log.complete,
        "ee_pos_err_max": stat(ee_err, np.max),
        "ee_pos_err_rms": rms(ee_err),
        "ee_rot_err_max": None if rot_err is None else stat(rot_err, np.max),
        "platform_pos_err_max": stat(pl_err, np.max),
        "platform_pos_err_rms": rms(pl_err),
        "level1_met_fraction": stat(met[:, 0], np.mean) if met.shape[1] > 0 else None,
        "level2_met_fraction": stat(met[:, 1], np.mean) if met.shape[1] > 1 else None,
    }
    for m in ("arm", "ee", "stack"):
        w = log["manip_" + m]
        out[f"manip_{m}_min"] = stat(w, np.min)
        out[f"manip_{m}_mean"] = stat(w, np.mean)
    # accelerations from one commanded velocity to the next (row 0: at rest) [/s²]
    dt = meta.get("dt")
    acc = None if dt is None else np.abs(np.diff(log["qdot"], axis=0)) / float(dt)
    out.update(
        {
            "platform_speed_min": stat(speed, np.min),
            "platform_speed_max": stat(speed, np.max),
            "platform_reversals": count_reversals(speed),
            "platform_acc_max": None if acc is None else stat(acc[:, n], np.max),
            "platform_yaw_acc_max": None if acc is None else stat(acc[:, n + 1], np.max),
            "joint_acc_max": None if acc is None else stat(acc[:, :n], np.max),
            "joint_limit_margin_min": stat(log["limit_margin"], np.min),
            "singular_steps": int(np.count_nonzero(log["singular"][rows])),
            "steps": steps,
            "wall_time_s": float(meta.get("wall_time_s", 0.0)),
        }
    )
    return out


def _cell(value: Any) -> str:
    if value is None:
        return "n/a"
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def metrics_table(docs: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> str:
    """A plain-text table of metrics documents, one column per run (scenario / variant).

    Args:
        docs: One metrics document (:func:`compute_metrics`) or several, side by side.
    """
    many = list(docs) if not isinstance(docs, Mapping) else [docs]
    if not many:
        return ""
    if len(many) == 1:
        d = many[0]
        head = f"{d['scenario']} / {d['variant']}" + (
            "" if d.get("complete", True) else " (incomplete)"
        )
        return "\n".join([head] + [f"  {k:<24} {_cell(d.get(k))}" for k in METRIC_KEYS]) + "\n"
    heads = [
        f"{d['variant'] or 'default'}" + ("" if d.get("complete", True) else " (incomplete)")
        for d in many
    ]
    scenarios = list(dict.fromkeys(d["scenario"] for d in many))
    cells = [[_cell(d.get(key)) for d in many] for key in METRIC_KEYS]
    widths = [max(len(h), *(len(row[i]) for row in cells)) for i, h in enumerate(heads)]
    lines = [" / ".join(scenarios)]
    lines.append(f"  {'':<24} " + "  ".join(h.rjust(w) for h, w in zip(heads, widths, strict=True)))
    for key, row in zip(METRIC_KEYS, cells, strict=True):
        lines.append(
            f"  {key:<24} " + "  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True))
        )
    return "\n".join(lines) + "\n"
