"""The first run on a fresh install: the kernels' one-time compilation is announced, and it
happens before the progress bar, which counts only steps (issue 14, item 5).

No durations are asserted (the machines are shared): only what is said, and in which order.
"""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys

import pytest

from wmra.scenarios import build, get_scenario, run
from wmra.solver import _kernels as K  # noqa: N812 - the kernels' namespace
from wmra.solver.fast import FastSolver, compile_notice

pytestmark = pytest.mark.skipif(not K.HAVE_NUMBA, reason="needs numba (the 'fast' extra)")

COMPILING = "compiling the fast path's kernels (first run only"
COMPILED = "compiled in "
BAR = re.compile(r"(\d+)/1210 \[")  # wmra demo: wmra-spherical, 1210 steps (with ramps)


def _demo(tmp_path, cache):
    """``wmra demo`` in a fresh process with numba's cache in ``cache``: its stderr split
    into the lines and the progress bar's redraws (``\\r``).
    """
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    proc = subprocess.run(
        [sys.executable, "-m", "wmra", "demo", "--plot", str(tmp_path / "demo.png")],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=3600,  # a hang, not a duration check
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "ee_pos_err_max" in proc.stdout
    return proc.stderr, [s for s in re.split(r"[\r\n]", proc.stderr) if s.strip()]


def _first(segments, pred):
    return next((i for i, s in enumerate(segments) if pred(s)), None)


def test_first_demo_announces_compilation_before_the_bar(tmp_path):
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    # the first run ever: an empty cache, so numba compiles
    text, segments = _demo(tmp_path, cache)
    compiling = _first(segments, lambda s: COMPILING in s)
    compiled = _first(segments, lambda s: COMPILED in s)
    bar = _first(segments, lambda s: BAR.search(s) is not None)
    assert compiling is not None, f"no compile announcement on stderr:\n{text}"
    assert compiled is not None, f"no 'compiled in' line on stderr:\n{text}"
    assert bar is not None, f"no progress bar on stderr:\n{text}"
    assert text.count(COMPILING) == 1  # said once
    # both lines come before the bar's first drawing, which shows no step done yet: the
    # compilation happened before the bar existed, so it is not counted as steps
    assert compiling < compiled < bar, text
    assert BAR.search(segments[bar]).group(1) == "0", text
    assert re.search(r"compiled in \d+\.\d s", segments[compiled])
    # the next run loads the kernels from the cache: nothing to announce
    text, segments = _demo(tmp_path, cache)
    assert COMPILING not in text and COMPILED not in text, text
    assert any(BAR.search(s) for s in segments), text


def test_compile_notice_speaks_only_when_numba_compiles(caplog):
    from numba import njit

    @njit
    def twice(x):
        return 2 * x

    lines: list[str] = []
    with compile_notice(lines.append) as watch:
        twice(1)  # a new function: compiled
    assert watch.seconds > 0.0
    assert len(lines) == 2 and COMPILING in lines[0] and lines[1].startswith(COMPILED)
    lines.clear()
    with compile_notice(lines.append) as watch:
        twice(2)  # compiled already
    assert watch.seconds == 0.0 and lines == []
    # without ``announce`` the two lines go to the logger
    with (
        caplog.at_level(logging.INFO, logger="wmra.solver.compile_watch"),
        compile_notice() as watch,
    ):
        twice(2.5)  # a new signature
    assert watch.seconds > 0.0
    assert COMPILING in caplog.text and COMPILED in caplog.text


@pytest.mark.parametrize(
    ("scenario", "variant", "kinematics"),
    [
        ("wmra-spherical", "ee-first-all", "compiled"),
        ("wmra-track", "mm", "compiled"),  # a track basis: base of 6/7 values, track arrays
        ("pmm-spherical", "ee-first-all", "pinocchio"),
    ],
)
def test_warm_up_loads_what_the_calls_use(scenario, variant, kinematics):
    """After ``warm_up`` the real ``step`` and ``rollout`` need no other signature of the
    kernels: the warm-up's scratch arguments have the types the real calls pass.
    """
    setup = build(get_scenario(scenario).with_variant(variant))
    dt = setup.scenario.dt
    fast = FastSolver(setup.robot, setup.stack, kinematics=kinematics)
    kernel = K.fk_step_kernel if kinematics == "compiled" else K.step_kernel
    fast.warm_up()
    assert fast.warm_up() == 0.0  # loaded now: nothing more to do
    signatures = len(kernel.signatures)
    with compile_notice() as watch:
        fast.step(setup.state0, dt)
    assert watch.seconds == 0.0
    assert len(kernel.signatures) == signatures
    if kinematics != "compiled":
        return
    fast.warm_up(rollout=True)
    signatures = len(K.run_kernel.signatures)
    with compile_notice() as watch:
        run(scenario, variant, progress=False)  # rollout() in chunks, as the runner calls it
    assert watch.seconds == 0.0
    assert len(K.run_kernel.signatures) == signatures
