"""The meshcat page in a real browser: headless Chromium loads it from localhost, and the
screenshots show the robot where its projected geometry says it must be.

Needs Debian's ``chromium`` (``.ci/run`` installs it and sets WMRA_REQUIRE_BROWSER=1, so in
CI these tests cannot be skipped).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

import wmra
from wmra.viz.browser import HeadlessChromium, find_chromium
from wmra.viz.scene import SceneRecorder
from wmra.viz.viewer import Viewer, serve

W, H = 640, 480

if find_chromium() is None:
    if os.environ.get("WMRA_REQUIRE_BROWSER") == "1":
        raise RuntimeError("WMRA_REQUIRE_BROWSER=1 but no Chromium is installed")
    pytest.skip("no Chromium (apt-get install chromium)", allow_module_level=True)


@pytest.fixture(scope="module")
def browser():
    with HeadlessChromium(W, H) as b:
        yield b


def _camera_js(camera) -> str:
    """A JS condition: the page's camera sits where the viewer put it (the camera node
    is y-up, rotated into the z-up world)."""
    off = np.asarray(camera.position) - np.asarray(camera.target)
    local = (float(off[0]), float(off[2]), float(-off[1]))
    return (
        "(() => { const p = viewer.camera.position; return "
        + " && ".join(
            f"Math.abs(p.{a} - ({v!r})) < 1e-6" for a, v in zip("xyz", local, strict=True)
        )
        + "; })()"
    )


def _count_js(n: int) -> str:
    return (
        "Object.keys(viewer.scene_tree.find(['meshcat', 'wmra', 'robot', 'visuals'])"
        f".children).length === {n}"
    )


def _robot_mask(viewer, state, camera, grow: int = 3) -> np.ndarray:
    """Pixels inside the projected bounding box of any visual geometry."""
    mask = np.zeros((H, W), dtype=bool)
    corners = viewer.robot_points(state).reshape(-1, 8, 3)
    for box in corners:
        px, depth = camera.project(box, W, H)
        assert np.all(depth > 0)
        u0, v0 = np.floor(px.min(axis=0)).astype(int) - grow
        u1, v1 = np.ceil(px.max(axis=0)).astype(int) + grow
        mask[max(v0, 0) : min(v1, H), max(u0, 0) : min(u1, W)] = True
    return mask


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    changed = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 40
    changed[:24, :] = False  # meshcat's "Open Controls" bar
    return changed


def test_robot_is_drawn_inside_its_projected_area(browser, wmra_robot):
    viewer = Viewer(wmra_robot, serve())
    state = wmra.State(np.radians([45, 90, 90, 90, 0, 0, 90]), [0.3, -0.2, 0.4])
    viewer.display(state)
    viewer.show_helpers(grid=False, axes=False)
    viewer.set_background((1.0, 1.0, 1.0))
    camera = viewer.framing(state=state)
    viewer.set_camera(camera)

    browser.open(viewer.url())
    browser.wait_for(_count_js(len(viewer.visual_nodes())))
    browser.wait_for(_camera_js(camera))
    time.sleep(0.3)
    with_robot = browser.screenshot()
    viewer.node("robot").set_property("visible", False)
    browser.wait_for(
        "viewer.scene_tree.find(['meshcat', 'wmra', 'robot']).object.visible === false"
    )
    time.sleep(0.3)
    without = browser.screenshot()

    assert with_robot.shape == (H, W, 3)
    # the background we set is white, everywhere the robot is not
    assert np.all(without[24:] > 245)
    drawn = _changed(with_robot, without)
    mask = _robot_mask(viewer, state, camera)
    inside = drawn[mask].sum()
    # the robot is drawn: thousands of pixels, all inside its projected boxes
    assert drawn.sum() > 0.02 * W * H, drawn.sum()
    assert inside / drawn.sum() > 0.99, (inside, drawn.sum())
    assert inside / mask.sum() > 0.15, (inside, mask.sum())
    # and where it is drawn it is the URDF's colours, not white
    assert with_robot[drawn].mean() < 200


def _ctrl_c_default() -> None:
    """In the child before exec: SIGINT at its default, so Python turns it into
    KeyboardInterrupt (Ctrl-C) even when the suite was started in the background, whose
    processes inherit SIGINT ignored (and a Python started so ignores it too).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_wmra_view_serves_a_logged_run(browser, tmp_path, scenario_run):
    log = scenario_run("pmm-track", "mm").log
    path = log.save(tmp_path / "run.npz")
    env = dict(os.environ, PYTHONPATH=str(Path(wmra.__file__).parents[1]))
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmra", "view", "--log", str(path), "--quiet", "--duration", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        preexec_fn=_ctrl_c_default,  # POSIX, as the signals this test sends
        text=True,
    )
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            m = re.match(r"meshcat viewer: (http://127\.0\.0\.1:\d+/static/)$", line.strip())
            url = m.group(1) if m else None
        assert url is not None, proc.stderr.read() if proc.poll() is not None else "no URL"

        # the same camera and robot as the CLI's page (both computed from the log)
        viewer = Viewer(wmra.load_robot("pmm"), SceneRecorder())
        camera = viewer.framing(log)
        state = wmra.State(log["arm"][0], log["platform"][0])
        viewer.set_camera(camera)
        browser.open(url)
        browser.wait_for(viewer.ready_js())  # the library's own readiness condition
        browser.wait_for(_camera_js(camera))
        browser.wait_for("viewer.animator.duration > 70")  # the run's 75 s are loaded
        time.sleep(0.3)
        shown = browser.screenshot()
        browser.evaluate(
            "viewer.scene_tree.find(['meshcat', 'wmra', 'robot']).object.visible = false;"
            "viewer.set_dirty(); true"
        )
        time.sleep(0.5)
        hidden = browser.screenshot()
        drawn = _changed(shown, hidden)
        mask = _robot_mask(viewer, state, camera)
        assert drawn.sum() > 50, drawn.sum()  # small: the camera frames a 7 m run
        assert drawn[mask].sum() / drawn.sum() > 0.99
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    # the meshcat server went down with the command
    with pytest.raises((urllib.error.URLError, ConnectionError)):
        urllib.request.urlopen(url, timeout=2)


