"""The simulated odometry data sets are a function of the seed alone (issue 20)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("open3d")
pytest.importorskip("filterpy")

from wmra.odometry import (
    BoxScene,
    DepthCamera,
    Intrinsics,
    SquareConfig,
    build_room,
    dataset_manifest,
    frame_rng,
    run_square,
    se2,
)
from wmra.odometry.square import CHECKSUM_CONFIG, square_frames

MANIFEST = Path(__file__).resolve().parents[1] / "docs" / "results" / "odometry-dataset.json"
REGENERATE = (
    "the simulated data set changed: regenerate every committed odometry result "
    "(docs/results.md gives each command), then `wmra odometry checksum --json "
    "docs/results/odometry-dataset.json`"
)


def test_the_data_sets_are_the_committed_ones():
    committed = json.loads(MANIFEST.read_text())
    now = dataset_manifest()
    assert now["small"]["config"] == committed["small"]["config"]
    for part in ("frames", "truth", "counts", "depth"):
        assert now["small"][part] == committed["small"][part], f"small {part}: {REGENERATE}"
    assert now["full"] == committed["full"], REGENERATE


def _lifted(x, y, yaw):
    T = se2(x, y, yaw)
    T[2, 3] = 0.17
    return T


def test_a_strided_frame_is_the_whole_frame_at_its_pixels():
    camera = DepthCamera(build_room(), Intrinsics().scaled(0.5))
    T = _lifted(1.2, 0.4, 0.7)
    whole = camera.render(T, frame_rng(3, 17))
    for stride in (2, 4, 8):
        part = camera.render(T, frame_rng(3, 17), stride)
        assert np.array_equal(part[::stride, ::stride], whole[::stride, ::stride])
        keep = np.zeros(whole.shape, dtype=bool)
        keep[::stride, ::stride] = True
        assert np.all(part[~keep] == 0.0)
    assert np.count_nonzero(whole) > 0.9 * whole.size
    other = camera.render(T, frame_rng(3, 18))  # another frame's noise
    # the 1/8-px quantisation absorbs most of the noise near the camera: ~28 % differ
    assert np.count_nonzero(other != whole) > 0.2 * whole.size


def test_the_path_does_not_depend_on_the_frames_rendered():
    config = replace(CHECKSUM_CONFIG, seed=7)
    camera = DepthCamera(build_room(), Intrinsics().scaled(config.resolution))
    every = list(square_frames(config, camera))
    none = list(square_frames(config, camera, lambda k: False))
    assert len(every) == len(none) > 100
    assert all(np.array_equal(a.truth, b.truth) for a, b in zip(every, none, strict=True))
    assert all(a.counts == b.counts for a, b in zip(every, none, strict=True))
    assert none[0].depth is None and every[5].depth is not None
    # and the slip is the seed's: another seed moves the true path
    moved = list(square_frames(replace(config, seed=8), camera, lambda k: False))
    assert not np.allclose(moved[-1].truth, none[-1].truth, atol=1e-4)


def test_the_online_rate_changes_no_data():
    config = replace(CHECKSUM_CONFIG, seed=2)
    keep = {"registrations": ("keyframe",)}
    offline = run_square(config, modes=("offline",), **keep)
    both = run_square(replace(config, online_rate_hz=5.0), modes=("offline", "online"), **keep)
    assert both.online_stride == 2
    assert np.array_equal(offline.truth, both.truth)
    assert np.array_equal(offline.encoder, both.encoder)
    a = offline.pipelines[("offline", "keyframe")].arrays()
    b = both.pipelines[("offline", "keyframe")].arrays()
    # the same frames, the same ICP (its sums on one thread: bitwise)
    assert np.array_equal(a["rel_icp"], b["rel_icp"])
    assert list(both.pipelines[("online", "keyframe")].frames) == list(range(2, len(both.t), 2))


def test_the_box_caster_agrees_with_embree():
    room = build_room()
    mine = DepthCamera(room, Intrinsics().scaled(0.5), noise=False)
    embree = DepthCamera(room.mesh(), Intrinsics().scaled(0.5), noise=False)
    for pose in ((1.0, 1.0, 0.3), (0.0, 0.0, 0.0), (2.0, 0.5, 2.5), (0.2, 1.8, -1.2)):
        a, b = mine.render(_lifted(*pose)), embree.render(_lifted(*pose))
        assert np.array_equal(a > 0, b > 0)
        assert np.max(np.abs(a - b)) < 3e-6  # Embree casts in float32


def test_a_box_needs_its_corners_in_order():
    with pytest.raises(Exception, match="lo < hi"):
        BoxScene().add((0.0, 0.0, 0.0), (1.0, -1.0, 1.0))


def test_depth_camera_rejects_a_bad_stride():
    camera = DepthCamera(build_room(), Intrinsics().scaled(0.25))
    with pytest.raises(Exception, match="stride"):
        camera.render(_lifted(0.0, 0.0, 0.0), None, 0)


def test_a_config_is_checked():
    with pytest.raises(Exception, match="side"):
        SquareConfig(side=-1.0)
