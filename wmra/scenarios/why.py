"""Why a run's levels were not met: the steps' reports, counted over a run log.

Each step's report says why its levels gave way (:attr:`wmra.solver.LevelReport.why`);
a run log keeps per row and level whether it was met, its task scale, its SR damping and
the bounds that held it (``level_met``, ``level_scale``, ``level_damping``, ``held``).
:func:`why_not_met` sums those over the rows where a level was not met: on how many
steps, when, how many were scaled by the bounds and which bounds held it most, how many
damped near a singularity.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from ..solver.report import WEIGHTS_RATIO, held_labels
from .log import RunLog

__all__ = ["why_not_met"]


def _joint_names(log: RunLog) -> tuple[str, ...]:
    names = log.meta.get("arm_joints")
    n = int(log.meta["n"])
    return tuple(names) if names else tuple(f"joint_{i + 1}" for i in range(n))


def _damped(log: RunLog, lv: int, rows: np.ndarray) -> list[str]:
    """The damped steps of level ``lv`` (``rows``, of the log without row 0), split: where
    the level is the end-effector task alone under joint-limit avoidance and its
    manipulability (weighted, as its damping reads it) is :data:`WEIGHTS_RATIO` below the
    tool's own, the joint-limit weights damped it (a joint near its limit); elsewhere a
    singularity of the kinematics.
    """
    if "level_manip" not in log.arrays:  # a log from before the field
        return [f"damped near a singularity on {rows.size}"]
    w = np.asarray(log["level_manip"])[1:, lv][rows]
    weighted = np.zeros(rows.size, dtype=bool)
    config = log.meta.get("config") or {}
    if config.get("avoid_limits") and (log.meta.get("levels") or [""])[lv] == "ee":
        weighted = np.asarray(log["manip_ee"])[1:][rows] > WEIGHTS_RATIO * w
    out = []
    if weighted.any():
        k = rows[weighted]
        margin = float(np.asarray(log["limit_margin"])[1:][k].min())
        out.append(
            f"damped by the joint-limit weights on {k.size} (w down to {w[weighted].min():.2g}, "
            f"the tool's own >= {float(np.asarray(log['manip_ee'])[1:][k].min()):.2g}; a joint "
            f"{margin:.2g} rad from its limit)"
        )
    if (~weighted).any():
        out.append(f"damped near a singularity on {(~weighted).sum()} (w down to "
                   f"{w[~weighted].min():.2g})")  # fmt: skip
    return out


def why_not_met(log: RunLog, *, top: int = 3) -> list[str]:
    """One line per level not met on some step of the run (none if every step met
    every level), e.g. ``"level 1 end_effector: not met on 34 of 2298 steps (t = 12.3 to
    15.8 s); scaled on 30 (down to 0.42), held most by joint_4 acceleration (upper) on
    22, left wheel speed (lower) on 8; damped near a singularity on 4 (w down to
    3.1e-05)"``. A damped step is put down to the joint-limit weights instead where they
    caused it (:func:`_damped`).

    Args:
        log: A run log (:func:`wmra.scenarios.run`'s, or one read back).
        top: How many of the bounds that held the level to name, most often first.
    """
    rows = slice(1, None)  # row 0 is the start
    met = np.asarray(log["level_met"])[rows]
    names = log.meta.get("levels") or [f"level {i + 1}" for i in range(met.shape[1])]
    t = np.asarray(log["t"])[rows]
    scale = np.asarray(log["level_scale"])[rows] if "level_scale" in log.arrays else None
    held = np.asarray(log["held"])[rows] if "held" in log.arrays else None
    damping = np.asarray(log["level_damping"])[rows]
    joints = _joint_names(log)
    lines = []
    for lv in range(met.shape[1]):
        off = np.flatnonzero(met[:, lv] < 0.5)
        if off.size == 0:
            continue
        text = (
            f"level {lv + 1} {names[lv]}: not met on {off.size} of {met.shape[0]} steps "
            f"(t = {t[off[0]]:.3g} to {t[off[-1]]:.3g} s)"
        )
        causes = []
        if scale is not None:
            scaled = off[scale[off, lv] < 1.0]
            if scaled.size:
                cause = f"scaled on {scaled.size} (down to {scale[scaled, lv].min():.3g})"
                if log.meta.get("bounds", "seed") == "seed":  # the uniform factor
                    cause += " by the speed caps"
                elif held is not None:
                    count: Counter[str] = Counter()
                    for k in scaled.tolist():
                        count.update(held_labels(joints, held[k, lv]))
                    most = ", ".join(f"{lab} on {c}" for lab, c in count.most_common(top))
                    if most:
                        cause += f", held most by {most}"
                causes.append(cause)
        damped = off[damping[off, lv] > 0.0]
        if damped.size:
            causes += _damped(log, lv, damped)
        if causes:
            text += "; " + "; ".join(causes)
        lines.append(text)
    return lines
