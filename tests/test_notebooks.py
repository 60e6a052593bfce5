"""Every notebook executes headless from a clean kernel, and is committed without outputs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import wmra

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def test_the_four_notebooks_exist():
    assert [p.stem for p in NOTEBOOKS] == [
        "01_pmm_dual_trajectory",
        "02_wmra_spherical_and_track",
        "03_odometry",
        "04_bring_your_own_robot",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, cell.source[:60]
            assert "def " not in cell.source and "class " not in cell.source, "logic in a notebook"


def _text(cell) -> str:
    return "".join(
        out.get("text", "") or out.get("data", {}).get("text/plain", "") for out in cell.outputs
    )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path, monkeypatch):
    # the kernel imports the wmra under test (installed in CI, the checkout here)
    root = str(Path(wmra.__file__).parents[1])
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError on any failing cell
    text = "\n".join(_text(c) for c in nb.cells if c.cell_type == "code")
    assert "Traceback" not in text
    images = [
        out for c in nb.cells if c.cell_type == "code" for out in c.outputs
        if "image/png" in out.get("data", {})
    ]  # fmt: skip
    assert images, "no figure was displayed"
    if path.stem != "03_odometry":
        assert "http://127.0.0.1:" in text  # the meshcat viewer was served
        assert "ee_pos_err_max" in text
    if path.stem == "04_bring_your_own_robot":
        assert "MISMATCH" not in text and text.count(" ok") >= 3  # Jacobian check passed
        assert "wheel_radius=0.0985, wheel_separation=0.4044" in text  # read from the URDF
    if path.stem == "03_odometry":
        assert "icp_optimised" in text