def test_wmra_view_screenshot_renders_the_robot(tmp_path, scenario_run):
    from PIL import Image

    path = scenario_run("tiago-track", "mm").log.save(tmp_path / "tiago.npz")
    png = tmp_path / "view.png"
    env = dict(os.environ, PYTHONPATH=str(Path(wmra.__file__).parents[1]))
    proc = subprocess.run(
        [sys.executable, "-m", "wmra", "view", "--log", str(path), "--no-animation",
         "--screenshot", str(png), "--size", "480x360"],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"screenshot written to {png}" in proc.stdout
    with Image.open(png) as img:
        image = np.asarray(img.convert("RGB"))
    assert image.shape == (360, 480, 3)
    # TIAGo's white shell is drawn where the robot projects (meshcat's sky is blue)
    viewer = Viewer(wmra.load_robot("tiago"), SceneRecorder())
    log = scenario_run("tiago-track", "mm").log
    camera = viewer.framing(log)
    corners = viewer.robot_points(wmra.State(log["arm"][0], log["platform"][0]))
    px, _ = camera.project(corners, 480, 360)
    u0, v0 = np.floor(px.min(axis=0)).astype(int)
    u1, v1 = np.ceil(px.max(axis=0)).astype(int)
    box = image[max(v0, 0) : v1, max(u0, 0) : u1]
    white = (box.min(axis=2) > 200).sum()
    assert white > 100, white
    everywhere = (image[24:].min(axis=2) > 200).sum()
    assert white / everywhere > 0.9  # and almost nowhere else
