"""Why a run's levels were not met: the steps' reports, counted over a run log.

Each step's report says why its levels gave way (:attr:`wmra.solver.LevelReport.why`);
a run log keeps per row and level whether it was met, its task scale, its SR damping and
the bounds that held it (``level_met``, ``level_scale``, ``level_damping``, ``held``).
:func:`why_not_met` sums those over the rows where a level was not met: on how many
steps, when, how many were scaled by the bounds and which bounds held it most, how many
damped near a singularity. :func:`level_cause` names the one cause that held a level
most over some rows (e.g. the steps before a run's tool first fell behind).
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from ..errors import InvalidValueError
from ..limits.rate_bounds import BOUND_KINDS
from ..solver.report import KIND_ROWS, ROW_ORDER, WEIGHTS_RATIO, held_labels
from .log import RunLog

__all__ = ["CAUSES", "level_cause", "why_not_met"]

#: What :func:`level_cause` names, in the order that breaks a tie: the bound families
#: that scaled a level under sns (a joint's acceleration, speed or position bound; the
#: wheels' speed caps; the platform's acceleration or speed cap; the track's extent; the
#: manipulability floor; a limit of the user's own), the speed caps of the seed
#: policy's uniform factor, the SR damping (by the joint-limit weights or near a
#: singularity of the kinematics), no directions left ("rank"), and "met" (the level
#: was met on every row: the tool's error is not the solver's, e.g. the first-order
#: step's).
CAUSES = (
    *(f"joint {kind}" for kind in BOUND_KINDS[1:]),
    "wheel speed",
    "platform acceleration",
    "platform yaw acceleration",
    "platform speed",
    "platform yaw speed",
    *ROW_ORDER[4:],
    "other bound",
    "speed caps",
    "joint-limit weights",
    "singularity",
    "rank",
    "met",
)


def _joint_names(log: RunLog) -> tuple[str, ...]:
    names = log.meta.get("arm_joints")
    n = int(log.meta["n"])
    return tuple(names) if names else tuple(f"joint_{i + 1}" for i in range(n))


def _weighted(log: RunLog, lv: int, rows: np.ndarray) -> np.ndarray:
    """Per step of ``rows`` (of the log without row 0): whether level ``lv``'s damping
    was the joint-limit weights' doing: the level is the end-effector task alone under
    joint-limit avoidance and its manipulability (weighted, as its damping reads it) is
    :data:`WEIGHTS_RATIO` below the tool's own (a joint near its limit).
    """
    weighted = np.zeros(rows.size, dtype=bool)
    if "level_manip" not in log.arrays:  # a log from before the field
        return weighted
    config = log.meta.get("config") or {}
    if config.get("avoid_limits") and (log.meta.get("levels") or [""])[lv] == "ee":
        w = np.asarray(log["level_manip"])[1:, lv][rows]
        weighted = np.asarray(log["manip_ee"])[1:][rows] > WEIGHTS_RATIO * w
    return weighted


def _damped(log: RunLog, lv: int, rows: np.ndarray) -> list[str]:
    """The damped steps of level ``lv`` (``rows``, of the log without row 0), split into
    those the joint-limit weights damped (:func:`_weighted`) and those near a singularity
    of the kinematics.
    """
    if "level_manip" not in log.arrays:  # a log from before the field
        return [f"damped near a singularity on {rows.size}"]
    w = np.asarray(log["level_manip"])[1:, lv][rows]
    weighted = _weighted(log, lv, rows)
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


def _families(n: int, held: np.ndarray) -> set[str]:
    """The bound families (:data:`CAUSES`) of one ``held`` row with ``n`` arm joints."""
    out = set()
    for i in np.flatnonzero(held).tolist():
        if i < n:
            out.add(f"joint {BOUND_KINDS[int(abs(held[i]))]}")
        else:
            name = ROW_ORDER[i - n]
            if name in KIND_ROWS:  # the platform's rates: by the bound that held them
                out.add(f"{name} {BOUND_KINDS[int(abs(held[i]))]}")
            else:
                out.add("wheel speed" if name.endswith("wheel speed") else name)
    return out


def level_cause(log: RunLog, rows: np.ndarray, level: int = 0) -> str:
    """What held level ``level`` (0 the first) most on the log's ``rows`` (indices of its
    rows, each ≥ 1: row k holds the step that led to it), one of :data:`CAUSES`.

    Each row where the level was not met counts once for each cause of its step: on a
    scaled step (``level_scale`` < 1) the family of each bound that held it (``held``;
    "other bound" for a row it does not slot; under the seed policy the speed caps),
    else on a damped step the joint-limit weights or a singularity (as
    :func:`why_not_met` tells them apart), else "rank". The most counted cause wins,
    ties in :data:`CAUSES` order; "met" when the level was met on every row.

    Args:
        log: A run log (:func:`wmra.scenarios.run`'s, or one read back).
        rows: The log rows to read [row indices].
        level: The level (0 the first).

    Raises:
        InvalidValueError: A row outside 1 … rows − 1, or a level the log does not have.
    """
    rows = np.asarray(rows, dtype=np.int64).ravel()
    met = np.asarray(log["level_met"])
    if not 0 <= level < met.shape[1]:
        raise InvalidValueError(f"level {level} is not in the log: valid 0 to {met.shape[1] - 1}")
    if rows.size and (rows.min() < 1 or rows.max() >= met.shape[0]):
        raise InvalidValueError(f"rows must lie in 1 to {met.shape[0] - 1} (row 0 is the start)")
    rows = rows[met[rows, level] < 0.5]
    if rows.size == 0:
        return "met"
    n = int(log.meta["n"])
    seed = log.meta.get("bounds", "seed") == "seed"
    scale = np.asarray(log["level_scale"])[rows, level] if "level_scale" in log.arrays else None
    held = np.asarray(log["held"])[rows, level] if "held" in log.arrays else None
    damped = np.asarray(log["level_damping"])[rows, level] > 0.0
    weighted = _weighted(log, level, rows - 1)
    count: Counter[str] = Counter()
    for i in range(rows.size):
        if scale is not None and scale[i] < 1.0:
            if seed or held is None:
                count["speed caps"] += 1
            else:
                count.update(_families(n, held[i]) or {"other bound"})
        elif damped[i]:
            count["joint-limit weights" if weighted[i] else "singularity"] += 1
        else:
            count["rank"] += 1
    return max(count, key=lambda c: (count[c], -CAUSES.index(c)))
