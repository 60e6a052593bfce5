"""The meshcat viewer's scene, built without a browser (an in-memory SceneRecorder)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wmra
from wmra.errors import DimensionError, InvalidValueError, ViewerError
from wmra.viz.scene import SceneRecorder
from wmra.viz.viewer import Camera, Viewer


@pytest.fixture(scope="module")
def spherical_run(scenario_run):
    return scenario_run("wmra-spherical", "ee-first-all")


@pytest.fixture(scope="module")
def run_viewer(spherical_run, wmra_robot):
    scene = SceneRecorder()
    viewer = Viewer(wmra_robot, scene)
    viewer.show_run(spherical_run.log, frames=6, fps=10.0)
    return viewer, scene


def _expected_visual_placements(robot, viewer, state):
    """Each visual's world placement from the robot's own FK (robot.forward), not the
    viewer's: its frame's placement, then the geometry's placement in that frame (a
    geometry's placement is given in its parent joint's frame)."""
    kin = robot.forward(state)
    out = {}
    for obj, name in zip(viewer.visual_model.geometryObjects, viewer.visual_nodes(), strict=True):
        frame = robot.model.frames[obj.parentFrame]
        in_frame = frame.placement.inverse() * obj.placement
        out[name] = (kin.placement(frame.name) * in_frame).homogeneous
    return out


@pytest.mark.parametrize("name", ["pmm", "wmra", "tiago"])
def test_robot_is_drawn_from_its_urdf_visuals(robots, name):
    robot = robots[name]
    scene = SceneRecorder()
    viewer = Viewer(robot, scene)
    geoms = viewer.visual_model.geometryObjects
    assert len(geoms) == {"pmm": 12, "wmra": 20, "tiago": 28}[name]
    state = robot.random_state(np.random.default_rng(3))
    viewer.display(state)
    expected = _expected_visual_placements(robot, viewer, state)
    for obj, node_name in zip(geoms, viewer.visual_nodes(), strict=True):
        node = scene.node(node_name)
        assert node.geometry is not None, node_name
        # Pinocchio applies the mesh scale on the transform
        T = expected[node_name] @ np.diag([*np.asarray(obj.meshScale).reshape(3), 1.0])
        np.testing.assert_allclose(scene.world_transform(node_name), T, atol=1e-9)
    kinds = {scene.node(n).geometry_type for n in viewer.visual_nodes()}
    if name == "tiago":  # real meshes from example-robot-data's share directory
        meshes = [n for n in viewer.visual_nodes() if scene.node(n).geometry_type == "_meshfile"]
        assert len(meshes) == 24, kinds  # the STL files, read from disk
        assert scene.node(meshes[0]).geometry.mesh_format == "stl"
        assert len(scene.node(meshes[0]).geometry.contents.data) > 1000
    else:
        assert {"BoxGeometry", "CylinderGeometry"} <= kinds


def test_run_paths_frames_and_animation(run_viewer, spherical_run, wmra_robot):
    viewer, scene = run_viewer
    log = spherical_run.log
    for name, field in (("ee_desired", "ee_pos_des"), ("ee_actual", "ee_pos")):
        line = scene.node(f"wmra/paths/{name}")
        assert line.geometry_type == "Line"
        np.testing.assert_allclose(line.geometry.geometry.position.T, log[field], atol=1e-6)
    platform = scene.node("wmra/paths/platform_actual").geometry.geometry.position.T
    np.testing.assert_allclose(platform[:, :2], log["platform"][:, :2], atol=1e-6)
    desired = scene.node("wmra/paths/platform_desired").geometry.geometry.position.T
    np.testing.assert_allclose(desired[:, :2], log["platform_des"][:, :2], atol=1e-6)

    # six frames of each, at evenly spaced rows, where the log says
    rows = np.linspace(0, log.rows - 1, 6).round().astype(int)
    ee_frames = scene.paths("wmra/frames/ee")
    assert len(ee_frames) == 6
    for k, i in enumerate(rows):
        T = scene.world_transform(f"wmra/frames/ee/{k}")
        np.testing.assert_allclose(T[:3, 3], log["ee_pos"][i], atol=1e-9)
        np.testing.assert_allclose(T[:3, :3], log["ee_rot"][i], atol=1e-9)
        P = scene.world_transform(f"wmra/frames/platform/{k}")
        np.testing.assert_allclose(P[:2, 3], log["platform"][i, :2], atol=1e-9)
        assert math.atan2(P[1, 0], P[0, 0]) == pytest.approx(log["platform"][i, 2], abs=1e-9)

    # the animation: one clip per visual, 10 frames per second of the run's time
    anim = scene.animation
    assert scene.animation_options == {"play": False, "repetitions": 1}
    duration = log["t"][-1] - log["t"][0]
    assert len(anim.clips) == len(viewer.visual_nodes())
    ee_id = wmra_robot.frame_id(wmra_robot.ee_frame)
    objs = viewer.visual_model.geometryObjects
    k = next(i for i, o in enumerate(objs) if o.parentFrame == ee_id)
    ee_node = viewer.visual_nodes()[k]
    clip = next(c for p, c in anim.clips.items() if p.lower() == "/meshcat/" + ee_node)
    pos = clip.tracks["position"]
    assert len(pos.frames) == math.floor(duration * 10) + 1
    # frame f shows row searchsorted(t, t0 + f/fps): its ee visual sits at the logged ee pose
    in_frame = wmra_robot.model.frames[ee_id].placement.inverse() * objs[k].placement
    offset = in_frame.translation
    for f in (0, len(pos.frames) // 2, len(pos.frames) - 1):
        i = min(int(np.searchsorted(log["t"], log["t"][0] + f / 10)), log.rows - 1)
        expected = log["ee_pos"][i] + log["ee_rot"][i] @ offset
        np.testing.assert_allclose(pos.values[f], expected, atol=1e-9)
        q = clip.tracks["quaternion"].values[f]  # (x, y, z, w)
        R_expected = log["ee_rot"][i] @ in_frame.rotation
        R = pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix()
        np.testing.assert_allclose(R, R_expected, atol=1e-9)
    # the robot is displayed at the first row
    expected = _expected_visual_placements(
        wmra_robot, viewer, wmra.State(log["arm"][0], log["platform"][0])
    )
    np.testing.assert_allclose(scene.world_transform(ee_node), expected[ee_node], atol=1e-9)


def test_for_log_reads_the_robot_from_the_log_file(tmp_path, scenario_run):
    log = scenario_run("pmm-track", "mm").log
    path = log.save(tmp_path / "run.npz")
    scene = SceneRecorder()
    viewer = Viewer.for_log(path, scene, animate=False)
    assert viewer.robot.name == "pmm"
    assert scene.animation is None
    assert len(scene.paths("wmra/frames/ee")) == 8
    # the camera sees every path point and the robot
    offset = scene.node("/Cameras/default/rotated/<object>").properties["position"]
    camera = viewer.framing(log)
    # meshcat looks at the page origin: the scene is shifted so that the target is there
    for path in ("wmra", "/Grid", "/Axes"):
        np.testing.assert_allclose(scene.node(path).transform[:3, 3], -np.array(camera.target))
    np.testing.assert_allclose(scene.node("/Cameras/default").transform, np.eye(4))
    world_offset = np.array([offset[0], -offset[2], offset[1]])  # y-up camera node -> z-up
    np.testing.assert_allclose(camera.target + world_offset, camera.position)
    # the shift moves the drawing, not the scene's own coordinates
    ee0 = scene.world_transform("wmra/frames/ee/0")[:3, 3] + camera.target
    np.testing.assert_allclose(ee0, log["ee_pos"][0], atol=1e-9)
    pts = np.vstack(
        [log["ee_pos"], viewer.robot_points(wmra.State(log["arm"][0], log["platform"][0]))]
    )
    px, depth = camera.project(pts, 800, 600)
    assert np.all(depth > 0)
    assert np.all((px >= 0) & (px <= [800, 600]))


def test_camera_projection():
    cam = Camera(target=(1.0, 2.0, 0.5), position=(1.0, -2.0, 0.5), fov_deg=90.0)
    right, up, forward = cam.basis()
    np.testing.assert_allclose(forward, [0, 1, 0])
    np.testing.assert_allclose(right, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-12)
    # 90° vertical field: the focal length is half the image height
    px, depth = cam.project(
        np.array([[1.0, 2.0, 0.5], [2.0, 2.0, 1.5], [1.0, -3.0, 0.5]]), 640, 480
    )
    np.testing.assert_allclose(px[0], [320, 240])
    np.testing.assert_allclose(px[1], [320 + 240 / 4, 240 - 240 / 4])
    np.testing.assert_allclose(depth, [4.0, 4.0, -1.0])
    with pytest.raises(InvalidValueError, match="straight above"):
        Camera(target=(0, 0, 0), position=(0, 0, 3))
    with pytest.raises(InvalidValueError, match="fov_deg"):
        Camera(target=(0, 0, 0), position=(1, 0, 0), fov_deg=0.0)


def test_bad_input(wmra_robot, spherical_run, pmm):
    scene = SceneRecorder()
    viewer = Viewer(wmra_robot, scene)
    with pytest.raises(DimensionError, match="expected"):
        viewer.show_path("p", np.zeros((5, 2)))
    with pytest.raises(InvalidValueError, match="finite"):
        viewer.show_path("p", np.full((5, 3), np.nan))
    with pytest.raises(DimensionError, match="arm joints"):
        Viewer(pmm, SceneRecorder()).show_run(spherical_run.log)
    with pytest.raises(InvalidValueError, match="fps"):
        viewer.animate([wmra_robot.state()] * 2, np.array([0.0, 1.0]), fps=0)
    bare = wmra.MobileManipulator(
        wmra_robot.model, ee_frame="ee_link", arm_joints=wmra_robot.arm_joints,
        drive=wmra_robot.drive,
    )  # fmt: skip
    with pytest.raises(ViewerError, match="no URDF text"):
        Viewer(bare, SceneRecorder())
    with pytest.raises(InvalidValueError, match="no scene node"):
        scene.node("wmra/nothing")


def test_missing_mesh_names_the_package_dirs(tmp_path):
    urdf = wmra.models.tiago_urdf()
    robot = wmra.MobileManipulator.from_urdf(
        urdf, package_dirs=[tmp_path], **wmra.models.ROBOTS["tiago"].kwargs
    )
    with pytest.raises(ViewerError, match="package_dirs"):
        Viewer(robot, SceneRecorder())
