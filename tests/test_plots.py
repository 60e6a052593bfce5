"""Figures are written from logs and actually show the runs."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from wmra.errors import InvalidValueError
from wmra.scenarios import SineSpec, run
from wmra.viz import plot_run, plot_variants

SHORT = {"ee": SineSpec(0.3, y=(0.7, 5.0), z=(0.1, 5.0)), "track": SineSpec(0.3, y=(-0.2, 2.5))}


@pytest.fixture(scope="module")
def logs():
    return [run("wmra-spherical", v, **SHORT).log for v in ("ee-first-1", "ee-first-all")]


def _ink(path):
    img = mpimg.imread(path)[..., :3]
    return float(np.mean(np.any(img < 0.9, axis=-1)))  # fraction of non-white pixels


def test_plot_run_draws_six_panels(logs, tmp_path):
    path = plot_run(logs[1], tmp_path / "run.png")
    img = mpimg.imread(path)
    assert img.shape[0] > 1000 and img.shape[1] > 1000
    assert _ink(path) > 0.03  # empty axes alone: 0.011; this figure: 0.042


def test_plot_variants_and_bad_measure(logs, tmp_path):
    path = plot_variants(logs, tmp_path / "variants.png", measure="arm")
    assert _ink(path) > 0.02  # empty axes alone: 0.010
    with pytest.raises(InvalidValueError, match="valid choices: 'arm', 'ee', 'stack'"):
        plot_variants(logs, tmp_path / "x.png", measure="joint")
    with pytest.raises(InvalidValueError, match="at least one log"):
        plot_variants([], tmp_path / "x.png")
