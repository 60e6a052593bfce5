"""The EKF's learned covariances, kept apart from the run they were learned on.

:func:`wmra.odometry.estimate` learns Q, R, the encoder bias M and the error growth
(α, β) from a calibration data set. A :class:`Calibration` holds what was learned, per
pipeline (mode, registration) and bias setting, and saves it as JSON (every float as
Python writes it, so a loaded calibration gives bit-identical estimates): the square
command writes one (``--fusion-out``) and ``wmra odometry replay --fusion`` reads it, so
a recording without a calibration run of its own can be fused.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidValueError, WmraError, choices
from .ekf import IncrementFusion
from .tracker import calibrate_fusion

__all__ = ["Calibration", "CalibrationError"]

_VERSION = 1


class CalibrationError(WmraError):
    """A calibration file cannot be read, or lacks a pipeline."""


Key = tuple[str, str, bool]
Growth = dict[str, tuple[float, float]]


@dataclass
class Calibration:
    """Learned fusions: (mode, registration, bias) → (IncrementFusion, growth α, β)."""

    fusions: dict[Key, tuple[IncrementFusion, Growth]] = field(default_factory=dict)

    @classmethod
    def learn(
        cls, run: Any, keys: Iterable[tuple[str, str]], biases: Iterable[bool] = (False,)
    ) -> Calibration:
        """Learn from a :class:`~wmra.odometry.SquareRun` with ground truth."""
        out = cls()
        half = 0.5 * run.config.wheel_separation
        for mode, reg in keys:
            if (mode, reg) not in run.pipelines:
                raise InvalidValueError(
                    f"pipeline {mode}/{reg} was not recorded; recorded: "
                    f"{choices(['/'.join(k) for k in run.pipelines])}"
                )
            for bias in biases:
                out.fusions[(mode, reg, bool(bias))] = calibrate_fusion(
                    run.pipelines[(mode, reg)].arrays(), half, bool(bias)
                )
        return out

    def get(self, mode: str, registration: str, bias: bool) -> tuple[IncrementFusion, Growth]:
        """The fusion of one pipeline.

        Raises:
            CalibrationError: It was not calibrated.
        """
        try:
            return self.fusions[(mode, registration, bool(bias))]
        except KeyError:
            have = [f"{m}/{r}" + (" bias" if b else "") for m, r, b in self.fusions]
            raise CalibrationError(
                f"the calibration has no {mode}/{registration}"
                + (" with the encoder bias" if bias else "")
                + f"; it has: {choices(have)}"
            ) from None

    def to_json(self) -> dict[str, Any]:
        """The JSON document."""
        items = []
        for (mode, reg, bias), (fusion, growth) in self.fusions.items():
            items.append(
                {
                    "mode": mode,
                    "registration": reg,
                    "bias": bias,
                    "half_base_m": fusion.half_base,
                    "planar": fusion.planar,
                    "Q": {c: fusion.Q[c].tolist() for c in fusion.CLASSES},
                    "R": {c: fusion.R[c].tolist() for c in fusion.CLASSES},
                    "M": None
                    if fusion.M is None
                    else {c: fusion.M[c].tolist() for c in fusion.CLASSES},
                    "growth": {c: list(v) for c, v in growth.items()},
                    "R_scale": fusion.R_scale,
                    "online_bias": fusion.online_bias,
                }
            )
        return {"wmra_calibration": _VERSION, "pipelines": items}

    def save(self, path: str | Path) -> Path:
        """Write the JSON file."""
        path = Path(path)
        path.write_text(json.dumps(self.to_json(), indent=1) + "\n", encoding="utf-8")
        return path

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a file written by :meth:`save`.

        Raises:
            CalibrationError: Missing, not JSON, or not a calibration.
        """
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            if doc.get("wmra_calibration") != _VERSION:
                raise ValueError(f"not a version-{_VERSION} wmra calibration")
            out = cls()
            for it in doc["pipelines"]:

                def mats(d: dict[str, Any]) -> dict[str, np.ndarray]:
                    return {c: np.array(v, dtype=float) for c, v in d.items()}

                fusion = IncrementFusion(
                    mats(it["Q"]),
                    mats(it["R"]),
                    float(it["half_base_m"]),
                    None if it["M"] is None else mats(it["M"]),
                    bool(it["planar"]),
                    None
                    if it.get("R_scale") is None
                    else {c: float(v) for c, v in it["R_scale"].items()},
                    bool(it.get("online_bias", False)),
                )
                growth = {c: (float(a), float(b)) for c, (a, b) in it["growth"].items()}
                out.fusions[(it["mode"], it["registration"], bool(it["bias"]))] = (fusion, growth)
        except OSError as exc:
            raise CalibrationError(f"calibration file {str(path)!r}: {exc.strerror}") from None
        except (ValueError, KeyError, TypeError, AttributeError, WmraError) as exc:
            raise CalibrationError(
                f"calibration file {str(path)!r} is not a wmra calibration: {exc}"
            ) from None
        return out
