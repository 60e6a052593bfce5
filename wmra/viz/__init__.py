"""Visualisation: matplotlib figures of runs (and, later, the meshcat viewer)."""

from .plots import plot_run, plot_variants

__all__ = ["plot_run", "plot_variants"]
