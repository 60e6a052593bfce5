"""Visualisation: matplotlib figures of runs, and the meshcat viewer.

The figures need only matplotlib. The viewer (:class:`Viewer`, :class:`Camera`,
:class:`SceneRecorder`, :class:`HeadlessChromium`) needs the ``viz`` extra (meshcat) and is
imported on first use, so ``import wmra.viz`` works without it.
"""

from __future__ import annotations

import importlib
from typing import Any

from .plots import plot_hardware, plot_policies, plot_run, plot_variants

__all__ = [
    "Camera",
    "HeadlessChromium",
    "SceneRecorder",
    "Viewer",
    "plot_hardware",
    "plot_policies",
    "plot_run",
    "plot_variants",
]

_LAZY = {
    "Camera": ".viewer",
    "Viewer": ".viewer",
    "SceneRecorder": ".scene",
    "HeadlessChromium": ".browser",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'wmra.viz' has no attribute {name!r}")
    return getattr(importlib.import_module(module, __name__), name)
