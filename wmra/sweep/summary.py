"""A sweep's summary: how many points meet their bounds, the error distribution, and for
the odometry the mean ± sd over the seeds.

A scenario point *meets the scenario's bounds* when its worst tool error (the metrics'
``ee_pos_err_max``, to the timed waypoints) stays within max(``tol``, 2× the nominal
run's worst error): the nominal run is the scenario's own start and values, run with
every scenario sweep, so a scenario whose nominal run already has a 2 mm linearisation
error is not failed for it. The share within ``tol`` alone (1 mm) is reported too, and
the points that cross a joint limit (``joint_limit_margin_min`` below −1e-9 rad).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from typing import Any

from .sweep import NOMINAL, Sweep

__all__ = ["DEFAULT_TOL", "ERROR_METRIC", "summarize", "summary_table"]

#: the error bound of a point [m]
DEFAULT_TOL = 1e-3
#: the metric a scenario point's error is read from [m]
ERROR_METRIC = "ee_pos_err_max"
#: a joint beyond its limit by more than this is a crossing [rad]
CROSSING = 1e-9
#: the odometry metrics summarised, with their units
ODOMETRY_METRICS = (
    ("final_pos_err_m", "m"),
    ("final_pos_err_pct", "% of distance"),
    ("final_heading_err_deg", "deg"),
    ("heading_err_pct", "% of rotation"),
    ("ape_rmse_m", "m"),
)
#: the odometry method the others are compared with
REFERENCE = "encoder"


def _metric(row: dict[str, Any], name: str) -> float | None:
    v = (row.get("metrics") or {}).get(name)
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def summarize(
    sweep: Sweep, rows: Sequence[dict[str, Any]], tol: float = DEFAULT_TOL
) -> dict[str, Any]:
    """The summary document of a sweep's rows (JSON-friendly).

    Args:
        sweep: The sweep.
        rows: Its rows (:attr:`SweepRun.rows`).
        tol: The error bound [m].
    """
    points = [r for r in rows if r["key"] != NOMINAL]
    ok = [r for r in points if r["status"] == "ok"]
    doc: dict[str, Any] = {
        "sweep": sweep.label(),
        "points": len(sweep.points) - (1 if sweep.kind == "scenario" else 0),
        "rows": len(points),
        "ok": len(ok),
        "errors": len(points) - len(ok),
        "error_texts": sorted({r.get("error", "") for r in points if r["status"] == "error"}),
    }
    if sweep.kind == "scenario":
        doc.update(_scenario_summary(rows, ok, tol, "grid" in sweep.origin))
    else:
        doc.update(_odometry_summary(ok))
    return doc


def _scenario_summary(
    rows: Sequence[dict[str, Any]], ok: list[dict[str, Any]], tol: float, grid: bool
) -> dict[str, Any]:
    nominal = next((r for r in rows if r["key"] == NOMINAL and r["status"] == "ok"), None)
    nominal_err = _metric(nominal, ERROR_METRIC) if nominal is not None else None
    bound = None if nominal_err is None else max(tol, 2.0 * nominal_err)
    errs = [(e, r["key"]) for r in ok if (e := _metric(r, ERROR_METRIC)) is not None]
    values = [e for e, _ in errs]
    margins = [m for r in ok if (m := _metric(r, "joint_limit_margin_min")) is not None]
    worst = max(errs) if errs else None
    return {
        "tol_m": tol,
        "nominal_err_m": nominal_err,
        "bound_m": bound,
        "within_tol": sum(e <= tol for e in values),
        "within_bound": None if bound is None else sum(e <= bound for e in values),
        "err_median_m": statistics.median(values) if values else None,
        "err_worst_m": worst[0] if worst else None,
        "worst_point": worst[1] if worst else None,
        "limit_crossings": sum(m < -CROSSING for m in margins),
        "grid": grid,
        "per_point": [
            {"key": r["key"], "params": r["params"], "err_m": _metric(r, ERROR_METRIC)} for r in ok
        ],
    }


def _odometry_summary(ok: list[dict[str, Any]]) -> dict[str, Any]:
    methods: list[str] = []
    for r in ok:
        for k in r.get("metrics", {}):
            m = k.split(".", 1)[0]
            if "." in k and m not in methods:
                methods.append(m)
    out: dict[str, Any] = {}
    for m in methods:
        entry: dict[str, Any] = {}
        for name, _unit in ODOMETRY_METRICS:
            xs = [x for r in ok if (x := _metric(r, f"{m}.{name}")) is not None]
            entry[name] = {
                "mean": statistics.fmean(xs) if xs else None,
                "sd": statistics.stdev(xs) if len(xs) > 1 else None,
                "n": len(xs),
            }
        out[m] = entry
    ref = out.get(REFERENCE)
    for m, entry in out.items():  # how many times better than the encoder, mean over mean
        entry["better_than_encoder"] = {
            what: _ratio(ref, entry, name) if ref is not None and m != REFERENCE else None
            for what, name in (
                ("position", "final_pos_err_m"),
                ("heading", "final_heading_err_deg"),
            )
        }
    return {"methods": out, "seeds": [r["params"].get("seed") for r in ok]}


def _ratio(ref: dict[str, Any], entry: dict[str, Any], name: str) -> float | None:
    a, b = ref[name]["mean"], entry[name]["mean"]
    return None if a is None or not b else float(a / b)


def _f(x: float | None, scale: float = 1.0, fmt: str = ".3g") -> str:
    return "n/a" if x is None else format(x * scale, fmt)


def summary_table(summary: dict[str, Any]) -> str:
    """The summary as lines of text (a Markdown table for the odometry)."""
    s = summary
    head = f"{s['sweep']}: {s['rows']} of {s['points']} points, {s['ok']} ok, {s['errors']} errors"
    lines = [head]
    if "methods" in s:
        names = " | ".join(f"{n} [{u}]" for n, u in ODOMETRY_METRICS)
        lines += [
            "",
            f"| method | {names} | better than encoder (pos. / heading) |",
            "|---" * (len(ODOMETRY_METRICS) + 2) + "|",
        ]
        for m, e in s["methods"].items():
            cells = []
            for name, _unit in ODOMETRY_METRICS:
                v = e[name]
                cells.append(
                    f"{_f(v['mean'])} ± {_f(v['sd'])}" if v["sd"] is not None else _f(v["mean"])
                )
            r = e["better_than_encoder"]
            ratio = "—" if r["position"] is None else f"{r['position']:.1f}× / {r['heading']:.1f}×"
            lines.append(f"| {m} | " + " | ".join(cells) + f" | {ratio} |")
        return "\n".join(lines) + "\n"
    n = max(s["ok"], 1)
    bound = s["bound_m"]
    if bound is not None:
        lines.append(
            f"within max({_f(s['tol_m'], 1e3)} mm, 2x nominal {_f(s['nominal_err_m'], 1e3)} mm)"
            f" = {_f(bound, 1e3)} mm: {s['within_bound']}/{s['ok']} "
            f"({100 * s['within_bound'] / n:.0f} %)"
        )
    lines.append(
        f"within {_f(s['tol_m'], 1e3)} mm: {s['within_tol']}/{s['ok']} "
        f"({100 * s['within_tol'] / n:.0f} %)"
    )
    lines.append(
        f"tool error median {_f(s['err_median_m'], 1e3)} mm, worst {_f(s['err_worst_m'], 1e3)} mm"
        f" ({s['worst_point']}); joint-limit crossings: {s['limit_crossings']}"
    )
    if s.get("grid"):
        for pt in s["per_point"]:
            lines.append(f"  {pt['key']:<40} {_f(pt['err_m'], 1e3):>10} mm")
    for text in s["error_texts"]:
        lines.append(f"error: {text}")
    return "\n".join(lines) + "\n"
