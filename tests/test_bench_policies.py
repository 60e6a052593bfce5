"""`python -m bench.policies`: docs/results.md's policy table, from the runs' metrics."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]  # bench/ is not in the wheel: import the checkout's


@pytest.fixture
def bp(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import bench.policies

    return bench.policies


def test_one_row_per_variant_and_three_policies_per_cell(bp, capsys):
    from wmra.scenarios import run

    text = bp.table(["tiago-track"])
    lines = text.splitlines()
    assert lines[0].startswith("| run | tool error max [mm] |")
    rows = {ln.split("|")[1].strip(): ln.split("|")[2:-1] for ln in lines[2:]}
    assert list(rows) == ["tiago-track / predefined", "tiago-track / ln", "tiago-track / mm"]
    seed, noacc, sns = (float(c) for c in rows["tiago-track / mm"][0].split("·"))
    assert seed == pytest.approx(1e3 * run("tiago-track", "mm", bounds="seed").metrics[
        "ee_pos_err_max"], rel=2e-3)  # fmt: skip
    assert sns == pytest.approx(1e3 * run("tiago-track", "mm").metrics["ee_pos_err_max"], rel=2e-3)
    # the platform's acceleration: seed's step from rest is unbounded (1.67 m/s²), sns's
    # at most its 1 m/s² bound (0.338 with the ramps)
    acc = [float(c) for c in rows["tiago-track / ln"][4].split("·")]
    assert acc[2] <= 1.0 + 1e-6 < acc[0]
    with pytest.raises(SystemExit) as info:
        bp.main(["--scenarios", "nope"])
    assert info.value.code == 2 and "valid choices" in capsys.readouterr().err
